"""The scheduled LQG through the reach ram (mastsway.reach_lqg, ReachLqg.fmu).

References:
- the filter's model against the co-simulated loop itself: ``reach_lqg``'s plant, ram
  and accelerometer, run with the controller's commands, are the model's open-loop
  prediction from rest to rounding (1e-12 m) in the states, and to the accelerometer's
  resolution (20 bit over +-2 g: 3.7e-5 m/s^2) in its samples;
- the gain sequence ends at the steady-state Kalman gain: its doubling solution against
  scipy's solve_discrete_are (1e-10 of the covariance, 1e-8 of the gains) and its own
  Riccati residual (1e-13);
- the feedback is mastsway.reach_control.ram_lqr's (held to python-control in
  tests/test_reach.py);
- the native step: the slave's Python step (MASTSWAY_FMU_NO_VALUE_BUFFER=1), to the bit.
"""

import numpy as np
import pytest
import scipy.linalg

from cosim.errors import CosimError
from cosim.fmu import FmuComponent
from cosim.variants import load_variant, run_variant
from mastsway.configure import reach_lqg_from_parameters
from mastsway.parameters import ParameterError
from mastsway.reach_lqg import GAIN_TOLERANCE, N, stationary_covariance

H = 1e-3
#: The sensors without noise or bias: the model's own error is what is left.
QUIET = {"accelerometer.noise_psd": 0.0, "accelerometer.bias": 0.0,
         "accelerometer.bias_drift_psd": 0.0, "ram.position_noise": 0.0}


def test_the_filters_model_is_the_co_simulated_loop(build_dir):
    # the plant holds the ram's force of the step's start, the accelerometer low-passes
    # what the plant reports: the model takes both (force_hold = 1), so its prediction
    # from rest under the recorded commands is the run
    run = run_variant("reach_lqg", step_size=H, stop_time=8.0, build_dir=build_dir,
                      overrides=QUIET, input_extrapolation=False)
    r = run.result
    design = reach_lqg_from_parameters({})[0]
    phi, gamma, _, c, _ = design.discrete(H)
    u = r["controller.speed_command"]  # recorded at the end of the step it is applied in
    a = r["drive.tractor_acceleration"]
    x = np.zeros(N)
    states = np.empty((len(u), N))
    for k in range(len(u)):
        states[k] = x
        x = phi @ x + gamma[:, 0] * (u[k + 1] if k + 1 < len(u) else 0.0) + gamma[:, 1] * a[k]
    for name, i in (("plant.deflection", 0), ("plant.deflection_rate", 1),
                    ("plant.stroke", 2), ("plant.stroke_rate", 3)):
        assert np.max(np.abs(r[name] - states[:, i])) < 1e-12, name
    w = r["ram.hydraulic_force"] / design.ram.oil_stiffness
    assert np.max(np.abs(w - states[:, 5])) < 1e-12
    measured = r["accelerometer.measured_acceleration"]
    assert np.max(np.abs(measured - states @ c[0])) < 4e-5
    # the continuous loop's model (force_hold 0) misses the samples by 10 noise sigmas
    phi, gamma, _, c, _ = reach_lqg_from_parameters({"force_hold": 0})[0].discrete(H)
    x = np.zeros(N)
    for k in range(len(u)):
        states[k] = x
        x = phi @ x + gamma[:, 0] * (u[k + 1] if k + 1 < len(u) else 0.0) + gamma[:, 1] * a[k]
    assert np.max(np.abs(measured - states @ c[0])) > 0.05


