"""The electronic dashpot: sway damping through the traction drive.

The controller measures the tractor and mast-tip velocities and commands the
drive to add the force

.. math:: F_c = g\\,(v_{tip} - v_t) = g\\,\\dot y

on the tractor, limited to |F_c| <= F_max and delayed by the drive's
first-order lag tau (tau F_c' + F_c = F_cmd).

Sign (physics notes, item 1): in the relative coordinate of
:mod:`mastsway.lumped`, ``y'' = ... - a_t``, and F_c raises a_t by F_c / m_t in
both drive modes, so the ideal closed loop is

.. math:: \\ddot y + \\left(2\\zeta\\omega + \\frac{g}{m_t}\\right)\\dot y + \\omega^2 y = \\ldots

and g > 0 *adds* damping: zeta_cl = zeta + g / (2 m_t omega). The seed's
F_g = -k_v (v_m - v_t) is g < 0, which removes damping and makes the sway
unstable once |g| / m_t exceeds 2 zeta omega. The seed's default gain
k_v = 5000 N s/m, with the corrected sign, is this module's default.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .lumped import DriveMode, LumpedMast, StateSpace, state_space, sway_mode
from .parameters import check_finite, check_nonnegative, check_positive

#: Default gain: the seed's k_v = 5000 N s/m (its script), with the damping sign.
DEFAULT_GAIN = 5000.0
#: Default force limit, N: 5 kN, about 0.15 g on the 3.45 t truck, a drive's
#: short-time traction reserve; the seed's manoeuvre needs at most about 1 kN.
DEFAULT_FORCE_LIMIT = 5000.0


@dataclass(frozen=True)
class Dashpot:
    """Parameters of the electronic dashpot.

    Parameters
    ----------
    gain : float
        g, N s/m. Positive adds damping; negative is the seed's sign.
    force_limit : float
        F_max > 0, N: the drive's force is limited to +-F_max.
    lag_time_constant : float
        tau >= 0, s: first-order drive lag; 0 is an ideal drive.
    """

    gain: float = DEFAULT_GAIN
    force_limit: float = DEFAULT_FORCE_LIMIT
    lag_time_constant: float = 0.0

    def __post_init__(self):
        check_finite("gain", self.gain, "N.s/m")
        check_positive("force_limit", self.force_limit, "N")
        check_nonnegative("lag_time_constant", self.lag_time_constant, "s")

    def command(self, tractor_velocity: float, tip_velocity: float, offset: float = 0.0) -> float:
        """Saturated force command clip(g (v_tip - v_t) + r, -F_max, F_max), N; r is
        the impulse return's ``offset`` (:class:`ImpulseReturn`; 0 without it)."""
        raw = self.gain * (tip_velocity - tractor_velocity)
        return min(max(raw + offset, -self.force_limit), self.force_limit)

    def lag_step(
        self, force: float, command: float, step_size: float, command_end: float | None = None
    ) -> float:
        """Drive force after ``step_size``, exact for the lag.

        With the command held (``command_end`` None):

        .. math:: F(t+h) = F_{cmd} + (F(t) - F_{cmd})\\, e^{-h/\\tau}

        With the command ramping linearly from ``command`` (c0) to
        ``command_end`` (rate c1 = (c_end - c0) / h):

        .. math:: F(t+h) = c_0 + c_1 (h - \\tau) + (F(t) - c_0 + c_1 \\tau)\\, e^{-h/\\tau}

        F(t) and the commands lie within the limits, so the result does too
        (clipped against rounding).
        """
        end = command if command_end is None else command_end
        if self.lag_time_constant == 0.0:
            return end
        tau, h = self.lag_time_constant, step_size
        decay = math.exp(-h / tau)
        rate = (end - command) / h
        value = command + rate * (h - tau) + (force - command + rate * tau) * decay
        return min(max(value, -self.force_limit), self.force_limit)


#: Default frequency of the impulse return, Hz (:class:`ImpulseReturn`): its four
#: poles at -2 pi 0.5 rad/s give back a clipped impulse within about 3 s, with a return
#: force of 0.1-0.2 m/s^2 times m_t after the harsh manoeuvre (the FMU's README).
DEFAULT_RETURN_FREQUENCY = 0.5


