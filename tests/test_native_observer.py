"""The SwayObserver's native step against its Python step, and the in-order filter.

After the first step at a step size the runtime asks the slave for its parameters and
the addresses of its state (``_observer_kernel``), and from then on
fmu_src/sway_observer/native_sway_observer.c does the whole step (the Kalman filter's
correction and prediction, the samples' ages, the stuck and outlier rules, the bias
jumps, the reference and the LQR feedback) and writes every output, without calling
into Python. The Python step (``mastsway.observer.ObserverState.step``) sums in the
order the C does (``in_order_dot``), so both give the same numbers to the bit: these
tests drive both paths (``MASTSWAY_FMU_NO_VALUE_BUFFER=1`` keeps every step in Python)
through every branch a run takes, and the ways back to Python (a sample of an age the
kernel has no row for, a restore, a refused step, a trace, a bad kernel answer).
"""

from __future__ import annotations

import math
import re
import sys

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.fmu import FmuComponent
from mastsway.observer import (
    ObserverState,
    in_order_dot,
    kalman_correction,
    kalman_prediction,
    solve_in_order,
)

from native_checks import counted
from native_checks import slave_object as _slave_object

INPUTS = ("measured_acceleration", "encoder_position", "encoder_valid",
          "feedforward_acceleration", "delivered_acceleration", "accelerometer_sample_time",
          "encoder_sample_time", "accelerometer_samples", "encoder_samples")


def _counted(component, methods=("do_step", "_observer_kernel")):
    return counted(component, methods)


class Sensors:
    """The observer's inputs at step k of h: a swaying tip's noisy acceleration and a
    creeping truck's position, sampled every ``period`` steps (sample_time the host
    time of the step before a new sample, as the sensors under the shipped order), with
    the faults of a run: the accelerometer stuck (steps 400 to 450), a jump of its
    value (600 to 612: outliers, then a bias jump), the encoder lost (700 to 760), a
    sensor that made no new sample (every 50th and 77th step), and one accelerometer
    sample two steps old (step ``odd_age``, None: none)."""

    def __init__(self, h, period=1, odd_age=900, seed=5):
        self.h, self.period, self.odd_age = h, period, odd_age
        self.rng = np.random.default_rng(seed)
        self.acc = [0.0, 0.0, 0.0]  # value, sample time, count
        self.enc = [0.0, 0.0, 0.0]

    def __call__(self, k):
        t, h, rng = k * self.h, self.h, self.rng
        value = 0.3 * math.sin(2 * math.pi * 1.1 * t) + rng.normal(0.0, 0.005)
        if 600 <= k < 612:
            value += 0.4
        position = 0.25 * t + rng.normal(0.0, 1e-4)
        sampled = k % self.period == 0
        if 400 <= k < 450:  # stuck: its samples go on, the value does not change
            value = self.acc[0]
        if sampled and k % 50 != 25:  # at odd_age, of an age the kernel has no row for
            self.acc = [value, (k - (2 if k == self.odd_age else 1)) * h, self.acc[2] + 1.0]
        if sampled and k % 77 != 3:
            self.enc = [position, (k - 1) * h, self.enc[2] + 1.0]
        valid = 0.0 if 700 <= k < 760 else 1.0
        command = 0.5 if 100 <= k < 300 else -0.5 if 800 <= k < 1000 else 0.0
        delivered = command * (1.0 - math.exp(-max(0.0, t - 0.1) / 0.08)) + rng.normal(0, 0.01)
        return [self.acc[0], self.enc[0], valid, command, delivered, self.acc[1], self.enc[1],
                self.acc[2], self.enc[2]]


