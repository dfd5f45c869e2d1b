r"""Sway control through the reach ram: LQR on the reach plant with the ram's linear part.

The reach ram (:mod:`mastsway.reach_ram`) is asked for a speed u; its valve passes
a flow q (as a ram speed) with a first-order lag, its oil column is a spring between
the flow's integral X and the stroke s, and the seals damp the stroke:

.. math:: \tau_v \dot q + q = u, \qquad \dot X = q, \qquad
          F = k_h (X - s) - c_r \dot s

(its flow and pressure limits and end stops left out: a design model). F pushes
the reach carriage forward and the mast top back, so with the free bodies of
:mod:`mastsway.reach`

.. math:: \ddot y = \frac{-k y - c \dot y - F}{m_m} - a_t, \qquad
          \ddot s = \frac{F}{m_r} - \frac{-k y - c \dot y - F}{m_m}

In the states z = (y, y', s, s', q, w), w = X - s the oil column's compression,
z' = A z + b_u u + b_a a_t (:func:`ram_model`). An earlier design that took the ram
as a stiff speed servo (s'' = (u - s') / tau_v, the oil column left out) rang the
oil column at heavy loads and settled in 2 s at 180 in / 3000 lb; with the column
in the model, 0.68 s.

Under a constant tractor acceleration a the loop rests at the equilibrium
z_eq a: the mast leaning as the lumped plant's, y = -(m_m + m_r) a / k, the oil
column carrying the reach carriage along, w = m_r a / k_h, the ram still. The
controller regulates about it,

.. math:: u = -K (z - z_{eq} a_d)

with a_d the driver's command (the tractor follows it), so that the ram does not
fight the quasi-static lean of an acceleration phase, which no stroke could hold
off. K minimises the energies

.. math:: J = \int k y^2 + m_{tip} \dot y^2 + q_s (k s^2 + m_r \dot s^2)
          + \rho\,(k_h w^2 + m_r u^2) \; dt

(scipy's continuous algebraic Riccati equation; the tests hold it to python-
control's ``lqr``): rho trades the ram's speed and force for the sway's decay,
q_s the stroke's return to the working position.

Pure functions of numpy and scipy, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parameters import ParameterError, check_positive
from .reach import ReachMast

#: Default weights: the middle of the grid ``cosim.studies.reach_actuator`` searches
#: (rho 0.01-10, q_s 0.01-1); the study picks per point and actuator.
DEFAULT_EFFORT_WEIGHT = 1.0
DEFAULT_STROKE_WEIGHT = 0.1
#: The states of :func:`ram_model`, in order.
STATES = ("deflection", "deflection_rate", "stroke", "stroke_rate", "flow", "compression")


def ram_model(mast: ReachMast, ram):
    """(A, b_u, b_a) of the reach plant with the ram's linear part (module docstring),
    z = :data:`STATES`, inputs the speed asked u and the tractor's acceleration a_t.

    Parameters
    ----------
    mast : ReachMast
        The reach plant's masses, stiffness and damping.
    ram : mastsway.reach_ram.ReachRam
        The ram, of valve order 1 (its valve_time_constant, oil_stiffness,
        ram_damping).

    Raises
    ------
    ParameterError
        For a second-order valve (the design model is for the first order).
    """
    if ram.valve_order != 1:
        raise ParameterError(f"valve_order = {ram.valve_order!r}: the design model is for 1")
    k, c, m_m, m_r = mast.stiffness, mast.damping, mast.mast_top_mass, mast.reach_mass
    k_h, c_r, tau = ram.oil_stiffness, ram.ram_damping, ram.valve_time_constant
    # the mast top's forces -k y - c y' - F and the ram's F, as rows on z
    top = np.array([-k, -c, 0.0, c_r, 0.0, -k_h])
    force = np.array([0.0, 0.0, 0.0, -c_r, 0.0, k_h])
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1] = top / m_m
    a[2, 3] = 1.0
    a[3] = force / m_r - top / m_m
    a[4, 4] = -1.0 / tau
    a[5, 4] = 1.0  # w' = q - s'
    a[5, 3] = -1.0
    b_u = np.array([0.0, 0.0, 0.0, 0.0, 1.0 / tau, 0.0])
    b_a = np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    return a, b_u, b_a


@dataclass(frozen=True)
class RamLqr:
    """The ram's speed command u = gain . z + feedforward a_d.

    Attributes
    ----------
    gain : tuple of float
        -K on z = :data:`STATES`, (m/s) per unit of each state (plain floats: the
        command is evaluated every step).
    feedforward : float
        -gain . z_eq, s: the equilibrium's share per m/s^2 of the driver's command.
    """

    gain: tuple[float, ...]
    feedforward: float

    def command(self, z, drive_acceleration: float) -> float:
        """u, m/s: the row summed left to right, then the feedforward."""
        g = self.gain
        u = g[0] * z[0]
        for i in range(1, 6):
            u = u + g[i] * z[i]
        return u + self.feedforward * drive_acceleration


def equilibrium(mast: ReachMast, ram) -> np.ndarray:
    """z_eq per m/s^2 of a constant tractor acceleration (module docstring)."""
    return np.array(
        [-mast.tip_mass / mast.stiffness, 0.0, 0.0, 0.0, 0.0, mast.reach_mass / ram.oil_stiffness]
    )


def ram_lqr(
    mast: ReachMast,
    ram,
    effort_weight: float = DEFAULT_EFFORT_WEIGHT,
    stroke_weight: float = DEFAULT_STROKE_WEIGHT,
) -> RamLqr:
    """The LQR of the module docstring for ``mast`` and ``ram``.

    Raises
    ------
    ParameterError
        For a weight that is not positive and finite, naming it, or a second-order
        valve.
    """
    from scipy.linalg import solve_continuous_are

    check_positive("effort_weight", effort_weight)
    check_positive("stroke_weight", stroke_weight)
    a, b_u, _ = ram_model(mast, ram)
    k, tip, m_r, k_h = mast.stiffness, mast.tip_mass, mast.reach_mass, ram.oil_stiffness
    q = np.diag([k, tip, stroke_weight * k, stroke_weight * m_r, 0.0, effort_weight * k_h])
    r = np.array([[effort_weight * m_r]])
    b = b_u[:, None]
    p = solve_continuous_are(a, b, q, r)
    gain = -np.linalg.solve(r, b.T @ p)[0]
    return RamLqr(tuple(gain.tolist()), float(-gain @ equilibrium(mast, ram)))


def den_hartog(top_mass: float, reach_mass: float, stiffness: float) -> tuple[float, float]:
    r"""(k_a N/m, c_a N s/m): Den Hartog's tuned absorber of the reach carriage on the
    mast top, for an undamped primary (the mast top on its spring k).

    .. math:: \mu = m_r / m_m, \quad \omega_a = \frac{\sqrt{k / m_m}}{1 + \mu}, \quad
              \zeta_a = \sqrt{\frac{3 \mu}{8 (1 + \mu)^3}}, \quad
              k_a = m_r \omega_a^2, \quad c_a = 2 \zeta_a m_r \omega_a
    """
    mu = reach_mass / top_mass
    w_a = math.sqrt(stiffness / top_mass) / (1.0 + mu)
    zeta = math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))
    return reach_mass * w_a * w_a, 2.0 * zeta * reach_mass * w_a


#: Default bandwidth of the absorber's force loop, Hz. The loop makes the virtual
#: damper by cancelling the seals' damping (c_r 2e4 N s/m, 26-130 times the absorber's
#: c_a) and the valve's lag: with the default 10 ms valve the linear loop's sway modes
#: are damped to 0.045-0.16 at 50 Hz (its oil-column mode at 58-81 Hz, 0.49-0.51), to
#: 0.084-0.19 at 100 Hz, against the ideal force's 0.12-0.16. 50 Hz, because at 100 Hz
#: one step of timing the filter does not know of (either master run with the other's
#: timing) takes the residual from 12-28% to 60-196%; at 50 Hz both masters give 21-39%
#: with the ReachLqg's default (Jacobi) timing (seed default and 300 in / 750 lb, seed
#: manoeuvre, 1 ms).
DEFAULT_FORCE_BANDWIDTH = 50.0


def absorber_law(mast: ReachMast, ram, bandwidth: float = DEFAULT_FORCE_BANDWIDTH) -> RamLqr:
    r"""The payload as a tuned absorber through the ram: the ram's speed command that
    makes its force follow a virtual spring and damper (:func:`den_hartog`) against the
    mast top, carrying the reach carriage along with the tractor's acceleration.

    The ram's force F = F_h - c_r s' is its oil column's, F_h = k_h w, less the seals'
    damping; the desired F_h is what makes F the absorber's:

    .. math:: F_{h,des} = -k_a s - (c_a - c_r) \dot s + m_r a_d

    and with the valve fast, F_h' = k_h (u - s'), so the command

    .. math:: u = \dot s + \frac{\dot F_{h,des} + g (F_{h,des} - F_h)}{k_h}, \qquad
              \dot F_{h,des} = -k_a \dot s - (c_a - c_r) \ddot s

    (s'' from the model's row, :func:`ram_model`; the command's rate left out) tracks
    it with a first-order error of bandwidth g = 2 pi ``bandwidth``. That is the flow
    q_des the valve must pass; its lag is inverted to the same bandwidth,
    u = q + tau_v g (q_des - q), so that q' = g (q_des - q). Without that the valve's
    lag left the ram as stiff as its oil column for tau_v k_h (1.5e5 N s/m, 1000 times
    c_a), and the absorber did nothing at 360 in unladen (the sway's damping ratio 0.04
    instead of 0.12). Linear in z = :data:`STATES` and a_d, so it is a
    :class:`RamLqr` (the gain and the feedforward).

    Raises
    ------
    ParameterError
        For a bandwidth that is not positive and finite.
    """
    g = 2.0 * math.pi * check_positive("force_bandwidth", bandwidth, "Hz")
    k_a, c_a = den_hartog(mast.mast_top_mass, mast.reach_mass, mast.stiffness)
    k_h, c_r = ram.oil_stiffness, ram.ram_damping
    a, _, b_a = ram_model(mast, ram)
    n = len(STATES)
    stroke, rate, compression = (
        np.eye(n)[STATES.index(x)] for x in ("stroke", "stroke_rate", "compression")
    )
    flow = np.eye(n)[STATES.index("flow")]
    desired = -k_a * stroke - (c_a - c_r) * rate  # F_h,des on z (and m_r a_d)
    desired_rate = -k_a * rate - (c_a - c_r) * a[3]  # its rate on z (and b_a[3] a_d)
    # the flow that tracks F_h,des, on z and a_d
    flow_gain = rate + (desired_rate + g * (desired - k_h * compression)) / k_h
    flow_feedforward = (-(c_a - c_r) * b_a[3] + g * mast.reach_mass) / k_h
    # the valve's lag inverted to the same bandwidth: q' = g (q_des - q)
    tau_g = ram.valve_time_constant * g
    gain = flow + tau_g * (flow_gain - flow)
    return RamLqr(tuple(float(x) for x in gain), float(tau_g * flow_feedforward))
