"""The truck's own hardware: traction drive, sensors, observer, and the variant using them.

References: the first-order lag's step response 1 - exp(-t/tau) and the
second-order one from scipy.signal (analytical / independent); the noise
standard deviation n_a sqrt(f_s / 2) of a sampled white noise of one-sided
density n_a; the steady Kalman covariance from scipy's discrete Riccati
solver and the LQR gain from python-control (independent of the filter's
own time-varying recursion and of scipy's continuous Riccati solver the design
calls). Tolerances are stated at each assertion.
"""

import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from cosim.variants import load_variant, run_variant
from mastsway.drive import GRAVITY, DriveOrder, DriveState, TractionDrive
from mastsway.observer import ObserverDesign, ObserverState
from mastsway.parameters import ParameterError
from mastsway.sensors import (Accelerometer, AccelerometerFault, AccelerometerState,
                              EncoderFault, EncoderState, WheelEncoder)

H = 1e-3


def step_response(drive: TractionDrive, seconds: float, command=1.0, corrective=0.0):
    state = DriveState(drive)
    out = []
    for _ in range(round(seconds / H)):
        state.step(command, corrective, H)
        out.append((state.acceleration, state.operator_acceleration,
                    state.corrective_acceleration))
    return np.array(out)


# --- drive -------------------------------------------------------------------------
def test_first_order_drive_follows_the_exact_lag():
    tau = 0.08
    a = step_response(TractionDrive(lag_time_constant=tau), 0.5)[:, 0]
    t = H * np.arange(1, a.size + 1)
    # exact discretization of an exact ODE: rounding only
    assert np.max(np.abs(a - (1.0 - np.exp(-t / tau)))) < 1e-12


def test_second_order_drive_matches_scipy():
    drive = TractionDrive(order=DriveOrder.SECOND, bandwidth=4.0, damping_ratio=0.7)
    a = step_response(drive, 1.0)[:, 0]
    w = 2 * math.pi * 4.0
    t = H * np.arange(0, a.size + 1)
    _, ref = scipy.signal.step(([w * w], [1.0, 2 * 0.7 * w, w * w]), T=t)
    # scipy.signal.step integrates with lsim (matrix exponential): agreement to 1e-9
    assert np.max(np.abs(a - ref[1:])) < 1e-9


def test_limits_budget_and_shares():
    drive = TractionDrive(lag_time_constant=0.02, max_acceleration=5.0,
                          friction_coefficient=0.3, driven_fraction=0.5,
                          corrective_budget=0.2)
    assert drive.acceleration_limit == pytest.approx(0.3 * GRAVITY * 0.5, rel=1e-15)
    out = step_response(drive, 1.0, command=1.0, corrective=0.9)
    # the budget cuts the correction to 0.2; the friction limit (1.47) does not bind
    assert out[-1, 0] == pytest.approx(1.2, abs=1e-9)
    assert out[-1, 2] == pytest.approx(0.2, abs=1e-9)
    out = step_response(drive, 1.0, command=1.4, corrective=0.2)
    assert np.max(np.abs(out[:, 0])) <= drive.acceleration_limit + 1e-15
    # the limit that cuts the sum is charged to the correction
    assert out[-1, 2] == pytest.approx(drive.acceleration_limit - 1.4, abs=1e-9)


def test_rate_limit_bounds_the_slope():
    drive = TractionDrive(lag_time_constant=0.01, rate_limit=2.0)
    a = step_response(drive, 1.0)[:, 0]
    assert np.max(np.diff(np.concatenate(([0.0], a)))) <= 2.0 * H * (1 + 1e-12)
    assert a[-1] == pytest.approx(1.0, abs=1e-6)  # it still gets there


@pytest.mark.parametrize("bad", [dict(lag_time_constant=-0.1), dict(driven_fraction=1.5),
                                 dict(order=3), dict(corrective_budget=math.nan)])
def test_drive_refuses_bad_parameters(bad):
    with pytest.raises(ParameterError, match=next(iter(bad)).replace("order", "drive_order")):
        TractionDrive(**bad)


# --- accelerometer ------------------------------------------------------------------
def samples(sensor, seconds, step=H, acceleration=0.0):
    state = AccelerometerState(sensor, 0.0)
    out = {}
    for k in range(round(seconds / step)):
        state.step(k * step, step, acceleration)
        out[round((k + 1) * step, 9)] = state.value
    return out


