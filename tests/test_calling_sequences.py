"""FMI calling sequences a host may make, and what the FMUs must do (issue 31).

A scripted C host and fmpy found these sequences giving numbers that depend
on the path (the value buffer or the Python path) or on state mixed from two
sources: inputs set in initialization mode and read only after steps (the
InputShaper); a state set in initialization mode (its time kept, its state
thrown away by fmi2ExitInitializationMode); a state taken in initialization
mode restored during the steps (the fixed parameters then accepted sets the
physics ignored); a deserialized state (no time, so any communication point
accepted); a parameter set in initialization mode (the calculated parameters
stale until the end of initialization). Each test holds the answer for every
FMU where the sequence applies. References: the same FMU run the plain way
(a state restored during the steps, the parameter set before the end of
initialization), the other path (``MASTSWAY_FMU_NO_VALUE_BUFFER=1``) and, for
the shaper, the closed form sum A_i u(t - t_i) on its grid.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from cosim.fmu import CosimError, FmuComponent
from mastsway import shaper as S
from mastsway.interfaces import all_interfaces

MODELS = tuple(all_interfaces())
H = 1e-3


def _refs(component, causality, kinds=("Real",)):
    return [v.valueReference for v in component.model_description.modelVariables
            if v.causality == causality and v.type in kinds]


def _drive(component, k):
    """Every Real input at step k: a few slow sines, different for each input."""
    refs = _refs(component, "input")
    t = k * H
    component.set_reals(refs, [0.5 * math.sin(2.1 * t + i) + 0.2 * i for i in range(len(refs))])


def _run(component, k0, n):
    """n steps from step k0 with :func:`_drive`'s inputs; every Real output after each."""
    outputs = _refs(component, "output")
    rows = []
    for k in range(k0, k0 + n):
        _drive(component, k)
        component.do_step(k * H, H)
        rows.append(component.get_reals(outputs))
    return np.array(rows)


def _reason(error: Exception) -> str:
    """The message of a CosimError less the instance's name and the call."""
    return str(error).split(" failed: ", 1)[-1]


def _at(line: str) -> float:
    """The time in "... the FMU is at T s ..." of a refusal."""
    return float(re.search(r"\bat (-?[0-9.e+-]+) s\b", line).group(1))


def _load(fmu_paths, model, name, monkeypatch=None, python_path=False):
    if monkeypatch is not None:
        if python_path:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
        else:
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
    return FmuComponent.load(fmu_paths[model], name)


# --- 9: inputs set in initialization mode, outputs read only after the steps --------------
@pytest.mark.parametrize("read_first", [False, True], ids=["read after steps", "read at t0"])
def test_the_shaper_gives_the_same_numbers_on_both_paths_however_it_is_read(
        fmu_paths, monkeypatch, read_first):
    # Publishing the outputs when initialization ends (the value buffer) had recorded the
    # input into the shaper's history, which a read did on the Python path only when the
    # host read before the first step: the last impulse came one step early (0.3713
    # instead of 0.2594 at t = 0.860 s). Reads must not change what comes later.
    runs = {}
    for python_path in (False, True):
        for read in (False, True) if read_first else (False,):
            c = _load(fmu_paths, "InputShaper", "shaper", monkeypatch, python_path)
            try:
                c.slave.setupExperiment(startTime=0.0)
                c.slave.enterInitializationMode()
                c.set("shaper_type", 1)  # ZV
                c.set("command_acceleration", 0.5)
                c.slave.exitInitializationMode()
                design = c.get("design_frequency"), c.get("design_damping_ratio")
                refs = _refs(c, "output")
                if read:
                    for _ in range(3):
                        c.get_reals(refs)
                rows = []
                for k in range(1200):
                    c.do_step(k * H, H)
                    rows.append(c.get("shaped_acceleration"))
                runs[python_path, read] = np.array(rows)
            finally:
                c.close()
    monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
    first = next(iter(runs.values()))
    for key, rows in runs.items():
        assert np.array_equal(rows, first), key
    # the command set in initialization mode is the command from the start time on
    f, zeta = design  # the FMU's (tuned to the plant's sway mode by default)
    grid = S.on_grid(S.ShaperType.ZV, S.zv(f, zeta), f, zeta, H)
    t = (np.arange(1200) + 1) * H
    expected = np.array([sum(a * (0.5 if x - ti > -1e-9 else 0.0)
                             for a, ti in zip(grid.amplitudes, grid.times)) for x in t])
    assert np.max(np.abs(first - expected)) < 1e-12


