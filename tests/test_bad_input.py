"""Bad parameters are refused at initialization with a message naming them.

Each case sets one parameter through fmpy, then expects exitInitialization
to fail with a log message that names the parameter and its value. The
co-simulation master turns that into one CosimError line.

The status is fmi2Error (the project's FMI runtime; pythonfmu 0.7's own
binary returned fmi2Fatal and then crashed the host process), and the
instance can still be freed or reset.
"""

import math

import pytest
from fmpy.fmi1 import FMICallException

from cosim.fmu import CosimError, FmuComponent

NAN, INF = float("nan"), float("inf")

PLANT_CASES = [
    ("tractor_mass", 0.0), ("tractor_mass", -1814.0), ("tractor_mass", NAN),
    ("tractor_mass", INF), ("payload_mass", -1.0), ("carriage_mass", NAN),
    ("mast_mass", -INF), ("mast_tip_mass_fraction", 1.5), ("mast_tip_mass_fraction", -0.1),
    ("natural_frequency", 0.0), ("natural_frequency", -0.58), ("natural_frequency", NAN),
    ("damping_ratio", -0.01), ("damping_ratio", INF),
    ("initial_deflection", NAN), ("initial_deflection_rate", INF),
    ("initial_tractor_velocity", NAN),
    ("drive_mode", 2), ("drive_mode", -1), ("mast_parameter_source", 5),
]
DIRECT_CASES = [("stiffness", 0.0), ("stiffness", -1.0), ("stiffness", NAN),
                ("damping", -245.0), ("damping", INF)]
OPERATOR_CASES = [
    ("vehicle_mass", 0.0), ("vehicle_mass", NAN), ("acceleration", INF),
    ("acceleration_duration", -2.0), ("braking_duration", NAN), ("deceleration", NAN),
    ("braking_start", 1.0),  # before the acceleration phase ends at 2 s
]


DASHPOT_CASES = [("gain", NAN), ("gain", INF), ("force_limit", 0.0), ("force_limit", -5.0),
                 ("lag_time_constant", -0.08), ("initial_force", NAN)]
ACTUATOR_CASES = [
    ("proof_mass", 0.0), ("proof_mass", NAN), ("tuning_rule", 7), ("control_mode", 3),
    ("target_frequency", 0.0), ("target_modal_mass", -1.0), ("stroke_limit", 0.0),
    ("force_limit", INF), ("restitution", 1.5), ("velocity_gain", NAN),
    ("gain_stroke", INF), ("initial_stroke", 0.5),
]


CONTINUOUS_CASES = [
    ("n_modes", 0), ("n_modes", 33), ("fork_height", 0.0), ("fork_height", 20.0),
    ("fork_height", NAN), ("root_stiffness", 0.0), ("root_stiffness", NAN),
    ("damping_ratio", -0.1), ("tractor_mass", -1.0), ("mast_mass", INF),
    ("carriage_rotary_inertia", -1.0), ("initial_deflection", NAN), ("drive_mode", 3),
]


def _value_text(value):
    return "nan" if isinstance(value, float) and math.isnan(value) else repr(value)


def _expect_refusal(fmu, name, value, extra=None):
    component = FmuComponent.load(fmu, "dut")
    try:
        with pytest.raises(CosimError) as info:
            component.initialize(0.0, 10.0, {**(extra or {}), name: value})
        line = str(info.value)
        errors = [r for r in component.log if r.status >= 3]
    finally:
        component.close()
    assert "\n" not in line
    assert line.startswith("dut: exitInitializationMode failed: ")
    assert f"{name} = {_value_text(value)}" in line
    # The FMU's own log, at error level, names the parameter and value.
    assert errors and errors[0].label == "ERROR"
    assert f"{name} = {_value_text(value)}" in errors[0].message


@pytest.mark.parametrize("name,value", PLANT_CASES)
def test_plant_refuses_bad_parameter(fmu_paths, name, value):
    _expect_refusal(fmu_paths["LumpedPlant"], name, value)


@pytest.mark.parametrize("name,value", DIRECT_CASES)
def test_plant_refuses_bad_stiffness_or_damping(fmu_paths, name, value):
    _expect_refusal(fmu_paths["LumpedPlant"], name, value, {"mast_parameter_source": 1})


@pytest.mark.parametrize("name,value", OPERATOR_CASES)
def test_operator_refuses_bad_parameter(fmu_paths, name, value):
    _expect_refusal(fmu_paths["Operator"], name, value)


