"""The TractionDrive's and the InputShaper's native steps against their Python path.

After its first step at a step size the runtime asks the drive for its kernel
(``_drive_kernel``: the state, the stamped requests' buffer, the acting request) and
the shaper for its (``_shaper_kernel``: its time and its command history's buffer),
and from then on their steps are C (fmu_src/traction_drive/native_traction_drive.c,
fmu_src/input_shaper/native_input_shaper.c) with no call into Python. These tests
hold them to the Python path (``MASTSWAY_FMU_NO_VALUE_BUFFER=1``, every step the
slave's) bit for bit over every branch the C has: the drive's first and second order,
rate, acceleration and budget limits, an ideal drive, time-stamped requests under a
Gauss-Seidel and a Jacobi order and with stamps out of order, within the slack, far
ahead or filling the buffer (the steps then go back to Python, with the same
numbers); reads after sets (the drive's requested acceleration computed in C); the
shaper's ZV, ZVD, EI and none, on and off the grid, a command held or changing at
every step (breakpoints appended, replaced, dropped; the rows moved to the buffer's
start; a full buffer handing the steps back to Python); restored and serialized
states; a host's jittered step size; a host that keeps time by addition; and whole
variants (shaper_zv, observer_lqg), whose drive and shaper call no Python after
their first step.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.fmu import FmuComponent
from cosim.variants import run_variant

from test_host_clock import _run as host_clock_run
from native_checks import counted as _counted
from native_checks import real_refs as _reals
from native_checks import slave_object as _slave_object

OFF = "MASTSWAY_FMU_NO_VALUE_BUFFER"


def _load(fmu_paths, model, label, native, parameters, monkeypatch):
    """An instance initialized with ``parameters``, natively or on the Python path (the
    switch is read when initialization ends)."""
    if not native:
        monkeypatch.setenv(OFF, "1")
    c = FmuComponent.load(fmu_paths[model], f"{label} {'native' if native else 'python'}")
    try:
        c.initialize(0.0, 100.0, parameters)
    finally:
        monkeypatch.delenv(OFF, raising=False)
    return c


# -- the drive ---------------------------------------------------------------------------
DRIVE_CASES = {
    "first order": {},
    "time-stamped": {"corrective_timing": 1},
    "second order, rate limit": {"drive_order": 2, "rate_limit": 4.0, "corrective_timing": 1},
    # the acceleration limit, the rate limit and the corrective budget all bind
    "limits bind": {"lag_time_constant": 0.02, "max_acceleration": 0.4, "rate_limit": 15.0,
                    "corrective_budget": 0.1, "corrective_timing": 1},
    "ideal": {"lag_time_constant": 0.0},
}
DRIVE_INPUTS = ["command_acceleration", "corrective_request", "corrective_force",
                "corrective_request_time"]
DRIVE_OUTPUTS = ["tractor_acceleration", "operator_acceleration", "corrective_acceleration",
                 "requested_acceleration"]


def _stamp(rng, k, t, h):
    """A request's time stamp as masters and controllers give it, in phases of 250 steps:
    the step's end (a controller stepped first, Gauss-Seidel), its start (Jacobi), the
    two in turn (a request replaced within the slack), and any of those or within the
    slack of them, older than the newest, a little or (rarely) far ahead."""
    phase = (k // 250) % 4
    if phase == 0:
        return t + h
    if phase == 1:
        return t
    if phase == 2:  # the last: at the edge of the slack of t (time_slack), which counts
        return [t + h, t, t + h + 3e-10, t - 2e-10, t + 1e-9 * max(1.0, abs(t))][
            rng.integers(5)]
    return [t + h, t, t + h + 3e-10, t - 3 * h, t + 4 * h, t + 0.05][
        rng.choice(6, p=[0.3, 0.3, 0.15, 0.1, 0.14, 0.01])]


def _drive_run(fmu_paths, monkeypatch, native, parameters, steps, seed=5, h=1e-3,
               stamp=_stamp, restore_at=None):
    """The drive's outputs after each step and after each set of its inputs between the
    steps (random inputs, read as ecos reads them), and the calls into its slave."""
    c = _load(fmu_paths, "TractionDrive", "drive", native, parameters, monkeypatch)
    try:
        calls = _counted(c, ("do_step", "_publish", "_drive_kernel"))
        inputs = c.value_references(DRIVE_INPUTS)
        outputs = c.value_references(DRIVE_OUTPUTS)
        rng = np.random.default_rng(seed)
        trace, saved = [], None
        command = 0.0
        for k in range(steps):
            t = k * h
            if k == restore_at:
                saved = c.slave.getFMUstate()
            if rng.random() < 0.02:  # the operator's command, piecewise constant
                command = float(rng.choice([0.0, 0.5, -0.5, 1.2, -1.4]))
            values = [command, float(rng.normal(0.0, 0.2)), float(rng.normal(0.0, 300.0)),
                      stamp(rng, k, t, h)]
            c.set_reals(inputs, values)
            if rng.random() < 0.3 and k:  # read after a set, before the step (not the first)
                trace.append(c.get_reals(outputs))
            c.step(t, h)
            trace.append(c.get_reals(outputs))
        if saved is not None:  # from the saved state again, through its bytes
            state = c.slave.deSerializeFMUstate(c.slave.serializeFMUstate(saved))
            c.slave.setFMUstate(state)
            for k in range(restore_at, steps):
                c.set_reals(inputs, [0.5, 0.01 * k % 0.3, 100.0, (k + 1) * h])
                c.step(k * h, h)
                trace.append(c.get_reals(outputs))
            c.slave.freeFMUstate(state)
            c.slave.freeFMUstate(saved)
        return np.array(trace), calls, _final_state(c)
    finally:
        c.close()


def _final_state(c):
    """The instance's whole state as bytes (its time, parameters, inputs, dynamic state:
    the stamped requests or the command history held, as lists)."""
    state = c.slave.getFMUstate()
    try:
        return bytes(c.slave.serializeFMUstate(state))
    finally:
        c.slave.freeFMUstate(state)


@pytest.mark.parametrize("parameters", DRIVE_CASES.values(), ids=DRIVE_CASES.keys())
def test_the_drive_steps_without_python_to_the_bit(fmu_paths, monkeypatch, parameters):
    native, calls, state = _drive_run(fmu_paths, monkeypatch, True, parameters, 3000)
    python, python_calls, python_state = _drive_run(fmu_paths, monkeypatch, False,
                                                    parameters, 3000)
    assert np.array_equal(native, python)
    assert state == python_state  # the requests held too
    # one step in Python (it publishes), the kernel; then none, the reads after a set
    # (requested_acceleration follows the inputs directly) computed in C too
    assert calls == {"do_step": 1, "_publish": 1, "_drive_kernel": 1}
    assert python_calls["do_step"] == 3000
    assert np.ptp(native, axis=0).min() > 0.0  # every output moved
    if parameters.get("max_acceleration"):  # the acceleration limit did act
        assert np.max(np.abs(native[:, 0])) == 0.4


def test_a_restored_drive_steps_on_as_the_python_path_does(fmu_paths, monkeypatch):
    parameters = DRIVE_CASES["time-stamped"]
    native, calls, state = _drive_run(fmu_paths, monkeypatch, True, parameters, 600,
                                      restore_at=300)
    python, _, python_state = _drive_run(fmu_paths, monkeypatch, False, parameters, 600,
                                         restore_at=300)
    assert np.array_equal(native, python) and state == python_state
    assert calls["do_step"] == 2 and calls["_drive_kernel"] == 2  # the restore drops it


def test_stamps_that_fill_the_buffer_hand_the_steps_back_to_python(fmu_paths, monkeypatch):
    # stamps running ahead of time (2 t): every one is held until its time comes, more
    # than the buffer's 32 pairs; Python makes a larger buffer, the C cannot, so from the
    # step that would overflow it on every step is Python's, with the same numbers
    def ahead(rng, k, t, h):
        return 2.0 * (t + h)

    runs = {native: _drive_run(fmu_paths, monkeypatch, native, {"corrective_timing": 1},
                               200, stamp=ahead) for native in (True, False)}
    assert np.array_equal(runs[True][0], runs[False][0]) and runs[True][2] == runs[False][2]
    calls = runs[True][1]
    assert 100 < calls["do_step"] < 200 and calls["_drive_kernel"] == 1


def test_a_drive_with_a_non_finite_request_is_refused_by_python(fmu_paths, monkeypatch):
    for native in (True, False):
        c = _load(fmu_paths, "TractionDrive", "refused drive", native,
                  {"corrective_timing": 1, "driven_mass": 1e-3}, monkeypatch)
        try:
            inputs = c.value_references(DRIVE_INPUTS)
            for k in range(5):
                c.set_reals(inputs, [0.5, 0.1, 0.0, (k + 1) * 1e-3])
                c.step(k * 1e-3, 1e-3)
            calls = _counted(c, ("do_step",))
            # finite inputs, a request that is not: corrective_force / driven_mass overflows
            c.set_reals(inputs, [0.5, 0.1, 1e308, 6e-3])
            with pytest.raises(CosimError, match="the corrective request became non-finite"):
                c.step(5e-3, 1e-3)
            assert calls["do_step"] == 1  # the C handed the step to Python, which refused
        finally:
            c.close()


# -- the shaper ---------------------------------------------------------------------------
SHAPER_CASES = {
    "ZV": ({"shaper_type": 1}, 1e-3),
    "ZVD": ({"shaper_type": 2}, 1e-3),
    "EI": ({"shaper_type": 3}, 1e-3),
    "none": ({"shaper_type": 0}, 1e-3),
    "ZV off the grid, 7 ms": ({"shaper_type": 1, "tuning_source": 0, "frequency": 0.5812},
                              7e-3),
    "ZVD, 0.5 ms": ({"shaper_type": 2, "initial_command_acceleration": 0.2,
                     "initial_command_force": -40.0}, 0.5e-3),
}
SHAPER_INPUTS = ["command_acceleration", "command_force"]
SHAPER_OUTPUTS = ["shaped_acceleration", "shaped_force"]


def _shaper_run(fmu_paths, monkeypatch, native, parameters, seconds, h, seed=9,
                restore_at=None, rows=None, first_rows=None):
    """The shaper's outputs after each step: a command that is held for a while and then
    changes at every step (breakpoints appended, replaced and dropped), natively or on
    the Python path; optionally a state restored once, or (``rows``) its native step
    told that the history's buffer holds only that many rows. ``first_rows``: a list
    to append the first live row of the history's buffer after each step to."""
    c = _load(fmu_paths, "InputShaper", "shaper", native, parameters, monkeypatch)
    try:
        calls = _counted(c, ("do_step", "_publish", "_shaper_kernel"))
        slave = _slave_object(c.name)
        if rows is not None:
            kernel = slave._shaper_kernel

            def smaller(step_size):
                answer = kernel(step_size)
                slave._kernel_parameters[4] = rows  # P's rows of the history
                return answer
            slave._shaper_kernel = smaller
        inputs = c.value_references(SHAPER_INPUTS)
        outputs = c.value_references(SHAPER_OUTPUTS)
        rng = np.random.default_rng(seed)
        steps = round(seconds / h)
        trace, saved, command = [], None, [0.0, 0.0]
        for k in range(steps):
            if k == restore_at:
                saved = c.slave.getFMUstate()
            phase = (k * h) % 4.0
            if phase > 2.5 or rng.random() < 0.01:  # changing at every step, or now and then
                command = [float(rng.normal(0.0, 0.5)), float(rng.normal(0.0, 1000.0))]
            c.set_reals(inputs, command)
            c.step(k * h, h)
            trace.append(c.get_reals(outputs))
            if first_rows is not None:
                first_rows.append(slave._history.buffer.item(0))
        if saved is not None:
            state = c.slave.deSerializeFMUstate(c.slave.serializeFMUstate(saved))
            c.slave.setFMUstate(state)
            for k in range(restore_at, steps):
                c.set_reals(inputs, [math.sin(k * h), 100.0 * math.cos(k * h)])
                c.step(k * h, h)
                trace.append(c.get_reals(outputs))
            c.slave.freeFMUstate(state)
            c.slave.freeFMUstate(saved)
        return np.array(trace), calls, _final_state(c)
    finally:
        c.close()