# --- 10: a state set in initialization mode ---------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_a_state_set_in_initialization_mode_holds_through_its_end(fmu_paths, model):
    # Reference: the same state restored during the steps of the instance that took it.
    with FmuComponent.load(fmu_paths[model], "source") as a:
        a.initialize(0.0, 10.0)
        _run(a, 0, 300)
        state = a.slave.getFMUstate()
        data = a.slave.serializeFMUstate(state)
        expected = _run(a, 300, 200)
        a.slave.setFMUstate(state)
        again = _run(a, 300, 200)
        a.slave.freeFMUstate(state)
    assert np.array_equal(expected, again)
    for how in ("state", "bytes"):
        with FmuComponent.load(fmu_paths[model], "restored") as b:
            b.slave.setupExperiment(startTime=0.0)
            b.slave.enterInitializationMode()
            if how == "state":  # a state this instance took, then the serialized one set
                other = b.slave.getFMUstate()
                b.slave.setFMUstate(other)
                b.slave.freeFMUstate(other)
            restored = b.slave.deSerializeFMUstate(data)
            b.slave.setFMUstate(restored)
            b.slave.exitInitializationMode()
            b._initialized = True
            got = _run(b, 300, 200)
            b.slave.freeFMUstate(restored)
        assert np.array_equal(got, expected), how


def test_a_state_set_in_initialization_mode_puts_the_fmu_at_its_time(fmu_paths):
    with FmuComponent.load(fmu_paths["LumpedPlant"], "source") as a:
        a.initialize(0.0, 10.0)
        _run(a, 0, 300)
        data = a.slave.serializeFMUstate(a.slave.getFMUstate())
    with FmuComponent.load(fmu_paths["LumpedPlant"], "restored") as b:
        b.slave.setupExperiment(startTime=0.0)
        b.slave.enterInitializationMode()
        b.slave.setFMUstate(b.slave.deSerializeFMUstate(data))
        b.slave.exitInitializationMode()
        b._initialized = True
        with pytest.raises(CosimError) as error:
            b.do_step(0.0, H)  # from rest at the experiment's start: not where the state is
        assert _at(str(error.value)) == pytest.approx(0.3, abs=1e-12)
        assert "\n" not in str(error.value)
        b.do_step(300 * H, H)


def test_a_state_set_before_the_experiment_is_set_up_keeps_its_time(fmu_paths):
    # fmi2SetupExperiment after a state was set would move the time and keep the state
    with FmuComponent.load(fmu_paths["Operator"], "source") as a:
        a.initialize(0.0, 10.0)
        _run(a, 0, 300)
        data = a.slave.serializeFMUstate(a.slave.getFMUstate())
    with FmuComponent.load(fmu_paths["Operator"], "restored") as b:
        b.slave.setFMUstate(b.slave.deSerializeFMUstate(data))
        with pytest.raises(CosimError) as error:
            b._call("setupExperiment", lambda: b.slave.setupExperiment(startTime=0.0))
        line = str(error.value)
        assert "start time 0 s" in line and "\n" not in line
        assert _at(line) == pytest.approx(0.3, abs=1e-12)


# --- 11: fixed parameters after restoring a state taken in initialization mode -------------
def _changed(variable):
    """A value of ``variable`` other than its start, within its declared range."""
    if variable.type == "String":
        return "0,1;1,0"
    start = variable.start
    if variable.type == "Integer":
        return start + 1 if variable.max is None or start + 1 <= variable.max else start - 1
    value = start * 1.25 if start != 0 else 0.01
    if variable.max is not None and value > variable.max:
        value = start * 0.8 if start != 0 else variable.max / 2
    return value


def _fixed_parameters(interface):
    return [(vr, v) for vr, v in enumerate(interface.variables)
            if v.causality == "parameter" and v.effective_variability == "fixed"]


def _read(component, vr, kind):
    getter = {"Real": component.slave.getReal, "Integer": component.slave.getInteger,
              "String": component.slave.getString}[kind]
    return getter([vr])[0]