@pytest.mark.parametrize("name,value", CONTINUOUS_CASES)
def test_continuous_plant_refuses_bad_parameter(fmu_paths, name, value):
    _expect_refusal(fmu_paths["ContinuousPlant"], name, value)


@pytest.mark.parametrize("name,value", DASHPOT_CASES)
def test_dashpot_refuses_bad_parameter(fmu_paths, name, value):
    _expect_refusal(fmu_paths["Dashpot"], name, value)


@pytest.mark.parametrize("name,value", ACTUATOR_CASES)
def test_actuator_refuses_bad_parameter(fmu_paths, name, value):
    _expect_refusal(fmu_paths["ProofMassActuator"], name, value)


def test_actuator_refuses_bad_given_spring(fmu_paths):
    _expect_refusal(fmu_paths["ProofMassActuator"], "spring_stiffness", -1.0,
                    {"tuning_rule": 0})


def test_status_is_fmi2error_and_the_instance_survives(fmu_paths):
    # Through fmpy's raw API: the call returns fmi2Error (3); the instance is then
    # in the error state, and fmi2Reset brings it back to a usable start.
    component = FmuComponent.load(fmu_paths["LumpedPlant"], "raw")
    try:
        component.slave.setupExperiment(startTime=0.0)
        component.slave.enterInitializationMode()
        component.slave.setReal([component.variable("tractor_mass").valueReference], [-5.0])
        with pytest.raises(FMICallException) as info:
            component.slave.exitInitializationMode()
        assert info.value.status == 3
        # Stepping an instance in the error state is refused, not crashed.
        with pytest.raises(FMICallException):
            component.slave.doStep(0.0, 1e-3)
        component.slave.reset()
        component.slave.setupExperiment(startTime=0.0)
        component.slave.enterInitializationMode()
        component.slave.exitInitializationMode()
        component.slave.doStep(0.0, 1e-3)
    finally:
        component.close()


def test_valid_parameters_initialize(fmu_paths):
    with FmuComponent.load(fmu_paths["LumpedPlant"], "ok") as plant:
        plant.initialize(0.0, 10.0, {"payload_mass": 0.0, "mast_tip_mass_fraction": 33 / 140})
        assert plant.get("tip_mass") > 0


def test_nonpositive_step_is_refused(fmu_paths):
    for step in (0.0, -1e-3):
        with FmuComponent.load(fmu_paths["LumpedPlant"], "plant") as plant:
            plant.initialize()
            with pytest.raises(CosimError, match="communication step size"):
                plant.do_step(0.0, step)


def test_nonfinite_input_is_refused(fmu_paths):
    with FmuComponent.load(fmu_paths["LumpedPlant"], "plant") as plant:
        plant.initialize()
        plant.set("tip_force", NAN)
        with pytest.raises(CosimError, match="input tip_force = nan"):
            plant.do_step(0.0, 1e-3)


def test_error_in_a_system_names_the_failing_instance(fmu_paths):
    # Messages of several FMUs in one process reach the right instance's log.
    from cosim.variants import run_variant
    with pytest.raises(CosimError) as info:
        run_variant("pma_active", 1e-3, 1.0, fmu_paths["LumpedPlant"].parent,
                    {"actuator.stroke_limit": -0.1})
    line = str(info.value)
    assert line.startswith("actuator: exitInitializationMode failed: ")
    assert "stroke_limit = -0.1 m" in line


def test_calls_in_the_wrong_state_are_refused(fmu_paths):
    # FMI 2.0's state machine (section 4.2.4): each call below is not allowed where it is made.
    component = FmuComponent.load(fmu_paths["LumpedPlant"], "seq")
    s = component.slave
    vr = [component.variable("deflection").valueReference]
    try:
        refused = []
        for name, call in [
            ("doStep before initialization", lambda: s.doStep(0.0, 1e-3)),
            ("exitInitializationMode before enterInitializationMode", s.exitInitializationMode),
            ("getReal before initialization", lambda: s.getReal(vr)),
        ]:
            with pytest.raises(FMICallException) as info:
                call()
            assert info.value.status == 3, name
            refused.append(component.log[-1].message)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        with pytest.raises(FMICallException):
            s.setupExperiment(startTime=0.0)  # only before initialization
        s.exitInitializationMode()
        with pytest.raises(FMICallException):
            s.enterInitializationMode()  # initialization is over
        s.doStep(0.0, 1e-3)  # and the instance still works
    finally:
        component.close()
    assert all("not allowed in state" in m for m in refused)