@dataclass(frozen=True)
class ImpulseReturn:
    """The dashpot's impulse return: what the force limit withheld, given back smoothly.

    Unclipped, the linear law F = g y' has no net effect on a truck that ends at
    rest: its impulse is g (y_end - y_0) = 0 and the position it adds is
    (g/m_t) int y dt = 0 (the sway's DC gain). The limit breaks both: the truck
    would roll on, or stand displaced, after a stop. The return keeps the excess
    J = int (F_cmd - g y') dt (N s: the impulse the limit and the return have
    added beyond the linear law) and its integral S = int J dt (N s^2), J/m_t and
    S/m_t being the velocity and the position they gave a rigid truck, and adds r
    to the command, F_cmd = clip(g y' + r, -F_max, F_max), with

    .. math:: \\ddot r = -(\\omega^4 S + 4 \\omega^3 J + 6 \\omega^2 r + 4 \\omega \\dot r),
        \\qquad \\dot J = F_{cmd} - g \\dot y, \\quad \\dot S = J

    Unclipped, F_cmd - g y' = r = S'', so S obeys (s + omega)^4 S = 0: J and S
    return to zero on four poles at -omega (omega = 2 pi ``frequency``), and r,
    the output of a double integrator, starts with zero slope: a smooth force,
    which the damped sway hardly notices. Clipped, J and S count what the limit
    withheld (the loop is the controller's own: the plant is not in it). While
    the limit never acts nothing is added: J, S and r stay exactly 0.

    Discrete form (the FMU): r is held over each step (r at the step's start
    enters the command at its start and at its end), and the state
    z = (S, J, r, r') is advanced exactly for the excess d = F_cmd - g y' ramping
    from its value at the step's start, d0, to the end's, d1:
    z(t + h) = Phi z + G0 d0 + G1 d1 (:meth:`matrices`, :func:`return_step`).

    On estimated velocities (an observer's) the linear law's own impulse
    g int (v_tip - v_t) dt need not vanish: the estimates' difference does not
    integrate to the estimated deflection, whose corrections jump y and y'
    apart. With ``deflection_reference`` the linear law's impulse is counted as
    g times the change of a deflection signal y (the observer's estimate), so

    .. math:: J = \\int F_{cmd}\\,dt - g\\,(y - y_0)

    and the return drives the whole commanded impulse to g (y_end - y_0), about
    0 at rest, whatever the estimates' integral: the truck ends at rest. Over a
    step the law's share is g (y_k - y_{k-1}) / h, the deflection's change over
    the step before (y known at the steps' starts only; the sum telescopes), so
    d0 = F_cmd(t) - g (y_k - y_{k-1}) / h and likewise d1 with F_cmd(t + h).
    The return then acts also while the limit does not, by what the estimates
    leave (about 1e-4 m of deflection over a manoeuvre, a few newtons).

    Parameters
    ----------
    frequency : float
        omega / (2 pi) > 0, Hz.
    deflection_reference : bool
        Count the linear law's impulse from a deflection signal (above) instead
        of from the velocities the law acts on.
    """

    frequency: float = DEFAULT_RETURN_FREQUENCY
    deflection_reference: bool = False

    def __post_init__(self):
        check_positive("return_frequency", self.frequency, "Hz")

    def system(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of z' = A z + b d, z = (S, J, r, r')."""
        w = 2.0 * math.pi * self.frequency
        A = np.zeros((4, 4))
        A[0, 1] = 1.0
        A[2, 3] = 1.0
        A[3] = [-(w**4), -4.0 * w**3, -6.0 * w**2, -4.0 * w]
        return A, np.array([0.0, 1.0, 0.0, 0.0])

    def matrices(self, step_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, G0, G1) for a step of ``step_size`` s with d ramping from d0 to d1.

        The blocks of expm(M h), M = [[A, b, 0], [0, 0, 1], [0, 0, 0]] (the ramp's
        value and slope as two more states): z(h) = Phi z + Gv d0 + Gs (d1 - d0) / h,
        so G0 = Gv - Gs / h and G1 = Gs / h (scipy's matrix exponential).
        """
        from scipy.linalg import expm

        A, b = self.system()
        h = step_size
        M = np.zeros((6, 6))
        M[:4, :4] = A
        M[:4, 4] = b
        M[4, 5] = 1.0
        E = expm(M * h)
        phi, gv, gs = E[:4, :4], E[:4, 4], E[:4, 5]
        return phi, gv - gs / h, gs / h


