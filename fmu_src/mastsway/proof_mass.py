"""Proof-mass actuator at the mast tip: tuned-mass damper and active control.

A proof mass m_p rides on the mast tip on a spring k_p and damper c_p; a
force generator F_g acts between tip and proof mass. With the stroke
s = x_p - x_tip, free-body diagrams (physics notes, item 6) give

.. math::

    m_p \\ddot x_p = -k_p s - c_p \\dot s - F_g

    F_{tip} = k_p s + c_p \\dot s + F_g

so F_g pushes the tip forward and the proof mass back (the seed's 6-state
model has the wrong sign on (c_m + c_p)/m_m and divides F_g by the wrong
mass). In the stroke coordinate, with the tip acceleration a_tip,

.. math:: \\ddot s = -\\frac{k_p s + c_p \\dot s + F_g}{m_p} - a_{tip}.

Tuning rules (mass ratio mu = m_p / M, target mode omega_0 and modal mass M):

===================  ================================  ====================================
rule                 absorber frequency                absorber damping ratio zeta_a
                     omega_a / omega_0
===================  ================================  ====================================
Den Hartog           1 / (1 + mu)                      sqrt(3 mu / (8 (1 + mu)^3))
Warburton            sqrt(1 - mu/2) / (1 + mu)         sqrt(3 mu / (8 (1 + mu)(1 - mu/2)))
equal modal damping  1 / (1 + mu)                      sqrt(mu / (1 + mu))
===================  ================================  ====================================

Den Hartog minimizes the peak response to a harmonic force on the main mass,
Warburton the peak relative response to harmonic base acceleration (the
truck accelerating), and equal modal damping makes both modes coincide with
damping ratio exactly sqrt(mu)/2 for an undamped main system: the fastest
transient decay. For f = 1/(1 + mu) and zeta_a below the equal-damping value
both modes have the same damping ratio zeta with
4 f zeta^4 - (1 + 3 f) zeta^2 + zeta_a^2 = 0 (:func:`tuned_modal_damping`).

Limits: F_g is saturated to +-F_max; the stroke is held within +-L by end
stops, modelled as an impact with coefficient of restitution e in [0, 1]
(e = 0: the proof mass stops dead) and, while the net force presses the proof
mass against a stop, as the proof mass locked to the tip. Impacts only ever
remove relative kinetic energy, and a locked proof mass does no work, so the
limits never create energy.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .lumped import DriveMode, LumpedMast, StateSpace, state_space, sway_mode
from .parameters import (
    ParameterError,
    check_finite,
    check_fraction,
    check_nonnegative,
    check_positive,
    enum_from_value,
)


class TuningRule(enum.IntEnum):
    """How k_p and c_p are chosen (FMU parameter ``tuning_rule``)."""

    GIVEN = 0
    DEN_HARTOG = 1
    WARBURTON = 2
    EQUAL_MODAL_DAMPING = 3


class ControlMode(enum.IntEnum):
    """What drives the force generator (FMU parameter ``control_mode``)."""

    PASSIVE = 0
    VELOCITY_FEEDBACK = 1
    FULL_STATE = 2


def tuning(rule: TuningRule, mass_ratio: float) -> tuple[float, float]:
    """(omega_a / omega_0, zeta_a) of a tuning rule for mass ratio mu."""
    mu = check_positive("mass_ratio", mass_ratio)
    rule = TuningRule(rule)
    if rule is TuningRule.DEN_HARTOG:
        return 1.0 / (1.0 + mu), math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))
    if rule is TuningRule.WARBURTON:
        if mu >= 2.0:
            raise ParameterError(f"mass_ratio = {mu!r}: Warburton's rule needs mu < 2")
        return (
            math.sqrt(1.0 - mu / 2.0) / (1.0 + mu),
            math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) * (1.0 - mu / 2.0))),
        )
    if rule is TuningRule.EQUAL_MODAL_DAMPING:
        return 1.0 / (1.0 + mu), math.sqrt(mu / (1.0 + mu))
    raise ValueError("TuningRule.GIVEN has no formula")


def tuned_spring_and_damper(
    rule: TuningRule, proof_mass: float, modal_mass: float, target_frequency: float
) -> tuple[float, float]:
    """k_p (N/m) and c_p (N s/m) from a tuning rule.

    k_p = m_p omega_a^2, c_p = 2 m_p zeta_a omega_a, omega_a = f omega_0.
    """
    check_positive("proof_mass", proof_mass, "kg")
    check_positive("target_modal_mass", modal_mass, "kg")
    check_positive("target_frequency", target_frequency, "Hz")
    f, zeta_a = tuning(rule, proof_mass / modal_mass)
    omega_a = f * 2.0 * math.pi * target_frequency
    return proof_mass * omega_a**2, 2.0 * proof_mass * zeta_a * omega_a


def tuned_modal_damping(mass_ratio: float, absorber_damping_ratio: float) -> float:
    """Damping ratio of both modes for f = 1/(1+mu), undamped main system.

    Exact root of 4 f zeta^4 - (1 + 3 f) zeta^2 + zeta_a^2 = 0 (the smaller
    one), valid up to the equal-modal-damping value zeta_a^2 = mu/(1+mu),
    where it is sqrt(mu)/2.
    """
    f = 1.0 / (1.0 + mass_ratio)
    disc = (1.0 + 3.0 * f) ** 2 - 16.0 * f * absorber_damping_ratio**2
    if disc < -1e-12:
        raise ValueError("absorber damping above the equal-modal-damping value")
    return math.sqrt(((1.0 + 3.0 * f) - math.sqrt(max(disc, 0.0))) / (8.0 * f))


def target_mode(mast: LumpedMast, drive_mode: DriveMode) -> tuple[float, float]:
    """Frequency (Hz) and modal mass at the tip (kg) of the plant's sway mode.

    Acceleration mode (clamped base): omega^2 = k/m_tip, modal mass m_tip.
    Force mode (free truck): the tractor moves -m_tip/m_t per unit of tip
    motion, so the modal mass at the tip is m_tip (1 + m_tip/m_t).
    """
    omega, _ = sway_mode(mast, drive_mode)
    if DriveMode(drive_mode) is DriveMode.ACCELERATION:
        modal = mast.tip_mass
    else:
        modal = mast.tip_mass * (1.0 + mast.tip_mass / mast.tractor_mass)
    return omega / (2.0 * math.pi), modal


@dataclass(frozen=True)
class ProofMass:
    """The proof-mass actuator's hardware and controller.

    Parameters
    ----------
    mass : float
        m_p, kg.
    stiffness, damping : float
        k_p (N/m) and c_p (N s/m) between tip and proof mass.
    control_mode : ControlMode
        Passive, velocity feedback F_g = -g_v y', or full state
        F_g = -(K_y y + K_y' y' + K_s s + K_s' s').
    velocity_gain : float
        g_v, N s/m.
    state_gains : tuple of 4 float
        (K_y N/m, K_y' N s/m, K_s N/m, K_s' N s/m).
    force_limit : float
        F_max > 0, N.
    stroke_limit : float
        L > 0, m: |s| <= L.
    restitution : float
        e in [0, 1] of the end stops.
    """

    mass: float
    stiffness: float
    damping: float
    control_mode: ControlMode = ControlMode.PASSIVE
    velocity_gain: float = 0.0
    state_gains: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    force_limit: float = 1000.0
    stroke_limit: float = 0.25
    restitution: float = 0.0

    def __post_init__(self):
        check_positive("proof_mass", self.mass, "kg")
        check_nonnegative("spring_stiffness", self.stiffness, "N/m")
        check_nonnegative("damper_coefficient", self.damping, "N.s/m")
        enum_from_value(ControlMode, "control_mode", self.control_mode)
        check_finite("velocity_gain", self.velocity_gain, "N.s/m")
        names = ("gain_deflection", "gain_deflection_rate", "gain_stroke", "gain_stroke_rate")
        if len(self.state_gains) != 4:
            raise ParameterError(f"state_gains = {self.state_gains!r}: need 4 gains")
        for name, g in zip(names, self.state_gains):
            check_finite(name, g)
        check_positive("force_limit", self.force_limit, "N")
        check_positive("stroke_limit", self.stroke_limit, "m")
        check_fraction("restitution", self.restitution)

    def feedback_row(self) -> np.ndarray:
        """F_g = row @ (y, y', s, s') before saturation (the control law).

        :class:`StrokeIntegrator` applies it with the force limit; the linear
        analysis uses it as it is (limits inactive).
        """
        mode = ControlMode(self.control_mode)
        if mode is ControlMode.PASSIVE:
            return np.zeros(4)
        if mode is ControlMode.VELOCITY_FEEDBACK:
            return np.array([0.0, -self.velocity_gain, 0.0, 0.0])
        return -np.asarray(self.state_gains, dtype=float)


#: Terms of the Taylor series of phi_2 in :func:`foh_maps` (its argument's 1-norm is
#: at most :data:`_FOH_NORM`: the first term left out is below 1e-19 of phi_2).
_FOH_TERMS = 14
_FOH_NORM = 0.5


def _mul2(p, q):
    """p q of two 2x2 matrices stored by rows, (p00, p01, p10, p11)."""
    return (
        p[0] * q[0] + p[1] * q[2],
        p[0] * q[1] + p[1] * q[3],
        p[2] * q[0] + p[3] * q[2],
        p[2] * q[1] + p[3] * q[3],
    )


def foh_maps(a, b, tau: float):
    r"""Exact maps of a two-state linear system over ``tau``, inputs ramping.

    For :math:`\dot x = A x + B u` with :math:`u(t) = u_0 + u_1 t`,

    .. math::

        x(\tau) = \Phi x(0) + \Gamma_0 u_0 + \Gamma_1 u_1, \qquad
        \Phi = e^{X}, \quad \Gamma_0 = \tau\, \varphi_1(X) B, \quad
        \Gamma_1 = \tau^2 \varphi_2(X) B, \quad X = A \tau,

    with :math:`\varphi_1(z) = (e^z - 1)/z` and :math:`\varphi_2(z) = (e^z - 1 - z)/z^2`
    (the blocks of :func:`mastsway.lumped.foh_discretize`'s exponential). Scaling and
    squaring: :math:`Y = X / 2^s`, s the least with :math:`\|Y\|_1 \le 1/2`;
    :math:`\varphi_2(Y) = \sum_{j=0}^{14} Y^j / (j + 2)!` by Horner,
    :math:`\varphi_1 = I + Y \varphi_2`, :math:`\varphi_0 = I + Y \varphi_1`; then s
    doublings :math:`\varphi_2(2Y) = (\varphi_1^2 + 2 \varphi_2)/4`,
    :math:`\varphi_1(2Y) = (\varphi_0 \varphi_1 + \varphi_1)/2`,
    :math:`\varphi_0(2Y) = \varphi_0^2`.

    Every operation is written out in a fixed order on floats, so that the actuator's
    native step (fmu_src/proof_mass/native_proof_mass.c) computes the same maps to the
    bit, at any tau (the end stops' bisection asks for many).

    Parameters
    ----------
    a : sequence of 4 float
        A by rows, (a00, a01, a10, a11).
    b : sequence of 2 sequences of m float
        B by rows.
    tau : float
        Time, s, finite and > 0.

    Returns
    -------
    (Phi, Gamma_0, Gamma_1)
        Phi as 4 floats by rows; Gamma_0 and Gamma_1 as 2 rows of m floats.

    Raises
    ------
    ParameterError
        If A tau or a map is not finite (a parameter far outside physics).
    """
    x = (a[0] * tau, a[1] * tau, a[2] * tau, a[3] * tau)
    norm = max(abs(x[0]) + abs(x[2]), abs(x[1]) + abs(x[3]))
    if not math.isfinite(norm):
        raise ParameterError(
            f"step_size = {tau!r} s: the model's matrices are not finite "
            "(a parameter far outside the physical range)"
        )
    s = 0
    while norm > _FOH_NORM:
        norm *= 0.5
        s += 1
    scale = math.ldexp(1.0, -s)
    y = (x[0] * scale, x[1] * scale, x[2] * scale, x[3] * scale)
    coefficients = [0.5]  # 1 / (j + 2)!
    for j in range(1, _FOH_TERMS + 1):
        coefficients.append(coefficients[-1] / (j + 2))
    c = coefficients[_FOH_TERMS]
    phi2 = (c, 0.0, 0.0, c)
    for j in range(_FOH_TERMS - 1, -1, -1):
        p = _mul2(y, phi2)
        c = coefficients[j]
        phi2 = (p[0] + c, p[1], p[2], p[3] + c)
    p = _mul2(y, phi2)
    phi1 = (p[0] + 1.0, p[1], p[2], p[3] + 1.0)
    p = _mul2(y, phi1)
    phi0 = (p[0] + 1.0, p[1], p[2], p[3] + 1.0)
    for _ in range(s):
        p = _mul2(phi1, phi1)
        phi2 = tuple((p[i] + 2.0 * phi2[i]) * 0.25 for i in range(4))
        p = _mul2(phi0, phi1)
        phi1 = tuple((p[i] + phi1[i]) * 0.5 for i in range(4))
        phi0 = _mul2(phi0, phi0)
    t2 = tau * tau
    w1 = (phi1[0] * tau, phi1[1] * tau, phi1[2] * tau, phi1[3] * tau)
    w2 = (phi2[0] * t2, phi2[1] * t2, phi2[2] * t2, phi2[3] * t2)
    b0, b1 = b
    gamma0 = tuple(
        [w1[2 * i] * b0[j] + w1[2 * i + 1] * b1[j] for j in range(len(b0))] for i in range(2)
    )
    gamma1 = tuple(
        [w2[2 * i] * b0[j] + w2[2 * i + 1] * b1[j] for j in range(len(b0))] for i in range(2)
    )
    if not all(map(math.isfinite, (*phi0, *gamma0[0], *gamma0[1], *gamma1[0], *gamma1[1]))):
        raise ParameterError(
            f"step_size = {tau!r} s: the exact discrete map overflows "
            f"(largest entry of the step's matrix: {max(map(abs, x)):.3g}); "
            "a parameter is far outside the physical range"
        )
    return phi0, gamma0, gamma1


def _apply(maps, x, u0, u1) -> list[float]:
    """Phi x + Gamma_0 u0 + Gamma_1 u1, each product summed from its first column."""
    phi, gamma0, gamma1 = maps
    out = []
    for i in range(2):
        free = phi[2 * i] * x[0] + phi[2 * i + 1] * x[1]
        g0, g1 = gamma0[i], gamma1[i]
        held = g0[0] * u0[0]
        ramp = g1[0] * u1[0]
        for j in range(1, len(g0)):
            held += g0[j] * u0[j]
            ramp += g1[j] * u1[j]
        out.append(free + held + ramp)
    return out


class StrokeIntegrator:
    r"""Stroke dynamics over a communication step, with force limit and end stops.

    The inputs u = (a_tip, y, y') are held over the step, or ramp at given
    rates (first-order hold, FMI input derivatives). While the generator
    force stays within its limit, the control law acts continuously within
    the step and the step is integrated exactly:

    .. math::

        \ddot s = -\frac{(k_p + K_s) s + (c_p + K_{\dot s}) \dot s + K_y y
                   + K_{\dot y} \dot y}{m_p} - a_{tip}

    (F_g = -(K_y y + K_y' y' + K_s s + K_s' s')). If the force would exceed
    its limit within the step, the step is split into
    :attr:`SATURATED_SUBSTEPS` substeps with the saturated force held over
    each. An end-stop impact is located by bisection on the exact solution
    (to 1e-12 of the step) and handled as described in the module docstring.

    The maps are :func:`foh_maps` and every sum is taken in a fixed order on floats:
    the actuator's native step (fmu_src/proof_mass/native_proof_mass.c) does this
    step with the same operations, to the bit.
    """

    MAX_IMPACTS_PER_STEP = 16
    SATURATED_SUBSTEPS = 16

    def __init__(self, pma: ProofMass):
        self.pma = pma
        m, k, c = pma.mass, pma.stiffness, pma.damping
        fb = pma.feedback_row()  # F_g = fb @ (y, y', s, s') before saturation
        self._feedback = tuple(float(v) for v in fb)
        # Unsaturated law closed inside: inputs (a_tip, y, y').
        self._linear = (
            np.array([[0.0, 1.0], [-(k + fb[2]) / m, -(c + fb[3]) / m]]),
            np.array([[0.0, 0.0, 0.0], [-1.0, -fb[0] / m, -fb[1] / m]]),
        )
        # Force held: inputs (a_tip, F_g).
        self._held = (
            np.array([[0.0, 1.0], [-k / m, -c / m]]),
            np.array([[0.0, 0.0], [-1.0, -1.0 / m]]),
        )
        # the same as floats, for foh_maps: (A by rows, B's rows)
        self.systems = {
            name: (tuple(a.ravel().tolist()), tuple(b.tolist()))
            for name, (a, b) in (("linear", self._linear), ("held", self._held))
        }
        self._cache: dict[tuple[str, float], tuple] = {}
        self.locked = 0  # +1 at the upper stop, -1 at the lower, 0 free
        self.impacts = 0

    def raw_force(self, x, deflection: float, deflection_rate: float) -> float:
        """F_g of the control law before saturation, N."""
        fb = self._feedback
        return fb[0] * deflection + fb[1] * deflection_rate + fb[2] * x[0] + fb[3] * x[1]

    def force(self, x, deflection: float, deflection_rate: float) -> float:
        """F_g after saturation, N."""
        limit = self.pma.force_limit
        return min(max(self.raw_force(x, deflection, deflection_rate), -limit), limit)

    def maps(self, system: str, tau: float):
        """:func:`foh_maps` of ``system`` ("linear" or "held") over tau, cached."""
        key = (system, tau)
        maps = self._cache.get(key)
        if maps is None:
            maps = foh_maps(*self.systems[system], tau)
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = maps
        return maps

    def _propagate(self, system, x, u0, u1, tau, cache=True):
        maps = self.maps(system, tau) if cache else foh_maps(*self.systems[system], tau)
        return _apply(maps, x, u0, u1)

    def stop_reaction(self, stroke: float, a_tip: float, f_g: float) -> float:
        """Force the stop exerts on a locked proof mass, N (R = m_p a_tip + k_p s + F_g)."""
        return self.pma.mass * a_tip + self.pma.stiffness * stroke + f_g

    def step(self, x, inputs, h: float, rates=None) -> np.ndarray:
        """Advance (s, s') by h; ``inputs`` = (a_tip, y, y') at the start, ``rates`` theirs."""
        limit = self.pma.force_limit
        x = [float(x[0]), float(x[1])]
        u0 = [float(v) for v in inputs]
        u1 = [0.0, 0.0, 0.0] if rates is None else [float(v) for v in rates]
        if not self.locked and abs(self.raw_force(x, u0[1], u0[2])) <= limit:
            saved = (self.locked, self.impacts)
            try:
                end = self._advance("linear", x, u0, u1, h, h)
            except ParameterError:
                # The unsaturated law's map over h overflows (a destabilising gain).
                # Take the substepped path below instead: it holds the clamped law
                # over each substep, an approximation that stays finite.
                end = None
            u_end = [u0[i] + u1[i] * h for i in range(3)]
            if end is not None and (
                self.locked or abs(self.raw_force(end, u_end[1], u_end[2])) <= limit
            ):
                return np.array(end)
            self.locked, self.impacts = saved  # the force saturates within the step: redo
        sub = h / self.SATURATED_SUBSTEPS
        for i in range(self.SATURATED_SUBSTEPS):
            u = [u0[j] + u1[j] * (i * sub) for j in range(3)]
            f_g = self.force(x, u[1], u[2])
            x = self._advance("held", x, [u[0], f_g], [u1[0], 0.0], sub, h, f_g)
        return np.array(x)

    def _advance(self, system, x, u0, u1, h, full_step, f_g=None):
        """Free motion under ``system`` for h (inputs u0 + u1 t), with end stops."""
        L = self.pma.stroke_limit
        remaining = h
        for _ in range(self.MAX_IMPACTS_PER_STEP):
            if self.locked:
                s_stop = self.locked * L
                if f_g is None:  # linear system: inputs (a_tip, y, y')
                    a_tip, force = u0[0], self.force((s_stop, 0.0), u0[1], u0[2])
                else:
                    a_tip, force = u0[0], f_g
                # Stay on the stop while it pushes (R has the sign opposite to the stop).
                if self.locked * self.stop_reaction(s_stop, a_tip, force) <= 0.0:
                    return [s_stop, 0.0]
                self.locked = 0
            end = self._propagate(system, x, u0, u1, remaining, cache=remaining == h)
            if abs(end[0]) <= L:
                return end
            # Locate the first crossing of |s| = L within (0, remaining].
            side = 1.0 if end[0] > 0 else -1.0
            lo, hi = 0.0, remaining
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if side * self._propagate(system, x, u0, u1, mid, cache=False)[0] > L:
                    hi = mid
                else:
                    lo = mid
                if hi - lo <= 1e-12 * full_step:
                    break
            at = self._propagate(system, x, u0, u1, hi, cache=False)
            self.impacts += 1
            rebound = -self.pma.restitution * at[1]
            x = [side * L, rebound]
            u0 = [u0[j] + u1[j] * hi for j in range(len(u0))]
            remaining -= hi
            if side * rebound >= 0.0:
                self.locked = int(side)
            if remaining <= 1e-12 * full_step:
                return x if not self.locked else [side * L, 0.0]
        # Too many impacts in one step (chatter): rest on the stop.
        self.locked = -1 if x[0] < 0.0 else 1
        return [self.locked * L, 0.0]

    def tip_force(self, x, a_tip: float, deflection: float, deflection_rate: float) -> float:
        """Force on the mast tip, N: k_p s + c_p s' + F_g, or -m_p a_tip when locked."""
        if self.locked:
            return -self.pma.mass * a_tip
        return (
            self.pma.stiffness * x[0]
            + self.pma.damping * x[1]
            + self.force(x, deflection, deflection_rate)
        )


# --- linear analysis and LQR design ---------------------------------------
SWAY_STATES = ("deflection", "deflection_rate", "stroke", "stroke_rate")


def sway_model(mast: LumpedMast, drive_mode: DriveMode, pma: ProofMass) -> StateSpace:
    """Sway subsystem with the proof mass, input F_g, open loop in F_g.

    States (y, y', s, s'); the rigid-body states drop out (the sway rows of
    the plant do not depend on them). Outputs: the states and F_tip.
    """
    plant = state_space(mast, drive_mode)
    iy, iyd = plant.states.index("deflection"), plant.states.index("deflection_rate")
    i_tip = plant.input_index("tip_force")
    # y'' row and tip acceleration row, restricted to (y, y') and F_tip.
    ydd = plant.A[iyd, [iy, iyd]], plant.B[iyd, i_tip]
    a_row = plant.output_index("tip_acceleration")
    atip = plant.C[a_row, [iy, iyd]], plant.D[a_row, i_tip]
    m, kp, cp = pma.mass, pma.stiffness, pma.damping
    # F_tip = kp s + cp s' + F_g
    ftip = np.array([0.0, 0.0, kp, cp]), 1.0
    A = np.zeros((4, 4))
    B = np.zeros((4, 1))
    A[0, 1] = 1.0
    A[1, :2] = ydd[0]
    A[1] += ydd[1] * ftip[0]
    B[1, 0] = ydd[1] * ftip[1]
    A[2, 3] = 1.0
    # s'' = -(F_tip)/m - a_tip, a_tip = atip_x @ (y, y') + atip_u F_tip
    a_x = np.concatenate([atip[0], [0.0, 0.0]]) + atip[1] * ftip[0]
    a_u = atip[1] * ftip[1]
    A[3] = -ftip[0] / m - a_x
    B[3, 0] = -ftip[1] / m - a_u
    C = np.vstack([np.eye(4), ftip[0]])
    D = np.array([[0.0], [0.0], [0.0], [0.0], [ftip[1]]])
    return StateSpace(A, B, C, D, SWAY_STATES, ("generator_force",), SWAY_STATES + ("tip_force",))


@dataclass(frozen=True)
class LqrWeights:
    """Weights of J = integral of (y/y_ref)^2 + (s/s_ref)^2 + (F_g/F_ref)^2 dt.

    Bryson's rule: each term is one when its variable reaches its scale.
    Defaults: 10 mm of sway, 0.05 m of stroke, 500 N of generator force, which
    keep the seed manoeuvre within 0.19 m of stroke and 210 N (README).
    """

    deflection_scale: float = 0.01
    stroke_scale: float = 0.05
    force_scale: float = 500.0


def lqr_gains(
    mast: LumpedMast, drive_mode: DriveMode, pma: ProofMass, weights: LqrWeights = LqrWeights()
) -> tuple[float, float, float, float]:
    """Full-state LQR gains K (F_g = -K x, x = (y, y', s, s')).

    Solves the continuous algebraic Riccati equation with scipy (the tests
    check the result against python-control's ``lqr``).
    """
    model = sway_model(mast, drive_mode, pma)
    Q = np.diag([1.0 / weights.deflection_scale**2, 0.0, 1.0 / weights.stroke_scale**2, 0.0])
    R = np.array([[1.0 / weights.force_scale**2]])
    P = scipy.linalg.solve_continuous_are(model.A, model.B, Q, R)
    k0, k1, k2, k3 = (float(k) for k in np.linalg.solve(R, model.B.T @ P).ravel())
    return k0, k1, k2, k3


def closed_loop_sway(mast: LumpedMast, drive_mode: DriveMode, pma: ProofMass) -> np.ndarray:
    """State matrix of the sway subsystem with the control law closed (limits inactive)."""
    model = sway_model(mast, drive_mode, pma)
    return model.A + model.B @ pma.feedback_row()[None, :]


def closed_loop(mast: LumpedMast, drive_mode: DriveMode, pma: ProofMass) -> StateSpace:
    """Linear closed loop plant + proof-mass actuator, limits inactive.

    States: the plant's (x_t, v_t, y, y') and (s, s'). Inputs: the plant's
    inputs except ``tip_force``. Outputs: the plant's outputs, then stroke,
    stroke rate, generator force and tip force.
    """
    plant = state_space(mast, drive_mode)
    i_tip = plant.input_index("tip_force")
    keep = [j for j in range(len(plant.inputs)) if j != i_tip]
    iy, iyd = plant.states.index("deflection"), plant.states.index("deflection_rate")
    n = len(plant.states)
    # Generator force and tip force as rows over the full state (z, s, s').
    g_row = np.zeros(n + 2)
    fb = pma.feedback_row()
    g_row[iy], g_row[iyd], g_row[n], g_row[n + 1] = fb
    ftip_row = g_row.copy()
    ftip_row[n] += pma.stiffness
    ftip_row[n + 1] += pma.damping
    b_tip = plant.B[:, i_tip]
    d_tip = plant.D[:, i_tip]
    A = np.zeros((n + 2, n + 2))
    A[:n, :n] = plant.A
    A[:n] += np.outer(b_tip, ftip_row)
    A[n, n + 1] = 1.0
    a_row = plant.output_index("tip_acceleration")
    a_tip_row = np.concatenate([plant.C[a_row], [0.0, 0.0]]) + plant.D[a_row, i_tip] * ftip_row
    A[n + 1] = -ftip_row / pma.mass - a_tip_row
    B = np.zeros((n + 2, len(keep)))
    B[:n] = plant.B[:, keep]
    B[n + 1] = -plant.D[a_row, keep]
    C = np.zeros((len(plant.outputs) + 4, n + 2))
    C[: len(plant.outputs), :n] = plant.C
    C[: len(plant.outputs)] += np.outer(d_tip, ftip_row)
    C[-4, n] = 1.0
    C[-3, n + 1] = 1.0
    C[-2] = g_row
    C[-1] = ftip_row
    D = np.zeros((len(plant.outputs) + 4, len(keep)))
    D[: len(plant.outputs)] = plant.D[:, keep]
    outputs = plant.outputs + ("stroke", "stroke_rate", "generator_force", "tip_force")
    return StateSpace(
        A,
        B,
        C,
        D,
        plant.states + ("stroke", "stroke_rate"),
        tuple(plant.inputs[j] for j in keep),
        outputs,
    )