def test_noise_has_the_datasheet_density():
    sensor = Accelerometer(bias=0.0, bias_drift=0.0, resolution=0.0)
    values = np.array(list(samples(sensor, 20.0).values()))
    # 20 000 samples: the standard deviation is known to 0.5% (1 sigma); 3% is 6 sigma
    assert np.std(values) == pytest.approx(sensor.noise_density * math.sqrt(500.0), rel=0.03)
    assert abs(np.mean(values)) < 4 * sensor.noise_std / math.sqrt(values.size)


def test_noise_is_seeded_and_the_same_at_every_step_size():
    sensor = Accelerometer()
    a, b = samples(sensor, 1.0, step=1e-3), samples(sensor, 1.0, step=5e-3)
    common = sorted(set(a) & set(b))
    assert len(common) == 200
    # bit for bit: the same draws for the same samples
    assert [a[t] for t in common] == [b[t] for t in common]
    other = samples(Accelerometer(seed=2), 1.0)
    assert list(other.values()) != list(a.values())


def test_range_and_quantization():
    sensor = Accelerometer(measurement_range=1.0)
    values = np.array(list(samples(sensor, 0.2, acceleration=3.0).values()))
    assert np.all(np.abs(values) <= 1.0)
    steps = np.array(list(samples(Accelerometer(), 0.2, acceleration=0.3).values()))
    lsb = Accelerometer().resolution
    assert np.allclose(steps / lsb, np.round(steps / lsb), rtol=0, atol=1e-6)


def test_accelerometer_faults():
    stuck = Accelerometer(fault=AccelerometerFault.STUCK, fault_time=0.3, fault_duration=0.5)
    values = samples(stuck, 1.0)
    held = [v for t, v in values.items() if 0.3 <= t < 0.8 - 1e-9]
    assert len(held) == 500 and len(set(held)) == 1
    assert len({v for t, v in values.items() if t >= 0.8}) > 100
    base = np.array(list(samples(Accelerometer(bias_drift=0.0), 2.0).values()))
    step = np.array(list(samples(Accelerometer(fault=AccelerometerFault.BIAS_STEP,
                                               fault_time=1.0, bias_drift=0.0), 2.0).values()))
    diff = step - base
    # the same noise draws: the difference is the step, to within one bit of rounding
    assert np.max(np.abs(diff[:999])) == 0.0
    assert np.allclose(diff[1000:], 0.05, atol=Accelerometer().resolution)


# --- encoder -------------------------------------------------------------------------
def test_encoder_counts_and_loss():
    enc = WheelEncoder(fault=EncoderFault.LOST, fault_time=0.5)
    d = enc.distance_per_count
    assert d == pytest.approx(2 * math.pi * 0.17 / (256 * 20), rel=1e-15)
    state = EncoderState(enc, 0.0)
    for k in range(1000):  # 0.3 m/s
        state.step(k * H, H, 0.3 * k * H)
        if k == 400:
            assert state.valid and state.position == pytest.approx(0.3 * 0.4, abs=d)
            assert state.velocity == pytest.approx(0.3, abs=d / enc.velocity_window + 1e-9)
    assert not state.valid
    # the last count, at 0.499 s, is made from the input the step held: x(0.498)
    assert state.position == pytest.approx(0.3 * 0.498, abs=d)


# --- observer design -------------------------------------------------------------------
DESIGN = ObserverDesign(omega=2 * math.pi * 0.8, zeta=0.03, lag=0.08,
                        accelerometer_noise=Accelerometer().noise_std,
                        encoder_resolution=WheelEncoder().distance_per_count,
                        bias_drift=Accelerometer().bias_drift)


def test_filter_recursion_keeps_the_riccati_solution():
    """The steady prior covariance of scipy's discrete Riccati solver is a fixed point of the
    filter's own correct-and-predict recursion (Joseph form), to 1e-9 relative: rounding."""
    phi, gamma, qd, _, r = DESIGN.discrete(H)
    c, _ = DESIGN.delayed_measurement(H)  # what the filter measures: the sample's age
    steady = scipy.linalg.solve_discrete_are(phi.T, c.T, qd, r)
    state = ObserverState(DESIGN)
    state.p = steady.copy()
    state.step(H, 0.0, True, 0.0, 0.0, 0.0)
    assert np.allclose(state.p, steady, rtol=1e-9, atol=1e-9 * np.max(np.abs(steady)))
    # with a measurement missing the covariance grows instead (it is not used)
    state.p = steady.copy()
    state.step(H, 0.0, False, 0.0, 0.0, 0.0)
    assert state.p[0, 0] > steady[0, 0]


