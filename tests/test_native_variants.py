"""Every shipped variant steps without Python, to the numbers of its Python slaves.

Each model's own native test (``test_native_<model>.py``) holds its C step to its
Python step through every branch. This file holds the product to it: a case of every
variant in ``cosim/variants/`` (and the continuous plant under the recommended
controllers, and the sensors' faults under ``observer_lqg``) calls no method of any
FMU slave between that slave's first step and its end, in our master and in fmpy, and
gives the numbers of the Python path (``MASTSWAY_FMU_NO_VALUE_BUFFER=1``, which keeps
every step in Python) to the bit, in every recorded column.

"Calls no method" is seen from the interpreter itself (:func:`sys.setprofile`): every
call into a slave from outside it (the runtime's C, or the master) is recorded with the
slave it enters. After a slave's first ``do_step`` has returned, only ``terminate`` may
enter it: a step, a getter or a setter in Python is a failure that names the slave and
the method.
"""

from __future__ import annotations

import sys
from collections import Counter

import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures("build_dir")

#: Past the seed manoeuvre's last stop (7.49 s) and settled: every branch a run goes
#: through (start, acceleration, braking, the rest after it) is in the case.
STOP_TIME = 9.0

#: Cases: (variant, plant model or None for the variant's own, parameter overrides).
CASES: dict[str, tuple[str, str | None, dict]] = {
    name: (name, None, {})
    for name in (
        "open_loop", "dashpot", "dashpot_scheduled", "observer_dashpot", "observer_lqg",
        "pma_active", "pma_active_scheduled", "pma_passive", "pma_passive_scheduled",
        "shaper_dashpot", "shaper_ei", "shaper_zv", "shaper_zvd", "reach_lqg",
        "reach_absorber",
    )
}
CASES.update({
    "dashpot_scheduled on the continuous mast": ("dashpot_scheduled", "ContinuousPlant", {}),
    "observer_lqg on the continuous mast": ("observer_lqg", "ContinuousPlant", {}),
    "pma_active on the continuous mast": ("pma_active", "ContinuousPlant", {}),
    # The sensors' faults (tests/test_onboard.py's, at times inside the case).
    "observer_lqg, stuck accelerometer": (
        "observer_lqg", None, {"accelerometer.fault": 1, "accelerometer.fault_time": 7.2}),
    "observer_lqg, bias step": (
        "observer_lqg", None, {"accelerometer.fault": 2, "accelerometer.fault_time": 7.0}),
    "observer_lqg, twice the noise": (
        "observer_lqg", None, {"accelerometer.fault": 3, "accelerometer.fault_time": 0.0}),
    "observer_lqg, lost encoder": (
        "observer_lqg", None, {"encoder.fault": 1, "encoder.fault_time": 6.0}),
})


class SlaveEntries:
    """A profile hook: the calls that enter an FMU slave from outside it.

    ``late`` lists ``(slave class, method)`` of every entry into a slave after its
    first step (its first Python step or the runtime's question for its
    native step, whichever comes first) returned, other than ``terminate`` and that
    question once (the runtime asks at the first step its C can serve); ``stepped`` counts the slaves
    that stepped at all (so that a run whose slaves were never seen cannot pass).
    """

    def __init__(self):
        from pythonfmu.fmi2slave import Fmi2Slave

        self._slave_type = Fmi2Slave
        self._stepped: set[int] = set()
        self._ended: set[int] = set()
        self._asked: set[int] = set()
        self.late: Counter = Counter()

    @property
    def stepped(self) -> int:
        return len(self._stepped)

    def __call__(self, frame, event, arg):
        slave = frame.f_locals.get("self")
        if not isinstance(slave, self._slave_type):
            return
        caller = frame.f_back.f_locals.get("self") if frame.f_back is not None else None
        if caller is slave:  # the slave calling itself: inside an entry already seen
            return
        key, method = id(slave), frame.f_code.co_name
        if event == "call":
            if method == "terminate":
                self._ended.add(key)
            elif _asks_kernel(method) and key not in self._asked:
                self._asked.add(key)  # once, at the first step the C can serve
            elif key in self._stepped and key not in self._ended:
                self.late[(type(slave).__name__, method)] += 1
        elif event == "return" and (method in STEPS or _asks_kernel(method)):
            self._stepped.add(key)


#: A slave's Python step as the runtime calls it (with the outputs' publishing after
#: it), and as pythonfmu's own runtime would.
STEPS = ("_step_and_publish", "do_step")


def _asks_kernel(method: str) -> bool:
    """The runtime's question for a native step at a slave's first step: the method its
    model's table names, ``_<name>_kernel`` (fmu_src/fmi_runtime/README.md)."""
    return method.startswith("_") and method.endswith("_kernel")