@pytest.mark.parametrize(("parameters", "h"), SHAPER_CASES.values(), ids=SHAPER_CASES.keys())
def test_the_shaper_steps_without_python_to_the_bit(fmu_paths, monkeypatch, parameters, h):
    seconds = 8.0 if h < 5e-3 else 16.0  # two phases of changes at every step
    native, calls, state = _shaper_run(fmu_paths, monkeypatch, True, parameters, seconds, h)
    python, python_calls, python_state = _shaper_run(fmu_paths, monkeypatch, False,
                                                     parameters, seconds, h)
    assert np.array_equal(native, python)
    assert state == python_state  # the breakpoints held too
    assert calls == {"do_step": 1, "_publish": 1, "_shaper_kernel": 1}
    assert python_calls["do_step"] == round(seconds / h)
    assert len(np.unique(native[:, 0])) > len(native) // 4  # the output moved


def test_a_restored_shaper_steps_on_as_the_python_path_does(fmu_paths, monkeypatch):
    runs = [_shaper_run(fmu_paths, monkeypatch, native, {"shaper_type": 2}, 4.0, 1e-3,
                        restore_at=2800) for native in (True, False)]
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][2] == runs[1][2]
    assert runs[0][1]["do_step"] == 2 and runs[0][1]["_shaper_kernel"] == 2


