"""The reach model (mastsway.reach): the lumped plant's tip split by the reach ram.

References, each independent of the model's relative-coordinate equations:
- the lumped plant (mastsway.lumped.state_space) for the locked ram, at every Table A2
  point and both drive modes: the same matrices to rounding (1e-12 relative: the tip
  mass is summed from its two parts, one rounding);
- the three masses' free-body equations in absolute coordinates (M q'' + C q' + K q =
  forces), discretized by python-control's c2d (zero-order hold) at 1, 5 and 37 ms,
  against scipy's matrix exponential of the relative model, mapped by the coordinate
  change: 1e-10 relative (both exact; what is left is the two exponentials' rounding);
- a ram held by a spring k_r: as k_r grows the sway frequency tends to the locked
  plant's (the locked ram is the stiff limit), within 1e-6 at k_r = 1e12 N/m.
"""

import math

import control
import numpy as np
import pytest

from mastsway.lumped import DriveMode, LumpedMast, zoh_discretize
from mastsway.lumped import state_space as lumped_state_space
from mastsway.parameters import ParameterError, TruckParameters
from mastsway.reach import (INPUTS, OUTPUTS, REACH_CARRIAGE_MASS, ReachMast, reach_mast,
                            reach_split, state_space)
from mastsway.schedule import table_a2_points
from mastsway.units import lb_to_kg


def _truck(point) -> TruckParameters:
    return TruckParameters(payload_mass=point.load, natural_frequency=point.natural_frequency,
                           damping_ratio=point.damping_ratio)


def test_the_split_keeps_the_tip_mass_and_puts_the_payload_on_the_reach_carriage():
    for point in table_a2_points():
        truck = _truck(point)
        top, reach = reach_split(truck)
        assert reach == REACH_CARRIAGE_MASS + point.load
        assert top + reach == pytest.approx(truck.tip_mass, rel=1e-15)
        assert top > 0.0
    # the seed default: 1500 lb on the forks
    top, reach = reach_split(TruckParameters())
    assert reach == pytest.approx(115.0 + lb_to_kg(1500.0), rel=1e-15)  # the units' pound


