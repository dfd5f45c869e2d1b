"""fmi2SetRealInputDerivatives: the runtime's direct path against the slave's own.

During the steps, the C runtime (fmu_src/fmi_runtime/mastsway_fmi2.c) writes
valid input derivatives straight into the slave's rate array, without calling
Python; in initialization mode, and for any argument it does not accept, the
call goes to the slave (``MastswaySlave.set_real_input_derivatives``). These
tests hold the two paths to the same result, bit for bit, and each refusal
to its one-line message, on the plant and the dashpot (the FMUs whose inputs
the master ramps). The reference for "the same result" is the other path:
both must give the same numbers, so any tolerance would hide a misplaced rate.
"""

from __future__ import annotations

import math
import re

import pytest

from cosim.fmu import CosimError, FmuComponent

H = 1e-3


def _refs(component, causality):
    return [v.valueReference for v in component.model_description.modelVariables
            if v.causality == causality and v.type == "Real"]


def _ramped_refs(component):
    return [v.valueReference for v in component.model_description.modelVariables
            if v.causality == "input" and v.type == "Real" and v.variability == "continuous"]


def _run(component, rates_in_init: bool, rates, steps: int = 5):
    """Outputs after ``steps`` steps, the first with ``rates`` set in initialization
    mode (slave's path) or just after it (runtime's direct path); later steps
    ramp with the same rates set in step mode."""
    refs = _ramped_refs(component)
    slave = component.slave
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    if rates_in_init:
        slave.setRealInputDerivatives(refs, [1] * len(refs), rates)
    slave.exitInitializationMode()
    component._initialized = True
    if not rates_in_init:
        component.set_input_derivatives(refs, rates)
    for k in range(steps):
        if k > 0:
            component.set_input_derivatives(refs, rates)
        component.step(k * H, H)
    return component.get_reals(_refs(component, "output"))


@pytest.mark.parametrize("fmu", ["LumpedPlant", "Dashpot"])
def test_rates_set_during_the_steps_act_as_those_set_in_initialization(fmu_paths, fmu):
    """The direct path puts each rate where the slave's own path puts it."""
    a = FmuComponent.load(fmu_paths[fmu], "a")
    b = FmuComponent.load(fmu_paths[fmu], "b")
    held = FmuComponent.load(fmu_paths[fmu], "held")
    try:
        n = len(_ramped_refs(a))
        assert n >= 2, "a test of the rate slots needs two ramped inputs"
        rates = [300.0 * (i + 1) * (-1) ** i for i in range(n)]  # distinct per slot
        slave_path = _run(a, True, rates)
        direct_path = _run(b, False, rates)
        no_rates = _run(held, False, [0.0] * n)
        assert direct_path == slave_path
        assert direct_path != no_rates  # the rates did act
    finally:
        for c in (a, b, held):
            c.close()


def test_after_reset_the_direct_path_writes_into_the_new_instance(fmu_paths):
    """fmi2Reset makes a new slave object: the runtime must not keep the old array."""
    reused = FmuComponent.load(fmu_paths["LumpedPlant"], "reused")
    fresh = FmuComponent.load(fmu_paths["LumpedPlant"], "fresh")
    try:
        n = len(_ramped_refs(reused))
        _run(reused, False, [5.0e3] * n)
        reused.reset()
        rates = [-2.0e3 + 1.0e3 * i for i in range(n)]
        assert _run(reused, False, rates) == _run(fresh, False, rates)
    finally:
        reused.close()
        fresh.close()


@pytest.mark.parametrize("refs, order, value, message", [
    ("output", 1, 1.0, r"tractor_position is not an input: it has no input derivative$"),
    ("input", 2, 1.0, r"input derivative of order 2 for drive_force: only order 1 is "
                      r"supported$"),
    ("input", 1, math.nan, r"input derivative of drive_force = nan: must be finite$"),
    ("input", 1, math.inf, r"input derivative of drive_force = inf: must be finite$"),
])
def test_a_refused_rate_during_the_steps_is_one_line_naming_it(fmu_paths, refs, order, value,
                                                               message):
    component = FmuComponent.load(fmu_paths["LumpedPlant"], "plant")
    try:
        component.initialize(0.0, 1.0)
        first = _refs(component, refs)[:1]
        slave = component.slave
        with pytest.raises(CosimError) as error:
            component._call("setRealInputDerivatives",
                            lambda: slave.setRealInputDerivatives(first, [order], [value]))
        text = str(error.value)
        assert "\n" not in text
        assert text.startswith("plant: setRealInputDerivatives failed: ")
        assert re.search(message, text), text
    finally:
        component.close()


def test_a_bad_rate_after_good_ones_in_one_call_is_refused(fmu_paths):
    """The direct path stops at the bad entry and hands the whole call to the slave."""
    component = FmuComponent.load(fmu_paths["Dashpot"], "controller")
    try:
        component.initialize(0.0, 1.0)
        refs = _ramped_refs(component)
        with pytest.raises(CosimError, match=r"input derivative of \w+ = nan: must be finite$"):
            component.set_input_derivatives(refs, [1.0] + [math.nan] * (len(refs) - 1))
    finally:
        component.close()