def test_feedback_gain_is_the_lqr_gain():
    w, z, tau = DESIGN.omega, DESIGN.zeta, DESIGN.lag
    a = np.zeros((5, 5))
    a[0, 1] = a[1, 4] = a[2, 3] = 1.0
    a[3, 2:5] = (-w * w, -2 * z * w, -1.0)
    a[4, 4] = -1.0 / tau
    b = np.zeros((5, 1))
    b[4, 0] = 1.0 / tau
    k, _, poles = control.lqr(a, b, np.diag([DESIGN.position_weight, DESIGN.velocity_weight,
                                              w * w, 1.0, 0.0]), DESIGN.effort_weight)
    assert np.allclose(DESIGN.feedback_gain(), np.ravel(k), rtol=1e-6)
    assert np.all(np.real(poles) < 0)


def test_no_feedback_on_a_coasting_estimate_while_the_accelerometer_is_stuck():
    """While the accelerometer's value has not changed for stuck_detection_time the sway
    estimate coasts on the model, and the correction is 0 (its model error is not sway:
    issue 22's stuck fault at harsh went from 0.67% to 0.07% of a/w2); it acts again as
    soon as the value changes."""
    state = ObserverState(DESIGN, stuck_detection_time=0.02)
    state.ref[2] = 1e-3  # the estimate 1 mm off the reference: a correction to make
    state.step(H, 0.0, True, 0.01, 0.0, 0.0)
    assert abs(state.feedback) > 1e-4
    for _ in range(round(0.02 / H) + 1):  # the same value for longer than 20 ms
        state.step(H, 0.0, True, 0.01, 0.0, 0.0)
    assert not state.accelerometer_used and state.feedback == 0.0
    state.step(H, 0.0, True, 0.011, 0.0, 0.0)
    assert state.accelerometer_used and abs(state.feedback) > 1e-4


# --- the variant: sensors in, drive out --------------------------------------------------
PLANT_OUTPUTS = {"plant.tip_acceleration", "plant.tractor_position"}


@pytest.mark.parametrize("name", ["observer_lqg", "observer_dashpot"])
def test_the_controller_reads_only_sensors_and_acts_only_through_the_drive(name):
    variant = load_variant(name)
    models = {name: model for name, model, _ in variant.components}
    for c in variant.connections:
        target = c.target.partition(".")[0]
        if models[target] == "SwayObserver":
            assert models[c.source.partition(".")[0]] in {
                "Accelerometer", "WheelEncoder", "TractionDrive", "InputShaper"}, c
        if models[target] == "Dashpot":  # the estimates, never the plant's velocities
            assert models[c.source.partition(".")[0]] == "SwayObserver", c
        if models[target] in ("LumpedPlant", "ContinuousPlant"):
            assert models[c.source.partition(".")[0]] == "TractionDrive", c
        if models[c.source.partition(".")[0]] in ("LumpedPlant",):
            assert c.source in PLANT_OUTPUTS and models[target] in {
                "Accelerometer", "WheelEncoder"}, c


FAULTS = {
    "none": {},
    "stuck accelerometer": {"accelerometer.fault": 1, "accelerometer.fault_time": 7.2},
    "bias step": {"accelerometer.fault": 2, "accelerometer.fault_time": 7.0},
    "twice the noise": {"accelerometer.fault": 3, "accelerometer.fault_time": 0.0},
    "lost encoder": {"encoder.fault": 1, "encoder.fault_time": 6.0},
}


#: What the loop leaves without noise at the seed default point, % of a/w^2: 0.022%
#: measured (cosim/studies/README.md), with margin; the noise's part adds at most that.
NOISE_FREE_RESIDUAL = 0.03


def _nominal_noise_quantile(p: float) -> float:
    """The p-quantile of the nominal residual the sensors' noise leaves at the seed default
    point, % of a/w^2 of the seed manoeuvre: the law cosim.studies.noise_floor_bound
    computes (checked against a simulation in tests/test_noise_floor_bound.py)."""
    from cosim.analysis import (amplitude_quantile, lqg_noise_covariance,
                                residual_amplitude_covariance)
    from cosim.studies.noise_floor_bound import braking_acceleration
    from mastsway.configure import (accelerometer_from_parameters, sway_observer_from_parameters,
                                    wheel_encoder_from_parameters)

    design = sway_observer_from_parameters({})[0]
    accelerometer, encoder = accelerometer_from_parameters({}), wheel_encoder_from_parameters({})
    cov = lqg_noise_covariance(design, H, accelerometer.noise_std, encoder.distance_per_count,
                               accelerometer.bias_drift)
    amplitude = residual_amplitude_covariance(cov, design.omega, design.zeta)
    unit = braking_acceleration("seed") / design.omega**2 / 100.0  # m per %
    return amplitude_quantile(amplitude, p) / unit