def _system(case, build_dir):
    from cosim.variants import load_variant

    name, plant, overrides = case
    variant = load_variant(name)
    if plant is not None:
        variant = variant.with_plant(plant)
    return variant, variant.system(build_dir, overrides)


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_a_case_enters_no_slave_after_its_first_step_and_equals_the_python_path(
        build_dir, monkeypatch, case):
    from cosim.master import cosimulate

    variant, system = _system(case, build_dir)
    hook = SlaveEntries()
    sys.setprofile(hook)
    try:
        native = cosimulate(system, step_size=1e-3, stop_time=STOP_TIME)
    finally:
        sys.setprofile(None)
    assert hook.stepped == len(variant.components)
    assert not hook.late, f"Python after the first step: {dict(hook.late)}"

    monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    python = cosimulate(_system(case, build_dir)[1], step_size=1e-3, stop_time=STOP_TIME)
    assert native.columns.keys() == python.columns.keys()
    assert np.array_equal(native.time, python.time)
    differ = [c for c in native.columns if not np.array_equal(native[c], python[c])]
    assert not differ, f"native and Python paths differ in {differ}"


def test_the_hook_sees_a_python_step(build_dir, monkeypatch):
    """The hook above can fail: on the Python path every step enters the slaves."""
    from cosim.master import cosimulate

    monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    variant, system = _system(CASES["observer_lqg"], build_dir)
    hook = SlaveEntries()
    sys.setprofile(hook)
    try:
        cosimulate(system, step_size=1e-3, stop_time=0.05)
    finally:
        sys.setprofile(None)
    steps = {cls: n for (cls, method), n in hook.late.items() if method in STEPS}
    # 50 steps, the first one not counted: 49 late steps into each of the variant's slaves.
    assert len(steps) == len(variant.components) and set(steps.values()) == {49}, steps


FMPY_CASES = ["observer_lqg", "pma_active", "shaper_zv"]


@pytest.mark.parametrize("name", FMPY_CASES)
def test_in_fmpy_each_fmu_of_a_variant_steps_without_python(build_dir, name):
    """fmpy's own simulate_fmu, one FMU of the variant at a time, 2 s at 1 ms with its
    inputs at their start values, recording every output (the ProofMassActuator's
    Integer ``end_stop_impacts`` among them, held in the value buffer as a double):
    after the first step, no slave is entered."""
    import fmpy

    from cosim.variants import load_variant
    from mastsway.interfaces import all_interfaces

    variant = load_variant(name)
    for _, model, _ in variant.components:
        outputs = [v.name for v in all_interfaces()[model].variables
                   if v.causality == "output"]
        hook = SlaveEntries()
        sys.setprofile(hook)
        try:
            fmpy.simulate_fmu(str(build_dir / f"{model}.fmu"), stop_time=2.0,
                              step_size=1e-3, output_interval=1e-3, output=outputs)
        finally:
            sys.setprofile(None)
        assert hook.stepped == 1, model
        assert not hook.late, f"{model}: Python after the first step: {dict(hook.late)}"


# -- the C++ engines: no Python call that grows with the steps ----------------------------
#: The slaves' Python entry points the runtime calls (mastsway_fmi): a step with its
#: publishing, a publishing after a set, the value accessors.
ENTRY_POINTS = ("_step_and_publish", "_publish", "get_real", "set_real",
                "set_real_input_derivatives", "_on_set")


@pytest.fixture
def entries(monkeypatch):
    """Calls of the slaves' entry points by (class, method), from any thread: libcosim
    and ecos step their FMUs in threads of their own, which a profile hook does not see.
    The entry points are the process's mastsway_fmi's (an FMU whose bundled copy
    differs is refused), so counting them there counts every slave's."""
    import functools

    import mastsway_fmi.base as base
    import mastsway_fmi.linear_plant as linear_plant

    calls: Counter = Counter()
    for module in (base, linear_plant):
        for cls in [c for c in vars(module).values() if isinstance(c, type)]:
            if cls.__module__ != module.__name__:
                continue
            for name in ENTRY_POINTS:
                if name in cls.__dict__:
                    def counted(self, *args, _f=cls.__dict__[name], _name=name, **kwargs):
                        calls[(type(self).__name__, _name)] += 1
                        return _f(self, *args, **kwargs)

                    monkeypatch.setattr(cls, name, functools.wraps(cls.__dict__[name])(counted))
    return calls


ENGINE_ARCHIVES = ["observer_lqg", "dashpot_scheduled", "shaper_zv", "pma_active_continuous"]


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
@pytest.mark.parametrize("archive", ENGINE_ARCHIVES)
def test_in_libcosim_and_ecos_no_python_call_grows_with_the_steps(
        archives, entries, engine, archive):
    """The archive's seed default set, 0.5 s and 1.5 s at 1 ms: the same calls into the
    slaves in both (the set-up's), each slave's Python step once (the first)."""
    from cosim.engines import run_ecos, run_libcosim

    run = run_libcosim if engine == "libcosim" else run_ecos
    counts = []
    for stop in (0.5, 1.5):
        entries.clear()
        run(archives[archive], "seed_default", 1e-3, stop, ["plant.deflection"])
        counts.append(dict(entries))
    short, long = counts
    assert long == short, {k: (short.get(k), v) for k, v in long.items() if short.get(k) != v}
    steps = {cls: n for (cls, method), n in long.items() if method == "_step_and_publish"}
    assert steps and set(steps.values()) == {1}, steps