def _run(fmu_paths, monkeypatch, native, parameters, steps, h=1e-3, restore_at=None,
         sensors=None):
    """(the inputs and outputs after each step, calls into the slave) of a SwayObserver
    stepped natively or on the Python path; optionally a state saved at step
    ``restore_at``, restored at the end and the same steps again."""
    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths["SwayObserver"], f"observer {'native' if native else 'py'}")
    try:
        c.initialize(0.0, 100.0, parameters)
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        calls = _counted(c)
        inputs = c.value_references(list(INPUTS))
        outputs = [v.valueReference for v in c.model_description.modelVariables
                   if v.causality == "output" and v.type == "Real"]
        sensors = sensors or Sensors(h)
        values = [sensors(k) for k in range(steps)]
        trace, saved = [], None
        for k in range(steps):
            if k == restore_at:
                saved = c.slave.getFMUstate()
            c.set_reals(inputs, values[k])
            c.do_step(k * h, h)
            trace.append(values[k] + c.get_reals(outputs))
        if saved is not None:
            c.slave.setFMUstate(saved)
            c.slave.freeFMUstate(saved)
            for k in range(restore_at, steps):
                c.set_reals(inputs, values[k])
                c.do_step(k * h, h)
                trace.append(values[k] + c.get_reals(outputs))
        names = list(INPUTS) + [v.name for v in c.model_description.modelVariables
                                if v.causality == "output" and v.type == "Real"]
        return np.array(trace), calls, names
    finally:
        c.close()


CASES = {
    "learnt ages": {"sample_age_source": 1},
    "fixed ages": {},
    "estimator": {"feedback_source": 0},
    "jumps of 8": {"sample_age_source": 1, "bias_jump_samples": 8, "outlier_threshold": 3.0},
}


@pytest.mark.parametrize("parameters", CASES.values(), ids=CASES.keys())
def test_native_steps_are_the_python_steps_to_the_bit_through_every_branch(
        fmu_paths, monkeypatch, parameters):
    steps = 1100
    native, calls, names = _run(fmu_paths, monkeypatch, True, parameters, steps)
    python, python_calls, _ = _run(fmu_paths, monkeypatch, False, parameters, steps)
    assert np.array_equal(native, python)
    learnt = parameters.get("sample_age_source") == 1
    # the first step, and with learnt ages the one sample two steps old, are Python's
    assert calls == {"do_step": 2 if learnt else 1, "_observer_kernel": 1}
    assert python_calls["do_step"] == steps
    out = dict(zip(names, native.T))
    # the branches did run: stuck (no correction meanwhile), outliers and a bias jump,
    # the lost encoder, the correction acting
    assert set(out["accelerometer_used"]) == {0.0, 1.0}
    stuck = out["accelerometer_used"] == 0.0
    assert np.all(out["state_feedback_acceleration"][stuck] == 0.0)
    assert out["bias_jumps"][-1] >= 1
    own = parameters.get("feedback_source", 1) == 1
    assert (np.max(np.abs(out["state_feedback_acceleration"])) > 1e-3) == own
    np.testing.assert_array_equal(out["state_feedback_time"], np.arange(steps) * 1e-3 + 1e-3)


def test_half_millisecond_steps_with_one_kilohertz_sensors_stay_native(fmu_paths, monkeypatch):
    # every other step has no new sample (its sensors' ages are then not looked at)
    h, steps = 5e-4, 1200
    runs = [_run(fmu_paths, monkeypatch, native, {"sample_age_source": 1}, steps, h,
                 sensors=Sensors(h, period=2, odd_age=None)) for native in (True, False)]
    assert np.array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == {"do_step": 1, "_observer_kernel": 1}


def test_a_restored_state_steps_on_as_the_python_path_does(fmu_paths, monkeypatch):
    parameters = {"sample_age_source": 1}
    native, calls, _ = _run(fmu_paths, monkeypatch, True, parameters, 700, restore_at=450)
    python, _, _ = _run(fmu_paths, monkeypatch, False, parameters, 700, restore_at=450)
    assert np.array_equal(native[450:700], native[700:])  # from the saved state again
    assert np.array_equal(native, python)
    assert calls == {"do_step": 2, "_observer_kernel": 2}  # the restore drops the kernel


