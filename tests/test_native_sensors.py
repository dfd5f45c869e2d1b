"""The sensors' native steps (Accelerometer, WheelEncoder) against Python, their noise
stream, and steps too long to take.

After the first step at a step size the runtime asks the slave for its kernel
(``_accelerometer_kernel``, ``_encoder_kernel``) and from then on steps the sensor
in C (fmu_src/accelerometer/native_accelerometer.c,
fmu_src/wheel_encoder/native_wheel_encoder.c) on the same arrays the Python step
advances. References and tolerances:

- the native steps against the Python path (``MASTSWAY_FMU_NO_VALUE_BUFFER=1``):
  every output after every step and the serialized state at the end, bit for bit,
  with every fault, several samples per step and none, saturation, no quantizer,
  step sizes changing in runs, a restored and a deserialized state;
- the noise against PCG64's raw outputs (numpy's bit generator, seeded as the
  FMU's ``seed``) through Marsaglia's polar method, written out here from the
  Accelerometer's README: bit for bit;
- the noise's law: mean, variance, correlation of a pair and kurtosis of 200 000
  deviates within 5 standard errors of N(0, 1)'s, and a Kolmogorov-Smirnov p-value
  above 1e-3;
- a step of 1e300 s (and one holding one sample more than the limit): refused at
  once on both paths, with one line naming the step size and the limit, the
  sensor's state unchanged.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.stats

from cosim.errors import CosimError
from cosim.fmu import FmuComponent
from mastsway.configure import accelerometer_from_parameters
from mastsway.parameters import ParameterError
from mastsway.sensors import (MAX_SAMPLES_PER_STEP, Accelerometer, AccelerometerState,
                              EncoderState, WheelEncoder, normal_pair, samples_due)

from test_native_step import _counted

KERNEL = {"Accelerometer": "_accelerometer_kernel", "WheelEncoder": "_encoder_kernel"}
INPUT = {"Accelerometer": "true_acceleration", "WheelEncoder": "true_position"}


def _signal(model, t, rng):
    """An input that moves: a sway-like acceleration, a truck's travel."""
    if model == "Accelerometer":
        return 0.4 * math.sin(2 * math.pi * 0.6 * t) + rng.normal(0.0, 0.01)
    return 0.3 * t + 0.02 * math.sin(5.0 * t) + rng.normal(0.0, 1e-4)


def _load(fmu_paths, monkeypatch, model, native, parameters, name):
    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths[model], f"{name} {'native' if native else 'python'}")
    c.initialize(0.0, 100.0, parameters)  # the path is chosen when initialization ends
    monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
    return c


def _outputs(c):
    return [v.valueReference for v in c.model_description.modelVariables
            if v.causality == "output" and v.type == "Real"]


#: (step size, steps): runs of one step size, so that each run is one Python step and
#: then native ones; 2.3 ms holds two or three samples at 1 kHz, 0.4 ms none in some
SCHEDULE = [(1e-3, 400), (2.3e-3, 150), (0.4e-3, 300), (1e-3, 300), (5e-3, 60)]


def _run(fmu_paths, monkeypatch, model, native, parameters, restore_at=250):
    """Outputs after every step of SCHEDULE; a state taken at step ``restore_at`` is
    restored once 200 steps after it (and once more, serialized and deserialized), and
    the steps from it repeated. Returns the rows, the serialized state at the end, the
    calls into the slave's do_step and kernel method, and how many steps the native
    path must leave to Python: the first of each run of a step size and the first after
    a restore."""
    c = _load(fmu_paths, monkeypatch, model, native, parameters, f"{model} bits")
    try:
        calls = _counted(c, ("do_step", KERNEL[model]))
        ref = c.value_references([INPUT[model]])
        outputs = _outputs(c)
        rng = np.random.default_rng(5)
        steps = [h for h, n in SCHEDULE for _ in range(n)]
        rows, t, saved, k, replays = [], 0.0, None, 0, 0
        asks, last_h = 0, None
        while k < len(steps):
            if k == restore_at and saved is None:
                saved = (t, c.slave.getFMUstate())
            c.set_reals(ref, [_signal(model, t, rng)])
            c.step(t, steps[k])
            asks += steps[k] != last_h
            last_h = steps[k]
            t += steps[k]
            rows.append(c.get_reals(outputs))
            k += 1
            if k == restore_at + 200 and replays < 2:
                state = saved[1]
                if replays == 1:  # through bytes, as a host stores it
                    state = c.slave.deSerializeFMUstate(c.slave.serializeFMUstate(saved[1]))
                c.slave.setFMUstate(state)  # drops the kernel
                t, k, last_h = saved[0], restore_at, None
                replays += 1
        final = c.slave.serializeFMUstate(c.slave.getFMUstate())
        return np.array(rows), bytes(final), calls, asks
    finally:
        c.close()


