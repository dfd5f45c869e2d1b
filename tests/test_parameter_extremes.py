"""Parameter values inside their declared ranges that the sensors and the observer cannot use.

Issue 31, item 15: an Accelerometer ``resolution`` of 1e-308 m/s2 (its range is
[0, 100]) with a bias fault failed mid-run ("OverflowError: cannot convert
float infinity to integer") and printed a RuntimeWarning's source line on
stderr. The class: values each in range whose arithmetic overflows or
underflows, alone or together (a quantizer finer than a double counts, a
travel per count that underflows to 0, a noise whose variance is nothing, an
LQR design whose Riccati equation fails). The claim, for every Real parameter
of the Accelerometer, the WheelEncoder and the SwayObserver at both ends of
its range and at the smallest positive numbers where 0 is allowed, alone and
in seeded random combinations (with every fault): either the end of
initialization refuses it in one line naming a parameter set to an extreme
with its value, or the FMU runs (inputs up to 1e3) with finite outputs,
without a Python warning and with nothing on stderr. Reference: none needed,
the claim is the behaviour.
"""

from __future__ import annotations

import math
import random
import warnings

import pytest
from tiers import sizes

from cosim.fmu import CosimError, FmuComponent
from mastsway.interfaces import all_interfaces

MODELS = ("Accelerometer", "WheelEncoder", "SwayObserver")
#: The faults each sensor can run with (the observer has none).
FAULTS = {"Accelerometer": (0, 1, 2, 3), "WheelEncoder": (0, 1), "SwayObserver": (None,)}
TINY = (5e-324, 1e-308, 1e-100)


def _real_parameters(model):
    return [v for v in all_interfaces()[model].variables
            if v.causality == "parameter" and v.type == "Real"]


def _extremes(variable):
    values = [x for x in (variable.min, variable.max) if x is not None]
    return values + (list(TINY) if variable.min == 0 else [])


def _outcome(component, parameters, steps):
    """None if ``component`` (a fresh instance, reset after) ran ``steps`` steps with
    finite outputs and no warning, "refused" if the end of initialization refused a
    parameter it names, else what went wrong."""
    description = component.model_description
    model = description.coSimulation.modelIdentifier
    inputs = [v.valueReference for v in description.modelVariables
              if v.causality == "input" and v.type == "Real"]
    outputs = [v.valueReference for v in description.modelVariables
               if v.causality in ("output", "calculatedParameter") and v.type == "Real"]
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                component.initialize(0.0, 10.0, parameters)
            except CosimError as error:
                line = str(error)
                named = [k for k, v in parameters.items() if f"{k} = {v!r}" in line]
                if "\n" in line or not named:
                    return f"{model} {parameters}: refused without naming one: {line}"
                return "refused"
            try:
                for k in range(steps):
                    scale = 10.0 ** (k % 4)  # up to 1e3: saturation, large travel
                    component.set_reals(inputs, [scale * math.sin(0.05 * k + i)
                                                 for i in range(len(inputs))])
                    component.do_step(k * 1e-3, 1e-3)
                    values = component.get_reals(outputs)
                    if not all(math.isfinite(y) for y in values):
                        return f"{model} {parameters}: outputs not finite at step {k}"
            except CosimError as error:
                return f"{model} {parameters}: failed mid-run: {error}"
        if caught:
            return f"{model} {parameters}: warning {caught[0].message}"
        return None
    finally:
        component.reset()


@pytest.mark.parametrize("model", MODELS)
def test_each_parameter_at_its_extremes_is_refused_in_one_line_or_runs(fmu_paths, capfd,
                                                                       model):
    problems = []
    with FmuComponent.load(fmu_paths[model], "dut") as component:
        for variable in _real_parameters(model):
            for value in _extremes(variable):
                for fault in FAULTS[model]:
                    parameters = {variable.name: value}
                    if fault is not None:
                        parameters = {"fault": fault, "fault_time": 0.02, **parameters}
                    problem = _outcome(component, parameters, 40)
                    if problem not in (None, "refused"):
                        problems.append(problem)
    assert not problems, "\n".join(problems[:10])
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("cases", sizes(15, 300))
@pytest.mark.parametrize("model", MODELS)
def test_extremes_together_are_refused_in_one_line_or_run(fmu_paths, capfd, model, cases):
    rng = random.Random(sum(map(ord, model)) + cases)
    variables = _real_parameters(model)
    problems = []
    with FmuComponent.load(fmu_paths[model], "dut") as component:
        for _ in range(cases):
            parameters = {v.name: rng.choice(_extremes(v)) for v in variables
                          if rng.random() < 0.3}
            if FAULTS[model][0] is not None:
                parameters.update(fault=rng.choice(FAULTS[model]), fault_time=0.02)
            problem = _outcome(component, parameters, 40 if cases < 100 else 200)
            if problem not in (None, "refused"):
                problems.append(problem)
    assert not problems, "\n".join(problems[:10])
    assert capfd.readouterr().err == ""


def test_the_accelerometer_resolution_of_issue_31_is_refused_naming_it(fmu_paths):
    # 1e-308 m/s2 with a bias fault: an OverflowError at the first sample after the fault
    with FmuComponent.load(fmu_paths["Accelerometer"], "dut") as c, \
            pytest.raises(CosimError) as error:
        c.initialize(0.0, 10.0, {"resolution": 1e-308, "fault": 2, "fault_time": 0.0})
    line = str(error.value)
    assert line.startswith("dut: exitInitializationMode failed: resolution = 1e-308 m/s2: ")
    assert "2^53" in line and "\n" not in line