@pytest.mark.parametrize("fault", FAULTS)
def test_observer_lqg_meets_the_targets_with_and_without_faults(build_dir, fault):
    """Seed default point, seed manoeuvre. Targets (issue 22): 1.0 s without a fault, 0.5%
    with one; the correction within the 0.5 m/s2 budget; no drift of the tractor.

    Without a fault the residual is one draw of the accelerometer's noise through the
    feedback, whose law is computed (cosim.studies.noise_floor_bound): at this point it
    exceeds the nominal 0.2% with probability 23%, so one run cannot be held to 0.2%
    (the seed's noise record gave 0.185% with numpy's normal draws, 0.250% with the
    PCG64 polar stream the native Accelerometer computes; P(> 0.25%) = 13% by the law).
    The bound is the law's 99% quantile (0.41%) plus what the loop leaves without noise.

    The bias step is taken as a jump of the sensor (a tip acceleration cannot step); the
    run also reads back that the observer took exactly one."""
    run = run_variant("observer_lqg", stop_time=11.0, build_dir=build_dir,
                      overrides=FAULTS[fault])
    m = run.metrics
    if fault == "none":
        limit = _nominal_noise_quantile(0.99) + NOISE_FREE_RESIDUAL
        assert 0.3 < limit < 0.5  # the law as measured: a change of it is a finding
    else:
        limit = 0.5
    assert m.residual_percent_of_braking <= limit
    if fault == "none":
        assert m.settling_time <= 1.0
    assert m.peak_corrective_acceleration <= 0.45
    v = run.result["plant.tractor_velocity"]
    # the operator's go-stop ends at rest: the correction leaves no speed behind
    assert abs(v[-1]) < 2e-3
    jumps = run.result["controller.bias_jumps"][-1]
    assert jumps == (1 if fault == "bias step" else 0)


def test_noise_free_observer_lqg_is_the_shaped_command_through_the_drive(build_dir):
    """With ideal sensors (no noise, bias, drift or rounding; a fine encoder) and an exact
    model, the feedback has next to nothing to act on: the plant's deflection is the shaped
    command through the 80 ms drive lag, solved exactly (scipy.signal.lsim, zero-order hold
    of the recorded shaped command, the plant's clamped sway mode at the seed default).
    The variant steps the drive before the shaper, so the drive holds the shaped command of
    each step's start, as lsim does. What is left is the feedback acting on the samples'
    timing, whose ages the observer learns from their sample times: measured 0.078% of the
    peak deflection at 1 ms and 0.039% at 0.5 ms (0.046% and 0.036% with the fixed ages of
    a Gauss-Seidel master stepping the plant first; 0.25% and 0.15%, first order in h, when
    the drive was stepped after the shaper and took every impulse but the first one step
    early). Bound: 0.1% at both steps."""
    from cosim.variants import load_variant

    ideal = {"accelerometer.noise_psd": 0.0, "accelerometer.bias": 0.0,
             "accelerometer.bias_drift_psd": 0.0, "accelerometer.resolution": 0.0,
             "encoder.counts_per_revolution": 2.56e6}
    reference = load_variant("observer_lqg").reference()
    w, zeta = reference.sway_frequency, reference.sway_damping_ratio
    tau = 0.08
    # y'' + 2 zeta w y' + w^2 y = -a_t,  tau a_t' + a_t = shaped command
    system = scipy.signal.lti([-1.0], np.polymul([tau, 1.0], [1.0, 2 * zeta * w, w * w]))
    errors = {}
    for h in (1e-3, 5e-4):
        # the samples' age is one step: the observer learns it from their sample times
        run = run_variant("observer_lqg", step_size=h, stop_time=10.0, build_dir=build_dir,
                          overrides=ideal)
        _, y, _ = scipy.signal.lsim(system, run.result["shaper.shaped_acceleration"],
                                    run.result.time, interp=False)
        errors[h] = np.max(np.abs(run.result["plant.deflection"] - y)) / np.max(np.abs(y))
        assert np.max(np.abs(run.result["drive.corrective_acceleration"])) < 1e-3
    assert errors[1e-3] <= 1e-3 and errors[5e-4] <= 1e-3