@pytest.mark.parametrize("rows", [1600, 1000], ids=["rows moved", "full"])
def test_a_history_at_its_buffers_end_moves_and_when_full_goes_back_to_python(
        fmu_paths, monkeypatch, rows):
    # the native step told that the buffer holds `rows` rows (the slave's has room for
    # 5.5 thousand): a command that changes at every step for 1.5 s in 4 s keeps up to
    # 1.5 thousand breakpoints. With 1600 rows, the C moves the live rows to the
    # buffer's start when the last one is its end; with 1000 they fill it, and the C
    # hands that step and every later one to Python, which has room
    first = []
    native, calls, state = _shaper_run(fmu_paths, monkeypatch, True, {"shaper_type": 2}, 8.0,
                                       1e-3, rows=rows, first_rows=first)
    python, _, python_state = _shaper_run(fmu_paths, monkeypatch, False, {"shaper_type": 2},
                                          8.0, 1e-3)
    assert np.array_equal(native, python) and state == python_state
    assert calls["_shaper_kernel"] == 1
    if rows == 1600:
        assert calls["do_step"] == 1
        assert np.any(np.diff(first) < 0)  # the rows did move to the start
    else:
        assert 1000 < calls["do_step"] < 8000


def test_a_shaper_with_a_non_finite_command_is_refused_naming_it(fmu_paths, monkeypatch):
    messages = []
    for native in (True, False):
        c = _load(fmu_paths, "InputShaper", "refused shaper", native, {}, monkeypatch)
        try:
            inputs = c.value_references(SHAPER_INPUTS)
            for k in range(5):
                c.set_reals(inputs, [0.5, 1000.0])
                c.step(k * 1e-3, 1e-3)
            c.set_reals(inputs, [0.5, math.nan])
            with pytest.raises(CosimError) as error:
                c.step(5e-3, 1e-3)
            messages.append(str(error.value).split(": ", 1)[1])
        finally:
            c.close()
    assert messages[0] == messages[1]
    assert "input command_force = nan: must be finite" in messages[0]