def return_step(z, d0: float, d1: float, phi, g0, g1) -> list[float]:
    """z(t + h) = Phi z + G0 d0 + G1 d1 in plain floats, each row summed left to right.

    The native step (``fmu_src/dashpot/native_dashpot.c``) sums in this order, so
    that both give the same bits. ``phi`` is indexable as phi[i][j] (rows of
    floats), ``g0`` and ``g1`` as sequences of 4.
    """
    out = []
    for i in range(4):
        row = phi[i]
        v = row[0] * z[0]
        v = v + row[1] * z[1]
        v = v + row[2] * z[2]
        v = v + row[3] * z[3]
        v = v + g0[i] * d0
        v = v + g1[i] * d1
        out.append(v)
    return out


def ideal_sway_damping(mast: LumpedMast, drive_mode: DriveMode, gain: float) -> float:
    """Damping ratio of the sway mode with an ideal dashpot (no lag, no limit).

    .. math:: \\zeta_{cl} = \\zeta + \\frac{g}{2 m_t \\omega}

    with omega and zeta of :func:`mastsway.lumped.sway_mode` (the dashpot does
    not change the stiffness term).
    """
    omega, zeta = sway_mode(mast, drive_mode)
    return zeta + gain / (2.0 * mast.tractor_mass * omega)


def closed_loop(mast: LumpedMast, drive_mode: DriveMode, dashpot: Dashpot) -> StateSpace:
    """Linear closed loop plant + dashpot, limits inactive.

    States: the plant's (x_t, v_t, y, y') and, with a lag, the drive force F_c.
    Inputs: the plant's inputs except ``tractor_control_force``. Outputs: the
    plant's outputs and ``tractor_control_force``.
    """
    plant = state_space(mast, drive_mode)
    i_c = plant.input_index("tractor_control_force")
    keep = [j for j in range(len(plant.inputs)) if j != i_c]
    b_c = plant.B[:, i_c]
    d_c = plant.D[:, i_c]
    # F_cmd = g y' = g * (row selecting y' from the state)
    k_row = np.zeros(4)
    k_row[plant.states.index("deflection_rate")] = dashpot.gain
    if dashpot.lag_time_constant == 0.0:
        A = plant.A + np.outer(b_c, k_row)
        B = plant.B[:, keep]
        C = np.vstack([plant.C + np.outer(d_c, k_row), k_row])
        D = np.vstack([plant.D[:, keep], np.zeros(len(keep))])
        states = plant.states
    else:
        tau = dashpot.lag_time_constant
        A = np.zeros((5, 5))
        A[:4, :4] = plant.A
        A[:4, 4] = b_c
        A[4, :4] = k_row / tau
        A[4, 4] = -1.0 / tau
        B = np.vstack([plant.B[:, keep], np.zeros(len(keep))])
        C = np.zeros((len(plant.outputs) + 1, 5))
        C[:-1, :4] = plant.C
        C[:-1, 4] = d_c
        C[-1, 4] = 1.0
        D = np.vstack([plant.D[:, keep], np.zeros(len(keep))])
        states = plant.states + ("tractor_control_force",)
    inputs = tuple(plant.inputs[j] for j in keep)
    return StateSpace(A, B, C, D, states, inputs, plant.outputs + ("tractor_control_force",))


# --- design: the gain that damps the sway most, for a given drive lag ---------------
#: Drive lag the scheduled dashpot is designed for by default, s (a traction
#: drive's current and speed loops; the lag the benchmark's robustness study
#: varies from 40 to 120 ms around).
DEFAULT_DESIGN_LAG = 0.08
#: Default limit of the corrective acceleration F_c / m_t, m/s^2: a tenth of the
#: traction a reach truck's drive can add on a dry floor, and what the seed's
#: manoeuvre itself commands (0.5 m/s^2).
DEFAULT_ACCELERATION_LIMIT = 0.5


@dataclass(frozen=True)
class DashpotDesign:
    """The best-damping dashpot for one plant and drive lag.

    Attributes
    ----------
    gain : float
        g, N s/m, maximising the damping ratio of the closed loop's slowest-
        damped oscillatory pole pair.
    damping_ratio : float
        That damping ratio, 1.
    pole_frequency : float
        Undamped natural frequency of that pole pair, Hz (the closed-loop sway
        mode an input shaper should be tuned to).
    """

    gain: float
    damping_ratio: float
    pole_frequency: float


