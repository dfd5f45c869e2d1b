r"""Continuous mast model: Euler-Bernoulli beam by assumed modes (Rayleigh-Ritz).

Work in progress towards the continuous plant (issue 6): the physics and its
checks are here; the FMU, the calibration table and the comparison are not
built yet.

Coordinates: the tractor position x_t, the rigid rotation theta of the mast
about its root (a rotational spring k_theta stands for the compliance of the
loading legs, mast root and rollers; theta is dropped for a clamped root),
and N bending coordinates q_n on cantilever mode shapes phi_n(z/L) of the
uniform beam. A point at height z moves with

.. math:: u(z, t) = x_t + z\,\theta + \sum_n \phi_n(z/L)\, q_n = b(z)^T r,
          \qquad r = (x_t, \theta, q_1, \dots, q_N).

Energies (physics notes, item 7: the strain energy is *plus* one half the
integral of EI w''^2):

.. math::

    T = \tfrac12 m_t \dot x_t^2 + \tfrac12 \int_0^L \rho A\, \dot u^2 dz
        + \tfrac12 M_c \dot u(h)^2 + \tfrac12 J_c \dot u'(h)^2

    V = \tfrac12 k_\theta \theta^2 + \tfrac12 \int_0^L EI\, (w'')^2 dz

with the payload and carriage M_c (rotary inertia J_c) at the fork height h,
which may be below the mast tip. Lagrange's equations give M r'' + C r' + K r
= f with

.. math::

    M = m_t e_0 e_0^T + \int_0^L \rho A\, b b^T dz + M_c\, b(h) b(h)^T
        + J_c\, b'(h) b'(h)^T, \qquad
    K_{\theta\theta} = k_\theta, \quad K_{mn} = \int_0^L EI\, \phi_m'' \phi_n'' dz.

The mode shapes are normalized on the *uniform* beam (integral of phi^2 over
[0, 1] is 1), so the tip mass and the steps of the beam still enter M and K
in full: nothing is assumed orthogonal. Integrals use Gauss-Legendre
quadrature on each beam section. Damping: the same ratio zeta on every mode of
the clamped-base system (modal damping), acting on the elastic coordinates
only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import scipy.linalg

from .parameters import ParameterError, check_nonnegative, check_positive


def _brentq(*args, **kwargs) -> float:
    """scipy.optimize.brentq, imported on first use: half a second of import (scipy.optimize)
    that a run of the lumped plant, which imports this module, never needs."""
    import scipy.optimize

    return scipy.optimize.brentq(*args, **kwargs)


#: Most modes of the Ritz basis: up to 32 the modes stay orthonormal to 1e-14 and a
#: uniform cantilever's frequencies exact to 1e-12 (tests/test_continuous.py).
MAX_MODES = 32


@cache
def cantilever_root(n: int) -> float:
    """beta_n L: the n-th root (n = 1, 2, ...) of cosh x cos x + 1 = 0.

    Found with scipy's brentq between (n - 1/2) pi -/+ 1/2... bracketed on
    [(n - 1) pi, n pi] where the function changes sign.
    """
    if n < 1:
        raise ValueError(f"mode number n = {n!r}: must be >= 1")

    def f(x):
        return math.cos(x) + 1.0 / math.cosh(x)  # same roots, bounded

    return _brentq(
        f, (n - 1) * math.pi + 1e-9, n * math.pi, xtol=1e-15, rtol=4 * np.finfo(float).eps
    )


def cantilever_modes(n_modes: int, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi_n(xi), phi_n'(xi), phi_n''(xi) for n = 1..n_modes, derivatives in xi.

    phi = cosh(b xi) - cos(b xi) - s (sinh(b xi) - sin(b xi)),
    s = (cosh b + cos b) / (sinh b + sin b), normalized so that the integral
    of phi^2 over [0, 1] is 1 (then |phi(1)| = 2). The hyperbolic parts are
    evaluated as exponentials with 1 - s computed without cancellation, which
    keeps full precision up to n = 32 (b about 99; orthonormal to 1e-14).
    """
    xi = np.asarray(xi, dtype=float)
    phis, d1s, d2s = [], [], []
    for n in range(1, n_modes + 1):
        b = cantilever_root(n)
        denom = math.sinh(b) + math.sin(b)
        s = (math.cosh(b) + math.cos(b)) / denom
        one_minus_s = (math.sin(b) - math.cos(b) - math.exp(-b)) / denom
        x = b * xi
        ep, em = np.exp(x - b) * math.exp(b), np.exp(-x)  # e^{x}, e^{-x}
        # cosh x - s sinh x = e^{x} (1 - s)/2 + e^{-x} (1 + s)/2 ; its derivative
        # sinh x - s cosh x = e^{x} (1 - s)/2 - e^{-x} (1 + s)/2.
        hyp = 0.5 * (ep * one_minus_s + em * (1.0 + s))
        dhyp = 0.5 * (ep * one_minus_s - em * (1.0 + s))
        phis.append(hyp - np.cos(x) + s * np.sin(x))
        d1s.append(b * (dhyp + np.sin(x) + s * np.cos(x)))
        d2s.append(b * b * (hyp + np.cos(x) - s * np.sin(x)))
    return np.array(phis), np.array(d1s), np.array(d2s)


