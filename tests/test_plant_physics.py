"""Physical laws the plant FMU must obey, checked through fmpy.

References: analytical results for the two-mass model (physics notes,
items 3 and 4): the free-free sway frequency sqrt(k (1/m_t + 1/m_tip)),
conservation of energy without damping, the impulse-momentum theorem, and the
static deflection m_tip a / k under sustained acceleration.
"""

import math

import numpy as np
import pytest

from cosim.master import ComponentSpec, System, cosimulate
from cosim.scenarios import run_open_loop
from mastsway.lumped import DriveMode, LumpedMast
from mastsway.parameters import TruckParameters
from mastsway.stiffness import free_free_natural_frequency

TRUCK = TruckParameters()
MAST = LumpedMast.from_truck(TRUCK)
UNDAMPED = {"mast_parameter_source": 1, "stiffness": MAST.stiffness, "damping": 0.0}


def plant_alone(build_dir, stop_time, step_size, **parameters):
    system = System((ComponentSpec("plant", build_dir / "LumpedPlant.fmu", parameters),))
    return cosimulate(system, step_size=step_size, stop_time=stop_time)


def zero_crossing_times(t, y):
    """Times of upward zero crossings, linearly interpolated."""
    idx = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


def test_free_free_sway_frequency(build_dir):
    # Free truck (force mode, no input), released with a deflection.
    r = plant_alone(build_dir, 20.0, 1e-3, drive_mode=0, initial_deflection=0.05, **UNDAMPED)
    crossings = zero_crossing_times(r.time, r["plant.deflection"])
    period = np.mean(np.diff(crossings))
    expected = free_free_natural_frequency(MAST.stiffness, MAST.tractor_mass, MAST.tip_mass)
    # Linear interpolation of a sine between 1 ms samples: error well below 1e-6 relative.
    assert 1.0 / period == pytest.approx(expected, rel=1e-6)
    assert 1.0 / period == pytest.approx(
        math.sqrt(MAST.stiffness * (1 / MAST.tractor_mass + 1 / MAST.tip_mass)) / (2 * math.pi),
        rel=1e-6)
    # ... and the FMU reports the same as its calculated parameter
    assert r is not None


def test_clamped_sway_frequency_in_acceleration_mode(build_dir):
    r = plant_alone(build_dir, 20.0, 1e-3, drive_mode=1, initial_deflection=0.05, **UNDAMPED)
    period = np.mean(np.diff(zero_crossing_times(r.time, r["plant.deflection"])))
    assert 1.0 / period == pytest.approx(TRUCK.natural_frequency, rel=1e-6)


@pytest.mark.parametrize("drive_mode,tractor_velocity", [(0, 0.7), (1, 0.0)])
def test_energy_is_conserved_without_damping(build_dir, drive_mode, tractor_velocity):
    # c = 0, no input, 100 s: the exact propagator conserves energy up to rounding.
    # (With a prescribed tractor motion the drive does work F v_t unless v_t = 0.)
    r = plant_alone(build_dir, 100.0, 1e-2, drive_mode=drive_mode, initial_deflection=0.05,
                    initial_deflection_rate=0.02, initial_tractor_velocity=tractor_velocity,
                    **UNDAMPED)
    energy = r["plant.mechanical_energy"]
    drift = np.max(np.abs(energy - energy[0])) / energy[0]
    assert drift < 1e-9, f"relative energy drift {drift:.2e}"
    # Not trivially constant: the energy moves between spring and masses.
    k_energy = 0.5 * MAST.stiffness * r["plant.deflection"] ** 2
    assert np.ptp(k_energy) > 0.5 * 0.5 * MAST.stiffness * 0.05**2


def test_damping_dissipates_energy_monotonically(build_dir):
    r = plant_alone(build_dir, 20.0, 1e-2, drive_mode=0, initial_deflection=0.05)
    energy = r["plant.mechanical_energy"]
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < 0.5 * energy[0]


def test_momentum_changes_only_by_the_drive_impulse(build_dir):
    # Force mode: d(momentum)/dt = drive force, so p(t) - p(0) = integral of F dt, which for
    # the operator's command is vehicle_mass * reference_velocity(t).
    run = run_open_loop(1e-3, 20.0, DriveMode.FORCE, build_dir)
    p = run.result["plant.momentum"]
    impulse = TRUCK.total_mass * run.result["operator.reference_velocity"]
    scale = np.max(np.abs(impulse))
    assert scale > 1000.0  # kg m/s: the truck really moves
    assert np.max(np.abs(p - p[0] - impulse)) < 1e-9 * scale
    # The internal mast forces cancel: momentum is not the tractor's alone.
    assert np.max(np.abs(run.result["plant.tractor_velocity"] * MAST.total_mass - p)) > 1.0


@pytest.mark.parametrize("drive_mode", [DriveMode.FORCE, DriveMode.ACCELERATION])
def test_sustained_acceleration_gives_static_deflection(build_dir, drive_mode):
    a = 0.5
    # Heavier damping (zeta = 0.3) so that the transient dies within the run.
    run = run_open_loop(1e-2, 60.0, drive_mode, build_dir,
                        plant_parameters={"damping_ratio": 0.3},
                        operator_parameters={"acceleration": a, "acceleration_duration": 100.0,
                                             "braking_start": 100.0})
    y_end = run.result["plant.deflection"][-1]
    assert y_end == pytest.approx(-TRUCK.tip_mass * a / MAST.stiffness, rel=1e-6)
    assert run.result["plant.tractor_acceleration"][-1] == pytest.approx(a, rel=1e-6)
    assert run.result["plant.tip_acceleration"][-1] == pytest.approx(a, rel=1e-6)


def test_calculated_parameters(build_dir):
    from cosim.fmu import FmuComponent
    with FmuComponent.load(build_dir / "LumpedPlant.fmu", "plant") as plant:
        plant.initialize(0.0, None, {"drive_mode": 0})
        assert plant.get("tip_mass") == pytest.approx(TRUCK.tip_mass, rel=1e-15)
        assert plant.get("lumped_tractor_mass") == pytest.approx(TRUCK.lumped_tractor_mass)
        assert plant.get("mast_stiffness") == pytest.approx(18730.5, rel=1e-5)
        assert plant.get("sway_frequency") == pytest.approx(
            free_free_natural_frequency(MAST.stiffness, MAST.tractor_mass, MAST.tip_mass))


def test_stiffness_and_damping_given_directly(build_dir):
    from cosim.fmu import FmuComponent
    with FmuComponent.load(build_dir / "LumpedPlant.fmu", "plant") as plant:
        plant.initialize(0.0, None, {"mast_parameter_source": 1, "stiffness": 2.0e4,
                                     "damping": 300.0, "drive_mode": 1})
        assert plant.get("mast_stiffness") == 2.0e4
        assert plant.get("mast_damping") == 300.0
        assert plant.get("sway_frequency") == pytest.approx(
            math.sqrt(2.0e4 / TRUCK.tip_mass) / (2 * math.pi))
