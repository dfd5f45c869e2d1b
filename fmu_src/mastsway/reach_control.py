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