def sway_poles(mast: LumpedMast, drive_mode: DriveMode, gain: float, lag: float) -> np.ndarray:
    """Poles of the linear closed loop plant + dashpot (limit inactive), 1/s.

    The eigenvalues of :func:`closed_loop`'s A matrix. In acceleration mode
    the sway part is the cubic

    .. math:: (s^2 + 2\\zeta\\omega s + \\omega^2)(\\tau s + 1) + \\frac{g}{m_t} s = 0

    (with the double pole of the rigid truck at 0 besides).
    """
    model = closed_loop(mast, drive_mode, Dashpot(gain, 1e30, lag))
    return np.linalg.eigvals(model.A)


def oscillatory_damping(poles: np.ndarray) -> tuple[float, float]:
    """(damping ratio, |pole| rad/s) of the least-damped oscillatory pole.

    (1.0, nan) if no pole has an imaginary part (every sway mode overdamped).
    """
    poles = np.asarray(poles)
    osc = poles[np.abs(poles.imag) > 1e-9 * np.maximum(1.0, np.abs(poles))]
    if osc.size == 0:
        return 1.0, math.nan
    ratios = -osc.real / np.abs(osc)
    i = int(np.argmin(ratios))
    return float(ratios[i]), float(np.abs(osc[i]))


#: The designs :func:`best_gain` found in this process: key (:func:`_design_key`) ->
#: design, the oldest dropped beyond :data:`DESIGN_CACHE_SIZE`.
_DESIGNS: OrderedDict[tuple, DashpotDesign] = OrderedDict()
_DESIGNS_LOCK = threading.Lock()
#: Designs :func:`best_gain` keeps per process (a study's worker meets each operating
#: point of a grid or Table A2 again and again; a random point once).
DESIGN_CACHE_SIZE = 4096
#: Normalised gains x = g / (m_t omega) :func:`best_gain` scans: 241, logarithmic.
SCAN = np.geomspace(1e-3, 1e3, 241)
#: How far below the scan's best damping ratio (computed for all gains at once, to
#: about 1e-12) a scan point is computed again on its own before the best is taken
#: (:func:`best_gain`).
SCAN_MARGIN = 1e-6


def _design_key(mast: LumpedMast, drive_mode: DriveMode, lag: float) -> tuple:
    """Everything :func:`best_gain`'s result depends on, exactly: the bit patterns of
    the plant's four parameters and of the lag (``float.hex``: -0.0 is not 0.0, each
    NaN is itself), and the drive mode."""
    return (
        *(float(v).hex() for v in (mast.tractor_mass, mast.tip_mass, mast.stiffness)),
        float(mast.damping).hex(),
        int(drive_mode),
        float(lag).hex(),
        type(mast).__qualname__,
    )


def best_gain(mast: LumpedMast, drive_mode: DriveMode, lag: float) -> DashpotDesign:
    """The gain that maximises the closed-loop sway damping with drive lag ``lag``.

    The damping ratio of the least-damped oscillatory pole is scanned over
    normalised gains x = g / (m_t omega) from 1e-3 to 1e3 (241 points,
    logarithmic, :data:`SCAN`; the ideal drive gives zeta_cl = zeta + x/2), and the
    best scan point is refined by Brent's method between its neighbours
    (:func:`_brent_max`, relative gain tolerance 1e-6; written here rather
    than taken from :func:`scipy.optimize.minimize_scalar` because importing
    scipy.optimize costs 0.3 s of CPU in every process that designs a dashpot,
    a third of a ``cosim run``'s budget; ``tests/test_dashpot.py`` holds it to
    minimize_scalar's answer).

    How it is computed, for speed, without changing the result: the scan's 241
    closed loops go to one batched :func:`numpy.linalg.eigvals` (LAPACK's geev
    for each, as one call for each would), their damping ratios computed together;
    every scan point within :data:`SCAN_MARGIN` of the best is then computed again
    on its own as the search computes a point, and the first best of those is the
    scan's best. A design is kept per process (up to :data:`DESIGN_CACHE_SIZE`),
    keyed by everything it depends on (the plant's k, c, m_t, m_tip and the lag to
    the bit, and the drive mode: :func:`_design_key`): the design of a point met
    again is the one computed the first time, the same numbers as computing it
    afresh (``tests/test_dashpot.py``; :func:`search_best_gain` computes it
    afresh).

    Parameters
    ----------
    mast : LumpedMast
        The plant the dashpot is designed for.
    drive_mode : DriveMode
        Its drive mode.
    lag : float
        tau > 0, s: the drive lag designed for. With an ideal drive (tau = 0)
        the damping grows with g until the sway is overdamped and there is no
        best gain.

    Raises
    ------
    ParameterError
        If ``lag`` is not finite and > 0.
    """
    check_positive("design_lag_time_constant", lag, "s")
    try:
        key = _design_key(mast, drive_mode, lag)
    except (TypeError, ValueError, AttributeError, OverflowError):  # not plain numbers
        return search_best_gain(mast, drive_mode, lag)
    with _DESIGNS_LOCK:
        design = _DESIGNS.get(key)
        if design is not None:
            _DESIGNS.move_to_end(key)
            return design
    design = search_best_gain(mast, drive_mode, lag)
    with _DESIGNS_LOCK:
        _DESIGNS[key] = design  # frozen: every caller may share it
        while len(_DESIGNS) > DESIGN_CACHE_SIZE:
            _DESIGNS.popitem(last=False)
    return design