CASES = [
    ("Accelerometer", {}),
    ("Accelerometer", {"fault": 1, "fault_time": 0.3, "fault_duration": 0.4}),
    ("Accelerometer", {"fault": 2, "fault_time": 0.5, "fault_bias_step": -0.03}),
    ("Accelerometer", {"fault": 3, "fault_time": 0.2, "measurement_range": 0.3}),  # saturates
    ("Accelerometer", {"resolution": 0.0, "sample_rate": 3000.0, "bandwidth": 40.0,
                       "seed": 2**31 - 1}),
    ("WheelEncoder", {}),
    ("WheelEncoder", {"fault": 1, "fault_time": 0.7}),
    ("WheelEncoder", {"velocity_window": 0.0005, "sample_rate": 4000.0}),  # W = 2
]


@pytest.mark.parametrize(("model", "parameters"), CASES,
                         ids=[f"{m} {p}" if p else m for m, p in CASES])
def test_native_steps_give_the_python_path_s_numbers_to_the_bit(fmu_paths, monkeypatch,
                                                                model, parameters):
    native, native_state, calls, asks = _run(fmu_paths, monkeypatch, model, True, parameters)
    python, python_state, python_calls, _ = _run(fmu_paths, monkeypatch, model, False,
                                                 parameters)
    assert np.array_equal(native, python)
    assert native_state == python_state  # the generator's words and the memory too
    assert calls == {"do_step": asks, KERNEL[model]: asks}
    assert python_calls["do_step"] == len(python) == len(native) > 10 * asks
    assert np.ptp(native, axis=0).max() > 0  # the outputs move


@pytest.mark.parametrize("model", sorted(KERNEL))
def test_after_the_first_step_a_sensor_steps_without_python(fmu_paths, monkeypatch, model):
    c = _load(fmu_paths, monkeypatch, model, True, {}, f"{model} counted")
    try:
        calls = _counted(c, ("do_step", "_publish", KERNEL[model]))
        ref, outputs = c.value_references([INPUT[model]]), _outputs(c)
        for k in range(100):
            c.set_reals(ref, [1e-3 * k])
            c.step(k * 1e-3, 1e-3)
            c.get_reals(outputs)
        assert calls == {"do_step": 1, "_publish": 1, KERNEL[model]: 1}
        samples = c.get_reals(c.value_references(["samples"]))[0]
        assert samples == 101.0  # the one at the start time and one a step
    finally:
        c.close()


@pytest.mark.parametrize("model", sorted(KERNEL))
def test_a_trace_keeps_every_sensor_step_in_python(fmu_paths, monkeypatch, tmp_path, model):
    monkeypatch.setenv("MASTSWAY_FMU_TRACE", str(tmp_path))
    c = _load(fmu_paths, monkeypatch, model, True, {}, f"{model} traced")
    try:
        calls = _counted(c, ("do_step",))
        for k in range(10):
            c.step(k * 1e-3, 1e-3)
        assert calls["do_step"] == 10
    finally:
        c.close()


# -- the noise stream ------------------------------------------------------------------
def _documented_pairs(seed, n):
    """n pairs (w, v) as the Accelerometer's README states them: PCG64(seed)'s raw
    outputs r, x = floor(r / 2^11) 2^-52 - 1 and y likewise, s = x^2 + y^2, taken if
    0 < s < 1, (x, y) sqrt(-2 ln s / s)."""
    bits = np.random.PCG64(seed)
    pairs = []
    while len(pairs) < n:
        x = (bits.random_raw() >> 11) * 2.0**-52 - 1.0
        y = (bits.random_raw() >> 11) * 2.0**-52 - 1.0
        s = x * x + y * y
        if 0.0 < s < 1.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            pairs.append((x * f, y * f))
    return pairs


@pytest.mark.parametrize("seed", [1, 0, 2**31 - 1])
def test_the_noise_is_pcg64_through_the_polar_method(fmu_paths, monkeypatch, seed):
    # no bias, no rounding, no range to speak of, at rest: the sample is sigma w_n; with
    # the white noise off and the drift on, it is the bias b_n = b_n-1 + sigma_b v_n
    n = 1500
    pairs = _documented_pairs(seed, n + 1)  # the first pair: the sample at t0
    white = {"bias": 0.0, "resolution": 0.0, "measurement_range": 1e4, "bias_drift_psd": 0.0,
             "seed": seed}
    drift = {**white, "noise_psd": 0.0, "bias_drift_psd": 1e-6}
    for parameters, check in ((white, "w"), (drift, "v")):
        c = _load(fmu_paths, monkeypatch, "Accelerometer", True, parameters, f"noise {check}")
        try:
            calls = _counted(c, ("do_step",))
            out = c.value_references(["measured_acceleration"])
            values = []
            for k in range(n):
                c.step(k * 1e-3, 1e-3)
                values.append(c.get_reals(out)[0])
            assert calls["do_step"] == 1  # native from the second step on
        finally:
            c.close()
        # sigma and the drift step as the FMU has them from its parameters
        sensor = accelerometer_from_parameters(parameters)
        if check == "w":
            expected = [sensor.noise_std * w for w, _ in pairs[1:]]
        else:
            bias, expected = 0.0, []
            for _, v in pairs[1:]:
                bias += sensor.drift_per_sample * v
                expected.append(bias)
        assert values == expected, check


