"""The master's hot path (cosim.fmu.RealPort and the calls on it) against fmpy's wrappers.

The master steps through the C functions fmpy loaded with arrays made once;
these tests check that it reads and writes the same values as fmpy's
getReal/setReal and fails with the same one-line messages as the
FmuComponent methods built on fmpy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.fmu import CosimError, FmuComponent


def _plant(fmu_paths, name="plant"):
    component = FmuComponent.load(fmu_paths["LumpedPlant"], name)
    component.initialize(0.0, 1.0)
    return component


def _refs(component, causality):
    return [v.valueReference for v in component.model_description.modelVariables
            if v.causality == causality and v.type == "Real"]


def test_ports_read_and_write_what_fmpy_does(fmu_paths):
    fast, slow = _plant(fmu_paths, "fast"), _plant(fmu_paths, "slow")
    try:
        inputs, outputs = _refs(fast, "input"), _refs(fast, "output")
        in_port = fast.real_port(inputs)
        out_port = fast.real_port(outputs, np.zeros(len(outputs)))
        rate_port = fast.real_port(inputs[:1])
        for k in range(20):
            values = [1000.0 * math.sin(0.3 * k + i) for i in range(len(inputs))]
            in_port.values[:] = values
            fast.set_port(in_port)
            slow.set_reals(inputs, values)
            rate_port.values[0] = 50.0 * math.cos(0.3 * k)
            fast.set_port_derivatives(rate_port)
            slow.set_input_derivatives(inputs[:1], [50.0 * math.cos(0.3 * k)])
            fast.step(k * 1e-3, 1e-3)
            slow.do_step(k * 1e-3, 1e-3)
            fast.get_port(out_port)
            # bit for bit: the same FMU calls with the same numbers
            assert out_port.values.tolist() == slow.get_reals(outputs)
    finally:
        fast.close()
        slow.close()


def test_a_failed_step_gives_the_same_line_as_do_step(fmu_paths):
    fast, slow = _plant(fmu_paths, "plant"), _plant(fmu_paths, "plant")
    try:
        inputs = _refs(fast, "input")
        port = fast.real_port(inputs[:1])
        port.values[0] = math.nan
        fast.set_port(port)
        slow.set_reals(inputs[:1], [math.nan])
        with pytest.raises(CosimError) as fast_error:
            fast.step(0.0, 1e-3)
        with pytest.raises(CosimError) as slow_error:
            slow.do_step(0.0, 1e-3)
        assert str(fast_error.value) == str(slow_error.value)
        assert str(fast_error.value).startswith("plant: doStep(t=0 s) failed: input ")
        assert "\n" not in str(fast_error.value)
    finally:
        fast.close()
        slow.close()


def test_setting_an_output_through_a_port_names_it(fmu_paths):
    component = _plant(fmu_paths)
    try:
        port = component.real_port(_refs(component, "output")[:1])
        with pytest.raises(CosimError, match=r"^plant: setReal failed: tractor_position is an "
                                             r"output: only parameters and inputs can be set$"):
            component.set_port(port)
    finally:
        component.close()


def test_ports_after_close_raise_instead_of_calling_freed_code(fmu_paths):
    component = _plant(fmu_paths)
    port = component.real_port(_refs(component, "output")[:2])
    component.close()
    for call, what in ((component.get_port, "getReal"), (component.set_port, "setReal"),
                       (component.set_port_derivatives, "setRealInputDerivatives")):
        with pytest.raises(CosimError, match=f"^plant: {what} after close"):
            call(port)
    with pytest.raises(CosimError, match=r"^plant: doStep\(t=0 s\) after close"):
        component.step(0.0, 1e-3)


def test_a_port_refuses_values_it_cannot_point_to(fmu_paths):
    component = _plant(fmu_paths)
    try:
        with pytest.raises(ValueError, match="contiguous float64"):
            component.real_port([0, 1], np.zeros(4)[::2])
        with pytest.raises(ValueError, match="contiguous float64"):
            component.real_port([0, 1], np.zeros(2, dtype=np.float32))
    finally:
        component.close()
