"""fmi2SetReal and fmi2GetReal through the slaves' value buffers, against the Python path.

During the steps the C runtime writes inputs into, and reads outputs from, one
float64 array per instance (fmu_src/fmi_runtime/README.md), so the only call
into Python per step is the doStep. With ``MASTSWAY_FMU_NO_VALUE_BUFFER`` set
when initialization ends, an instance takes the Python path for every call
instead, as before. These tests drive two instances of each FMU, one of each
kind, with the same calls in a random order (set inputs, read everything,
step, read before and after a step, restore a state) and require the same
numbers bit for bit and the same refusals: the buffer must be invisible. The
same through initialization mode (issue 31): inputs and parameters set there,
outputs read there, or only after the steps, or not at all, states taken and
set there (one taken during the steps, after a reset), states taken there
restored during the steps, serialized states.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.fmu import CosimError, FmuComponent

from native_checks import slave_object as _slave_object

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


# --- initialization mode too (issue 31) ------------------------------------------------
def _both(fast, slow, call):
    """``call(c)`` on both instances: their results, which must be the same bit for bit,
    or the same refusal (then None is returned)."""
    results, errors = [], []
    for c in (fast, slow):
        try:
            results.append(call(c))
            errors.append(None)
        except CosimError as error:
            results.append(None)
            errors.append(str(error).split(": ", 1)[1])  # less the instance's name
    assert errors[0] == errors[1], errors
    if errors[0] is not None:
        return None
    assert results[0] is None or _same(results[0], results[1])
    return results


def _initialization(fast, slow, monkeypatch, rng, everything, parameters, state):
    """Both instances through initialization mode alike, with random calls: sets of
    inputs and of Real parameters (within 1% of their start), reads of everything, a
    state taken and set in initialization mode, and ``state`` (a pair taken during the
    steps, and its time, or None) set at some point. Returns the pair of states taken
    there and its time (or None), and the time the steps start from, or False if both refused a read
    or the end of initialization alike."""
    inputs = _refs(fast, "input")
    tunable = [v for v in fast.model_description.modelVariables
               if v.causality == "parameter" and v.type == "Real" and float(v.start) != 0.0]
    for c in (fast, slow):
        c.slave.setupExperiment(startTime=0.0)
        c.slave.enterInitializationMode()
        for name, value in (parameters or {}).items():
            c.set(name, value)
    taken, time = None, 0.0
    for _ in range(rng.integers(0, 12)):
        action = rng.integers(6)
        if action == 0 and inputs:
            chosen = list(rng.permutation(inputs)[: rng.integers(1, len(inputs) + 1)])
            values = rng.normal(0.0, 0.5, len(chosen)).tolist()
            _both(fast, slow, lambda c, r=chosen, v=values: c.set_reals(r, v))
        elif action == 1 and tunable:
            p = tunable[rng.integers(len(tunable))]
            value = float(p.start) * (1.0 + 0.01 * rng.uniform(-1.0, 1.0))
            _both(fast, slow, lambda c, r=p.valueReference, v=value: c.set_reals([r], [v]))
        elif action == 2:
            chosen = list(rng.choice(everything, rng.integers(1, len(everything) + 1)))
            if _both(fast, slow, lambda c, r=chosen: c.get_reals(r)) is None:
                return False  # a parameter combination refused, alike
        elif action == 3 and taken is None:
            taken = (fast.slave.getFMUstate(), slow.slave.getFMUstate(), time)
        elif action == 4 and taken is not None:
            fast.slave.setFMUstate(taken[0])
            slow.slave.setFMUstate(taken[1])
            time = taken[2]
        elif action == 5 and state is not None:
            fast.slave.setFMUstate(state[0])
            slow.slave.setFMUstate(state[1])
            time, state = state[2], None
    if state is not None:  # set in any case, last
        fast.slave.setFMUstate(state[0])
        slow.slave.setFMUstate(state[1])
        time = state[2]
    # the path is chosen when initialization ends
    errors = []
    for c, off in ((fast, ""), (slow, "1")):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        else:
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        try:
            c._call("exitInitializationMode", c.slave.exitInitializationMode)
            c._initialized = True
            errors.append(None)
        except CosimError as error:
            errors.append(str(error).split(": ", 1)[1])
    monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
    assert errors[0] == errors[1], errors
    return (taken, time) if errors[0] is None else False


@pytest.mark.parametrize(("model", "parameters"), CASES,
                         ids=[m + (" ideal drive" if p else "") for m, p in CASES])
def test_random_sequences_through_initialization_read_the_same_as_the_python_path(
        fmu_paths, monkeypatch, model, parameters):
    # Every kind of call in any order, initialization mode included: inputs and
    # parameters set there, outputs then read only after the steps or not at all,
    # states taken and set there (one taken during the steps too, after a reset),
    # states taken there restored during the steps, serialized states, resets.
    fast = FmuComponent.load(fmu_paths[model], "init buffered")
    slow = FmuComponent.load(fmu_paths[model], "init python")
    rng = np.random.default_rng(31 + sum(map(ord, model)) + bool(parameters))
    inputs, outputs = _refs(fast, "input"), _refs(fast, "output")
    everything = (inputs + outputs + _refs(fast, "parameter")
                  + _refs(fast, "calculatedParameter"))
    saved = None  # a pair of states taken during the steps, and their time
    try:
        for run in range(3):
            state = saved if run == 2 else None  # the last run starts from it
            started = _initialization(fast, slow, monkeypatch, rng, everything, parameters,
                                      state)
            if started is not False:
                early, t = started
                h = 1e-3
                for _ in range(150):
                    action = rng.integers(8)
                    if action == 0 and inputs:
                        chosen = list(rng.permutation(inputs)[: rng.integers(1, len(inputs) + 1)])
                        values = rng.normal(0.0, 0.5, len(chosen)).tolist()
                        fast.set_reals(chosen, values)
                        slow.set_reals(chosen, values)
                    elif action == 1:
                        chosen = list(rng.choice(everything, rng.integers(1, 2 * len(everything))))
                        assert _same(fast.get_reals(chosen), slow.get_reals(chosen)), chosen
                    elif action in (2, 3):
                        fast.do_step(t, h)
                        slow.do_step(t, h)
                        t += h
                    elif action == 4 and (saved is None or run == 1):
                        saved = (fast.slave.getFMUstate(), slow.slave.getFMUstate(), t)
                    elif action == 5 and saved is not None and run < 2:
                        t = saved[2]
                        pair = saved[:2]
                        if rng.integers(2):  # through its bytes
                            pair = [c.slave.deSerializeFMUstate(c.slave.serializeFMUstate(s))
                                    for c, s in zip((fast, slow), pair)]
                        fast.slave.setFMUstate(pair[0])
                        slow.slave.setFMUstate(pair[1])
                        assert _same(fast.get_reals(everything), slow.get_reals(everything))
                    elif action == 6 and early is not None:  # taken in initialization mode
                        t = early[2]
                        fast.slave.setFMUstate(early[0])
                        slow.slave.setFMUstate(early[1])
                        assert _same(fast.get_reals(everything), slow.get_reals(everything))
                assert _same(fast.get_reals(everything), slow.get_reals(everything))
            for c in (fast, slow):
                c.reset()
    finally:
        fast.close()
        slow.close()