def search_best_gain(mast: LumpedMast, drive_mode: DriveMode, lag: float) -> DashpotDesign:
    """:func:`best_gain` computed afresh, without its cache."""
    check_positive("design_lag_time_constant", lag, "s")
    omega, _ = sway_mode(mast, drive_mode)
    scale = mast.tractor_mass * omega
    # the closed loop's A is affine in the gain: A(g) = A(0) + g (A(1) - A(0))
    a0 = closed_loop(mast, drive_mode, Dashpot(0.0, 1e30, lag)).A
    da = closed_loop(mast, drive_mode, Dashpot(1.0, 1e30, lag)).A - a0

    def damping(x):
        return oscillatory_damping(np.linalg.eigvals(a0 + (x * scale) * da))[0]

    xs = SCAN
    scanned, doubtful = _scan_damping(a0, da, xs * scale)
    best = np.nanmax(scanned) if np.isfinite(scanned).any() else math.nan
    if math.isfinite(best):
        near = np.flatnonzero((scanned >= best - SCAN_MARGIN) | doubtful)
    else:  # nothing finite to compare: every point on its own
        near = np.arange(len(xs))
    exact = [damping(xs[i]) for i in near]
    j = int(np.argmax(exact))
    k, zeta_k = int(near[j]), exact[j]
    lo, hi = xs[max(k - 1, 0)], xs[min(k + 1, len(xs) - 1)]
    logx, zeta_found = _brent_max(
        lambda logx: damping(math.exp(logx)), math.log(lo), math.log(hi), 1e-6
    )
    x = math.exp(logx) if zeta_found >= zeta_k else xs[k]
    zeta, w = oscillatory_damping(np.linalg.eigvals(a0 + (x * scale) * da))
    return DashpotDesign(float(x * scale), zeta, w / (2.0 * math.pi))


#: (3 - sqrt 5) / 2 = 0.382, the golden section's step as a share of the interval.
_GOLDEN = (3.0 - math.sqrt(5.0)) / 2.0


def _brent_max(f, a: float, b: float, tol: float) -> tuple[float, float]:
    """(x, f(x)): a local maximum of f on [a, b] by Brent's method, to ``tol`` in x.

    Brent (1973), *Algorithms for Minimization without Derivatives*, ch. 5: a
    parabola through the three best points so far proposes the next point when
    it falls well inside the interval and moves less than half the step before
    last; otherwise a golden-section step into the larger part. It stops when
    the best point is within ``tol`` (plus 1.5e-8 relative) of the interval's
    middle and half the interval; about 10 values of f for a smooth maximum,
    against 30 for golden sections alone. Values that are not numbers (NaN)
    count as smallest.
    """
    small = math.sqrt(2.220446049250313e-16)

    def cost(x):
        y = f(x)
        return -y if y == y else math.inf

    x = w = v = a + _GOLDEN * (b - a)
    fx = fw = fv = cost(x)
    step = before = 0.0  # the last step and the one before it
    while True:
        middle = 0.5 * (a + b)
        near = small * abs(x) + tol / 3.0
        if abs(x - middle) <= 2.0 * near - 0.5 * (b - a):
            return x, -fx
        parabolic = False
        if abs(before) > near:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            p, q = (-p, q) if q > 0.0 else (p, -q)
            if abs(p) < abs(0.5 * q * before) and q * (a - x) < p < q * (b - x):
                before, step = step, p / q
                u = x + step
                if u - a < 2.0 * near or b - u < 2.0 * near:
                    step = near if x < middle else -near
                parabolic = True
        if not parabolic:
            before = (b - x) if x < middle else (a - x)
            step = _GOLDEN * before
        u = x + (step if abs(step) >= near else math.copysign(near, step))
        fu = cost(u)
        if fu <= fx:
            if u < x:
                b = x
            else:
                a = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v in (x, w):
                v, fv = u, fu


