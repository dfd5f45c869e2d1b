"""Controllers that follow the operating point (gain_source / design_source = 1).

References: the closed-loop sway damping over the dashpot gain scanned with
python-control (plant from mastsway.lumped, drive lag as a transfer function
1/(tau s + 1), positive feedback of y' through control.feedback; 3000 gains,
log-spaced, then the neighbourhood of the best refined 100-fold), independent
of the design's own search; the proof mass's tuning and LQR design of
mastsway.interfaces.default_proof_mass, which the parameter sets carry.
"""

import math

import control
import numpy as np
import pytest

from cosim.fmu import FmuComponent
from mastsway.configure import designed_plant, operating_point_parameters, parameter_sets
from mastsway.dashpot import best_gain
from mastsway.interfaces import dashpot_interface
from mastsway.lumped import DriveMode, LumpedMast, state_space
from mastsway.schedule import table_a2_points

LAG = 0.08
SCHEDULED = {"gain_source": 1, "design_lag_time_constant": LAG, "lag_time_constant": LAG,
             "force_limit_source": 1, "acceleration_limit": 0.5}


def scanned_best_damping(mast: LumpedMast, lag: float) -> tuple[float, float]:
    """(gain, damping) maximising the least oscillatory damping, python-control scan."""
    ss = state_space(mast, DriveMode.ACCELERATION)
    j = ss.inputs.index("tractor_control_force")
    k = ss.outputs.index("deflection_rate")
    plant = control.ss(ss.A, ss.B[:, [j]], ss.C[[k]], ss.D[[k]][:, [j]])
    drive = control.tf([1.0], [lag, 1.0])

    def damping(g):
        loop = control.feedback(plant * drive, g, sign=+1)  # F = +g y'
        poles = control.poles(loop)
        osc = poles[np.abs(poles.imag) > 1e-9]
        return float(np.min(-osc.real / np.abs(osc)))

    gains = np.geomspace(1e2, 1e6, 3000)
    zetas = [damping(g) for g in gains]
    i = int(np.argmax(zetas))
    fine = np.linspace(gains[max(i - 1, 0)], gains[min(i + 1, len(gains) - 1)], 301)
    zf = [damping(g) for g in fine]
    return float(fine[int(np.argmax(zf))]), float(max(zf))


def fmu_values(path, parameters, names):
    with FmuComponent.load(path, "dashpot") as fmu:
        fmu.initialize(0.0, 1.0, parameters)
        return {n: fmu.get(n) for n in names}


@pytest.mark.parametrize("point", table_a2_points(), ids=lambda p: p.name)
def test_scheduled_gain_gives_the_best_damping_at_every_point(fmu_paths, point):
    # Issue 11: the design's closed-loop damping equals the scan's maximum within 1%.
    values = fmu_values(fmu_paths["Dashpot"], {**SCHEDULED, "fork_height": point.fork_height,
                                               "payload_mass": point.load},
                        ["applied_gain", "design_damping_ratio", "applied_force_limit",
                         "design_pole_frequency"])
    mast = LumpedMast.from_truck(point.truck())
    gain, zeta = scanned_best_damping(mast, LAG)
    assert values["design_damping_ratio"] == pytest.approx(zeta, rel=0.01)
    assert values["applied_gain"] == pytest.approx(gain, rel=0.05)  # the optimum is flat
    # the limit as a corrective acceleration: 0.5 m/s^2 times the lumped tractor mass
    assert values["applied_force_limit"] == pytest.approx(0.5 * mast.tractor_mass, rel=1e-12)
    # the dashpot moves the sway pole up (issue 11: to 1.0-2.9 Hz)
    assert 0.9 < values["design_pole_frequency"] < 3.0


def test_a_frequency_error_moves_the_design_not_the_plant(fmu_paths):
    point = table_a2_points()[5]
    base = {**SCHEDULED, "fork_height": point.fork_height, "payload_mass": point.load}
    off = fmu_values(fmu_paths["Dashpot"], {**base, "frequency_error": 0.25}, ["applied_gain"])
    truck = point.truck()
    wrong = LumpedMast.from_truck(truck.replace(natural_frequency=1.25 * truck.natural_frequency))
    assert off["applied_gain"] == pytest.approx(best_gain(wrong, DriveMode.ACCELERATION,
                                                          LAG).gain, rel=1e-9)
    assert off["applied_gain"] > fmu_values(fmu_paths["Dashpot"], base, ["applied_gain"])[
        "applied_gain"]


def test_given_gain_keeps_the_seed_behaviour(fmu_paths):
    values = fmu_values(fmu_paths["Dashpot"], {}, ["applied_gain", "applied_force_limit"])
    d = dashpot_interface()
    assert values["applied_gain"] == d["gain"].start == 5000.0
    assert values["applied_force_limit"] == d["force_limit"].start


@pytest.mark.parametrize("name", [p.name for p in table_a2_points()[::4]])
def test_scheduled_proof_mass_is_the_design_the_parameter_sets_carry(fmu_paths, name):
    # The sets bind the tuning target and LQR gains designed offline for the point;
    # design_source = 1 must compute the same in the FMU from fork height and load.
    carried = parameter_sets()[name]["ProofMassActuator"]
    with FmuComponent.load(fmu_paths["ProofMassActuator"], "pma") as fmu:
        fmu.initialize(0.0, 1.0, {"design_source": 1, "control_mode": 2,
                                  "fork_height": carried["fork_height"],
                                  "payload_mass": carried["payload_mass"]})
        assert fmu.get("applied_target_frequency") == pytest.approx(
            carried["target_frequency"], rel=1e-12)
        assert fmu.get("applied_target_modal_mass") == pytest.approx(
            carried["target_modal_mass"], rel=1e-12)
        for gain in ("gain_deflection", "gain_deflection_rate", "gain_stroke",
                     "gain_stroke_rate"):
            assert fmu.get(f"applied_{gain}") == pytest.approx(carried[gain], rel=1e-8), gain


def test_designed_plant_refuses_a_wild_frequency_error():
    p = {"tractor_mass": 1814.36, "payload_mass": 0.0, "carriage_mass": 608.5,
         "mast_mass": 347.0, "mast_tip_mass_fraction": 1 / 3, "drive_mode": 1,
         "fork_height": 9.144, "frequency_error": 3.0}
    with pytest.raises(ValueError, match=r"frequency_error = 3.0: must lie in \[-0.5, 1.0\]"):
        designed_plant(p)
    assert operating_point_parameters()["Dashpot"]["fork_height"] == pytest.approx(9.144)
