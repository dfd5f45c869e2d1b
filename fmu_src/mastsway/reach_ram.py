r"""The reach ram: a valve-controlled hydraulic cylinder between mast top and reach carriage.

The ram drives the stroke s of :mod:`mastsway.reach` (the reach carriage relative
to the mast top, from its working position). A controller asks for a ram speed u
(m/s: the valve's opening in the flow it passes, per piston area); the ram gives the
force F_ram that :class:`mastsway.reach` takes (on the reach carriage, its reaction
on the mast top). Its parts, in SI units:

**Valve.** The spool follows the command with first-order

.. math:: \tau_v \dot q + q = u

or second-order dynamics, q'' + 2 zeta_v omega_v q' + omega_v^2 q = omega_v^2 u
(``valve_order`` 1 or 2), q the flow it passes as a ram speed.

**Flow limit.** The valve passes at most Q_max: |q| <= v_max = Q_max / A (the
ram's speed limit).

**Oil column.** The oil between valve and piston is a spring: the flow the piston
does not take compresses it. With X the integral of the valve's flow (the piston's
position were the oil rigid),

.. math:: F_h = k_h\,(X - s), \qquad \dot X = \mathrm{clip}(q, \pm v_{max}), \qquad
          k_h = \frac{4 \beta A^2}{V_t}

the hydraulic stiffness (bulk modulus beta, total oil volume V_t, both chambers).
The pressure limit (the relief valve at the supply pressure p_s) holds
|F_h| <= F_max = p_s A: beyond it the relief valve spills, X = s +- F_max / k_h.

**Ram force.** F_ram = F_h - c_r s' + F_stop: c_r the seals' and the oil's
viscous friction, F_stop the end stops at +-s_max around the working position,
stiff springs with dampers that only push back:

.. math:: F_{stop} = -\max(0,\; k_s (s - s_{max}) + c_s \dot s) \quad (s > s_{max}),
          \quad \max(0,\; k_s (-s_{max} - s) - c_s \dot s) \quad (s < -s_{max})

**Position sensor.** The ram's own stroke sensor reports s + n rounded to its
resolution, n Gaussian (std ``position_noise``), one sample per communication step,
of the stroke at the step's start. The noise is the sensors' stream
(:class:`mastsway.sensors.NoiseGenerator`, numpy's PCG64 by its raw outputs, and
:func:`mastsway.sensors.normal_pair`, the polar method, one pair a sample, its first
used): operations a native step can repeat to the bit.

Discrete form (the FMU, inputs held over a step of h): the valve advances exactly
(the matrix exponential of its dynamics with the integral of q as one more state,
so that the step's mean flow q_bar is exact too), X by clip(q_bar, +-v_max) h, and
the relief valve spills what the stroke at the step's start leaves beyond F_max. The
force is k_h (X - s) at the stroke as it is read (direct feedthrough), so that the
oil column couples with the plant as a spring evaluated at each communication point.
The ram is stiff: with the defaults, k_h on the reduced mass of the reach carriage
and the mast top (345 kg at the seed default, 96 kg unladen) is 210-400 rad/s,
0.2-0.4 rad per 1 ms step, inside an explicit coupling's stability (omega h < 2).

Defaults are stated assumptions for a 1.5 t reach truck, not the seed's data (it
has none on the ram): a 50 mm bore (A = 1.96e-3 m^2), 16 MPa supply (F_max = 31.4
kN), 20 L/min through the valve (v_max = 0.17 m/s, a reach speed of the order reach
trucks' data sheets give), a proportional valve with tau_v = 10 ms (16 Hz), beta =
1 GPa with hoses, V_t = 1 litre (k_h = 1.54e7 N/m), c_r = 2e4 N s/m, end stops at
+-150 mm, k_s = 1e7 N/m, c_s = 5e4 N s/m, a 0.1 mm sensor with 20 um noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parameters import ParameterError, check_nonnegative, check_positive
from .sensors import NoiseGenerator, normal_pair

PISTON_AREA = math.pi * 0.05**2 / 4.0  # m^2, a 50 mm bore
SUPPLY_PRESSURE = 16e6  # Pa
MAX_FLOW = 20e-3 / 60.0  # m^3/s, 20 L/min
VALVE_TIME_CONSTANT = 0.01  # s
VALVE_FREQUENCY = 30.0  # Hz (second order)
VALVE_DAMPING = 0.7
#: beta = 1 GPa (oil with hoses), V_t = 1 litre
OIL_STIFFNESS = 4.0 * 1.0e9 * PISTON_AREA**2 / 1.0e-3  # N/m
RAM_DAMPING = 2.0e4  # N s/m
STROKE_LIMIT = 0.15  # m
END_STOP_STIFFNESS = 1.0e7  # N/m
END_STOP_DAMPING = 5.0e4  # N s/m
POSITION_RESOLUTION = 1e-4  # m
POSITION_NOISE = 2e-5  # m


@dataclass(frozen=True)
class ReachRam:
    """Parameters of the reach ram (module docstring), SI units."""

    piston_area: float = PISTON_AREA
    supply_pressure: float = SUPPLY_PRESSURE
    max_flow: float = MAX_FLOW
    valve_order: int = 1
    valve_time_constant: float = VALVE_TIME_CONSTANT
    valve_frequency: float = VALVE_FREQUENCY
    valve_damping: float = VALVE_DAMPING
    oil_stiffness: float = OIL_STIFFNESS
    ram_damping: float = RAM_DAMPING
    stroke_limit: float = STROKE_LIMIT
    end_stop_stiffness: float = END_STOP_STIFFNESS
    end_stop_damping: float = END_STOP_DAMPING
    position_resolution: float = POSITION_RESOLUTION
    position_noise: float = POSITION_NOISE
    seed: int = 1

    def __post_init__(self):
        check_positive("piston_area", self.piston_area, "m2")
        check_positive("supply_pressure", self.supply_pressure, "Pa")
        check_positive("max_flow", self.max_flow, "m3/s")
        if isinstance(self.valve_order, bool) or self.valve_order not in (1, 2):
            raise ParameterError(f"valve_order = {self.valve_order!r}: must be 1 or 2")
        check_positive("valve_time_constant", self.valve_time_constant, "s")
        check_positive("valve_frequency", self.valve_frequency, "Hz")
        check_positive("valve_damping", self.valve_damping)
        check_positive("oil_stiffness", self.oil_stiffness, "N/m")
        check_nonnegative("ram_damping", self.ram_damping, "N.s/m")
        check_positive("stroke_limit", self.stroke_limit, "m")
        check_positive("end_stop_stiffness", self.end_stop_stiffness, "N/m")
        check_nonnegative("end_stop_damping", self.end_stop_damping, "N.s/m")
        check_nonnegative("position_resolution", self.position_resolution, "m")
        check_nonnegative("position_noise", self.position_noise, "m")
        if (
            isinstance(self.seed, bool)
            or not 0 <= int(self.seed) < 2**31
            or (int(self.seed) != self.seed)
        ):
            raise ParameterError(f"seed = {self.seed!r}: an integer from 0 to 2^31 - 1")

    @property
    def force_limit(self) -> float:
        """F_max = p_s A, N."""
        return self.supply_pressure * self.piston_area

    @property
    def speed_limit(self) -> float:
        """v_max = Q_max / A, m/s."""
        return self.max_flow / self.piston_area

    def valve_system(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of the valve with its flow's integral: state (q, [q',] int q), input u."""
        if self.valve_order == 1:
            tau = self.valve_time_constant
            a = np.array([[-1.0 / tau, 0.0], [1.0, 0.0]])
            return a, np.array([1.0 / tau, 0.0])
        w = 2.0 * math.pi * self.valve_frequency
        z = self.valve_damping
        a = np.array([[0.0, 1.0, 0.0], [-w * w, -2.0 * z * w, 0.0], [1.0, 0.0, 0.0]])
        return a, np.array([0.0, w * w, 0.0])

    def valve_step(self, step_size: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Gamma) of the valve over ``step_size`` with u held (scipy's expm of
        [[A, b], [0, 0]] h); the last state is the integral of q over the step when it
        starts at 0."""
        from scipy.linalg import expm

        a, b = self.valve_system()
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n] = a * step_size, b * step_size
        e = expm(m)
        return e[:n, :n], e[:n, n]

    def end_stop_force(self, stroke: float, stroke_rate: float) -> float:
        """F_stop, N (module docstring): 0 between the stops."""
        s_max = self.stroke_limit
        if stroke > s_max:
            return -max(
                0.0,
                self.end_stop_stiffness * (stroke - s_max) + self.end_stop_damping * stroke_rate,
            )
        if stroke < -s_max:
            return max(
                0.0,
                self.end_stop_stiffness * (-s_max - stroke) - self.end_stop_damping * stroke_rate,
            )
        return 0.0


#: The slots of :attr:`RamState.memory`: the valve's q and q' (q' 0 in first order),
#: the flow integral X, the last step's flow-limited mean flow q_bar, whether the flow
#: limit cut it and the relief valve spilled (1/0), and the sensor's last sample.
MEMORY = ("flow", "flow_rate", "flow_position", "mean_flow", "flow_limited", "spilled", "measured")


class RamState:
    """The ram while it runs: the valve's state, the oil's flow integral X, the sensor.

    The state is one float64 array, :attr:`memory` (slots :data:`MEMORY`), for the
    state's life (never rebound: a native step advances it), and the sensor's
    :class:`mastsway.sensors.NoiseGenerator`.

    Parameters
    ----------
    ram : ReachRam
        Its ``seed`` starts the position sensor's noise stream.
    initial_stroke : float
        The stroke at the start, m: X starts there (no force), and the sensor's first
        sample is of it.
    """

    def __init__(self, ram: ReachRam, initial_stroke: float):
        self.ram = ram
        self.memory = np.zeros(len(MEMORY))
        self.memory[2] = float(initial_stroke)  # X
        self.noise = NoiseGenerator(int(ram.seed))
        self.memory[6] = self._measure(initial_stroke)
        self._step: tuple[float, list, list] | None = None  # h, Phi rows, Gamma

    @property
    def valve(self) -> np.ndarray:
        """(q[, q']), the valve's state (a copy)."""
        return self.memory[: self.ram.valve_order].copy()

    @property
    def flow_position(self) -> float:
        return self.memory.item(2)

    @property
    def mean_flow(self) -> float:
        return self.memory.item(3)

    @property
    def flow_limited(self) -> bool:
        return self.memory.item(4) != 0.0

    @property
    def spilled(self) -> bool:
        return self.memory.item(5) != 0.0

    @property
    def measured(self) -> float:
        return self.memory.item(6)

    def _measure(self, stroke: float) -> float:
        ram = self.ram
        n, _ = normal_pair(self.noise.draws())
        self.noise.keep()
        value = stroke + ram.position_noise * n
        d = ram.position_resolution
        return d * round(value / d) if d > 0.0 else value

    def valve_matrices(self, step_size: float) -> tuple[list, list]:
        """(Phi rows, Gamma) of the valve over ``step_size`` as plain floats, kept for
        the last step size (:meth:`ReachRam.valve_step`)."""
        if self._step is None or self._step[0] != step_size:
            phi, gamma = self.ram.valve_step(step_size)
            self._step = (step_size, phi.tolist(), gamma.tolist())
        return self._step[1], self._step[2]

    def step(self, step_size: float, command: float, stroke: float, stroke_rate: float) -> None:
        """Advance over ``step_size`` with the inputs held (module docstring).

        The valve's rows are summed left to right in plain floats, the order of the
        native step (``fmu_src/reach_ram/native_reach_ram.c``), so both give the same
        bits."""
        ram = self.ram
        phi, gamma = self.valve_matrices(step_size)
        n = ram.valve_order
        m = self.memory
        start = m.tolist()[:n] + [0.0]  # (q[, q'], int q from 0)
        z = []
        for row, g in zip(phi, gamma):
            v = row[0] * start[0]
            for j in range(1, n + 1):
                v = v + row[j] * start[j]
            z.append(v + g * command)
        mean = z[n] / step_size
        limit = ram.speed_limit
        flow = min(max(mean, -limit), limit)
        x = m.item(2) + flow * step_size
        # the relief valve: no more than F_max in the oil column
        reach = ram.force_limit / ram.oil_stiffness
        held = min(max(x, stroke - reach), stroke + reach)
        if not (math.isfinite(held) and math.isfinite(sum(z))):
            raise ParameterError("the ram's state is not finite (inputs out of range)")
        m[:n] = z[:n]
        m[2] = held
        m[3] = flow
        m[4] = float(flow != mean)
        m[5] = float(held != x)
        m[6] = self._measure(stroke)

    def hydraulic_force(self, stroke: float) -> float:
        """F_h = k_h (X - s) within +-F_max, N, at the stroke now."""
        f_max = self.ram.force_limit
        return min(max(self.ram.oil_stiffness * (self.flow_position - stroke), -f_max), f_max)

    def pressure_limited(self, stroke: float) -> bool:
        """Whether the relief valve spilled in the last step or holds the force now."""
        return self.spilled or abs(self.hydraulic_force(stroke)) >= self.ram.force_limit

    def output_force(self, stroke: float, stroke_rate: float) -> float:
        """F_ram = F_h - c_r s' + F_stop, N, at the stroke and rate now."""
        ram = self.ram
        return (
            self.hydraulic_force(stroke)
            - ram.ram_damping * stroke_rate
            + ram.end_stop_force(stroke, stroke_rate)
        )

    def state(self) -> dict:
        return {
            "valve": self.valve.tolist(),
            "flow_position": self.flow_position,
            "mean_flow": self.mean_flow,
            "flow_limited": self.flow_limited,
            "spilled": self.spilled,
            "measured": self.measured,
            "noise": self.noise.state(),
        }

    def restore(self, d: dict) -> None:
        valve = np.array(d["valve"], dtype=float)
        if valve.shape != (self.ram.valve_order,):
            raise ValueError(f"a ram state of valve shape {valve.shape}")
        m = self.memory
        m[:] = 0.0
        m[: valve.size] = valve
        m[2] = float(d["flow_position"])
        m[3] = float(d["mean_flow"])
        m[4] = float(bool(d["flow_limited"]))
        m[5] = float(bool(d["spilled"]))
        m[6] = float(d["measured"])
        self.noise.restore(d["noise"])