def test_the_noise_has_the_law_of_independent_standard_normals():
    bits = np.random.PCG64(12345)
    pairs = np.array([normal_pair(bits.random_raw) for _ in range(100_000)])
    z = pairs.ravel()
    n = z.size
    assert abs(z.mean()) < 5 / math.sqrt(n)
    assert abs(z.var() - 1.0) < 5 * math.sqrt(2.0 / n)
    assert abs(np.corrcoef(pairs[:, 0], pairs[:, 1])[0, 1]) < 5 / math.sqrt(n / 2)
    assert abs(scipy.stats.kurtosis(z, fisher=False) - 3.0) < 5 * math.sqrt(24.0 / n)
    assert scipy.stats.kstest(z, "norm").pvalue > 1e-3


# -- steps too long to take ---------------------------------------------------------------
@pytest.mark.timeout(120)
@pytest.mark.parametrize("native", [True, False], ids=["native", "python path"])
@pytest.mark.parametrize("model", sorted(KERNEL))
def test_a_step_of_1e300_s_is_refused_at_once_naming_it(fmu_paths, monkeypatch, model, native):
    c = _load(fmu_paths, monkeypatch, model, native, {}, f"{model} long step")
    try:
        for k in range(3):  # the kernel is there on the native path
            c.step(k * 1e-3, 1e-3)
        with pytest.raises(CosimError) as error:
            c.step(3e-3, 1e300)
        line = str(error.value).split(": ", 1)[1]
        assert "communication step size = 1e+300 s" in line, line
        assert f"more than the {MAX_SAMPLES_PER_STEP} a step may hold" in line, line
        assert "\n" not in line
    finally:
        c.close()


@pytest.mark.parametrize("make", [
    lambda: AccelerometerState(Accelerometer(), 0.0),
    lambda: EncoderState(WheelEncoder(), 0.0),
], ids=["accelerometer", "encoder"])
def test_the_physics_refuses_a_long_step_and_changes_nothing(make):
    state = make()
    state.step(0.0, 2e-3, 0.1)
    before = json.dumps(state.state())
    for h in (1e300, 1.7e308, (MAX_SAMPLES_PER_STEP + 1.5) / 1000.0):
        with pytest.raises(ParameterError, match="a step may hold"):
            state.step(2e-3, h, 0.1)
        assert json.dumps(state.state()) == before
    state.step(2e-3, 1e-3, 0.1)  # and it steps on
    assert state.index == 3


def test_a_step_may_hold_the_limit_and_no_more():
    rate = 1000.0
    # samples 1 .. MAX due in (0, MAX / rate]; one more sample is one too many
    assert samples_due(0.0, MAX_SAMPLES_PER_STEP / rate, 0.0, rate, 0) == MAX_SAMPLES_PER_STEP
    with pytest.raises(ParameterError, match=r"1e\+06 samples|1\.0\de\+06 samples"):
        samples_due(0.0, (MAX_SAMPLES_PER_STEP + 1) / rate, 0.0, rate, 0)
    # counted from the last sample made, not from the start
    assert samples_due(5.0, 1e-3, 0.0, rate, 5000) == 1


def test_a_filter_that_overflows_is_refused_alike_on_both_paths(fmu_paths, monkeypatch):
    lines = []
    for native in (True, False):
        c = _load(fmu_paths, monkeypatch, "Accelerometer", native, {}, "overflow")
        try:
            ref = c.value_references(["true_acceleration"])
            c.set_reals(ref, [-1.7e308])
            for k in range(3):  # the filter state follows it to about -1.7e308
                c.step(k * 1e-3, 1e-3)
            c.set_reals(ref, [1.7e308])  # a + (a_f - a) e^-x: -inf
            with pytest.raises(CosimError) as error:
                c.step(3e-3, 1e-3)
            lines.append(str(error.value).split(": ", 1)[1])
        finally:
            c.close()
    assert lines[0] == lines[1]
    assert "input true_acceleration = 1.7e+308 m/s2" in lines[0], lines[0]


def test_a_position_too_far_to_count_is_refused_alike_on_both_paths(fmu_paths, monkeypatch):
    lines = []
    for native in (True, False):
        c = _load(fmu_paths, monkeypatch, "WheelEncoder", native, {}, "far")
        try:
            ref = c.value_references(["true_position"])
            for k in range(3):
                c.set_reals(ref, [0.01 * k])
                c.step(k * 1e-3, 1e-3)
            c.set_reals(ref, [1e300])
            with pytest.raises(CosimError) as error:
                c.step(3e-3, 1e-3)
            lines.append(str(error.value).split(": ", 1)[1])
        finally:
            c.close()
    assert lines[0] == lines[1]
    assert "input true_position = 1e+300 m: more than 2^53 counts" in lines[0], lines[0]