@dataclass(frozen=True)
class BeamSection:
    """A length of the mast with uniform properties: [start, end] in m from the root."""

    start: float
    end: float
    bending_stiffness: float  # EI, N m^2
    mass_per_length: float  # rho A, kg/m

    def __post_init__(self):
        if not (self.end > self.start >= 0.0):
            raise ParameterError(
                f"beam section [{self.start!r}, {self.end!r}] m: needs 0 <= start < end"
            )
        check_positive("bending_stiffness", self.bending_stiffness, "N.m2")
        check_nonnegative("mass_per_length", self.mass_per_length, "kg/m")


@dataclass(frozen=True)
class ContinuousMast:
    """Mast as a stepped Euler-Bernoulli beam on a tractor.

    Parameters
    ----------
    sections : tuple of BeamSection
        Contiguous, from 0 to the mast height L.
    tractor_mass : float
        m_t, kg (tractor without the mast).
    carriage_mass : float
        M_c, kg: payload plus carriage, a point mass at ``fork_height``.
    fork_height : float
        h, m: 0 < h <= L.
    carriage_rotary_inertia : float
        J_c, kg m^2 about the horizontal axis through the carriage.
    root_stiffness : float
        k_theta, N m/rad; ``math.inf`` clamps the root.
    damping_ratio : float
        zeta of every elastic mode.
    n_modes : int
        N, 1 to 32.
    control_mass : float, optional
        m_c, kg: in acceleration drive mode the controller force F_c reaches
        the tractor through the drive as the added acceleration F_c / m_c.
        None: the rigid-body mass M_00 (the whole truck).
        :func:`reach_truck_mast` gives the lumped plant's tractor mass
        (tractor + (1 - f) mast), so that a controller gain and its
        corrective acceleration F_c / m_t mean the same on both plants.
    """

    sections: tuple[BeamSection, ...]
    tractor_mass: float
    carriage_mass: float
    fork_height: float
    carriage_rotary_inertia: float = 0.0
    root_stiffness: float = math.inf
    damping_ratio: float = 0.0
    n_modes: int = 4
    control_mass: float | None = None

    def __post_init__(self):
        if not self.sections:
            raise ParameterError("sections: the mast needs at least one beam section")
        for a, b in zip(self.sections[:-1], self.sections[1:]):
            if abs(a.end - b.start) > 1e-12:
                raise ParameterError(
                    f"beam sections must be contiguous: {a.end!r} m vs {b.start!r} m"
                )
        if self.sections[0].start != 0.0:
            raise ParameterError("the first beam section must start at the root (0 m)")
        check_nonnegative("tractor_mass", self.tractor_mass, "kg")
        check_nonnegative("carriage_mass", self.carriage_mass, "kg")
        check_nonnegative("carriage_rotary_inertia", self.carriage_rotary_inertia, "kg.m2")
        if self.control_mass is not None:
            check_positive("control_mass", self.control_mass, "kg")
        check_nonnegative("damping_ratio", self.damping_ratio)
        if not (0.0 < self.fork_height <= self.length + 1e-12):
            raise ParameterError(
                f"fork_height = {self.fork_height!r} m: must be in "
                f"(0, {self.length!r}] (the mast height)"
            )
        if not (isinstance(self.n_modes, int) and 1 <= self.n_modes <= MAX_MODES):
            raise ParameterError(f"n_modes = {self.n_modes!r}: must be an integer 1..{MAX_MODES}")
        if not (self.root_stiffness > 0.0):
            raise ParameterError(
                f"root_stiffness = {self.root_stiffness!r} N.m/rad: must be "
                "> 0 (inf clamps the root)"
            )

    @property
    def length(self) -> float:
        """Mast height L, m."""
        return self.sections[-1].end

    @property
    def clamped_root(self) -> bool:
        return math.isinf(self.root_stiffness)

    def _influence(self, z: np.ndarray):
        """b(z) and b'(z) over the coordinates (x_t, [theta], q_1..q_N)."""
        L = self.length
        phi, d1, _ = cantilever_modes(self.n_modes, z / L)
        rows = [np.ones_like(z)]
        drows = [np.zeros_like(z)]
        if not self.clamped_root:
            rows.append(z)
            drows.append(np.ones_like(z))
        return np.vstack(rows + list(phi)), np.vstack(drows + list(d1 / L))

    def matrices(
        self, quadrature_points: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, C, K in the coordinates (x_t, [theta], q_1..q_N).

        ``quadrature_points``: Gauss-Legendre points per beam section (default
        max(32, 4 N): mode N has about N/2 waves over the mast, and products of two
        such modes need about four points per wave; 32 points at 32 modes leave
        the mass matrix indefinite).
        """
        L, N = self.length, self.n_modes
        if quadrature_points is None:
            quadrature_points = max(32, 4 * N)
        nodes, weights = np.polynomial.legendre.leggauss(quadrature_points)
        n_rigid = 1 if self.clamped_root else 2
        size = n_rigid + N
        M = np.zeros((size, size))
        K = np.zeros((size, size))
        M[0, 0] += self.tractor_mass
        for sec in self.sections:
            half = 0.5 * (sec.end - sec.start)
            z = sec.start + half * (nodes + 1.0)
            w = half * weights
            b, _ = self._influence(z)
            M += (b * (sec.mass_per_length * w)) @ b.T
            _, _, d2 = cantilever_modes(N, z / L)
            curvature = d2 / L**2
            K[n_rigid:, n_rigid:] += (curvature * (sec.bending_stiffness * w)) @ curvature.T
        bh, dbh = self._influence(np.array([self.fork_height]))
        M += self.carriage_mass * (bh @ bh.T) + self.carriage_rotary_inertia * (dbh @ dbh.T)
        if not self.clamped_root:
            K[1, 1] += self.root_stiffness
        C = self._modal_damping(M, K, n_rigid)
        return M, C, K

    def _modal_damping(self, M, K, n_rigid):
        """zeta on every mode of the clamped-base (tractor held) system."""
        if self.damping_ratio == 0.0:
            return np.zeros_like(M)
        Me, Ke = M[1:, 1:], K[1:, 1:]
        w2, V = scipy.linalg.eigh(Ke, Me)  # mass-normalized: V^T Me V = I
        omega = np.sqrt(np.maximum(w2, 0.0))
        Ce = Me @ V @ np.diag(2.0 * self.damping_ratio * omega) @ V.T @ Me
        C = np.zeros_like(M)
        C[1:, 1:] = Ce
        return C

    def clamped_frequencies(self) -> np.ndarray:
        """Natural frequencies with the tractor held (base fixed), Hz, ascending."""
        M, _, K = self.matrices()
        w2 = scipy.linalg.eigh(K[1:, 1:], M[1:, 1:], eigvals_only=True)
        return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * math.pi)


def uniform_cantilever(
    length: float,
    bending_stiffness: float,
    mass_per_length: float,
    tip_mass: float = 0.0,
    n_modes: int = 4,
) -> ContinuousMast:
    """A uniform clamped beam with an optional tip mass (for checks)."""
    return ContinuousMast(
        sections=(BeamSection(0.0, length, bending_stiffness, mass_per_length),),
        tractor_mass=0.0,
        carriage_mass=tip_mass,
        fork_height=length,
        n_modes=n_modes,
    )


def tip_mass_frequency_root(mass_ratio: float, n: int = 1) -> float:
    """x = beta L of a uniform cantilever with tip mass ratio mu = M / (rho A L).

    The n-th root of 1 + cos x cosh x + mu x (cos x sinh x - sin x cosh x) = 0,
    divided through by cosh x so that it stays bounded; bracketed between the
    roots of the clamped-pinned limit and the cantilever's.
    """
    mu = check_nonnegative("mass_ratio", mass_ratio)

    def f(x):
        return (
            1.0 / math.cosh(x) + math.cos(x) + mu * x * (math.cos(x) * math.tanh(x) - math.sin(x))
        )

    # The root lies below the cantilever's n-th root and above the (n-1)-th root of
    # the infinite-tip-mass limit tan x = tanh x, i.e. above (n - 3/4) pi ... (n-1) pi.
    hi = cantilever_root(n)
    lo = max((n - 1) * math.pi + 1e-6, 1e-6)
    grid = np.linspace(lo, hi, 2001)
    values = [f(x) for x in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:]):
        if fa == 0.0:
            return a
        if fa * fb < 0.0:
            return _brentq(f, a, b, xtol=1e-14)
    raise ValueError(f"no root found for mass_ratio = {mu!r}, n = {n}")


#: Clearance from the forks to the mast tip, m (the seed's mast is 366 in high at
#: its full extension for a fork height of 360 in).
TIP_CLEARANCE = 6 * 0.0254


def reach_truck_mast(
    fork_height: float,
    payload_mass: float,
    truck=None,
    root_stiffness: float = math.inf,
    damping_ratio: float = 0.0,
    n_modes: int = 4,
    carriage_rotary_inertia: float = 0.0,
) -> ContinuousMast:
    """The seed's three-telescope mast, extended for a fork height.

    Overlap assumptions (the seed gives none):

    * the mast tip is :data:`TIP_CLEARANCE` above the forks, never below the
      top of the bottom section (153 in);
    * the bottom section (C-channel) is always fully exposed; the middle and
      top sections extend equally, each at most its own length (106.5 in);
    * each exposed length bends with its own section's EI (Table A1) only:
      the stiffening where a section overlaps the one below is neglected;
    * the mast's mass (Table A1) is spread uniformly over its current height.

    The payload and carriage (with the script's 115 kg) are a point mass at
    the fork height; the tractor carries no part of the mast. The controller
    force's mass ``control_mass`` is the lumped plant's tractor mass
    (``truck.lumped_tractor_mass``): a drive adds the same corrective
    acceleration F_c / m_t to the tractor whichever plant stands behind it.
    """
    from .parameters import TruckParameters

    truck = TruckParameters() if truck is None else truck
    check_positive("fork_height", fork_height, "m")
    (l1, l2, l3), (i1, i2, i3) = truck.telescope_lengths, truck.telescope_second_moments
    E = truck.youngs_modulus
    height = max(fork_height + TIP_CLEARANCE, l1)
    if height > l1 + l2 + l3 + 1e-12:
        raise ParameterError(
            f"fork_height = {fork_height!r} m: above the mast's reach "
            f"({l1 + l2 + l3 - TIP_CLEARANCE:.3f} m)"
        )
    extension = 0.5 * (height - l1)
    rho_a = truck.mast_mass / height
    bounds = [(0.0, l1, E * i1)]
    if extension > 0.0:
        bounds += [(l1, l1 + extension, E * i2), (l1 + extension, height, E * i3)]
    sections = tuple(BeamSection(a, b, ei, rho_a) for a, b, ei in bounds)
    return ContinuousMast(
        sections=sections,
        tractor_mass=truck.tractor_mass,
        carriage_mass=payload_mass + truck.carriage_mass,
        fork_height=min(fork_height, height),
        root_stiffness=root_stiffness,
        damping_ratio=damping_ratio,
        n_modes=n_modes,
        carriage_rotary_inertia=carriage_rotary_inertia,
        control_mass=truck.lumped_tractor_mass,
    )


def calibrate_root_stiffness(
    point, truck=None, n_modes: int = 4, carriage_rotary_inertia: float = 0.0
) -> float:
    """Root stiffness k_theta (N m/rad) that puts the first clamped frequency at f_n.

    ``point`` is an operating point (:class:`mastsway.parameters.OperatingPoint`,
    e.g. a Table A2 row or one from :mod:`mastsway.schedule`); the mast is
    built as :func:`reach_truck_mast` builds it with ``n_modes`` and
    ``carriage_rotary_inertia``. Raises ParameterError if even a clamped root
    is too soft.
    """

    def mismatch(log_k):
        mast = reach_truck_mast(
            point.fork_height,
            point.load,
            truck,
            math.exp(log_k),
            n_modes=n_modes,
            carriage_rotary_inertia=carriage_rotary_inertia,
        )
        return mast.clamped_frequencies()[0] - point.natural_frequency

    clamped = reach_truck_mast(
        point.fork_height,
        point.load,
        truck,
        n_modes=n_modes,
        carriage_rotary_inertia=carriage_rotary_inertia,
    )
    if clamped.clamped_frequencies()[0] < point.natural_frequency:
        raise ParameterError(
            f"{point.name}: even with a rigid root the mast's first frequency, "
            f"{clamped.clamped_frequencies()[0]:.4g} Hz, is below the target "
            f"{point.natural_frequency:.4g} Hz; no root stiffness reaches it (are the mast, "
            "carriage or payload masses, or carriage_rotary_inertia, too large?)"
        )
    return math.exp(_brentq(mismatch, math.log(1e2), math.log(1e12), xtol=1e-12))


# --- state space, in the same signals as the lumped plant --------------------------
#: Outputs of the continuous plant: the lumped plant's (tip = mast tip, z = L; the
#: carriage at z = fork height), the root rotation and the first modal coordinates.
N_MODAL_OUTPUTS = 3


def continuous_outputs() -> tuple[str, ...]:
    from .lumped import OUTPUTS

    return (
        OUTPUTS
        + ("root_rotation",)
        + tuple(f"modal_coordinate_{i}" for i in range(1, N_MODAL_OUTPUTS + 1))
    )


def state_space(mast: ContinuousMast, drive_mode):
    r"""Linear model with the lumped plant's inputs and :func:`continuous_outputs`.

    Coordinates r = (x_t, r_e), r_e = ([theta], q); states (x_t, v_t, r_e, r_e').
    Force mode: M r'' + C r' + K r = e_0 (F_d + F_c) + b(L) F_tip. Acceleration
    mode: the drive prescribes the tractor's motion,

    .. math:: \ddot x_t = a_d + F_c / m_c,

    with m_c the mast's ``control_mass`` (as in the lumped plant, where the
    controller force adds F_c / m_t), and the elastic coordinates obey
    M_ee r_e'' + C_ee r_e' + K_ee r_e = -M_e0 x_t'' + b_e(L) F_tip; the drive
    delivers M_00 x_t'' + M_0e r_e'' - F_c.
    """
    from .lumped import INPUTS, DriveMode, StateSpace

    M, C, K = mast.matrices()
    n = M.shape[0]
    ne = n - 1
    b_tip, _ = mast._influence(np.array([mast.length]))
    b_car, _ = mast._influence(np.array([mast.fork_height]))
    b_tip, b_car = b_tip[:, 0], b_car[:, 0]
    # accelerations r'' = P z + Q u over states z = (x_t, v_t, r_e, r_e') and inputs u
    ns = 2 + 2 * ne
    P = np.zeros((n, ns))
    Q = np.zeros((n, 4))
    i_fd, i_ad, i_fc, i_ft = (
        INPUTS.index(s)
        for s in ("drive_force", "drive_acceleration", "tractor_control_force", "tip_force")
    )
    pos_e = slice(2, 2 + ne)
    vel_e = slice(2 + ne, ns)
    drive_force_x = np.zeros(ns)
    drive_force_u = np.zeros(4)
    if DriveMode(drive_mode) is DriveMode.FORCE:
        Minv = np.linalg.inv(M)
        # rigid coordinate x_t has no stiffness or damping
        P[:, pos_e] = -Minv[:, 1:] @ K[1:, 1:] if ne else 0.0
        P[:, vel_e] = -Minv[:, 1:] @ C[1:, 1:] if ne else 0.0
        Q[:, i_fd] = Minv[:, 0]
        Q[:, i_fc] = Minv[:, 0]
        Q[:, i_ft] = Minv @ b_tip
        drive_force_u[i_fd] = 1.0
    else:
        Mee_inv = np.linalg.inv(M[1:, 1:])
        m00 = M[0, 0]
        m_c = m00 if mast.control_mass is None else mast.control_mass
        # x_t'' = a_d + F_c / m_c
        Q[0, i_ad] = 1.0
        Q[0, i_fc] = 1.0 / m_c
        P[1:, pos_e] = -Mee_inv @ K[1:, 1:]
        P[1:, vel_e] = -Mee_inv @ C[1:, 1:]
        Q[1:, :] = -np.outer(Mee_inv @ M[1:, 0], Q[0, :])
        Q[1:, i_ft] += Mee_inv @ b_tip[1:]
        # drive force: M_00 x_t'' + M_0e r_e'' - F_c
        drive_force_x = M[0, 1:] @ P[1:, :]
        drive_force_u = m00 * Q[0, :] + M[0, 1:] @ Q[1:, :]
        drive_force_u[i_fc] -= 1.0
    A = np.zeros((ns, ns))
    B = np.zeros((ns, 4))
    A[0, 1] = 1.0
    A[1], B[1] = P[0], Q[0]
    A[pos_e, vel_e] = np.eye(ne)
    A[vel_e], B[vel_e] = P[1:], Q[1:]

    def position(b):  # b . r over states
        row = np.zeros(ns)
        row[0] = b[0]
        row[pos_e] = b[1:]
        return row

    def velocity(b):
        row = np.zeros(ns)
        row[1] = b[0]
        row[vel_e] = b[1:]
        return row

    def acceleration(b):
        return b @ P, b @ Q

    e_t = np.zeros(n)
    e_t[0] = 1.0
    rows, feed = [], []

    def out(x_row, u_row=None):
        rows.append(x_row)
        feed.append(np.zeros(4) if u_row is None else u_row)

    rel_tip, rel_car = b_tip - e_t, b_car - e_t
    out(position(e_t))
    out(velocity(e_t))
    out(*acceleration(e_t))
    out(position(b_tip))
    out(velocity(b_tip))
    out(*acceleration(b_tip))
    out(position(rel_tip))
    out(velocity(rel_tip))
    out(drive_force_x, drive_force_u)
    out(position(b_car))
    out(velocity(b_car))
    out(*acceleration(b_car))
    out(position(rel_car))
    theta = np.zeros(n)
    if not mast.clamped_root:
        theta[1] = 1.0
    out(position(theta))
    n_rigid = 1 if mast.clamped_root else 2
    for i in range(N_MODAL_OUTPUTS):
        e = np.zeros(n)
        if n_rigid + i < n:
            e[n_rigid + i] = 1.0
        out(position(e))
    states = (
        ("tractor_position", "tractor_velocity")
        + tuple(f"r{i}" for i in range(1, ne + 1))
        + tuple(f"r{i}_rate" for i in range(1, ne + 1))
    )
    return StateSpace(A, B, np.array(rows), np.array(feed), states, INPUTS, continuous_outputs())


def in_order_quadratic(rows, v) -> float:
    r"""v^T Q v as :math:`\sum_i v_i \sum_j Q_{ij} v_j`, every sum from its first term.

    On Python floats, each inner sum starting at 0 and the outer one too, so that the
    continuous plant's native step (fmu_src/continuous_plant/native_continuous_plant.c)
    computes it with the same operations, to the bit; numpy's product sums in an order
    of its own. ``rows`` are Q's rows (sequences of float), ``v`` a sequence of float.
    """
    total = 0.0
    for row, vi in zip(rows, v):
        s = 0.0
        for a, b in zip(row, v):
            s += a * b
        total += vi * s
    return total


def energy_and_momentum(mast: ContinuousMast, state, M=None, K=None):
    r"""Mechanical energy (J) and momentum (kg m/s) for a state (x_t, v_t, r_e, r_e').

    With the coordinates :math:`r = (x_t, r_e)` and their rates :math:`v = (v_t, r_e')`,

    .. math::

        E = \tfrac12 v^T M v + \tfrac12 r^T K r, \qquad p = M_{0\cdot} v

    (:math:`M_{0\cdot} v`: the generalized momentum of the tractor coordinate, the
    truck's total momentum). The sums are taken in order
    (:func:`in_order_quadratic`; p from its first term), as the plant's native step
    takes them. ``M`` and ``K`` (arrays, or lists of rows) default to
    ``mast.matrices()``.
    """
    if M is None or K is None:
        M, _, K = mast.matrices()
    m_rows = M.tolist() if isinstance(M, np.ndarray) else M
    k_rows = K.tolist() if isinstance(K, np.ndarray) else K
    x = state.tolist() if isinstance(state, np.ndarray) else [float(s) for s in state]
    ne = len(m_rows) - 1
    r = [x[0], *x[2 : 2 + ne]]
    v = [x[1], *x[2 + ne : 2 + 2 * ne]]
    energy = 0.5 * in_order_quadratic(m_rows, v) + 0.5 * in_order_quadratic(k_rows, r)
    momentum = 0.0
    for a, b in zip(m_rows[0], v):
        momentum += a * b
    return energy, momentum
