"""The reach ram (mastsway.reach_ram, ReachRam.fmu): each limit acts, bad values are refused.

References:
- the first-order valve's step response in closed form, q = u (1 - e^(-t/tau)) and its
  integral u (t - tau (1 - e^(-t/tau))): the valve's exact step to 1e-12;
- the second-order valve: scipy's solve_ivp (DOP853, rtol 1e-12) of q'' + 2 zeta w q'
  + w^2 q = w^2 u: to 1e-9;
- the limits from the parameters: the speed limit Q_max / A, the force limit p_s A, the
  end stop's static penetration F / k_s;
- the sensor: its rounding to the resolution, exact; its noise's standard deviation over
  4000 samples within 5% (the estimate's own spread is 1.1%);
- the ram driving the reach plant (ReachPlant.fmu) in a Gauss-Seidel loop written here,
  the truck standing: the stroke rate settles at the speed limit (2%), the ram stops at
  the end stop within its penetration.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.errors import CosimError
from cosim.fmu import FmuComponent
from mastsway.parameters import ParameterError
from mastsway.reach_ram import RamState, ReachRam

H = 1e-3


def test_the_first_order_valve_steps_exactly():
    ram = ReachRam(valve_time_constant=0.02)
    phi, gamma = ram.valve_step(H)
    u, tau = 0.1, 0.02
    q, integral = phi @ np.zeros(2) + gamma * u
    assert q == pytest.approx(u * (1.0 - math.exp(-H / tau)), rel=1e-12)
    assert integral == pytest.approx(u * (H - tau * (1.0 - math.exp(-H / tau))), rel=1e-12)


def test_the_second_order_valve_steps_exactly():
    ram = ReachRam(valve_order=2, valve_frequency=20.0, valve_damping=0.5)
    w, z, u, h = 2 * math.pi * 20.0, 0.5, 0.1, 0.005
    phi, gamma = ram.valve_step(h)
    x0 = np.array([0.02, -1.0, 0.0])
    ref = solve_ivp(lambda t, x: [x[1], w * w * (u - x[0]) - 2 * z * w * x[1], x[0]],
                    (0.0, h), x0, rtol=1e-12, atol=1e-14, method="DOP853").y[:, -1]
    np.testing.assert_allclose(phi @ x0 + gamma * u, ref, rtol=1e-9, atol=1e-12)


def test_the_oil_column_stops_at_the_pressure_limit():
    # the piston blocked (the stroke held at 0), the valve open: the oil column's force
    # k_h (X - s) grows at k_h v until the relief valve holds it at p_s A
    ram = ReachRam()
    state = RamState(ram, 0.0)
    for _ in range(200):
        state.step(H, 0.1, 0.0, 0.0)
    assert state.hydraulic_force(0.0) == pytest.approx(ram.force_limit, rel=1e-12)
    assert state.pressure_limited(0.0)
    for _ in range(30):  # opened the other way: once the valve has turned, the force falls
        state.step(H, -0.1, 0.0, 0.0)
    assert state.hydraulic_force(0.0) < ram.force_limit and not state.pressure_limited(0.0)
    # the force follows the stroke as read: 1 mm more stroke, k_h 1 mm less force
    f = state.hydraulic_force(0.0)
    assert state.hydraulic_force(1e-3) == pytest.approx(f - ram.oil_stiffness * 1e-3, rel=1e-9)


def test_the_flow_limit_cuts_the_mean_flow():
    ram = ReachRam()
    state = RamState(ram, 0.0)
    for _ in range(100):
        state.step(H, 1.0, 0.0, 0.0)
    assert state.mean_flow == ram.speed_limit and state.flow_limited
    assert ram.speed_limit == pytest.approx(20e-3 / 60.0 / (math.pi * 0.05**2 / 4), rel=1e-12)


def test_the_end_stops_only_push_back():
    ram = ReachRam()
    s_max, k_s, c_s = ram.stroke_limit, ram.end_stop_stiffness, ram.end_stop_damping
    assert ram.end_stop_force(0.0, 1.0) == 0.0
    assert ram.end_stop_force(s_max + 1e-3, 0.0) == pytest.approx(-k_s * 1e-3)
    assert ram.end_stop_force(-s_max - 1e-3, 0.0) == pytest.approx(k_s * 1e-3)
    # leaving the stop fast: the damper would pull, the stop does not
    assert ram.end_stop_force(s_max + 1e-4, -1.0) == 0.0
    assert ram.end_stop_force(s_max + 1e-3, 0.1) == pytest.approx(-(k_s * 1e-3 + c_s * 0.1))


@pytest.mark.parametrize(("noise", "resolution"), [(0.0, 1e-4), (1e-3, 0.0)])
def test_the_stroke_sensor_rounds_and_adds_its_noise(noise, resolution):
    ram = ReachRam(position_noise=noise, position_resolution=resolution, seed=7)
    state = RamState(ram, 0.0)
    true = np.linspace(-0.1, 0.1, 4000)
    measured = []
    for s in true:
        state.step(H, 0.0, float(s), 0.0)
        measured.append(state.measured)
    error = np.array(measured) - true
    if noise == 0.0:
        np.testing.assert_array_equal(measured, resolution * np.round(true / resolution))
    else:
        assert np.std(error) == pytest.approx(noise, rel=0.05)


@pytest.mark.parametrize(("field", "value"), [
    ("piston_area", 0.0), ("supply_pressure", -1.0), ("max_flow", math.nan),
    ("valve_order", 3), ("valve_time_constant", 0.0), ("oil_stiffness", 0.0),
    ("ram_damping", -1.0), ("stroke_limit", 0.0), ("position_noise", -1e-3),
])
def test_bad_ram_parameters_are_refused_naming_them(field, value):
    with pytest.raises(ParameterError, match=field):
        ReachRam(**{field: value})


@pytest.mark.parametrize(("parameters", "message"), [
    ({"valve_order": 3}, "valve_order"),
    ({"piston_area": 0.0}, "piston_area"),
    ({"seed": -1}, "seed"),
])
def test_the_fmu_refuses_bad_parameters_in_one_line(fmu_paths, parameters, message):
    ram = FmuComponent.load(fmu_paths["ReachRam"], "bad ram")
    try:
        with pytest.raises(CosimError, match=message) as info:
            ram.initialize(0.0, 1.0, parameters)
        assert "\n" not in str(info.value)
    finally:
        ram.close()


def _ram_on_the_plant(fmu_paths, command: float, seconds: float, ram_parameters=None):
    """The ram driving the reach plant, the truck standing, in a Gauss-Seidel loop:
    rows of (stroke, stroke rate, ram force, flow_limited, end_stop_contact)."""
    plant = FmuComponent.load(fmu_paths["ReachPlant"], "reach plant")
    ram = FmuComponent.load(fmu_paths["ReachRam"], "reach ram")
    try:
        plant.initialize(0.0, seconds)
        ram.initialize(0.0, seconds, ram_parameters or {})
        p_out = plant.value_references(["stroke", "stroke_rate"])
        p_in = plant.value_references(["ram_force"])
        r_in = ram.value_references(["speed_command", "stroke", "stroke_rate"])
        r_out = ram.value_references(["ram_force", "flow_limited", "end_stop_contact"])
        rows = []
        t = 0.0
        for _ in range(int(round(seconds / H))):
            stroke, rate = plant.get_reals(p_out)
            ram.set_reals(r_in, [command, stroke, rate])
            force, limited, contact = ram.get_reals(r_out)
            plant.set_reals(p_in, [force])
            rows.append((stroke, rate, force, limited, contact))
            plant.do_step(t, H)
            ram.do_step(t, H)
            t += H
        return np.array(rows)
    finally:
        plant.close()
        ram.close()


def test_on_the_reach_plant_the_ram_runs_at_its_speed_limit_and_stops_at_its_end(fmu_paths):
    limit = ReachRam().speed_limit
    rows = _ram_on_the_plant(fmu_paths, 1.0, 1.5)  # asks six times the speed limit
    t = np.arange(len(rows)) * H
    cruising = (t > 0.3) & (rows[:, 0] < 0.14)
    assert np.any(cruising)
    np.testing.assert_allclose(rows[cruising, 1], limit, rtol=0.02)
    assert np.all(rows[cruising, 3] == 1.0)
    # at the stop: held within the penetration the ram's force limit gives the stop
    s_max = ReachRam().stroke_limit
    penetration = ReachRam().force_limit / ReachRam().end_stop_stiffness
    assert rows[-1, 4] == 1.0
    assert s_max < rows[-1, 0] <= s_max + 1.2 * penetration
    assert abs(rows[-1, 1]) < 1e-3


def test_on_the_reach_plant_a_slow_valve_lags_the_command(fmu_paths):
    # 0.05 m/s asked, inside the limit: after 0.3 valve time constants the stroke rate
    # has made less than half its way; from five on it follows the command on average
    # (the oil column rings about it, lightly damped), and at the end within 1%
    for tau in (0.01, 0.05):
        rows = _ram_on_the_plant(fmu_paths, 0.05, 0.4, {"valve_time_constant": tau})
        assert rows[int(round(0.3 * tau / H)), 1] < 0.5 * 0.05, tau
        settled = rows[int(round(5 * tau / H)):, 1]
        assert np.mean(settled) == pytest.approx(0.05, rel=0.03), tau
        assert settled[-1] == pytest.approx(0.05, rel=0.01), tau


def test_at_1_ms_the_loop_is_the_loop_at_a_quarter_of_it(fmu_paths, monkeypatch):
    # the oil column is a spring evaluated at each communication point: at 1 ms the
    # stroke is the 0.25 ms loop's to 0.2% of its travel, and its rate rings no more
    runs = {}
    for h in (1e-3, 2.5e-4):
        monkeypatch.setattr(__import__(__name__), "H", h)
        runs[h] = _ram_on_the_plant(fmu_paths, 0.05, 0.4)
    coarse, fine = runs[1e-3], runs[2.5e-4]
    assert abs(coarse[-1, 0] - fine[-1, 0]) < 2e-3 * abs(fine[-1, 0])
    tail = slice(-100, None)
    assert np.std(coarse[tail, 1]) < 0.02 * 0.05


def test_a_valve_parameter_of_the_other_order_is_known_not_to_act():
    # mastsway.interfaces.ACTS_WHEN: what a --set or a study key is refused by, in one line
    from mastsway.interfaces import acts

    first, second = {"valve_order": 1}, {"valve_order": 2}
    assert acts("ReachRam", "valve_time_constant", first)
    assert not acts("ReachRam", "valve_time_constant", second)
    assert acts("ReachRam", "valve_frequency", second) and acts("ReachRam", "valve_damping", second)
    assert not acts("ReachRam", "valve_frequency", first)
    # and each acts where it is said to: the valve steps differ
    assert not np.allclose(ReachRam(valve_time_constant=0.02).valve_step(H)[1],
                           ReachRam().valve_step(H)[1])
    assert not np.allclose(ReachRam(valve_order=2, valve_damping=0.3).valve_step(H)[1],
                           ReachRam(valve_order=2).valve_step(H)[1])


#: Parameters that drive each branch: the flow limit and the relief valve within a few
#: steps (a small ram), the end stops (a short stroke), the second-order valve, no
#: resolution (the noise unrounded).
NATIVE_CASES = {
    "defaults": {},
    "limits": {"max_flow": 2e-5, "supply_pressure": 2e5, "stroke_limit": 0.01},
    "second order": {"valve_order": 2, "valve_frequency": 15.0, "stroke_limit": 0.01},
    "unrounded": {"position_resolution": 0.0, "position_noise": 1e-3},
}


def _native_run(fmu_paths, monkeypatch, parameters, native: bool, steps: int = 600):
    """Every output after each of ``steps`` 1 ms steps under random inputs (a stroke
    up to +-20 mm, so past a 10 mm end stop, commands up to +-0.3 m/s), natively or on
    the Python path, the calls of the slave's do_step and the outputs' names."""
    from native_checks import counted

    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths["ReachRam"], f"ram {native} {sorted(parameters)}")
    try:
        c.initialize(0.0, 10.0, parameters)
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        calls = counted(c, ("do_step",))
        variables = c.model_description.modelVariables
        inputs = c.value_references(["speed_command", "stroke", "stroke_rate"])
        outputs = [v.valueReference for v in variables if v.causality == "output"]
        names = [v.name for v in variables if v.causality == "output"]
        rng = np.random.default_rng(3)
        trace = []
        for k in range(steps):
            c.set_reals(inputs, [rng.uniform(-0.3, 0.3), rng.uniform(-0.02, 0.02),
                                 rng.uniform(-0.2, 0.2)])
            trace.append(c.get_reals(outputs))  # the feedthrough before the step
            c.do_step(k * H, H)
            trace.append(c.get_reals(outputs))
        return np.array(trace), calls["do_step"], names
    finally:
        c.close()


@pytest.mark.parametrize("parameters", NATIVE_CASES.values(), ids=NATIVE_CASES.keys())
def test_the_native_step_gives_the_python_steps_numbers_to_the_bit(fmu_paths, monkeypatch,
                                                                   parameters):
    # native_reach_ram.c against the slave's Python (MASTSWAY_FMU_NO_VALUE_BUFFER=1):
    # every output, before and after each step; after its first step no Python step
    native, native_calls, names = _native_run(fmu_paths, monkeypatch, parameters, True)
    python, python_calls, _ = _native_run(fmu_paths, monkeypatch, parameters, False)
    assert np.array_equal(native, python)
    assert native_calls == 1 and python_calls == 600
    column = {name: native[:, i] for i, name in enumerate(names)}
    if parameters.get("stroke_limit"):  # the branches were driven
        assert column["end_stop_contact"].any()
    if "max_flow" in parameters:
        assert column["flow_limited"].any() and column["pressure_limited"].any()