def _refusal(fmu_paths, monkeypatch, native, bad):
    """The message of the step refused after 20 steps when ``bad(values)`` changes the
    inputs, and the Python steps from there on."""
    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths["SwayObserver"], f"refusing {native}")
    try:
        c.initialize(0.0, 10.0, {"sample_age_source": 1})
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        inputs, sensors = c.value_references(list(INPUTS)), Sensors(1e-3)
        for k in range(20):
            c.set_reals(inputs, sensors(k))
            c.do_step(k * 1e-3, 1e-3)
        calls = _counted(c)
        for k in range(20, 25):
            c.set_reals(inputs, bad(sensors(k)))
            try:
                c.do_step(k * 1e-3, 1e-3)
            except CosimError as error:
                return str(error).split(": ", 1)[1], calls
        raise AssertionError("no step was refused")
    finally:
        c.close()


REFUSED = {
    "not finite": (lambda v: [math.nan, *v[1:]], r"failed: input measured_acceleration = nan: must be finite$"),
    "samples lost": (lambda v: [*v[:7], v[7] + 1.0, v[8]],
                     r"the accelerometer made 2 samples in one step of 0.001 s"),
    "estimate not finite": (lambda v: [v[0], 1.7e308, v[2], -1.7e308, -1.7e308, *v[5:]],
                            r"the observer's estimate is not finite"),
}


@pytest.mark.parametrize("bad", REFUSED.values(), ids=REFUSED.keys())
def test_a_step_python_refuses_after_native_steps_is_refused_with_its_line(
        fmu_paths, monkeypatch, bad):
    change, message = bad
    native, calls = _refusal(fmu_paths, monkeypatch, True, change)
    python, _ = _refusal(fmu_paths, monkeypatch, False, change)
    assert native == python and "\n" not in native
    assert re.search(message, native), native
    assert calls["do_step"] >= 1  # the refused step was handed to Python


def test_a_trace_keeps_every_step_in_python(fmu_paths, tmp_path, monkeypatch):
    monkeypatch.setenv("MASTSWAY_FMU_TRACE", str(tmp_path))
    c = FmuComponent.load(fmu_paths["SwayObserver"], "traced observer")
    try:
        c.initialize(0.0, 10.0)
        calls = _counted(c, ("do_step",))
        for k in range(10):
            c.do_step(k * 1e-3, 1e-3)
        assert calls["do_step"] == 10
    finally:
        c.close()


@pytest.mark.parametrize("base", [1e-3, 1e-3 / 3], ids=["1 ms", "1/3 ms"])
def test_a_hosts_jittered_step_size_keeps_the_native_step_and_the_exact_numbers(
        fmu_paths, monkeypatch, base):
    # communication points as libcosim makes them (k * base): the step sizes differ by
    # ulps, and resolve as base does (mastsway_fmi.resolved_step)
    times = [k * base for k in range(1201)]
    assert len({b - a for a, b in zip(times, times[1:])}) > 5
    runs, calls = {}, {}
    for label, off in (("native", ""), ("python", "1"), ("exact", "")):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        c = FmuComponent.load(fmu_paths["SwayObserver"], f"jitter observer {label}")
        try:
            c.initialize(0.0, 10.0, {"sample_age_source": 1})
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
            calls[label] = _counted(c, ("do_step",))
            inputs = c.value_references(list(INPUTS))
            outputs = c.value_references(["deflection_estimate", "state_feedback_acceleration",
                                          "bias_estimate", "accelerometer_used"])
            rng = np.random.default_rng(2)
            trace = []
            for k in range(1200):
                previous = times[k - 1] if k else 0.0
                c.set_reals(inputs, [0.3 * math.sin(7.0 * times[k]) + rng.normal(0, 0.005),
                                     0.25 * times[k], 1.0, 0.1, 0.1, previous, previous,
                                     float(k), float(k)])
                c.do_step(times[k], times[k + 1] - times[k] if label != "exact" else base)
                trace.append(c.get_reals(outputs))
            runs[label] = np.array(trace)
        finally:
            c.close()
    assert calls["native"]["do_step"] == 1 and calls["python"]["do_step"] == 1200
    assert np.array_equal(runs["native"], runs["python"])
    assert np.array_equal(runs["native"], runs["exact"])