def test_a_trace_keeps_the_shaper_in_python(fmu_paths, tmp_path, monkeypatch):
    monkeypatch.setenv("MASTSWAY_FMU_TRACE", str(tmp_path))
    c = FmuComponent.load(fmu_paths["InputShaper"], "traced shaper")
    try:
        c.initialize(0.0, 10.0)
        calls = _counted(c, ("do_step",))
        for k in range(10):
            c.step(k * 1e-3, 1e-3)
        assert calls["do_step"] == 10
    finally:
        c.close()


# -- both: a host's clock -------------------------------------------------------------------
@pytest.mark.parametrize("base", [1e-3, 1e-3 / 3], ids=["1 ms", "1/3 ms"])
@pytest.mark.parametrize("model", ["TractionDrive", "InputShaper"])
def test_a_hosts_jittered_step_size_keeps_the_native_step_and_the_numbers(
        fmu_paths, monkeypatch, model, base):
    # libcosim's points in integer nanoseconds: step sizes that are base to a few ulps,
    # which the drive resolves to 10 digits (mastsway_fmi.resolved_step) in C and in
    # Python alike; the shaper's clock is the host's times either way
    times = [k * base for k in range(3001)]
    assert len({b - a for a, b in zip(times, times[1:])}) > 5
    parameters = {"corrective_timing": 1} if model == "TractionDrive" else {"shaper_type": 2}
    names = DRIVE_INPUTS if model == "TractionDrive" else SHAPER_INPUTS
    runs, calls = {}, {}
    for label, native in (("native", True), ("python", False), ("exact", True)):
        c = _load(fmu_paths, model, f"jitter {label}", native, parameters, monkeypatch)
        try:
            calls[label] = _counted(c, ("do_step",))
            inputs = c.value_references(names)
            outputs = _reals(c, "output")
            rng = np.random.default_rng(11)
            trace = []
            for k in range(3000):
                values = rng.normal(0.0, 0.3, len(names)).tolist()
                if model == "TractionDrive":
                    values[3] = times[k + 1]
                c.set_reals(inputs, values)
                c.step(times[k], times[k + 1] - times[k] if label != "exact" else base)
                trace.append(c.get_reals(outputs))
            runs[label] = np.array(trace)
        finally:
            c.close()
    assert calls["native"]["do_step"] == 1 and calls["python"]["do_step"] == 3000
    assert np.array_equal(runs["native"], runs["python"])
    assert np.array_equal(runs["native"], runs["exact"])