def _scan_damping(a0: np.ndarray, da: np.ndarray, gains: np.ndarray):
    """The damping ratio of :func:`oscillatory_damping` of A = a0 + g da for each gain
    g of ``gains``, computed for all of them at once, to within about 1e-12 (not to
    the bit); and which of them that cannot be trusted to hold (a double root near,
    or a pole on the edge of being oscillatory).

    The states of A whose column or row holds only their diagonal entry, in a0 and
    da alike (the truck's position and velocity: the dashpot reads neither), give
    real poles, which no damping ratio counts; they are set aside in turn, as
    LAPACK's balancing isolates them. When three states are left (the sway, its
    rate and the drive's force), their characteristic cubic is solved in closed
    form (Cardano's formula, its smaller root from the product of the roots); any
    other shape takes every A through one batched :func:`numpy.linalg.eigvals`.
    """
    keep = list(range(a0.shape[0]))
    fixed = (a0 != 0.0) | (da != 0.0)
    while True:
        for j in keep:
            others = [i for i in keep if i != j]
            if not fixed[others, j].any() or not fixed[j, others].any():
                keep.remove(j)
                break
        else:
            break
    if len(keep) != 3:
        stack = a0 + gains[:, None, None] * da
        return _damping_ratios(np.linalg.eigvals(stack)), np.zeros(len(gains), dtype=bool)
    b = a0[np.ix_(keep, keep)] + gains[:, None, None] * da[np.ix_(keep, keep)]
    # s^3 + p2 s^2 + p1 s + p0: the trace, the principal minors, the determinant
    p2 = -(b[:, 0, 0] + b[:, 1, 1] + b[:, 2, 2])
    p1 = (
        b[:, 0, 0] * b[:, 1, 1]
        - b[:, 0, 1] * b[:, 1, 0]
        + b[:, 0, 0] * b[:, 2, 2]
        - b[:, 0, 2] * b[:, 2, 0]
        + b[:, 1, 1] * b[:, 2, 2]
        - b[:, 1, 2] * b[:, 2, 1]
    )
    p0 = -np.linalg.det(b)
    # s = t - p2/3: t^3 + p t + q = 0
    p = p1 - p2 * p2 / 3.0
    q = 2.0 * p2**3 / 27.0 - p2 * p1 / 3.0 + p0
    disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
    size = (q / 2.0) ** 2 + np.abs(p / 3.0) ** 3
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        u = np.cbrt(-q / 2.0 - np.copysign(root, q))  # the larger: no cancellation
        v = np.where(u != 0.0, -p / (3.0 * u), 0.0)  # u v = -p/3
        real = -(u + v) / 2.0 - p2 / 3.0
        imag = np.sqrt(3.0) / 2.0 * np.abs(u - v)
        modulus = np.hypot(real, imag)
        oscillating = (disc > 0.0) & (imag > 1e-9 * np.maximum(1.0, modulus))
        ratios = np.where(oscillating, -real / np.where(oscillating, modulus, 1.0), 1.0)
    doubtful = (
        (np.abs(disc) <= 1e-6 * size)  # near a double root: the pair about to part
        | (np.abs(imag - 1e-9 * np.maximum(1.0, modulus)) <= 1e-6 * np.maximum(1.0, modulus))
        | ~np.isfinite(ratios)
    )
    return ratios, doubtful


def _damping_ratios(poles: np.ndarray) -> np.ndarray:
    """:func:`oscillatory_damping`'s damping ratio of each row of ``poles`` (n x m),
    computed for all rows at once (1.0 for a row without an oscillatory pole)."""
    poles = np.asarray(poles, dtype=complex)
    size = np.abs(poles)
    osc = np.abs(poles.imag) > 1e-9 * np.maximum(1.0, size)
    ratios = np.where(osc, -poles.real / np.where(osc, size, 1.0), np.inf)
    out = ratios.min(axis=1)
    out[~osc.any(axis=1)] = 1.0
    return out