#: Answers to ``_observer_kernel`` the checks refuse: the good answer at the step size
#: asked (its arrays alive) and what is made wrong in it.
BAD_ANSWERS = {
    "short": lambda good, kernel, h: good[:-1],
    "null address": lambda good, kernel, h: [good[0], 0, *good[2:]],
    "an output's slot for an input": lambda good, kernel, h: good[:5] + [good[-1]] + good[6:],
    "an input's slot for an output": lambda good, kernel, h: good[:-1] + [good[5]],
    "parameters for another step size": lambda good, kernel, h: kernel(2.0 * h),
    "a memory without room for the outliers": lambda good, kernel, h:
        good[:4] + [good[4] - 1] + good[5:],
    "parameters of another length": lambda good, kernel, h: good[:3] + [good[3] - 9] + good[4:],
}


def test_a_kernel_answer_the_checks_refuse_keeps_the_steps_in_python(fmu_paths):
    c = FmuComponent.load(fmu_paths["SwayObserver"], "checked observer")
    try:
        c.initialize(0.0, 10.0)
        slave = _slave_object(c.name)
        good_kernel = slave._observer_kernel
        calls = _counted(c, ("do_step",))
        t, h = 0.0, 1e-3
        for label, make in [*BAD_ANSWERS.items(), ("good", lambda good, kernel, h: good)]:
            def answer(step_size, _make=make):
                return _make(good_kernel(step_size), good_kernel, step_size)
            slave._observer_kernel = answer
            h = 0.5e-3 if h == 1e-3 else 1e-3  # a new step size: asked again
            before = calls["do_step"]
            for _ in range(3):
                c.do_step(t, h)
                t += h
            assert calls["do_step"] - before == (1 if label == "good" else 3), label
    finally:
        c.close()


def test_ages_are_compared_before_rounding_as_round_resolves_them(fmu_paths):
    # the rows' age bounds: the floats x with round(x, 9) == age, whose ends round to it
    # and whose neighbours do not; a tie (1/1024 s: ...65) goes to the even digit
    c = FmuComponent.load(fmu_paths["SwayObserver"], "rounding observer")
    try:
        c.initialize(0.0, 10.0)
        resolving = type(_slave_object(c.name))._observer_kernel.__globals__["_resolving_to"]
    finally:
        c.close()
    rng = np.random.default_rng(9)
    ages = [1e-3, 1.262e-3, 0.0, round(1 / 1024, 9), 5e-4, -2e-3,
            *(round(float(a), 9) for a in rng.uniform(-0.01, 0.01, 40))]
    for age in ages:
        lo, hi = resolving(age)
        assert round(lo, 9) == age and round(hi, 9) == age, age
        assert round(math.nextafter(lo, -math.inf), 9) != age, age
        assert round(math.nextafter(hi, math.inf), 9) != age, age
        for x in rng.uniform(lo - 1e-9, hi + 1e-9, 50):
            assert (lo <= x <= hi) == (round(float(x), 9) == age)
    assert resolving(0.000976562)[1] == 1 / 1024  # the tie rounds down to ...62


# -- the variants: no Python between the first step and the end ------------------------
RUNS = {
    "observer_lqg bias step": ("observer_lqg", {"accelerometer.fault": 2,
                                                "accelerometer.fault_time": 0.6}),
    "observer_lqg stuck": ("observer_lqg", {"accelerometer.fault": 1,
                                            "accelerometer.fault_time": 0.6}),
    "observer_dashpot": ("observer_dashpot", {}),
}