@pytest.mark.parametrize("step", [0.5e-3, 1e-3, 2e-3], ids=["0.5ms", "1ms", "2ms"])
def test_the_drives_stamps_hold_for_a_host_keeping_time_by_addition(fmu_paths, step):
    # a controller stamping its request for the step's end as (k + 1) h, a host whose time
    # is t += h (test_host_clock.py): the drive matches the stamps to its time within the
    # slack, so both hosts give the same numbers
    def seed(t):
        return 0.5 if 0.0 <= t < 2.0 else -0.5 if 5.49 <= t < 7.49 else 0.0

    inputs = {
        "command_acceleration": lambda k, grid, host, previous: seed(grid),
        "corrective_request": lambda k, grid, host, previous: 0.3 * math.sin(7.0 * grid),
        "corrective_request_time": lambda k, grid, host, previous: (k + 1) * step,
    }
    outputs = DRIVE_OUTPUTS
    runs = [host_clock_run(fmu_paths["TractionDrive"], {"corrective_timing": 1}, inputs,
                           outputs, step, 15.0, by_addition) for by_addition in (False, True)]
    assert np.array_equal(runs[0], runs[1])
    assert np.ptp(runs[0][:, 2]) > 0.1  # the correction acted


# -- kernel answers the drive's and the shaper's checks refuse ----------------------------
BAD_ANSWERS = {
    ("TractionDrive", "a stamped drive's answer without its buffer"):
        lambda good, kernel, h: good[:3] + good[4:],
    ("TractionDrive", "parameters for another step size"):
        lambda good, kernel, h: kernel(2.0 * h),
    ("InputShaper", "parameters for another step size"):
        lambda good, kernel, h: kernel(2.0 * h),
    ("InputShaper", "short"): lambda good, kernel, h: good[:-1],
}