def test_noise_free_observer_dashpot_is_the_exact_dashpot_through_the_drive(build_dir, tmp_path):
    """The observer-fed dashpot with ideal sensors against the same dashpot fed the plant's
    exact velocities through the same drive (the variant file with those two connections
    changed): the estimates' error on the deflection, measured 0.046% of the peak at 1 ms
    and 0.057% at 0.5 ms (the observer's model of the samples' age and its process noise);
    bound 0.2%. The observer's own correction stays 0 (feedback_source = 0)."""
    from cosim.variants import VARIANT_DIR

    ideal = {"accelerometer.noise_psd": 0.0, "accelerometer.bias": 0.0,
             "accelerometer.bias_drift_psd": 0.0, "accelerometer.resolution": 0.0,
             "encoder.counts_per_revolution": 2.56e6}
    text = (VARIANT_DIR / "observer_dashpot.toml").read_text()
    exact = tmp_path / "exact_dashpot_through_the_drive.toml"
    exact.write_text(text.replace('from = "observer.tractor_velocity_estimate"',
                                  'from = "plant.tractor_velocity"')
                     .replace('from = "observer.tip_velocity_estimate"', 'from = "plant.tip_velocity"'))
    assert exact.read_text().count('from = "plant.') == 4  # both replaced
    for h in (1e-3, 5e-4):
        fed = run_variant("observer_dashpot", step_size=h, stop_time=10.0,
                          build_dir=build_dir, overrides=ideal)
        reference = run_variant(exact, step_size=h, stop_time=10.0, build_dir=build_dir,
                                overrides=ideal)
        y, y_ref = fed.result["plant.deflection"], reference.result["plant.deflection"]
        assert np.max(np.abs(y - y_ref)) <= 2e-3 * np.max(np.abs(y_ref))
        assert np.max(np.abs(fed.result["observer.state_feedback_acceleration"])) == 0.0
        # the dashpot does act: the correction is the dashpot's force over the driven mass
        assert np.max(np.abs(fed.result["drive.corrective_acceleration"])) > 0.1


def test_the_drive_lag_is_the_traction_drive_s_alone(build_dir):
    """With a TractionDrive, --drive-lag and the benchmark's drive_lag study set its lag
    only: the dashpot's own simulated lag stays 0, else the lag would count twice."""
    from cosim import simulate
    from cosim.studies.benchmark import Case

    variant = load_variant("observer_dashpot")
    overrides = Case("observer_dashpot", "h360in_load0lb", drive_lag=0.12).overrides(variant)
    assert overrides["drive.lag_time_constant"] == 0.12
    assert "controller.lag_time_constant" not in overrides
    sim = simulate("observer_dashpot", drive_lag="120ms", stop=0.1, step=1e-2, build=build_dir)
    ran = sim.run.result.parameters
    assert ran["drive.lag_time_constant"] == pytest.approx(0.12, rel=1e-15)
    assert ran["controller.lag_time_constant"] == 0.0
    assert "drive lag 120 ms" in sim.ran["text"]


def test_the_scenario_reaches_the_drive_and_the_observer(build_dir):
    """--drive-lag sets the TractionDrive's lag (the observer keeps its 80 ms design, as a
    dashpot does); the ran line, read back from the FMUs, says so."""
    from cosim import simulate

    sim = simulate("observer_lqg", fork_height="250in", payload="1000lb", drive_lag="100ms",
                   stop=0.1, step=1e-3, build=build_dir)
    ran = sim.run.result.parameters
    assert ran["drive.lag_time_constant"] == pytest.approx(0.1, rel=1e-15)
    assert ran["controller.design_lag_time_constant"] == pytest.approx(0.08, rel=1e-15)
    assert "drive lag 100 ms" in sim.ran["text"]
    assert "controller and shaper designed for 250 in" in sim.ran["text"]


def test_the_shipped_studies_of_the_drive_parse_and_refuse_a_wrong_row(tmp_path):
    """The actuator-limits studies: 4 corners x 5 budgets x 4 lags; the noise floor: 4 x 10."""
    from pathlib import Path

    from cosim.errors import CosimError
    from cosim.studies.study import load_study

    studies = Path(__file__).resolve().parent.parent / "cosim" / "studies"
    for name, count in (("actuator_limits_seed", 80), ("actuator_limits_harsh", 80),
                        ("noise_floor", 40)):
        study = load_study(studies / f"{name}.toml")
        assert len(study.cases) == count
        assert {c.point for c in study.cases} == {
            "h360in_load0lb", "h360in_load1500lb", "h180in_load0lb", "h180in_load3000lb"}
    bad = (studies / "noise_floor.toml").read_text().replace('"h180in_load0lb"',
                                                              '"h999in_load0lb"')
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(CosimError, match="points.rows.*'h999in_load0lb' is not a Table A2 row"):
        load_study(tmp_path / "bad.toml")