@pytest.mark.parametrize("run", RUNS.values(), ids=RUNS.keys())
def test_a_variant_calls_no_observer_python_after_its_first_step_to_the_same_numbers(
        build_dir, monkeypatch, run):
    from cosim.master import cosimulate
    from cosim.variants import load_variant

    name, overrides = run
    variant = load_variant(name)
    calls: list[str] = []
    asked = []

    def profile(frame, event, arg):
        slave = frame.f_locals.get("self")
        if type(slave).__name__ in ("SwayObserver", "ObserverState"):
            if event == "return" and frame.f_code.co_name == "_observer_kernel":
                asked.append(True)
            elif event == "call" and asked:
                calls.append(frame.f_code.co_name)

    results = []
    for off in ("", "1"):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        sys.setprofile(profile if not off else None)
        try:
            result = cosimulate(variant.system(build_dir, overrides), step_size=1e-3,
                                stop_time=1.5)
        finally:
            sys.setprofile(None)
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        results.append(result)
    assert asked and calls == ["terminate"]  # fmi2Terminate at the end: no step's
    native, python = results
    assert native.columns.keys() == python.columns.keys()
    for column in native.columns:
        assert np.array_equal(native[column], python[column]), column
    observer = next(c for c, model, _ in variant.components if model == "SwayObserver")
    if overrides.get("accelerometer.fault") == 2:  # the fault's branch did run
        assert native[f"{observer}.bias_jumps"][-1] == 1
    if overrides.get("accelerometer.fault") == 1:
        assert np.min(native[f"{observer}.accelerometer_used"]) == 0.0


# -- the in-order filter against numpy's products (an independent reference) ------------
def _spd(rng, n):
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


def test_in_order_dot_sums_from_the_first_term_without_compensation():
    assert in_order_dot([1.0, 1.0, -1.0], [1e16, 1.0, 1e16]) == 0.0  # the 1 is lost
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=7), rng.normal(size=7)
    assert in_order_dot(a.tolist(), b.tolist()) == pytest.approx(float(a @ b), rel=1e-14)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_solve_in_order_is_the_linear_solve(m):
    rng = np.random.default_rng(m)
    s, b = _spd(rng, m), rng.normal(size=(m, 6))
    np.testing.assert_allclose(solve_in_order(s.tolist(), b.tolist()), np.linalg.solve(s, b),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_the_correction_and_prediction_are_the_kalman_filters_equations(m):
    rng = np.random.default_rng(10 + m)
    z, p = rng.normal(size=6), _spd(rng, 6) * 1e-3
    c, r, y = rng.normal(size=(m, 6)), np.diag(rng.uniform(0.1, 1.0, m)), rng.normal(size=m)
    s = c @ p @ c.T + r
    k = np.linalg.solve(s, c @ p).T
    ikc = np.eye(6) - k @ c
    z_new, p_new = kalman_correction(z.tolist(), p.ravel().tolist(), c.tolist(), r.tolist(),
                                     y.tolist())
    np.testing.assert_allclose(z_new, z + k @ (y - c @ z), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.reshape(p_new, (6, 6)), ikc @ p @ ikc.T + k @ r @ k.T,
                               rtol=1e-12, atol=1e-15)
    phi, gamma, qd = rng.normal(size=(6, 6)), rng.normal(size=6), _spd(rng, 6) * 1e-6
    z_pred, p_pred = kalman_prediction(z.tolist(), p.ravel().tolist(), phi.tolist(),
                                       gamma.tolist(), qd.tolist(), 0.3)
    np.testing.assert_allclose(z_pred, phi @ z + gamma * 0.3, rtol=1e-12, atol=1e-14)
    expected = phi @ p @ phi.T + qd
    np.testing.assert_allclose(np.reshape(p_pred, (6, 6)), expected, rtol=1e-12, atol=1e-15)
    assert np.array_equal(np.reshape(p_pred, (6, 6)), np.reshape(p_pred, (6, 6)).T)


def test_the_state_lives_in_one_array_the_step_never_rebinds():
    from mastsway.configure import sway_observer_from_parameters

    design, stuck, bias0, bias_std, *_, (threshold, jump), own = \
        sway_observer_from_parameters({"sample_age_source": 1})
    state = ObserverState(design, stuck, bias0, bias_std**2, threshold, jump, own)
    memory, address = state.memory, state.memory.ctypes.data
    sensors = Sensors(1e-3)
    saved = None
    for k in range(700):
        v = sensors(k)
        if k == 300:
            saved = state.state()
        state.step(1e-3, v[1], v[2] >= 0.5, v[0], v[3], v[4], k * 1e-3, *v[5:])
    assert state.memory is memory and state.memory.ctypes.data == address
    assert state.bias_jumps >= 1 and state.z is not None
    state.restore(saved)  # in place too
    assert state.memory is memory and state.state() == saved