@pytest.mark.parametrize(("model", "label"), BAD_ANSWERS.keys(),
                         ids=[" ".join(key) for key in BAD_ANSWERS])
def test_a_kernel_answer_the_checks_refuse_keeps_the_steps_in_python(fmu_paths, model, label):
    c = FmuComponent.load(fmu_paths[model], "checked")
    try:
        c.initialize(0.0, 10.0, {"corrective_timing": 1} if model == "TractionDrive" else {})
        slave = _slave_object(c.name)
        method = "_drive_kernel" if model == "TractionDrive" else "_shaper_kernel"
        good = getattr(slave, method)
        make = BAD_ANSWERS[model, label]
        setattr(slave, method, lambda h: make(good(h), good, h))
        calls = _counted(c, ("do_step",))
        for k in range(5):
            c.step(k * 1e-3, 1e-3)
        assert calls["do_step"] == 5  # declined: every step Python's
    finally:
        c.close()


# -- whole variants ---------------------------------------------------------------------------
#: The Python files of each model: its slave and its physics.
FILES = {"drive": ("mastsway_traction_drive.py", "mastsway/drive.py"),
         "shaper": ("mastsway_input_shaper.py", "mastsway/shaper.py")}
KERNELS = {"drive": "_drive_kernel", "shaper": "_shaper_kernel"}


class _PythonCalls:
    """Every call into the drive's and the shaper's Python (a profile hook), counted by
    model once that model's kernel method has returned: after its first step."""

    def __init__(self):
        self.after = {model: 0 for model in FILES}
        self.kernels = {model: 0 for model in FILES}
        self.names = {model: set() for model in FILES}
        self._inside = None

    def _model(self, code):
        path = code.co_filename.replace("\\", "/")
        for model, files in FILES.items():
            if path.endswith(files):
                return model
        return None

    def __call__(self, frame, event, arg):
        if event == "call":
            model = self._model(frame.f_code)
            if model is None:
                return
            if frame.f_code.co_name == KERNELS[model] and self._inside is None:
                self._inside = frame
                self.kernels[model] += 1
            elif self._inside is None and self.kernels[model]:
                self.after[model] += 1
                self.names[model].add(frame.f_code.co_name)
        elif event == "return" and frame is self._inside:
            self._inside = None


@pytest.mark.parametrize("variant", ["shaper_zv", "observer_lqg"])
def test_a_variant_runs_its_drive_and_shaper_without_python_to_the_bit(
        build_dir, monkeypatch, variant):
    calls = _PythonCalls()
    sys.setprofile(calls)
    try:
        native = run_variant(variant, stop_time=10.0, build_dir=build_dir)
    finally:
        sys.setprofile(None)
    monkeypatch.setenv(OFF, "1")
    python = run_variant(variant, stop_time=10.0, build_dir=build_dir)
    monkeypatch.delenv(OFF)
    assert native.result.loop == "c"
    columns = native.result.columns
    assert columns.keys() == python.result.columns.keys()
    differ = [name for name in columns
              if not np.array_equal(columns[name], python.result.columns[name])]
    assert not differ, differ
    used = [m for m in FILES if any(c.startswith(f"{m}.") for c in columns)]
    assert "shaper" in used and (variant != "observer_lqg" or "drive" in used)
    for model in used:  # asked once, and nothing after it
        assert calls.kernels[model] == 1, (model, calls.kernels)
        assert calls.after[model] == 0, (model, calls.names[model])
