"""FMU state: get, set, serialize and reset restore an FMU exactly.

Each FMU runs 10 s under scripted inputs, its state is saved, it runs 5 s
more, the state is restored, and the same 5 s are run again: the outputs must
be bit-identical (the restore rebuilds cached matrices from the parameters
deterministically). The same through serialization to bytes and back, and
fmi2Reset must bring an instance back to its start.
"""

import math

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.fmu import FmuComponent

H = 1e-2

# Scripted inputs (name -> function of time) and parameters that exercise the
# interesting states (drive lag, end stops, ramped inputs).
CASES = {
    "LumpedPlant": ({"drive_mode": 0},
                    {"drive_force": lambda t: 1500 * math.sin(0.7 * t),
                     "tip_force": lambda t: 50 * math.cos(2.1 * t)}),
    "Operator": ({"braking_start": 11.0}, {}),
    "ContinuousPlant": ({"drive_mode": 0, "n_modes": 5},
                        {"drive_force": lambda t: 1500 * math.sin(0.7 * t),
                         "tip_force": lambda t: 50 * math.cos(2.1 * t)}),
    "Dashpot": ({"lag_time_constant": 0.08, "force_limit": 300.0},
                {"tractor_velocity": lambda t: math.sin(t),
                 "tip_velocity": lambda t: math.sin(t) + 0.1 * math.cos(3 * t)}),
    "ProofMassActuator": ({"control_mode": 2, "stroke_limit": 0.02, "force_limit": 150.0,
                           "restitution": 0.2},
                          {"tip_acceleration": lambda t: 2.0 * math.sin(2.5 * t),
                           "deflection": lambda t: 0.03 * math.sin(3.6 * t),
                           "deflection_rate": lambda t: 0.1 * math.cos(3.6 * t)}),
}


def outputs_of(fmu):
    md = read_model_description(str(fmu))
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


def run(component, inputs, outputs, k0, n):
    refs = component.value_references(outputs)
    in_refs = component.value_references(list(inputs))
    rows = []
    for k in range(k0, k0 + n):
        t = k * H
        if in_refs:
            component.set_reals(in_refs, [f(t) for f in inputs.values()])
            # Ramped inputs too, where the FMU accepts them.
            if component.can_interpolate_inputs:
                component.set_input_derivatives(in_refs, [(f(t + H) - f(t)) / H
                                                          for f in inputs.values()])
        component.do_step(t, H)
        rows.append(component.get_reals(refs))
    return np.array(rows)


@pytest.mark.parametrize("model", list(CASES))
def test_get_set_and_serialize_restore_bit_for_bit(fmu_paths, model):
    parameters, inputs = CASES[model]
    fmu = fmu_paths[model]
    outputs = outputs_of(fmu)
    md = read_model_description(str(fmu))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    with FmuComponent.load(fmu, "dut") as c:
        c.initialize(0.0, None, parameters)
        run(c, inputs, outputs, 0, 1000)  # 10 s
        state = c.slave.getFMUstate()
        first = run(c, inputs, outputs, 1000, 500)  # 5 s
        c.slave.setFMUstate(state)
        again = run(c, inputs, outputs, 1000, 500)
        data = c.slave.serializeFMUstate(state)
        copy = c.slave.deSerializeFMUstate(data)
        c.slave.setFMUstate(copy)
        from_bytes = run(c, inputs, outputs, 1000, 500)
        c.slave.freeFMUstate(state)
        c.slave.freeFMUstate(copy)
        if model == "ProofMassActuator":
            assert c.get("end_stop_impacts") > 0  # the end stops were in play
    assert np.array_equal(first, again)
    assert np.array_equal(first, from_bytes)
    assert np.ptp(first, axis=0).max() > 0  # something was changing


@pytest.mark.parametrize("model", list(CASES))
def test_reset_returns_to_the_start(fmu_paths, model):
    parameters, inputs = CASES[model]
    fmu = fmu_paths[model]
    outputs = outputs_of(fmu)
    with FmuComponent.load(fmu, "dut") as c:
        c.initialize(0.0, None, parameters)
        first = run(c, inputs, outputs, 0, 300)
        c.slave.reset()
        c.initialize(0.0, None, parameters)
        second = run(c, inputs, outputs, 0, 300)
    assert np.array_equal(first, second)


def test_a_state_from_another_fmu_is_refused(fmu_paths):
    with FmuComponent.load(fmu_paths["Operator"], "op") as op, \
            FmuComponent.load(fmu_paths["Dashpot"], "dp") as dp:
        op.initialize()
        dp.initialize()
        foreign = dp.slave.deSerializeFMUstate(op.slave.serializeFMUstate(op.slave.getFMUstate()))
        from fmpy.fmi1 import FMICallException
        with pytest.raises(FMICallException):
            dp.slave.setFMUstate(foreign)
        assert "different FMU" in dp.log[-1].message
