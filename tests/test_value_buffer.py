"""fmi2SetReal and fmi2GetReal through the slaves' value buffers, against the Python path.

During the steps the C runtime writes inputs into, and reads outputs from, one
float64 array per instance (fmu_src/fmi_runtime/README.md), so the only call
into Python per step is the doStep. With ``MASTSWAY_FMU_NO_VALUE_BUFFER`` set
when initialization ends, an instance takes the Python path for every call
instead, as before. These tests drive two instances of each FMU, one of each
kind, with the same calls in a random order (set inputs, read everything,
step, read before and after a step, restore a state) and require the same
numbers bit for bit and the same refusals: the buffer must be invisible.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.fmu import CosimError, FmuComponent

MODELS = (
    "LumpedPlant",
    "ContinuousPlant",
    "Dashpot",
    "ProofMassActuator",
    "Operator",
    "InputShaper",
    "TractionDrive",
    "Accelerometer",
    "WheelEncoder",
    "SwayObserver",
)
#: Parameters under which an output depends on an input at once (the ideal drive).
PARAMETERS = {"Dashpot": {"lag_time_constant": 0.0}, "TractionDrive": {"lag_time_constant": 0.0}}


def _pair(fmu_paths, model, monkeypatch, parameters=None, prefix=""):
    """(buffered, python-path) instances of ``model``, initialized alike."""
    out = []
    for off in ("", "1"):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        else:
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        c = FmuComponent.load(fmu_paths[model], prefix + ("python" if off else "buffered"))
        c.initialize(0.0, 10.0, parameters or {})
        out.append(c)
    monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
    return out


def _refs(component, causality):
    return [v.valueReference for v in component.model_description.modelVariables
            if v.causality == causality and v.type == "Real"]


def _same(a, b):
    """Equal bit for bit (NaN equal to NaN)."""
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


CASES = [(m, None) for m in MODELS] + [(m, p) for m, p in PARAMETERS.items()]


@pytest.mark.parametrize(("model", "parameters"), CASES,
                         ids=[m + (" ideal drive" if p else "") for m, p in CASES])
def test_random_call_sequences_read_the_same_as_the_python_path(fmu_paths, monkeypatch,
                                                                 model, parameters):
    fast, slow = _pair(fmu_paths, model, monkeypatch, parameters)
    rng = np.random.default_rng(sum(map(ord, model)) + bool(parameters))
    inputs, outputs = _refs(fast, "input"), _refs(fast, "output")
    # parameters and calculated parameters too: the buffer holds the Real ones
    everything = (inputs + outputs + _refs(fast, "parameter")
                  + _refs(fast, "calculatedParameter"))
    t, h, saved = 0.0, 1e-3, None
    try:
        # read first: what initialization left
        assert _same(fast.get_reals(everything), slow.get_reals(everything))
        for _ in range(300):
            action = rng.integers(6)
            if action == 0 and inputs:  # some inputs, any order
                chosen = list(rng.permutation(inputs)[: rng.integers(1, len(inputs) + 1)])
                values = rng.normal(0.0, 0.5, len(chosen)).tolist()
                fast.set_reals(chosen, values)
                slow.set_reals(chosen, values)
            elif action == 1:  # read any subset, repeated references included
                chosen = list(rng.choice(everything, rng.integers(1, 2 * len(everything))))
                assert _same(fast.get_reals(chosen), slow.get_reals(chosen)), chosen
            elif action in (2, 3):
                fast.do_step(t, h)
                slow.do_step(t, h)
                t += h
            elif action == 4 and saved is None:
                saved = (t, fast.slave.getFMUstate(), slow.slave.getFMUstate())
            elif action == 5 and saved is not None:
                t = saved[0]
                fast.slave.setFMUstate(saved[1])
                slow.slave.setFMUstate(saved[2])
                assert _same(fast.get_reals(everything), slow.get_reals(everything))
        assert _same(fast.get_reals(everything), slow.get_reals(everything))
    finally:
        fast.close()
        slow.close()


@pytest.mark.parametrize("model", ["LumpedPlant", "Dashpot", "TractionDrive", "SwayObserver"])
def test_a_non_finite_input_is_refused_by_the_step_with_the_same_line(fmu_paths, monkeypatch,
                                                                       model):
    fast, slow = _pair(fmu_paths, model, monkeypatch)
    try:
        first = _refs(fast, "input")[:1]
        errors = []
        for c in (fast, slow):
            c.set_reals(first, [math.inf])
            with pytest.raises(CosimError) as error:
                c.do_step(0.0, 1e-3)
            errors.append(str(error.value).split(": ", 1)[1])  # less the instance's name
        assert errors[0] == errors[1]
        assert "must be finite" in errors[0] and "\n" not in errors[0]
    finally:
        fast.close()
        slow.close()


@pytest.mark.parametrize(("refs", "message"), [
    ("output", "tractor_position is an output: only parameters and inputs can be set"),
    ("unknown", "valueReference 10000 is not a variable of this FMU"),
])
def test_setting_an_output_or_an_unknown_reference_keeps_its_message(fmu_paths, monkeypatch,
                                                                     refs, message):
    fast, slow = _pair(fmu_paths, "LumpedPlant", monkeypatch)
    try:
        chosen = _refs(fast, "output")[:1] if refs == "output" else [10_000]
        messages = []
        for c in (fast, slow):
            with pytest.raises(CosimError) as error:
                c.set_reals(chosen, [1.0])
            messages.append(str(error.value).split(": ", 1)[1])
        assert messages[0] == messages[1]
        assert messages[0].endswith(message)
    finally:
        fast.close()
        slow.close()


def test_parameters_are_read_through_python_as_before(fmu_paths, monkeypatch):
    fast, slow = _pair(fmu_paths, "SwayObserver", monkeypatch)
    try:
        refs = _refs(fast, "parameter") + _refs(fast, "calculatedParameter")
        assert _same(fast.get_reals(refs), slow.get_reals(refs))
    finally:
        fast.close()
        slow.close()


def _slave_object(instance_name):
    """The Python slave object behind an instance of this process (fmpy loads the FMU
    here, so its slave lives in this interpreter)."""
    import gc

    from pythonfmu import Fmi2Slave

    gc.collect()  # instances freed before: their slaves may wait in reference cycles
    found = [o for o in gc.get_objects()
             if isinstance(o, Fmi2Slave) and o.instance_name == instance_name]
    assert len(found) == 1, found
    return found[0]


def test_only_the_step_calls_into_python_and_the_switch_restores_the_python_path(
        fmu_paths, monkeypatch):
    fast, slow = _pair(fmu_paths, "LumpedPlant", monkeypatch, prefix="counted ")
    try:
        counts = {}
        for c in (fast, slow):
            slave = _slave_object(c.name)
            counts[c.name] = calls = {"get_real": 0, "set_real": 0}
            for method in calls:
                def counted(*args, _method=getattr(slave, method), _name=method, _calls=calls):
                    _calls[_name] += 1
                    return _method(*args)
                setattr(slave, method, counted)
            inputs, outputs = _refs(c, "input"), _refs(c, "output")
            for k in range(10):
                c.set_reals(inputs, [0.1 * k] * len(inputs))
                c.do_step(k * 1e-3, 1e-3)
                c.get_reals(outputs)
        assert counts[fast.name] == {"get_real": 0, "set_real": 0}
        assert counts[slow.name] == {"get_real": 10, "set_real": 10}
    finally:
        fast.close()
        slow.close()
