"""Property tests (hypothesis) on every FMU, through fmpy.

Valid parameters and input sequences drawn at random (1000 cases per FMU in
make test-long, 150 in make test) must give finite outputs at every step, and the plant must balance energy: over a step with
forces held, the change of its mechanical energy equals the work of the
forces minus what the damper dissipates, F_tractor dx_t + F_tip dx_tip - D
with D >= 0 (equality without damping). Invalid values must give an error
status with a message naming them, never a crash or a hang (each example has
a 60 s deadline: far above the 0.1 s an example takes, so that a loaded
machine cannot trip it, while a hang would). One instance per FMU is reused
through fmi2Reset, so a stale state would also show up here.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.fmu import CosimError, FmuComponent

from tiers import sizes


def valid(examples: int) -> settings:
    """Settings of the valid-input properties: ``examples`` cases (tiers.sizes: 150 in
    make test, 1000 in make test-long), the same cases on every run."""
    return settings(max_examples=examples, deadline=60000, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


INVALID = settings(max_examples=300, deadline=60000, derandomize=True,
                   suppress_health_check=[HealthCheck.too_slow])
STEPS = st.sampled_from([1e-4, 1e-3, 1e-2, 0.1])
N_STEPS = 12
BAD_NUMBERS = st.sampled_from([float("nan"), float("inf"), -float("inf")])


def finite(lo, hi):
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


@pytest.fixture(scope="module")
def instances(fmu_paths):
    components = {name: FmuComponent.load(path, "prop") for name, path in fmu_paths.items()}
    yield components
    for c in components.values():
        c.close()


def fresh(component, parameters):
    component.reset()
    component.initialize(0.0, None, parameters)


def run_steps(component, inputs_per_step, h, outputs):
    refs = component.value_references(outputs)
    rows = []
    for k, inputs in enumerate(inputs_per_step):
        if inputs:
            component.set_reals(component.value_references(list(inputs)), list(inputs.values()))
        component.do_step(k * h, h)
        rows.append(component.get_reals(refs))
    return np.array(rows)


# --- plant --------------------------------------------------------------------------
plant_parameters = st.fixed_dictionaries({
    "drive_mode": st.sampled_from([0, 1]),
    "mast_parameter_source": st.sampled_from([0, 1]),
    "tractor_mass": finite(100.0, 1e5), "payload_mass": finite(0.0, 5e3),
    "carriage_mass": finite(0.0, 3e3), "mast_mass": finite(0.0, 2e3),
    "mast_tip_mass_fraction": finite(0.0, 1.0), "natural_frequency": finite(0.05, 20.0),
    "damping_ratio": finite(0.0, 2.0), "stiffness": finite(10.0, 1e7),
    "damping": st.one_of(st.just(0.0), finite(0.0, 1e5)),
    "initial_deflection": finite(-1.0, 1.0), "initial_deflection_rate": finite(-5.0, 5.0),
    "initial_tractor_velocity": finite(-5.0, 5.0),
})
plant_inputs = st.fixed_dictionaries({
    "drive_force": finite(-1e5, 1e5), "drive_acceleration": finite(-10.0, 10.0),
    "tractor_control_force": finite(-1e4, 1e4), "tip_force": finite(-1e4, 1e4)})
PLANT_OUT = ["tractor_position", "tip_position", "tractor_velocity", "tip_velocity",
             "tractor_acceleration", "tip_acceleration", "deflection", "deflection_rate",
             "drive_force_applied", "mechanical_energy", "momentum"]


def assert_energy_balance(start, inputs, rows, undamped: bool, tolerance: float) -> None:
    """Over each step with forces held: energy change <= work of the forces
    (the damper only dissipates), equal to it without damping.

    ``start`` and ``rows`` are the plant outputs (:data:`PLANT_OUT`) before the
    first step and after each; ``tolerance`` is relative to the energy scale
    (the equality uses 10 times it, relatively).
    """
    col = {n: i for i, n in enumerate(PLANT_OUT)}
    previous = np.array(start)
    for u, row in zip(inputs, rows):
        work = ((u["drive_force"] + u["tractor_control_force"])
                * (row[col["tractor_position"]] - previous[col["tractor_position"]])
                + u["tip_force"] * (row[col["tip_position"]] - previous[col["tip_position"]]))
        change = row[col["mechanical_energy"]] - previous[col["mechanical_energy"]]
        scale = max(abs(row[col["mechanical_energy"]]), abs(previous[col["mechanical_energy"]]),
                    abs(work), 1e-6)
        assert change <= work + tolerance * scale
        if undamped:
            assert change == pytest.approx(work, rel=10 * tolerance, abs=tolerance * scale)
        previous = row


@pytest.mark.parametrize("examples", sizes(150, 1000))
def test_plant_outputs_are_finite_and_energy_balances(instances, examples):
    @valid(examples)
    @given(parameters=plant_parameters, h=STEPS,
           inputs=st.lists(plant_inputs, min_size=N_STEPS, max_size=N_STEPS))
    def case(parameters, h, inputs):
        if parameters["payload_mass"] + parameters["carriage_mass"] + \
                parameters["mast_tip_mass_fraction"] * parameters["mast_mass"] < 1.0:
            # The tip needs a mass: at 1e-237 kg the discrete map overflows, which the FMU
            # refuses at the step (test_degenerate_plant_is_refused).
            parameters["payload_mass"] = 1.0
        plant = instances["LumpedPlant"]
        fresh(plant, parameters)
        start = plant.get_reals(plant.value_references(PLANT_OUT))
        rows = run_steps(plant, inputs, h, PLANT_OUT)
        assert np.all(np.isfinite(rows))
        if parameters["drive_mode"] != 0:
            return  # a prescribed tractor motion does work we do not see: energy in force mode
        undamped = parameters["mast_parameter_source"] == 1 and parameters["damping"] == 0.0
        assert_energy_balance(start, inputs, rows, undamped, tolerance=1e-7)

    case()


@INVALID
@given(name=st.sampled_from(["tractor_mass", "natural_frequency", "stiffness", "damping",
                             "damping_ratio", "mast_tip_mass_fraction", "payload_mass"]),
       value=st.one_of(BAD_NUMBERS, finite(-1e6, -1e-6)))
def test_plant_refuses_invalid_parameters(instances, name, value):
    plant = instances["LumpedPlant"]
    plant.reset()
    with pytest.raises(CosimError, match=rf"{name} = "):
        plant.initialize(0.0, None, {"mast_parameter_source": 1, name: value})


def test_degenerate_plant_is_refused(instances):
    # Found by the property test: a tip mass of 2e-237 kg is a valid number, but its
    # discrete-time map overflows. The step is refused with a message; no NaN comes out.
    plant = instances["LumpedPlant"]
    plant.reset()
    plant.initialize(0.0, None, {"tractor_mass": 100.0, "payload_mass": 2.3e-237,
                                 "carriage_mass": 0.0, "mast_mass": 0.0})
    with pytest.raises(CosimError, match="step_size = 0.0001 s: the exact discrete map "
                                         "overflows"):
        plant.do_step(0.0, 1e-4)
    assert np.isfinite(plant.get("deflection"))


@INVALID
@given(name=st.sampled_from(["drive_force", "drive_acceleration", "tractor_control_force",
                             "tip_force"]), value=BAD_NUMBERS)
def test_plant_refuses_non_finite_inputs(instances, name, value):
    plant = instances["LumpedPlant"]
    fresh(plant, {})
    plant.set(name, value)
    with pytest.raises(CosimError, match=rf"input {name} = "):
        plant.do_step(0.0, 1e-3)


# --- operator -----------------------------------------------------------------------
@st.composite
def operator_parameters(draw):
    acc_start = draw(finite(-5.0, 10.0))
    acc_duration = draw(finite(0.0, 10.0))
    return {"acceleration": draw(finite(-5.0, 5.0)), "acceleration_start": acc_start,
            "acceleration_duration": acc_duration, "deceleration": draw(finite(-5.0, 5.0)),
            "braking_start": acc_start + acc_duration + draw(finite(0.0, 10.0)),
            "braking_duration": draw(finite(0.0, 10.0)),
            "vehicle_mass": draw(finite(1.0, 1e5))}


@pytest.mark.parametrize("examples", sizes(150, 1000))
def test_operator_outputs_are_finite(instances, examples):
    @valid(examples)
    @given(parameters=operator_parameters(), h=STEPS)
    def case(parameters, h):
        op = instances["Operator"]
        fresh(op, parameters)
        rows = run_steps(op, [{}] * N_STEPS, h, ["drive_acceleration", "drive_force",
                                                 "reference_velocity"])
        assert np.all(np.isfinite(rows))
        assert np.all(np.abs(rows[:, 0]) <= max(abs(parameters["acceleration"]),
                                                abs(parameters["deceleration"])))

    case()


@INVALID
@given(name=st.sampled_from(["acceleration", "vehicle_mass", "braking_duration",
                             "acceleration_duration"]),
       value=st.one_of(BAD_NUMBERS, finite(-1e6, -1e-6)))
def test_operator_refuses_invalid_parameters(instances, name, value):
    op = instances["Operator"]
    op.reset()
    if name == "acceleration" and math.isfinite(value):
        value = float("nan")  # a negative acceleration is valid
    with pytest.raises(CosimError, match=rf"{name} = "):
        op.initialize(0.0, None, {name: value})


# --- dashpot ------------------------------------------------------------------------
dashpot_parameters = st.fixed_dictionaries({
    "gain": finite(-1e5, 1e5), "force_limit": finite(1.0, 1e5),
    "lag_time_constant": st.one_of(st.just(0.0), finite(1e-4, 1.0)),
    "initial_force": finite(-1e5, 1e5)})
dashpot_inputs = st.fixed_dictionaries({"tractor_velocity": finite(-10.0, 10.0),
                                        "tip_velocity": finite(-10.0, 10.0)})


@pytest.mark.parametrize("examples", sizes(150, 1000))
def test_dashpot_outputs_are_finite_and_limited(instances, examples):
    @valid(examples)
    @given(parameters=dashpot_parameters, h=STEPS,
           inputs=st.lists(dashpot_inputs, min_size=N_STEPS, max_size=N_STEPS))
    def case(parameters, h, inputs):
        dp = instances["Dashpot"]
        fresh(dp, parameters)
        rows = run_steps(dp, inputs, h, ["tractor_control_force", "force_command"])
        assert np.all(np.isfinite(rows))
        assert np.all(np.abs(rows) <= parameters["force_limit"] * (1 + 1e-12))

    case()


@INVALID
@given(name=st.sampled_from(["gain", "force_limit", "lag_time_constant"]),
       value=st.one_of(BAD_NUMBERS, finite(-1e6, -1e-6)))
def test_dashpot_refuses_invalid_parameters(instances, name, value):
    dp = instances["Dashpot"]
    dp.reset()
    if name == "gain" and math.isfinite(value):
        value = float("inf")  # a negative gain is valid (the seed's sign)
    with pytest.raises(CosimError, match=rf"{name} = "):
        dp.initialize(0.0, None, {name: value})


# --- proof-mass actuator ------------------------------------------------------------
@st.composite
def actuator_parameters(draw):
    m = draw(finite(1.0, 1000.0))
    return {"proof_mass": m, "tuning_rule": draw(st.sampled_from([0, 1, 2, 3])),
            "target_frequency": draw(finite(0.05, 10.0)),
            "target_modal_mass": m * draw(finite(1.0, 100.0)),
            "spring_stiffness": draw(finite(0.0, 1e5)),
            "damper_coefficient": draw(finite(0.0, 1e4)),
            "control_mode": draw(st.sampled_from([0, 1, 2])),
            "velocity_gain": draw(finite(-1e4, 1e4)),
            "gain_deflection": draw(finite(-1e5, 1e5)),
            "gain_deflection_rate": draw(finite(-1e5, 1e5)),
            "gain_stroke": draw(finite(-1e5, 1e5)), "gain_stroke_rate": draw(finite(-1e4, 1e4)),
            "force_limit": draw(finite(1.0, 1e4)), "stroke_limit": draw(finite(1e-3, 1.0)),
            "restitution": draw(finite(0.0, 1.0))}


actuator_inputs = st.fixed_dictionaries({"tip_acceleration": finite(-20.0, 20.0),
                                         "deflection": finite(-0.5, 0.5),
                                         "deflection_rate": finite(-2.0, 2.0)})


@pytest.mark.parametrize("examples", sizes(150, 1000))
def test_actuator_outputs_are_finite_and_within_limits(instances, examples):
    @valid(examples)
    @given(parameters=actuator_parameters(), h=STEPS,
           inputs=st.lists(actuator_inputs, min_size=N_STEPS, max_size=N_STEPS))
    def case(parameters, h, inputs):
        pma = instances["ProofMassActuator"]
        fresh(pma, parameters)
        rows = run_steps(pma, inputs, h, ["tip_force", "stroke", "stroke_rate", "generator_force"])
        assert np.all(np.isfinite(rows))
        assert np.all(np.abs(rows[:, 1]) <= parameters["stroke_limit"] * (1 + 1e-12))
        assert np.all(np.abs(rows[:, 3]) <= parameters["force_limit"] * (1 + 1e-12))

    case()


@INVALID
@given(name=st.sampled_from(["proof_mass", "target_frequency", "force_limit", "stroke_limit",
                             "restitution", "gain_stroke"]),
       value=st.one_of(BAD_NUMBERS, finite(-1e6, -1e-6)))
def test_actuator_refuses_invalid_parameters(instances, name, value):
    pma = instances["ProofMassActuator"]
    pma.reset()
    if name == "gain_stroke" and math.isfinite(value):
        value = float("nan")  # negative gains are valid
    with pytest.raises(CosimError, match=rf"{name} = "):
        pma.initialize(0.0, None, {name: value})


# --- continuous plant ---------------------------------------------------------------
continuous_parameters = st.fixed_dictionaries({
    "drive_mode": st.sampled_from([0, 1]), "tractor_mass": finite(100.0, 1e5),
    "payload_mass": finite(0.0, 5e3), "carriage_mass": finite(0.0, 3e3),
    "mast_mass": finite(10.0, 2e3), "fork_height": finite(0.5, 9.14),
    "carriage_rotary_inertia": finite(0.0, 1e3), "root_stiffness": finite(1e4, 1e9),
    "damping_ratio": finite(0.0, 0.5), "n_modes": st.integers(1, 8),
    "initial_deflection": finite(-0.5, 0.5), "initial_tractor_velocity": finite(-5.0, 5.0),
})
@pytest.mark.parametrize("examples", sizes(150, 1000))
def test_continuous_plant_outputs_are_finite_and_energy_balances(instances, examples):
    @valid(examples)
    @given(parameters=continuous_parameters, h=STEPS,
           inputs=st.lists(plant_inputs, min_size=N_STEPS, max_size=N_STEPS))
    def case(parameters, h, inputs):
        plant = instances["ContinuousPlant"]
        fresh(plant, parameters)
        start = plant.get_reals(plant.value_references(PLANT_OUT))
        rows = run_steps(plant, inputs, h, PLANT_OUT)
        assert np.all(np.isfinite(rows))
        if parameters["drive_mode"] != 0:
            return
        assert_energy_balance(start, inputs, rows, parameters["damping_ratio"] == 0.0,
                              tolerance=1e-6)

    case()


@INVALID
@given(name=st.sampled_from(["fork_height", "root_stiffness", "damping_ratio", "mast_mass"]),
       value=st.one_of(BAD_NUMBERS, finite(-1e6, -1e-6)))
def test_continuous_plant_refuses_invalid_parameters(instances, name, value):
    plant = instances["ContinuousPlant"]
    plant.reset()
    if name == "root_stiffness" and value == float("inf"):
        value = float("nan")  # an infinite root stiffness is valid: a clamped root
    with pytest.raises(CosimError, match=rf"{name} = "):
        plant.initialize(0.0, None, {name: value})