@pytest.mark.parametrize("drive_mode", list(DriveMode))
def test_the_locked_ram_is_the_lumped_plant_at_every_table_a2_point(drive_mode):
    lumped_rows = [OUTPUTS.index(n) for n in (
        "tractor_position", "tractor_velocity", "tractor_acceleration", "tip_position",
        "tip_velocity", "tip_acceleration", "deflection", "deflection_rate",
        "drive_force_applied")]
    for point in table_a2_points():
        truck = _truck(point)
        reach = reach_mast(truck)
        lumped = lumped_state_space(LumpedMast.from_truck(truck), drive_mode)
        locked = state_space(reach, drive_mode, locked=True)
        cols = [INPUTS.index(n) for n in lumped.inputs]
        np.testing.assert_allclose(locked.A, lumped.A, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(locked.B[:, cols], lumped.B, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(locked.C[lumped_rows], lumped.C[:9], rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(locked.D[np.ix_(lumped_rows, cols)], lumped.D[:9],
                                   rtol=1e-12, atol=0.0)
        # the locked ram takes no command: its force input acts on nothing
        assert not locked.B[:, INPUTS.index("ram_force")].any()
        # and carries the reach carriage with the mast top: F_r = m_r x_m''
        ram, tip = OUTPUTS.index("ram_force_applied"), OUTPUTS.index("tip_acceleration")
        np.testing.assert_allclose(locked.C[ram], reach.reach_mass * locked.C[tip], rtol=1e-15)


def _absolute_model(mast: ReachMast, drive_mode: DriveMode):
    """The free-body equations in absolute coordinates q = (x_t, x_m, x_r), written
    out on their own: M q'' + C q' + K q = G u, as a python-control state space of
    (q, q') with inputs INPUTS (acceleration mode: x_t'' prescribed)."""
    m_t, m_m, m_r, k, c = (mast.tractor_mass, mast.mast_top_mass, mast.reach_mass,
                           mast.stiffness, mast.damping)
    A = np.zeros((6, 6))
    B = np.zeros((6, 5))
    A[0:3, 3:6] = np.eye(3)
    # mast top: m_m x_m'' = -k (x_m - x_t) - c (v_m - v_t) - F_r + F_tip
    A[4, [0, 1, 3, 4]] = [k / m_m, -k / m_m, c / m_m, -c / m_m]
    B[4, 3], B[4, 4] = 1.0 / m_m, -1.0 / m_m
    # reach carriage: m_r x_r'' = F_r
    B[5, 4] = 1.0 / m_r
    if drive_mode is DriveMode.FORCE:
        # tractor: m_t x_t'' = k (x_m - x_t) + c (v_m - v_t) + F_d + F_c
        A[3, [0, 1, 3, 4]] = [-k / m_t, k / m_t, -c / m_t, c / m_t]
        B[3, 0], B[3, 2] = 1.0 / m_t, 1.0 / m_t
    else:
        B[3, 1], B[3, 2] = 1.0, 1.0 / m_t  # x_t'' = a_d + F_c / m_t
    return control.ss(A, B, np.eye(6), np.zeros((6, 5)))


@pytest.mark.parametrize("drive_mode", list(DriveMode))
@pytest.mark.parametrize("step", [1e-3, 5e-3, 37e-3])
def test_the_free_ram_matches_the_absolute_free_body_model_discretized_by_python_control(
        drive_mode, step):
    # relative z = (x_t, v_t, y, y', s, s') from absolute (x_t, x_m, x_r, v_t, v_m, v_r)
    T = np.zeros((6, 6))
    T[0, 0] = T[1, 3] = 1.0
    T[2, 1], T[2, 0] = 1.0, -1.0
    T[3, 4], T[3, 3] = 1.0, -1.0
    T[4, 2], T[4, 1] = 1.0, -1.0
    T[5, 5], T[5, 4] = 1.0, -1.0
    for point in table_a2_points()[::3]:
        mast = reach_mast(_truck(point))
        ours = state_space(mast, drive_mode)
        phi, gamma = zoh_discretize(ours.A, ours.B, step)
        reference = control.c2d(_absolute_model(mast, drive_mode), step, method="zoh")
        want_phi = T @ reference.A @ np.linalg.inv(T)
        want_gamma = T @ reference.B
        np.testing.assert_allclose(phi, want_phi, rtol=1e-10, atol=1e-10 * np.abs(phi).max())
        np.testing.assert_allclose(gamma, want_gamma, rtol=1e-10,
                                   atol=1e-10 * np.abs(gamma).max())


def test_a_stiff_ram_tends_to_the_locked_plant():
    # The ram as a spring k_r and damper between mast top and reach carriage: the sway
    # mode of the free model with F_r = -k_r s - c_r s' tends to the locked plant's.
    mast = reach_mast(TruckParameters())
    free = state_space(mast, DriveMode.ACCELERATION)
    locked_w = math.sqrt(mast.stiffness / mast.tip_mass)
    ram = INPUTS.index("ram_force")
    gaps = []
    for k_r in (1e8, 1e10, 1e12):
        A = free.A.copy()
        feedback = np.zeros(6)
        feedback[4] = -k_r
        A += np.outer(free.B[:, ram], feedback)
        poles = np.linalg.eigvals(A)
        slow = min((p for p in poles if p.imag > 1e-9), key=lambda p: abs(p))
        gaps.append(abs(abs(slow) / locked_w - 1.0))
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-6


def test_bad_splits_are_refused_naming_the_value():
    lumped = LumpedMast.from_truck(TruckParameters())
    with pytest.raises(ParameterError, match="reach_mass = 2000"):
        ReachMast.from_lumped(lumped, 2000.0)
    with pytest.raises(ParameterError, match="reach_mass"):
        ReachMast.from_lumped(lumped, -1.0)
    with pytest.raises(ParameterError, match="mast_top_mass"):
        ReachMast(1000.0, 0.0, 100.0, 1e4, 10.0)


# --- the FMU --------------------------------------------------------------------------
LUMPED_OUTPUTS = ["tractor_position", "tractor_velocity", "tractor_acceleration",
                  "tip_position", "tip_velocity", "tip_acceleration", "deflection",
                  "deflection_rate", "drive_force_applied"]
PLANT_INPUTS = ["drive_force", "drive_acceleration", "tractor_control_force", "tip_force"]


def _drive(component, inputs, outputs, steps, step, seed=3):
    """Outputs after each of ``steps`` steps of random inputs held over each step."""
    rng = np.random.default_rng(seed)
    ins, outs = component.value_references(inputs), component.value_references(outputs)
    scale = {"drive_force": 2000.0, "drive_acceleration": 0.5, "tractor_control_force": 500.0,
             "tip_force": 300.0, "ram_force": 400.0}
    trace = []
    for k in range(steps):
        component.set_reals(ins, [scale[n] * rng.standard_normal() for n in inputs])
        component.do_step(k * step, step)
        trace.append(component.get_reals(outs))
    return np.array(trace)


def _point_parameters(point, drive_mode):
    return {"drive_mode": int(drive_mode), "mast_parameter_source": 2,
            "fork_height": point.fork_height, "payload_mass": point.load}


@pytest.mark.parametrize("drive_mode", list(DriveMode))
def test_the_locked_fmu_is_the_lumped_plant_fmu(fmu_paths, drive_mode):
    # the same random inputs into ReachPlant (ram locked) and LumpedPlant, 2 s at 1 ms:
    # every output they share agrees to 1e-9 of its largest value (the locked matrices
    # are the lumped ones to 1e-12; their exponentials and 2000 steps keep the rest)
    from cosim.fmu import FmuComponent

    for point in table_a2_points()[::4]:
        runs = []
        for model, extra in (("ReachPlant", {"ram_locked": 1}), ("LumpedPlant", {})):
            c = FmuComponent.load(fmu_paths[model], f"{model} locked {point.name}")
            try:
                c.initialize(0.0, 2.0, {**_point_parameters(point, drive_mode), **extra})
                runs.append(_drive(c, PLANT_INPUTS, LUMPED_OUTPUTS, 2000, 1e-3))
            finally:
                c.close()
        reach, lumped = runs
        scale = np.abs(lumped).max(axis=0)
        assert np.all(np.abs(reach - lumped) <= 1e-9 * scale), point.name


@pytest.mark.parametrize("step", [1e-3, 5e-3, 37e-3])
def test_the_free_fmu_matches_python_controls_exact_discretization(fmu_paths, step):
    # the FMU's deflection, stroke and reach carriage after each held step, against the
    # absolute free-body model discretized by python-control (zoh), stepped by hand
    from cosim.fmu import FmuComponent

    point = table_a2_points()[2]
    mast = reach_mast(_truck(point))
    for drive_mode in DriveMode:
        reference = control.c2d(_absolute_model(mast, drive_mode), step, method="zoh")
        rng = np.random.default_rng(11)
        u = rng.standard_normal((200, 5)) * [2000.0, 0.5, 500.0, 300.0, 400.0]
        q = np.zeros(6)
        want = []
        for row in u:
            q = reference.A @ q + reference.B @ row
            # deflection y = x_m - x_t, stroke s = x_r - x_m, reach position x_r
            want.append([q[1] - q[0], q[2] - q[1], q[2]])
        c = FmuComponent.load(fmu_paths["ReachPlant"], f"free reach {step} {drive_mode}")
        try:
            c.initialize(0.0, 200 * step, {"drive_mode": int(drive_mode),
                                           "mast_parameter_source": 0,
                                           "natural_frequency": point.natural_frequency,
                                           "damping_ratio": point.damping_ratio,
                                           "payload_mass": point.load})
            ins = c.value_references(INPUTS)
            outs = c.value_references(["deflection", "stroke", "reach_position"])
            got = []
            for k, row in enumerate(u):
                c.set_reals(ins, row.tolist())
                c.do_step(k * step, step)
                got.append(c.get_reals(outs))
        finally:
            c.close()
        got, want = np.array(got), np.array(want)
        assert np.all(np.abs(got - want) <= 1e-9 * np.abs(want).max(axis=0)), drive_mode


def test_the_fmu_steps_without_python_after_its_first_step(fmu_paths):
    from cosim.fmu import FmuComponent
    from native_checks import counted

    c = FmuComponent.load(fmu_paths["ReachPlant"], "native reach")
    try:
        c.initialize(0.0, 10.0, {})
        calls = counted(c, ("do_step", "_linear_kernel"))
        _drive(c, INPUTS, ["stroke", "deflection"], 100, 1e-3)
        assert calls == {"do_step": 1, "_linear_kernel": 1}, calls
        assert c.get("reach_mass") == pytest.approx(REACH_CARRIAGE_MASS + lb_to_kg(1500.0))
    finally:
        c.close()


@pytest.mark.parametrize(("name", "value", "message"), [
    ("ram_locked", 2, "ram_locked = 2"),
    ("reach_carriage_mass", -1.0, "reach_carriage_mass"),
    ("reach_carriage_mass", 5000.0, "reach_mass = "),
    ("initial_stroke", math.nan, "initial_stroke"),
])
def test_bad_reach_parameters_are_refused_in_one_line(fmu_paths, name, value, message):
    from cosim.fmu import CosimError, FmuComponent

    c = FmuComponent.load(fmu_paths["ReachPlant"], f"bad reach {name}")
    try:
        with pytest.raises(CosimError) as error:
            c.initialize(0.0, 1.0, {name: value})
        assert message in str(error.value) and "\n" not in str(error.value)
    finally:
        c.close()


def test_the_payload_as_a_tuned_absorber_damps_the_sway_but_not_to_the_targets():
    # cosim.studies.reach_absorber: Den Hartog's absorber on a virtual spring and damper
    # through an ideal ram. References: the open loop's damping (Table A2's zeta, 0.02-
    # 0.05) and the targets of issue 36 (settled within 0.5 s, within +-100 mm of stroke).
    from cosim.studies.reach_absorber import absorber_run
    from mastsway.reach_control import den_hartog
    from mastsway.manoeuvre import SEED

    # the rule itself: mu = 1 gives w_a = w_p / 2 and zeta_a = sqrt(3 / 64)
    k_a, c_a = den_hartog(100.0, 100.0, 4.0e4)
    assert k_a == pytest.approx(100.0 * (20.0 / 2.0) ** 2, rel=1e-12)
    assert c_a == pytest.approx(2.0 * math.sqrt(3.0 / 64.0) * 100.0 * 10.0, rel=1e-12)
    point = next(p for p in table_a2_points() if p.name == "h360in_load1500lb")
    run = absorber_run(point, SEED)
    assert run["least_damping"] > 5 * point.damping_ratio  # measured 0.136 against 0.024
    assert run["settling"] > 0.5  # measured: it never settles within the 5.5 s stand
    assert run["stroke"] > 0.1  # measured 164.5 mm


def test_an_ideal_ram_under_lqr_about_the_commands_equilibrium_holds_it_and_settles():
    # cosim.studies.reach_lqr: full-state LQR on the reach plant, an ideal ram.
    # References: the equilibrium a constant command a_d holds, from the free bodies
    # (mastsway.reach): y_eq = -(m_m + m_r) a_d / k, the stroke at rest, the ram force
    # m_r a_d (it carries the reach carriage along); the targets of issue 36 and the
    # reach ram's default limits (mastsway.reach_ram).
    from cosim.studies.reach_absorber import state_feedback_run
    from cosim.studies.reach_lqr import lqr_gain
    from mastsway.manoeuvre import SEED
    from mastsway.reach_ram import ReachRam

    point = next(p for p in table_a2_points() if p.name == "h180in_load0lb")
    mast = reach_mast(point.truck())
    row, feedforward = lqr_gain(mast, 1.0, 0.01)
    model = state_space(mast, DriveMode.ACCELERATION)
    ram, drive = INPUTS.index("ram_force"), INPUTS.index("drive_acceleration")
    a = model.A + np.outer(model.B[:, ram], row)
    b = model.B[:, drive] + feedforward * model.B[:, ram]
    # under a_d = 1 m/s^2 the mast-top and stroke states rest at the equilibrium
    # (y, y', s, s') = (y_eq, 0, 0, 0): their derivatives vanish there (1e-12 of the
    # terms' size: rounding)
    k = mast.stiffness
    z = np.array([0.0, 0.0, -(mast.mast_top_mass + mast.reach_mass) / k, 0.0, 0.0, 0.0])
    np.testing.assert_allclose((a @ z + b)[2:], 0.0, atol=1e-12)
    assert row @ z + feedforward == pytest.approx(mast.reach_mass, rel=1e-12)
    # and the closed loop is stable
    poles = np.linalg.eigvals(a[2:, 2:])
    assert np.all(poles.real < 0.0)
    run = state_feedback_run(mast, row, feedforward=feedforward, manoeuvre=SEED)
    limits = ReachRam()
    # measured: settled 0.42 s, 0.005% of a/w^2, 6.2 mm, 334 N, 0.075 m/s
    assert run["settling"] <= 0.5 and run["residual"] <= 0.2
    assert run["stroke"] <= 0.1 and run["force"] <= limits.force_limit
    assert run["rate"] <= limits.speed_limit


# -- control through the ram (mastsway.reach_control) and the actuator study ----------
def _ram_and_mast(name="h360in_load1500lb"):
    from mastsway.reach_ram import ReachRam

    point = next(p for p in table_a2_points() if p.name == name)
    return reach_mast(point.truck()), ReachRam()


def test_the_design_model_is_the_reach_plant_with_the_rams_linear_part():
    # reference: the reach plant's free-body model (mastsway.reach.state_space, the ram
    # force an input) driven by the ram's equations written here from
    # mastsway.reach_ram's docstring: F = k_h (X - s) - c_r s', q' = (u - q) / tau_v,
    # X' = q; random states and inputs
    from mastsway.reach_control import ram_model

    mast, ram = _ram_and_mast()
    a, b_u, b_a = ram_model(mast, ram)
    plant = state_space(mast, DriveMode.ACCELERATION)
    i_ram, i_drive = INPUTS.index("ram_force"), INPUTS.index("drive_acceleration")
    rng = np.random.default_rng(5)
    for _ in range(20):
        y, yd, s, sd, q, w = rng.normal(0.0, [0.01, 0.1, 0.05, 0.1, 0.1, 1e-4])
        u, acc = rng.normal(0.0, 0.1), rng.normal(0.0, 1.0)
        force = ram.oil_stiffness * w - ram.ram_damping * sd
        rates = plant.A @ [0.0, 0.0, y, yd, s, sd] + plant.B[:, i_ram] * force \
            + plant.B[:, i_drive] * acc
        expected = [yd, rates[3], sd, rates[5], (u - q) / ram.valve_time_constant, q - sd]
        got = a @ [y, yd, s, sd, q, w] + b_u * u + b_a * acc
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)


def test_the_ram_lqr_is_python_controls_and_holds_the_commands_equilibrium():
    # references: python-control's lqr with the weights of the module docstring; the
    # equilibrium of a constant command, y = -(m_m + m_r) a / k, the oil column
    # carrying the reach carriage along (w = m_r a / k_h), the ram still
    import control

    from mastsway.reach_control import equilibrium, ram_lqr, ram_model
    from mastsway.reach_ram import ReachRam

    ram = ReachRam()
    for point in table_a2_points():
        mast = reach_mast(point.truck())
        law = ram_lqr(mast, ram, 1.0, 0.1)
        a, b_u, b_a = ram_model(mast, ram)
        k, tip, m_r, k_h = mast.stiffness, mast.tip_mass, mast.reach_mass, ram.oil_stiffness
        q = np.diag([k, tip, 0.1 * k, 0.1 * m_r, 0.0, k_h])
        gain, _, _ = control.lqr(a, b_u[:, None], q, [[m_r]])
        np.testing.assert_allclose(law.gain, -np.asarray(gain)[0], rtol=1e-8)
        assert np.all(np.linalg.eigvals(a + np.outer(b_u, law.gain)).real < 0.0)
        z_eq = equilibrium(mast, ram)
        np.testing.assert_allclose(z_eq[[0, 5]], [-tip / k, m_r / k_h], rtol=1e-15)
        # at rest there under a = 1 m/s^2: every rate 0 (the terms' rounding, 1e-9 of
        # k_h w / m_r), and the command 0
        np.testing.assert_allclose(a @ z_eq + b_a, 0.0, atol=1e-9)
        assert law.command(z_eq, 1.0) == pytest.approx(0.0, abs=1e-12)


def test_a_second_order_valve_is_refused_by_the_design_model():
    from mastsway.reach_control import ram_model
    from mastsway.reach_ram import ReachRam

    mast, _ = _ram_and_mast()
    with pytest.raises(ParameterError, match="valve_order = 2"):
        ram_model(mast, ReachRam(valve_order=2))


def test_through_the_real_ram_the_lqr_settles_the_short_mast_in_half_a_second(build_dir):
    # cosim.studies.reach_actuator: ReachRam.fmu (the default ram) driving
    # ReachPlant.fmu under the LQR on known states, at 180 in unladen, seed
    # manoeuvre. References: the targets of issue 36 (0.5 s, 0.2%, 100 mm) and the
    # ram's own limit flags; measured settled 0.45 s, 0.006%, 8.1 mm
    from cosim.studies.reach_actuator import actuator_parameters, reach_run
    from mastsway.reach_ram import ReachRam

    default = actuator_parameters(20.0, 0.01, 16.0, 150.0)
    r = reach_run("h180in_load0lb", "seed", default, 0.1, 0.01, build_dir)
    assert r["settling"] <= 0.5 and r["residual"] <= 0.2 and r["stroke"] <= 0.1
    assert not (r["flow_limited"] or r["pressure_limited"] or r["end_stop"])
    assert r["force"] < ReachRam().force_limit
    # and at 360 in / 1500 lb the default ram's flow limit binds and it misses
    r = reach_run("h360in_load1500lb", "seed", default, 0.1, 0.01, build_dir)
    assert r["flow_limited"] and r["settling"] > 0.5


def test_the_settling_bound_is_feasible_and_tight_and_falls_as_the_limits_grow():
    # cosim.studies.reach_bound: the least settling time a ram's limits allow (a
    # linear feasibility problem, scipy's linprog, bisected). References: the problem's
    # own constraints, checked on the profile it returns (stroke, speed and force
    # within the limits); the bisection's tolerance (a T one tolerance shorter is
    # infeasible, so the bound is tight); more speed and stroke cannot make it longer;
    # without any ram (a force limit of 1 N) the open loop's own decay (zeta 0.02-0.05)
    # takes longer than 6 s
    from cosim.studies.reach_bound import settling_bound
    from mastsway.reach_ram import ReachRam

    ram = ReachRam()
    point, limits = "h360in_load1500lb", (ram.force_limit, ram.speed_limit, 0.1)
    r = settling_bound(point, "seed", *limits, tolerance=0.02)
    assert 0.0 < r["settling"] < 6.0
    assert r["stroke"] <= 0.1 + 1e-9 and r["speed"] <= ram.speed_limit + 1e-9
    assert r["force"] <= ram.force_limit + 1e-6
    shorter = settling_bound(point, "seed", *limits, tolerance=0.02,
                             longest=max(r["settling"] - 0.02, 1e-3))
    assert math.isinf(shorter["settling"])
    larger = settling_bound(point, "seed", ram.force_limit, 2 * ram.speed_limit, 0.2,
                            tolerance=0.02)
    assert larger["settling"] <= r["settling"] + 0.02
    none = settling_bound(point, "seed", 1.0, ram.speed_limit, 0.1, tolerance=0.02)
    assert math.isinf(none["settling"])