def test_the_gains_end_at_the_steady_state_kalman_gain():
    design = reach_lqg_from_parameters({})[0]
    gains = design.gains(H)
    phi, _, qd, c, r = design.discrete(H)
    # the steady state by doubling (stationary_covariance), against scipy's QZ: the
    # covariances to 1e-10 of the largest, the gains to 1e-8 of each column's largest
    # (the bias's gain on the stroke is the most sensitive: 2e-9 apart), and the
    # doubling's Riccati residual at rounding (4e-14; scipy's 1.4e-13)
    p = scipy.linalg.solve_discrete_are(phi.T, c.T, qd, r)
    mine = stationary_covariance(phi, c, qd, r)
    assert np.max(np.abs(mine - p)) <= 1e-10 * np.max(np.abs(p))
    s = c @ mine @ c.T + r
    residual = phi @ mine @ phi.T - phi @ mine @ c.T @ np.linalg.solve(s, c @ mine @ phi.T) \
        + qd - mine
    assert np.max(np.abs(residual)) <= 1e-13 * np.max(np.abs(mine))
    steady = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
    scale = np.max(np.abs(steady), axis=0)
    assert np.all(np.abs(gains[-1] - steady) <= 1e-8 * scale)
    # the first gain within the tolerance is where the sequence ends
    assert np.any(np.abs(gains[-2] - steady) > GAIN_TOLERANCE * scale)
    assert 1 < len(gains) < 2000  # the bias is learnt in the first seconds
    assert np.all(gains[0, :6] == 0.0)  # the states at rest known: the bias alone moves


def test_the_estimate_follows_the_plant_on_the_seed_manoeuvre(build_dir):
    # with the sensors' noise and the accelerometer's 2 mg bias (the defaults): the
    # deflection estimate within 3 mm of the plant's (the peak is 45 mm), the stroke's
    # within 0.2 mm (the sensor's 0.1 mm resolution, and a step of the ram's 0.17 m/s:
    # the filter takes the Jacobi timing, a step staler than this Gauss-Seidel loop),
    # the bias learnt within 10 mm/s^2
    run = run_variant("reach_lqg", step_size=H, stop_time=13.0, build_dir=build_dir)
    r = run.result
    assert np.max(np.abs(r["controller.deflection_estimate"] - r["plant.deflection"])) < 3e-3
    assert np.max(np.abs(r["controller.stroke_estimate"] - r["plant.stroke"])) < 2e-4
    bias = r.parameters["accelerometer.bias"]
    assert abs(r["controller.bias_estimate"][-1] - bias) < 0.01
    # the ram does the work: it moves, the drive is the operator's command
    assert np.max(np.abs(r["plant.stroke"])) > 0.02
    limit = reach_lqg_from_parameters({})[0].ram.speed_limit
    assert np.max(np.abs(r["controller.speed_command"])) <= limit
    m = run.metrics
    assert m.at_rest  # nothing acts through the drive
    assert m.residual_percent_of_braking < 10.0  # open loop: 60-100 %


@pytest.mark.parametrize("bad, message", [
    ({"drive_mode": 0}, "drive_mode = 0"),
    ({"force_hold": 2}, "force_hold = 2"),
    ({"sample_delay": 3}, "sample_delay = 3"),
    ({"effort_weight": 0.0}, "effort_weight"),
    ({"accelerometer_bandwidth": 0.0}, "accelerometer_bandwidth"),
    ({"position_noise": 0.0, "position_resolution": 0.0}, "position_noise = 0.0"),
])
def test_bad_parameters_are_refused_in_one_line(bad, message):
    with pytest.raises(ParameterError, match=message):
        reach_lqg_from_parameters(bad)


def test_the_fmu_refuses_a_bad_parameter_naming_it(fmu_paths):
    c = FmuComponent.load(fmu_paths["ReachLqg"], "bad reach lqg")
    try:
        with pytest.raises(CosimError, match="effort_weight"):
            c.initialize(0.0, 1.0, {"effort_weight": -1.0})
    finally:
        c.close()


def _run(fmu_paths, monkeypatch, parameters, native: bool, steps: int = 400):
    from native_checks import counted

    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths["ReachLqg"], f"reach lqg {native} {sorted(parameters)}")
    try:
        c.initialize(0.0, 10.0, parameters)
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        calls = counted(c, ("do_step",))
        variables = c.model_description.modelVariables
        inputs = c.value_references(
            ["measured_acceleration", "measured_stroke", "delivered_acceleration"])
        outputs = [v.valueReference for v in variables if v.causality == "output"]
        rng = np.random.default_rng(5)
        trace = []
        for k in range(steps):
            c.set_reals(inputs, [rng.uniform(-1, 1), rng.uniform(-0.02, 0.02),
                                 rng.uniform(-1, 1)])
            c.do_step(k * H, H)
            trace.append(c.get_reals(outputs))
        return np.array(trace), calls["do_step"]
    finally:
        c.close()


