"""The seed's data and Table 1, reproduced from the parameter source.

References: seed document (shared/seed), Table A1 (inputs), Table A2
(measured f_n and zeta), Table 1 (k and c), and its Matlab script.
"""

import math

import pytest

from mastsway.parameters import SEED_DEFAULT_CONDITION, TABLE_A2, TruckParameters
from mastsway.stiffness import (clamped_natural_frequency, geometric_stiffness,
                                identified_damping, identified_stiffness, telescope_stiffnesses)
from mastsway.units import in4_to_m4, in_to_m, lb_to_kg

TRUCK = TruckParameters()


def sig(value: float, digits: int = 3) -> float:
    """Round to ``digits`` significant figures, as the seed prints its table."""
    return float(f"{value:.{digits - 1}e}")


def test_table_a1_masses_in_si():
    # Table A1 in lb, converted with the script's 0.45359 kg/lb; +115 kg carriage (script).
    assert TRUCK.tractor_mass == pytest.approx(4000 * 0.45359, rel=1e-15)
    assert TRUCK.payload_mass == pytest.approx(1500 * 0.45359, rel=1e-15)
    assert TRUCK.carriage_mass == pytest.approx(1088 * 0.45359 + 115, rel=1e-15)
    assert TRUCK.mast_mass == pytest.approx(765 * 0.45359, rel=1e-15)
    # Script: Mtip = 1/3*Mm + Mc + Mp
    assert TRUCK.tip_mass == pytest.approx(765 * 0.45359 / 3 + 115 + 1088 * 0.45359
                                           + 1500 * 0.45359, rel=1e-14)


def test_mass_is_conserved_by_lumping():
    # The mast share not at the tip moves with the tractor (physics notes, data).
    assert TRUCK.lumped_tractor_mass + TRUCK.tip_mass == pytest.approx(TRUCK.total_mass, rel=1e-15)


def test_table_1_identified_stiffness_and_damping():
    # Seed Table 1: k_eff from experimental data 1.87e4, c_eff 245 N s/m (3 s.f.).
    k = identified_stiffness(TRUCK.tip_mass, TRUCK.natural_frequency)
    c = identified_damping(TRUCK.tip_mass, TRUCK.natural_frequency, TRUCK.damping_ratio)
    assert sig(k) == 1.87e4
    assert sig(c) == 245.0


def test_cantilever_stiffness_is_3EI_over_L_cubed():
    # Analytical: the tip deflection of a cantilever is F L^3 / (3 E I).
    E, I, L = 200e9, in4_to_m4(93.0), in_to_m(153.0)
    k1 = telescope_stiffnesses(TRUCK)[0]
    assert k1 == pytest.approx(3 * E * I / L**3, rel=1e-15)
    assert 1.0 / k1 == pytest.approx(L**3 / (3 * E * I), rel=1e-15)


def test_geometric_stiffness_and_why_it_differs_from_the_seed():
    # Three telescopes in series with Table A1's inputs give 1.97e5 N/m.
    k_geom = geometric_stiffness(TRUCK)
    assert sig(k_geom) == 1.97e5
    # The seed's Table 1 prints 1.90e5 (3.6% lower), which Table A1's inputs cannot
    # give. A modulus of 193 GPa (the handbook value for stainless steel) reproduces
    # it to three figures: the seed most likely ran with E = 193 GPa, not the 200 GPa
    # its Table A1 states.
    assert sig(geometric_stiffness(TRUCK.replace(youngs_modulus=193e9))) == 1.90e5


def test_geometric_frequency_is_about_3_2_times_the_measured_one():
    # Seed, Results and Discussion: "approximately 3 times"; physics notes: about 3.2.
    f_geom = clamped_natural_frequency(geometric_stiffness(TRUCK), TRUCK.tip_mass)
    ratio = f_geom / TRUCK.natural_frequency
    assert ratio == pytest.approx(3.2, abs=0.05)
    # Exactly sqrt(k_geom / k_exp), both from the same tip mass.
    k_exp = identified_stiffness(TRUCK.tip_mass, TRUCK.natural_frequency)
    assert ratio == pytest.approx(math.sqrt(geometric_stiffness(TRUCK) / k_exp), rel=1e-12)


def test_table_a2_as_data():
    # Seed Table A2: 12 conditions, fork heights 180..360 in, loads 0..3000 lb.
    assert len(TABLE_A2) == 12
    heights = sorted({round(p.fork_height / 0.0254) for p in TABLE_A2})
    loads = sorted({round(p.load / 0.45359) for p in TABLE_A2})
    assert heights == [180, 240, 300, 360]
    assert loads == [0, 750, 1500, 3000]
    assert SEED_DEFAULT_CONDITION.name == "h360in_load1500lb"
    assert SEED_DEFAULT_CONDITION.natural_frequency == 0.5812
    assert SEED_DEFAULT_CONDITION.damping_ratio == 0.0239
    assert SEED_DEFAULT_CONDITION.truck() == TRUCK
    assert len({p.name for p in TABLE_A2}) == 12


def test_units():
    assert lb_to_kg(1.0) == 0.45359
    assert in_to_m(1.0) == 0.0254
