"""The native steps (the plants', the dashpot's, the operator's) against Python.

A plant's step is one mat-vec, [x'; u'; y'] = M [x; u; r]. After the first step
at a step size the runtime asks the slave for M and the addresses of its arrays
(``_linear_kernel``), and from then on the plants' native step
(fmu_src/mastsway_fmi/linear_plant_step.h, fmu_src/fmi_runtime/README.md) steps
without calling into Python; the dashpot's and the operator's likewise.
Python sums each row in the same order (``sequential_matvec``), so both paths give
the same numbers to the bit; the random call sequences of ``test_value_buffer.py``
hold them to that with the native step on one side and the Python path on the
other. These tests check that the step really leaves Python, and each way back
to it: another step size, a restored state, a non-finite input or result, a
trace. (No FMU has an output only Python computes any more, kind 16: the
continuous plant's energy and momentum are its native step's too,
tests/test_native_pm.py.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.fmu import FmuComponent
from mastsway_fmi.linear_plant import sequential_matvec

from native_checks import counted
from native_checks import slave_object as _slave_object

PLANTS = ("LumpedPlant", "ContinuousPlant")


def _counted(component, methods=("do_step", "_publish", "_linear_kernel")):
    return counted(component, methods)


def _refs(component, names):
    return component.value_references(names)


@pytest.mark.parametrize("model", PLANTS)
def test_after_the_first_step_a_plant_steps_without_python(fmu_paths, model):
    plant = FmuComponent.load(fmu_paths[model], f"native {model}")
    try:
        plant.initialize(0.0, 10.0)
        # the continuous plant's table asks for its own kernel, the linear step's and more
        kernel = "_continuous_kernel" if model == "ContinuousPlant" else "_linear_kernel"
        calls = _counted(plant, ("do_step", "_publish", kernel))
        force = _refs(plant, ["drive_force"])
        read = _refs(plant, ["deflection", "tip_velocity", "tractor_acceleration",
                             "mechanical_energy", "momentum"])
        for k in range(50):
            plant.set_reals(force, [1000.0 * math.sin(0.1 * k)])
            plant.do_step(k * 1e-3, 1e-3)
            plant.get_reals(read)
        # one step in Python (which publishes), then the kernel for 1 ms, then none
        assert calls == {"do_step": 1, "_publish": 1, kernel: 1}
    finally:
        plant.close()


def test_another_step_size_is_one_python_step_then_native_again(fmu_paths):
    plant = FmuComponent.load(fmu_paths["LumpedPlant"], "resized plant")
    try:
        plant.initialize(0.0, 10.0)
        calls = _counted(plant)
        t = 0.0
        for h in (1e-3, 1e-3, 2e-3, 2e-3, 2e-3, 1e-3, 1e-3):
            plant.do_step(t, h)
            t += h
        # Python at the first 1 ms, the first 2 ms and the return to 1 ms: each asks anew
        assert calls["do_step"] == 3 and calls["_linear_kernel"] == 3
    finally:
        plant.close()


def test_a_restored_state_steps_on_as_the_python_path_does(fmu_paths, monkeypatch):
    runs = []
    for off in ("", "1"):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        plant = FmuComponent.load(fmu_paths["LumpedPlant"], f"restored {off or 'native'}")
        try:
            plant.initialize(0.0, 10.0)  # the switch is read when it ends
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
            force, out = _refs(plant, ["drive_force"]), _refs(plant, ["deflection"])
            plant.set_reals(force, [3000.0])
            for k in range(20):
                plant.do_step(k * 1e-3, 1e-3)
            saved = plant.slave.getFMUstate()
            trace = []
            for _ in range(2):  # from the saved state twice: the same numbers
                plant.slave.setFMUstate(saved)
                for k in range(20, 40):
                    plant.do_step(k * 1e-3, 1e-3)
                    trace.append(plant.get_reals(out)[0])
            plant.slave.freeFMUstate(saved)
            runs.append(trace)
        finally:
            plant.close()
    assert runs[0][:20] == runs[0][20:]
    assert runs[0] == runs[1]  # native against the Python path, bit for bit


def test_a_non_finite_input_after_native_steps_is_refused_naming_it(fmu_paths):
    plant = FmuComponent.load(fmu_paths["LumpedPlant"], "refusing plant")
    try:
        plant.initialize(0.0, 10.0)
        for k in range(5):
            plant.do_step(k * 1e-3, 1e-3)
        calls = _counted(plant)
        plant.set_reals(_refs(plant, ["tractor_control_force"]), [math.nan])
        with pytest.raises(CosimError, match=r"input tractor_control_force = nan: must be finite"):
            plant.do_step(5e-3, 1e-3)
        assert calls["do_step"] == 1  # the runtime handed the step to Python, which refused
    finally:
        plant.close()


def test_a_trace_keeps_every_step_in_python(fmu_paths, tmp_path, monkeypatch):
    monkeypatch.setenv("MASTSWAY_FMU_TRACE", str(tmp_path))
    plant = FmuComponent.load(fmu_paths["LumpedPlant"], "traced plant")
    try:
        plant.initialize(0.0, 10.0)
        calls = _counted(plant)
        for k in range(10):
            plant.do_step(k * 1e-3, 1e-3)
        assert calls["do_step"] == 10
    finally:
        plant.close()
    lines = (tmp_path / "traced_plant.csv").read_text().splitlines()
    assert len(lines) == 1 + 10  # header and every step


def test_sequential_matvec_sums_in_order():
    # 1e16 + 1 - 1e16 in order is 0 (the 1 is lost), not 1: no compensation
    assert sequential_matvec([[1.0, 1.0, -1.0]], [1e16, 1.0, 1e16]) == [0.0]
    rng = np.random.default_rng(1)
    m, z = rng.normal(size=(5, 7)), rng.normal(size=7)
    np.testing.assert_allclose(sequential_matvec(m.tolist(), z.tolist()), m @ z,
                               rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize(("model", "parameters"), [
    ("LumpedPlant", {}),
    ("Dashpot", {"lag_time_constant": 0.08}),
    ("Dashpot", {"lag_time_constant": 0.0}),
    ("Dashpot", {"lag_time_constant": 0.05, "force_limit": 300.0}),  # the limit acts
    # the limit acts and the impulse return gives it back, without a lag; and with none
    ("Dashpot", {"lag_time_constant": 0.0, "force_limit": 300.0, "return_frequency": 2.0}),
    ("Dashpot", {"lag_time_constant": 0.05, "force_limit": 300.0, "return_frequency": 0.0}),
    # the return counting the law's impulse from the deflection input (observer_dashpot)
    ("Dashpot", {"lag_time_constant": 0.05, "force_limit": 300.0, "return_frequency": 1.0,
                 "impulse_reference_source": 1}),
], ids=["plant", "dashpot lag", "dashpot ideal", "dashpot limited", "dashpot ideal returning",
        "dashpot limited, no return", "dashpot returning on its deflection input"])
def test_ramped_native_steps_match_the_python_path_to_the_bit(fmu_paths, monkeypatch, model,
                                                              parameters):
    runs, calls = [], []
    for off in ("", "1"):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        c = FmuComponent.load(fmu_paths[model], f"ramped {model} {off or 'native'}")
        try:
            c.initialize(0.0, 10.0, parameters)  # the switch is read when it ends
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
            calls.append(_counted(c, ("do_step",)))
            inputs = [v.valueReference for v in c.model_description.modelVariables
                      if v.causality == "input" and v.type == "Real"]
            outputs = [v.valueReference for v in c.model_description.modelVariables
                       if v.causality == "output" and v.type == "Real"]
            rng = np.random.default_rng(7)
            trace = []
            for k in range(200):
                c.set_reals(inputs, rng.normal(0.0, 0.3, len(inputs)).tolist())
                if k % 3:  # ramps on two steps of three
                    c.set_input_derivatives(inputs, rng.normal(0.0, 5.0, len(inputs)).tolist())
                c.do_step(k * 1e-3, 1e-3)
                trace.append(c.get_reals(inputs + outputs))
            runs.append(trace)
        finally:
            c.close()
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))
    assert calls[0]["do_step"] == 1 and calls[1]["do_step"] == 200


def test_the_lumped_plants_energy_and_momentum_are_forms_the_runtime_computes(fmu_paths):
    plant = FmuComponent.load(fmu_paths["LumpedPlant"], "formed plant")
    try:
        plant.initialize(0.0, 10.0)
        calls = _counted(plant, ("do_step", "_publish", "_publish_lazy"))
        plant.set_reals(_refs(plant, ["drive_force", "drive_acceleration"]), [2000.0, 0.5])
        names = ["mechanical_energy", "momentum", "tractor_velocity", "deflection",
                 "deflection_rate"]
        for k in range(30):
            plant.do_step(k * 1e-3, 1e-3)
        energy, momentum, v_t, y, y_rate = plant.get_reals(_refs(plant, names))
        # no call into Python after the first step, for these outputs either
        assert calls == {"do_step": 1, "_publish": 1, "_publish_lazy": 0}
        # against the physics' own functions (mastsway.lumped; v**2 there, v*v in the
        # form: equal within one rounding), at the state the plant reports
        from mastsway.configure import plant_from_parameters
        from mastsway.lumped import mechanical_energy
        from mastsway.lumped import momentum as momentum_of

        mast = plant_from_parameters({})[0]
        state = [0.0, v_t, y, y_rate]
        assert energy == pytest.approx(mechanical_energy(mast, state), rel=1e-15)
        assert momentum == pytest.approx(momentum_of(mast, state), rel=1e-15)
        assert energy > 0.0
    finally:
        plant.close()


# -- the operator: a go-stop is a function of time, computed here too (_clock_kernel)
OPERATOR_OUTPUTS = ["drive_acceleration", "drive_force", "reference_velocity"]


def _operator_run(fmu_paths, monkeypatch, native, parameters, steps, h=1e-3, restore_at=None):
    """The operator's outputs after each of ``steps`` steps of ``h`` from t = 0 (the
    master's t = k h), natively or on the Python path; optionally a state saved at
    step ``restore_at`` and restored once at the end, then the same steps again."""
    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths["Operator"], f"operator {'native' if native else 'py'}")
    try:
        c.initialize(0.0, 20.0, parameters)
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        calls = _counted(c, ("do_step", "_clock_kernel"))
        refs = _refs(c, OPERATOR_OUTPUTS)
        trace, saved = [], None
        for k in range(steps):
            if k == restore_at:
                saved = c.slave.getFMUstate()
            c.do_step(k * h, h)
            trace.append(c.get_reals(refs))
        if saved is not None:
            c.slave.setFMUstate(saved)
            c.slave.freeFMUstate(saved)
            for k in range(restore_at, steps):
                c.do_step(k * h, h)
                trace.append(c.get_reals(refs))
        return trace, calls
    finally:
        c.close()


@pytest.mark.parametrize(("parameters", "h"), [
    ({}, 1e-3),  # the seed's go-stop: braking from 5.49 s, on a 1 ms grid's point
    ({}, 0.7e-3),  # switches between grid points
    ({"acceleration": -0.8, "acceleration_start": 0.25, "deceleration": -0.3,
      "braking_start": 3.0, "braking_duration": 0.5, "vehicle_mass": 1234.5}, 1e-3),
], ids=["seed", "off grid", "reversing"])
def test_an_operators_go_stop_steps_without_python_to_the_bit(fmu_paths, monkeypatch,
                                                              parameters, h):
    steps = int(round(8.5 / h))  # past every switch
    native, calls = _operator_run(fmu_paths, monkeypatch, True, parameters, steps, h)
    python, python_calls = _operator_run(fmu_paths, monkeypatch, False, parameters, steps, h)
    assert calls == {"do_step": 1, "_clock_kernel": 1}
    assert python_calls["do_step"] == steps
    assert np.array_equal(np.array(native), np.array(python))
    # and against the physics' own function (mastsway.manoeuvre), at the master's t = k h
    from mastsway.configure import operator_from_parameters
    from mastsway.interfaces import operator_interface

    defaults = {v.name: v.start for v in operator_interface().variables
                if v.causality == "parameter"}
    manoeuvre, mass = operator_from_parameters({**defaults, **parameters})
    expected = [[manoeuvre.acceleration_at((k + 1) * h),
                 mass * manoeuvre.acceleration_at((k + 1) * h),
                 manoeuvre.velocity_at((k + 1) * h)] for k in range(steps)]
    # the FMU's time is the running sum t_k + h, (k + 1) h is one rounding away: the
    # accelerations agree exactly (switches resolved to 1 ns), the velocity within
    # 1e-12 m/s (a few roundings of 10 s)
    got = np.array(native)
    np.testing.assert_array_equal(got[:, :2], np.array(expected)[:, :2])
    np.testing.assert_allclose(got[:, 2], np.array(expected)[:, 2], rtol=0, atol=1e-12)
    assert {a for a, _, _ in native} >= {0.0, manoeuvre.acceleration, -manoeuvre.deceleration}


def test_an_operator_restored_steps_on_as_the_python_path_does(fmu_paths, monkeypatch):
    native, calls = _operator_run(fmu_paths, monkeypatch, True, {}, 3000, restore_at=1500)
    python, _ = _operator_run(fmu_paths, monkeypatch, False, {}, 3000, restore_at=1500)
    assert native[1500:3000] == native[3000:]  # from the saved time again
    assert native == python
    assert calls == {"do_step": 2, "_clock_kernel": 2}  # the restore drops the kernel


def test_an_operators_table_stays_in_python(fmu_paths, monkeypatch):
    table = {"manoeuvre_source": 1, "manoeuvre_table": "0,0.5;2,0;5.49,-0.5;7.49,0"}
    native, calls = _operator_run(fmu_paths, monkeypatch, True, table, 100)
    assert calls == {"do_step": 100, "_clock_kernel": 1}  # asked once, declined
    assert native[-1][0] == 0.5


@pytest.mark.parametrize("lag", [0.08, 0.0], ids=["lag", "ideal"])
def test_a_dashpot_read_after_its_inputs_are_set_calls_no_python(fmu_paths, monkeypatch, lag):
    # a host that sets the inputs after the step and reads the outputs before the next
    # (ecos's order): the outputs that follow the inputs directly are computed here
    runs, calls = [], []
    for native in (True, False):
        if not native:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
        c = FmuComponent.load(fmu_paths["Dashpot"], f"fed dashpot {native}")
        try:
            c.initialize(0.0, 10.0, {"lag_time_constant": lag})
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
            calls.append(_counted(c, ("do_step", "_publish")))
            inputs = _refs(c, ["tractor_velocity", "tip_velocity"])
            outputs = _refs(c, ["tractor_control_force", "force_command"])
            rng = np.random.default_rng(3)
            trace = []
            for k in range(100):
                c.do_step(k * 1e-3, 1e-3)
                c.set_reals(inputs, rng.normal(0.0, 0.02, 2).tolist())  # below the limit
                trace.append(c.get_reals(outputs))
            runs.append(trace)
        finally:
            c.close()
    assert runs[0] == runs[1]
    assert calls[0] == {"do_step": 1, "_publish": 1}  # the first (Python) step's only
    assert calls[1]["do_step"] == 100  # the Python path
    assert len({tuple(r) for r in runs[0]}) == 100  # the outputs did follow the inputs


@pytest.mark.parametrize("base", [1e-3, 1e-3 / 3], ids=["1 ms", "1/3 ms"])
@pytest.mark.parametrize(("model", "parameters"), [
    ("LumpedPlant", {}),
    ("ContinuousPlant", {}),
    ("Dashpot", {"lag_time_constant": 0.08}),
], ids=["lumped", "continuous", "dashpot"])
def test_a_hosts_jittered_step_size_keeps_the_native_step_and_the_exact_numbers(
        fmu_paths, monkeypatch, model, parameters, base):
    # communication points as libcosim makes them (integer nanoseconds to seconds, here
    # k * base): the step sizes t_{k+1} - t_k are base give or take a few ulps
    times = [k * base for k in range(3001)]
    steps = [b - a for a, b in zip(times, times[1:])]
    assert len(set(steps)) > 5  # the jitter this is about
    runs, calls = {}, {}
    for label, grid, off in (("native", times, ""), ("python", times, "1"),
                             ("exact", times, "")):
        if off:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", off)
        c = FmuComponent.load(fmu_paths[model], f"jitter {model} {label}")
        try:
            c.initialize(0.0, 10.0, parameters)
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
            calls[label] = _counted(c, ("do_step",))
            inputs = [v.valueReference for v in c.model_description.modelVariables
                      if v.causality == "input" and v.type == "Real"]
            outputs = [v.valueReference for v in c.model_description.modelVariables
                       if v.causality == "output" and v.type == "Real"]
            rng = np.random.default_rng(11)
            trace = []
            for k in range(3000):
                c.set_reals(inputs, rng.normal(0.0, 0.05, len(inputs)).tolist())
                if k % 2:
                    c.set_input_derivatives(inputs, rng.normal(0.0, 1.0, len(inputs)).tolist())
                # the exact run steps by base itself (the FMU allows the points' drift)
                c.do_step(grid[k], grid[k + 1] - grid[k] if label != "exact" else base)
                trace.append(c.get_reals(outputs))
            runs[label] = np.array(trace)
        finally:
            c.close()
    # every jittered step size resolves as base does (mastsway_fmi.resolved_step, and
    # the runtime's own rounding in C): one Python step, then native; the numbers are
    # the Python path's and those of steps of base
    assert calls["native"]["do_step"] == 1 and calls["python"]["do_step"] == 3000
    assert np.array_equal(runs["native"], runs["python"])
    assert np.array_equal(runs["native"], runs["exact"])


def test_step_sizes_resolve_to_ten_digits_as_c_rounds_them():
    from mastsway_fmi import resolved_step

    assert resolved_step(1e-3) == 1e-3
    assert resolved_step(0.0010000000000000009) == 1e-3
    assert resolved_step(0.0009999999999994458) == 1e-3
    assert resolved_step(1e-3 / 3) == 3.333333333e-4  # a step of 1/3 ms: 1e-10 shorter
    rng = np.random.default_rng(5)
    for h in 10.0 ** rng.uniform(-6, 0, 200):  # within half a unit of the 10th digit
        assert abs(resolved_step(float(h)) - h) <= 5e-10 * h


def test_non_real_parameters_read_at_every_step_are_kept_by_the_runtime(fmu_paths):
    # libcosim reads every Integer and String variable at every step; they change only
    # through a set or a restore, which drop what the runtime kept
    table = "0,0.5;2,0;5.49,-0.5;7.49,0"
    c = FmuComponent.load(fmu_paths["Operator"], "kept operator")
    try:
        c.initialize(0.0, 20.0, {"manoeuvre_source": 1, "manoeuvre_table": table})
        calls = _counted(c, ("get_integer", "get_string"))
        source = [c.variable("manoeuvre_source").valueReference]
        text = [c.variable("manoeuvre_table").valueReference]
        read = []
        for k in range(20):
            c.do_step(k * 1e-3, 1e-3)
            read.append((c.slave.getInteger(source)[0], c.slave.getString(text)[0]))
        assert set(read) == {(1, table.encode())}
        assert calls == {"get_integer": 1, "get_string": 1}  # the first read only
        saved = c.slave.getFMUstate()
        c.slave.setFMUstate(saved)  # a restore may change them: read again
        c.slave.freeFMUstate(saved)
        assert c.slave.getInteger(source) == [1] and calls["get_integer"] == 2
        # another request is another read (and kept in its place)
        both = source + source
        assert c.slave.getInteger(both) == [1, 1] and calls["get_integer"] == 3
        assert c.slave.getInteger(both) == [1, 1] and calls["get_integer"] == 3
        with pytest.raises(Exception):  # a set of a fixed parameter is refused ...
            c.slave.setInteger(source, [0])
        assert c.slave.getInteger(both) == [1, 1] and calls["get_integer"] == 4  # read anew
    finally:
        c.close()


#: Answers to ``_lag_kernel`` that the runtime's one reader of a kernel answer
#: (mastsway_parse_kernel) or the dashpot's own checks refuse: the good answer at the
#: step size asked (its arrays alive) and what is made wrong in it.
BAD_ANSWERS = {
    "empty": lambda good, kernel, h: [],
    "short": lambda good, kernel, h: good[:-1],
    "long": lambda good, kernel, h: good + [good[-1]],
    "null address": lambda good, kernel, h: [0] + good[1:],
    # the Dashpot's answer: 4 addresses, 2 input slots, 4 output slots, 1 input slot
    # (native_dashpot.c)
    "an output's slot for an input": lambda good, kernel, h: good[:4] + [good[6]] + good[5:],
    "an input's slot for an output": lambda good, kernel, h: good[:6] + [good[4]] + good[7:],
    "no slot": lambda good, kernel, h: good[:4] + [-1] + good[5:],
    "a slot outside the buffer": lambda good, kernel, h: good[:-1] + [10**6],
    "not an int": lambda good, kernel, h: good[:-1] + [float(good[-1])],
    "an output's slot for the deflection": lambda good, kernel, h: good[:-1] + [good[6]],
    "parameters for another step size": lambda good, kernel, h: kernel(2.0 * h),
}


def test_a_kernel_answer_the_checks_refuse_keeps_the_steps_in_python(fmu_paths):
    # the contract's reader of a slave's answer (fmu_src/fmi_runtime/native_model.h):
    # each bad answer is declined and the steps stay Python's; the good one is taken
    c = FmuComponent.load(fmu_paths["Dashpot"], "checked dashpot")
    try:
        c.initialize(0.0, 10.0, {"lag_time_constant": 0.05})
        slave = _slave_object(c.name)
        good_kernel = slave._lag_kernel
        calls = _counted(c, ("do_step",))
        inputs = _refs(c, ["tractor_velocity", "tip_velocity"])
        t, h = 0.0, 1e-3
        cases = [*BAD_ANSWERS.items(), ("good", lambda good, kernel, h: good)]
        for label, make in cases:
            def answer(step_size, _make=make):
                return _make(good_kernel(step_size), good_kernel, step_size)
            slave._lag_kernel = answer
            h = 0.5e-3 if h == 1e-3 else 1e-3  # a new step size: asked again
            before = calls["do_step"]
            for _ in range(3):
                c.set_reals(inputs, [0.01, 0.02])
                c.do_step(t, h)
                t += h
            # declined: every step Python's; taken: only the one that asked
            assert calls["do_step"] - before == (1 if label == "good" else 3), label
    finally:
        c.close()