@pytest.mark.parametrize("parameters", [
    {}, {"sample_delay": 0, "command_timing": 0}, {"force_hold": 0, "max_flow": 1e-5},
    {"feedback_law": 1}],
    ids=["defaults", "gauss-seidel timing", "continuous force, small ram", "tuned absorber"])
def test_the_native_step_gives_the_python_steps_numbers_to_the_bit(fmu_paths, monkeypatch,
                                                                   parameters):
    native, native_calls = _run(fmu_paths, monkeypatch, parameters, True)
    python, python_calls = _run(fmu_paths, monkeypatch, parameters, False)
    assert np.array_equal(native, python)
    assert native_calls == 1 and python_calls == 400
    assert np.any(native[:, 0] != 0.0)


def test_the_variant_cannot_be_put_on_another_plant():
    with pytest.raises(CosimError, match="cannot be swapped"):
        load_variant("reach_lqg").with_plant("ContinuousPlant")
    assert load_variant("reach_lqg").with_plant("LumpedPlant").name == "reach_lqg"


def test_the_tuned_absorber_law_makes_the_ram_the_den_hartog_absorber():
    # with a fast valve and a fast force loop the loop through the ram's linear part is
    # the ideal absorber's: F_ram = -(k_a s + c_a s') on the reach plant (its poles)
    import dataclasses

    from mastsway.lumped import DriveMode
    from mastsway.reach import INPUTS, state_space
    from mastsway.reach_control import absorber_law, den_hartog, ram_model
    from mastsway.units import in_to_m, lb_to_kg

    for height, load in ((360, 0), (360, 1500), (180, 3000)):
        design = reach_lqg_from_parameters({"feedback_law": 1, "fork_height": in_to_m(height),
                                            "payload_mass": lb_to_kg(load)})[0]
        mast = design.mast
        k_a, c_a = den_hartog(mast.mast_top_mass, mast.reach_mass, mast.stiffness)
        ideal = state_space(mast, DriveMode.ACCELERATION)
        force = INPUTS.index("ram_force")
        row = np.zeros(6)
        row[4], row[5] = -k_a, -c_a
        expected = np.linalg.eigvals(ideal.A + np.outer(ideal.B[:, force], row))
        expected = np.sort_complex(expected[np.abs(expected.imag) > 1e-9])
        fast = dataclasses.replace(design.ram, valve_time_constant=1e-4)
        a, b_u, _ = ram_model(mast, fast)
        law = absorber_law(mast, fast, 1000.0)
        poles = np.linalg.eigvals(a + np.outer(b_u, law.gain))
        slow = np.sort_complex(poles[(np.abs(poles.imag) > 1e-9) & (np.abs(poles) < 100.0)])
        np.testing.assert_allclose(slow, expected, rtol=2e-3)
        # the default valve (10 ms) inverted: damped, if less; the more the faster the
        # force loop (mastsway.reach_control.DEFAULT_FORCE_BANDWIDTH: 0.045 and 0.084 at
        # 360 in unladen, the lightest absorber)
        a, b_u, _ = ram_model(mast, design.ram)
        for bandwidth, least in ((50.0, 0.04), (100.0, 0.08)):
            poles = np.linalg.eigvals(a + np.outer(b_u, absorber_law(mast, design.ram,
                                                                     bandwidth).gain))
            sway = poles[(np.abs(poles.imag) > 1e-9) & (np.abs(poles) < 100.0)]
            assert np.all(poles.real < 0.0) and np.min(-sway.real / np.abs(sway)) > least


def test_each_laws_parameters_act_only_under_it():
    from mastsway.interfaces import acts

    lqr, absorber = {"feedback_law": 0}, {"feedback_law": 1}
    assert acts("ReachLqg", "effort_weight", lqr) and not acts("ReachLqg", "effort_weight",
                                                               absorber)
    assert acts("ReachLqg", "force_loop_bandwidth", absorber)
    assert not acts("ReachLqg", "force_loop_bandwidth", lqr)
    one = reach_lqg_from_parameters({"feedback_law": 1})[0].feedback()
    two = reach_lqg_from_parameters({"feedback_law": 1, "force_loop_bandwidth": 100.0})[0]
    assert one.gain != two.feedback().gain