@pytest.mark.parametrize("model", MODELS)
def test_fixed_parameters_stay_fixed_whatever_state_was_restored(fmu_paths, model):
    interface = all_interfaces()[model]
    with FmuComponent.load(fmu_paths[model], "dut") as c:
        c.slave.setupExperiment(startTime=0.0)
        c.slave.enterInitializationMode()
        early = c.slave.getFMUstate()  # taken before the parameters were locked
        c.slave.exitInitializationMode()
        c._initialized = True
        _run(c, 0, 5)
        for vr, var in _fixed_parameters(interface):
            c.slave.setFMUstate(early)
            before = _read(c, vr, var.type)
            with pytest.raises(CosimError) as error:
                c.set(var.name, _changed(var))
            assert f"parameter {var.name} is fixed" in str(error.value), var.name
            assert _read(c, vr, var.type) == before, var.name  # what the physics uses
            c.reset()
            c.slave.setupExperiment(startTime=0.0)
            c.slave.enterInitializationMode()
            c.slave.exitInitializationMode()
            c._initialized = True


# --- 12: a deserialized state carries its time -------------------------------------------
@pytest.mark.parametrize("model", ["Operator", "LumpedPlant", "Dashpot"])
def test_a_deserialized_state_puts_the_fmu_at_its_time(fmu_paths, model):
    with FmuComponent.load(fmu_paths[model], "dut") as c:
        c.initialize(0.0, 10.0)
        _run(c, 0, 500)
        state = c.slave.getFMUstate()
        expected = _run(c, 500, 50)
        copy = c.slave.deSerializeFMUstate(c.slave.serializeFMUstate(state))
        c.slave.setFMUstate(copy)
        for at in (-3.0, 0.0, 0.55, 0.4999):
            with pytest.raises(CosimError) as error:
                c.do_step(at, 0.5)
            line = str(error.value)
            assert "steps must follow on" in line and "\n" not in line
            assert _at(line) == pytest.approx(0.5, abs=1e-12)
        got = _run(c, 500, 50)
        c.slave.freeFMUstate(state)
        c.slave.freeFMUstate(copy)
    assert np.array_equal(got, expected)


def test_bytes_that_are_not_a_state_are_refused_in_one_line(fmu_paths):
    with FmuComponent.load(fmu_paths["Operator"], "dut") as c:
        c.initialize(0.0, 10.0)
        data = bytes(c.slave.serializeFMUstate(c.slave.getFMUstate()))
        for bad in (data[:10], b"x" * len(data), data[:16] + b"{"):
            with pytest.raises(FMICallException):
                c.slave.deSerializeFMUstate(bad)
            errors = [r for r in c.log if r.status >= 3]
            assert errors and "\n" not in errors[-1].message
            assert "fmi2DeSerializeFMUstate" in errors[-1].message


# --- 13: calculated parameters after a set in initialization mode -------------------------
def _read_all(component, refs):
    try:
        return component.get_reals(refs)
    except CosimError as error:
        return _reason(error)


@pytest.mark.parametrize("model", MODELS)
def test_calculated_parameters_follow_a_set_in_initialization_mode(fmu_paths, model):
    # Reference: the parameter set in initialization mode, read when it has ended (or the
    # end refused, naming it). The outputs too, but the shaper's: in initialization mode
    # its output is its input (README), after it the shaped command.
    interface = all_interfaces()[model]
    chosen = [(vr, v) for vr, v in enumerate(interface.variables)
              if v.causality == "parameter" and v.type in ("Real", "Integer")]
    with FmuComponent.load(fmu_paths[model], "dut") as dut, \
            FmuComponent.load(fmu_paths[model], "reference") as ref:
        calculated = _refs(dut, "calculatedParameter")
        outputs = [] if model == "InputShaper" else _refs(dut, "output")
        refs = calculated + outputs
        assert calculated or model in ("Operator",), model
        for _, var in chosen:
            value = _changed(var)
            ref.slave.setupExperiment(startTime=0.0)
            ref.slave.enterInitializationMode()
            ref.set(var.name, value)
            try:
                ref.slave.exitInitializationMode()
                expected = ref.get_reals(refs)
            except FMICallException:
                expected = next(r for r in ref.log if r.status >= 3).message
            dut.slave.setupExperiment(startTime=0.0)
            dut.slave.enterInitializationMode()
            dut.get_reals(refs)  # read once before the set
            dut.set(var.name, value)
            got = _read_all(dut, refs)
            if isinstance(expected, str):
                assert got == expected, var.name  # refused, with the same line
            else:
                assert not isinstance(got, str), (var.name, got)
                assert np.array_equal(got, expected), var.name
            for c in (ref, dut):
                c.reset()
