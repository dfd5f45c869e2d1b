r"""Input shaping: a command convolved with a few impulses cancels the sway.

A shaper replaces the operator's acceleration command u(t) by

.. math:: u_s(t) = \sum_i A_i\, u(t - t_i), \qquad \sum_i A_i = 1,\; A_i > 0,

so every step of the command becomes a staircase that ends t_n after it
(the shaper's duration) and reaches the same final value. For a mode with
natural frequency omega and damping ratio zeta, the residual vibration of
the shaped command relative to that of a single impulse applied at t_n is
(the *percentage residual vibration* of shaper theory)

.. math:: V(\omega, \zeta) = e^{-\zeta\omega t_n} \sqrt{C^2 + S^2},\quad
          C = \sum_i A_i e^{\zeta\omega t_i}\cos(\omega_d t_i),\;
          S = \sum_i A_i e^{\zeta\omega t_i}\sin(\omega_d t_i),

with omega_d = omega sqrt(1 - zeta^2) (:func:`residual_vibration`).

Shapers (K = exp(-zeta pi / sqrt(1 - zeta^2)), T_d = 2 pi / omega_d):

ZV (zero vibration)
    A = (1, K)/(1 + K) at t = (0, T_d/2): V = 0 at the design mode.
ZVD (zero vibration and derivative)
    A = (1, 2K, K^2)/(1 + K)^2 at (0, T_d/2, T_d): also dV/domega = 0, so
    V stays small for a frequency error.
EI (extra insensitive, tolerance V_tol)
    Three impulses at (0, t_2, T_d) with V = V_tol (real part, no imaginary
    part) and dV/domega = 0 at the design mode; undamped:
    A = ((1 + V_tol)/4, (1 - V_tol)/2, (1 + V_tol)/4), t_2 = T_d/2. With
    damping the three linear conditions are solved for the amplitudes and
    t_2 by :func:`scipy.optimize.fsolve` from the undamped solution.

Impulses off the communication grid
-----------------------------------
A co-simulation holds every input over a communication step h, so a
command can only switch at t_0 + k h. :func:`on_grid` moves the impulses
onto the grid: each impulse off it is spread over the four grid points
around it (floor - 1 to ceil + 1 of t_i / h), and of the non-negative
amplitudes on as many of those points as the shaper has conditions that
meet its conditions *exactly* (sum 1 and V = 0 for ZV; also dV/domega = 0
for ZVD; V = 0 at the EI's two zero frequencies) the one closest to the
linear split between the two neighbours is taken. A piecewise-constant
command that switches on the grid then gives a piecewise-constant shaped
command on the grid, which the plant integrates exactly: the shaper's
conditions hold for the co-simulation to rounding. The sensitivity curve
V(omega) moves by O((omega h)^2) (3e-4 at 10% frequency error, h = 10 ms).
"""

from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass

import numpy as np

from .manoeuvre import time_slack
from .parameters import ParameterError, check_finite, check_nonnegative, check_positive


class ShaperType(enum.IntEnum):
    """Shaper family (FMU parameter ``shaper_type``)."""

    NONE = 0
    ZV = 1
    ZVD = 2
    EI = 3


#: Default tolerance of the EI shaper: 5% residual vibration at the design mode.
DEFAULT_VIBRATION_TOLERANCE = 0.05


@dataclass(frozen=True)
class Shaper:
    """A sequence of impulses: amplitudes (sum 1) and times (s, first 0)."""

    amplitudes: tuple[float, ...]
    times: tuple[float, ...]
    #: EI only: the two angular frequencies (rad/s) where V = 0, kept on the grid.
    zeros: tuple[float, ...] = ()

    def __post_init__(self):
        if len(self.amplitudes) != len(self.times) or not self.amplitudes:
            raise ParameterError("a shaper needs as many amplitudes as times, at least one")
        if abs(sum(self.amplitudes) - 1.0) > 1e-9:
            raise ParameterError(f"shaper amplitudes sum to {sum(self.amplitudes)!r}, not 1")
        if self.times[0] != 0.0 or any(b < a for a, b in zip(self.times, self.times[1:])):
            raise ParameterError(f"shaper times {self.times!r}: must start at 0 and ascend")

    @property
    def duration(self) -> float:
        """t_n: how much later the shaped command ends than the command, s."""
        return self.times[-1]

    def apply(self, command, time: np.ndarray) -> np.ndarray:
        """u_s(t) = sum A_i u(t - t_i) for a callable command u (u = u(t_0) before t_0)."""
        time = np.asarray(time, dtype=float)
        t0 = time[0]
        shaped = np.zeros_like(time)
        for a, ti in zip(self.amplitudes, self.times):
            shaped += a * np.array([command(max(t - ti, t0)) for t in time])
        return shaped


def _check_mode(frequency: float, damping_ratio: float) -> tuple[float, float]:
    check_positive("frequency", frequency, "Hz")
    check_nonnegative("damping_ratio", damping_ratio)
    if damping_ratio >= 1.0:
        raise ParameterError(
            f"damping_ratio = {damping_ratio!r}: a shaper needs an oscillatory mode (< 1)"
        )
    return 2.0 * math.pi * frequency, damping_ratio


def zv(frequency: float, damping_ratio: float) -> Shaper:
    """Zero-vibration shaper for a mode of ``frequency`` Hz and ``damping_ratio``."""
    omega, zeta = _check_mode(frequency, damping_ratio)
    root = math.sqrt(1.0 - zeta * zeta)
    k = math.exp(-zeta * math.pi / root)
    return Shaper((1.0 / (1.0 + k), k / (1.0 + k)), (0.0, math.pi / (omega * root)))


def zvd(frequency: float, damping_ratio: float) -> Shaper:
    """Zero-vibration-and-derivative shaper."""
    omega, zeta = _check_mode(frequency, damping_ratio)
    root = math.sqrt(1.0 - zeta * zeta)
    k = math.exp(-zeta * math.pi / root)
    half = math.pi / (omega * root)
    d = (1.0 + k) ** 2
    return Shaper((1.0 / d, 2.0 * k / d, k * k / d), (0.0, half, 2.0 * half))


def _vibration_terms(amplitudes, times, omega, zeta):
    """Complex Z = sum A_i e^{zeta w t_i} e^{i w_d t_i} and dZ/dw."""
    a = np.asarray(amplitudes, dtype=float)
    t = np.asarray(times, dtype=float)
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    phase = np.exp(zeta * omega * t + 1j * wd * t)
    dphase = (zeta + 1j * math.sqrt(1.0 - zeta * zeta)) * t * phase
    return a @ phase, a @ dphase


def _conditions(kind: ShaperType, times, omega, zeta, zeros=()):
    """Linear conditions C a = d on the amplitudes of impulses at ``times``.

    Rows: sum 1; ZV: Re Z = Im Z = 0 at the design mode; ZVD: and Re Z' =
    Im Z' = 0; EI: Z = 0 at both ``zeros`` (rad/s), which with the sum fixes
    the hump V_tol at the design mode to second order in the step.
    """
    t = np.asarray(times, dtype=float)
    rows, rhs = [np.ones_like(t)], [1.0]
    frequencies = zeros if kind is ShaperType.EI else (omega,)
    for w in frequencies:
        wd = w * math.sqrt(1.0 - zeta * zeta)
        phase = np.exp(zeta * w * t + 1j * wd * t)
        rows += [phase.real, phase.imag]
        rhs += [0.0, 0.0]
    if kind is ShaperType.ZVD:
        dphase = (zeta + 1j * math.sqrt(1.0 - zeta * zeta)) * t * phase
        rows += [dphase.real, dphase.imag]
        rhs += [0.0, 0.0]
    return np.array(rows), np.array(rhs)


def ei(
    frequency: float, damping_ratio: float, tolerance: float = DEFAULT_VIBRATION_TOLERANCE
) -> Shaper:
    """Extra-insensitive shaper: V = ``tolerance`` at the design mode, a hump between two zeros.

    Unknowns: three amplitudes, times t_2 and t_3, and the two frequencies
    w_lo < w < w_hi where the vibration vanishes. Conditions (7): the
    amplitudes sum to 1; Z(w_lo) = Z(w_hi) = 0 (real and imaginary parts);
    V(w) = V_tol and dV/dw = 0 at the design mode. Solved by
    :func:`scipy.optimize.fsolve` from the undamped solution, whose zeros lie
    at w_lo,hi / w = 1 -+ (1 - arccos(-(1 - V_tol)/(1 + V_tol)) / pi).
    """
    from scipy.optimize import fsolve

    omega, zeta = _check_mode(frequency, damping_ratio)
    check_finite("vibration_tolerance", tolerance)
    if not 0.0 < tolerance < 1.0:
        raise ParameterError(f"vibration_tolerance = {tolerance!r}: must lie in (0, 1)")
    period = 2.0 * math.pi / (omega * math.sqrt(1.0 - zeta * zeta))
    edge = math.acos(-(1.0 - tolerance) / (1.0 + tolerance)) / math.pi
    guess = [
        (1 + tolerance) / 4,
        (1 - tolerance) / 2,
        (1 + tolerance) / 4,
        0.5,
        1.0,
        edge,
        2.0 - edge,
    ]

    def vibration(a, t, w):
        z, dz = _vibration_terms(a, t, w, zeta)
        decay = math.exp(-zeta * w * t[-1])
        v = decay * abs(z)
        # dV/dw = e^{-zeta w t_n} (Re(conj(Z) Z')/|Z| - zeta t_n |Z|)
        dv = decay * ((z.conjugate() * dz).real / max(abs(z), 1e-300) - zeta * t[-1] * abs(z))
        return z, v, dv

    def equations(x):
        a, t = x[:3], np.array([0.0, x[3], x[4]]) * period
        z_lo = _vibration_terms(a, t, x[5] * omega, zeta)[0]
        z_hi = _vibration_terms(a, t, x[6] * omega, zeta)[0]
        _, v, dv = vibration(a, t, omega)
        return [
            a.sum() - 1.0,
            z_lo.real,
            z_lo.imag,
            z_hi.real,
            z_hi.imag,
            v - tolerance,
            dv * omega,
        ]

    x, _, ok, _ = fsolve(equations, guess, xtol=1e-13, full_output=True)
    a, t = x[:3], (0.0, float(x[3] * period), float(x[4] * period))
    if (
        ok != 1
        or np.max(np.abs(equations(x))) > 1e-9
        or np.any(a <= 0.0)
        or not 0.0 < t[1] < t[2]
        or not x[5] < 1.0 < x[6]
    ):
        raise ParameterError(
            f"no EI shaper for damping_ratio = {zeta!r}, vibration_tolerance = "
            f"{tolerance!r}: the conditions have no positive solution"
        )
    return Shaper(
        tuple(float(v) for v in a / a.sum()), t, (float(x[5] * omega), float(x[6] * omega))
    )


def design(
    kind: ShaperType,
    frequency: float,
    damping_ratio: float,
    tolerance: float = DEFAULT_VIBRATION_TOLERANCE,
) -> Shaper:
    """The shaper of ``kind`` for a mode; ``NONE`` passes the command through."""
    kind = ShaperType(kind)
    if kind is ShaperType.NONE:
        return Shaper((1.0,), (0.0,))
    if kind is ShaperType.ZV:
        return zv(frequency, damping_ratio)
    if kind is ShaperType.ZVD:
        return zvd(frequency, damping_ratio)
    return ei(frequency, damping_ratio, tolerance)


def residual_vibration(shaper: Shaper, frequency: float, damping_ratio: float) -> float:
    """Percentage residual vibration V (as a fraction) of ``shaper`` on a mode.

    The closed form of the module docstring: the residual amplitude after the
    shaped command relative to that after one impulse at t_n.
    """
    omega, zeta = _check_mode(frequency, damping_ratio)
    z, _ = _vibration_terms(shaper.amplitudes, shaper.times, omega, zeta)
    return float(math.exp(-zeta * omega * shaper.duration) * abs(z))


def on_grid(
    kind: ShaperType, shaper: Shaper, frequency: float, damping_ratio: float, step_size: float
) -> Shaper:
    """The shaper with every impulse on the grid k h, its conditions kept exactly.

    See the module docstring. ``frequency`` and ``damping_ratio`` are the
    design mode the conditions refer to (those ``shaper`` was designed for).

    Raises
    ------
    ParameterError
        If h is not finite and > 0, or too coarse for the impulse times (an
        amplitude would be negative).
    """
    kind = ShaperType(kind)
    check_positive("communication step size", step_size, "s")
    if kind is ShaperType.NONE:
        return shaper
    omega, zeta = _check_mode(frequency, damping_ratio)
    n = np.array(shaper.times) / step_size
    if np.all(np.abs(n - np.round(n)) < 1e-9):
        return Shaper(
            shaper.amplitudes, tuple(float(k) * step_size for k in np.round(n)), shaper.zeros
        )
    # candidate grid points: 0 for the first impulse, four around each other one,
    # starting from the linear split between its two neighbours
    slots: dict[int, float] = {0: shaper.amplitudes[0]}
    for a, x in zip(shaper.amplitudes[1:], n[1:]):
        lo = math.floor(x + 1e-9)
        frac = x - lo
        for k, w in ((lo - 1, 0.0), (lo, 1.0 - frac), (lo + 1, frac), (lo + 2, 0.0)):
            if k <= 0:
                raise ParameterError(
                    f"communication step size = {step_size!r} s is too "
                    f"coarse for an input shaper lasting "
                    f"{shaper.duration!r} s"
                )
            slots[k] = slots.get(k, 0.0) + a * w
    ks = np.array(sorted(slots))
    guess = np.array([slots[k] for k in ks])
    C, d = _conditions(kind, ks * step_size, omega, zeta, shaper.zeros)
    Cf, df, g = C, d, guess
    # Non-negative amplitudes that meet the conditions exactly, on as many grid
    # points as there are conditions (a basic solution); of those, the one
    # closest to the linear split.
    best = math.inf
    found: np.ndarray | None = None  # the amplitudes on the grid
    for support in itertools.combinations(range(len(g)), Cf.shape[0]):
        cols = list(support)
        try:
            x = np.linalg.solve(Cf[:, cols], df)
        except np.linalg.LinAlgError:
            continue
        if np.min(x) < 0.0:
            continue
        trial = np.zeros_like(g)
        trial[cols] = x
        if np.max(np.abs(Cf @ trial - df)) > 1e-10:
            continue
        distance = float(np.sum((trial - g) ** 2))
        if distance < best:
            best, found = distance, trial
    if found is None:
        raise ParameterError(
            f"communication step size = {step_size!r} s is too coarse for "
            f"an input shaper lasting {shaper.duration!r} s"
        )
    amplitudes = found
    keep = amplitudes > 0.0
    return Shaper(
        tuple(float(x) for x in amplitudes[keep] / amplitudes[keep].sum()),
        tuple(float(k) * step_size for k in ks[keep]),
        shaper.zeros,
    )


class CommandHistory:
    """Piecewise-constant history of a vector command, for delayed lookups.

    ``record(t, u)`` notes the value u from time t on; ``at(t)`` is the value
    at t (right-continuous, to :func:`mastsway.manoeuvre.time_slack`: a host that
    keeps time by addition lands on the same breakpoints); before the first
    record, the initial value. Breakpoints older than ``horizon`` before the latest are dropped,
    so memory stays bounded.

    The history lives in one float64 array, ``buffer`` (the InputShaper FMU's native
    step, fmu_src/input_shaper/native_input_shaper.c, records into the same memory):
    [f, n, initial (c values), then rows (time, value (c values))], the n breakpoints
    in rows f to f + n - 1, oldest first. A breakpoint is appended after the last
    row; when that is the buffer's end the live rows move to its start first, and
    when they fill it, a buffer twice as large replaces it (:meth:`reserve` makes
    room ahead).
    """

    def __init__(self, initial, horizon: float, capacity: int = 16):
        initial = np.array(initial, dtype=float).ravel()
        self.channels = initial.size
        self.horizon = float(horizon)
        self.buffer = np.zeros(2 + self.channels + max(int(capacity), 1) * (1 + self.channels))
        self.buffer[2 : 2 + self.channels] = initial

    @property
    def capacity(self) -> int:
        """Rows the buffer holds."""
        return (self.buffer.size - 2 - self.channels) // (1 + self.channels)

    def _row(self, row: int) -> int:
        """Index in ``buffer`` of row ``row``'s time (its values follow)."""
        return 2 + self.channels + row * (1 + self.channels)

    @property
    def initial(self) -> np.ndarray:
        """The value before the first breakpoint."""
        return self.buffer[2 : 2 + self.channels].copy()

    @property
    def times(self) -> list[float]:
        """The breakpoints' times, oldest first."""
        f, n = int(self.buffer[0]), int(self.buffer[1])
        return [self.buffer.item(self._row(r)) for r in range(f, f + n)]

    @property
    def values(self) -> list[np.ndarray]:
        """The values from each breakpoint on."""
        f, n, c = int(self.buffer[0]), int(self.buffer[1]), self.channels
        return [
            self.buffer[self._row(r) + 1 : self._row(r) + 1 + c].copy() for r in range(f, f + n)
        ]

    def reserve(self, rows: int) -> None:
        """Make the buffer hold at least ``rows`` rows (a new array if it must grow)."""
        if rows > self.capacity:
            f, n = int(self.buffer[0]), int(self.buffer[1])
            grown = np.zeros(self._row(rows))
            grown[: 2 + self.channels] = self.buffer[: 2 + self.channels]
            grown[self._row(0) : self._row(n)] = self.buffer[self._row(f) : self._row(f + n)]
            grown[0] = 0.0
            self.buffer = grown

    def record(self, time: float, value) -> None:
        """Note ``value`` (c values) from ``time`` on: nothing if it is the latest value,
        the latest breakpoint replaced if ``time`` is within the slack of it, else a
        breakpoint appended; then those no lookup within the horizon can reach dropped
        (the last one before it kept, as the initial value)."""
        value = [float(x) for x in value]
        b, c, w = self.buffer, self.channels, 1 + self.channels
        f, n = int(b[0]), int(b[1])
        if n:
            last = self._row(f + n - 1)
            if all(b.item(last + 1 + j) == value[j] for j in range(c)):
                return
            latest = b.item(last)
            replace = time <= latest + time_slack(latest)
        else:
            replace = False
        if not replace:
            if f + n == self.capacity:  # at the buffer's end: the live rows to its start
                if n == self.capacity:
                    self.reserve(2 * n)
                    b = self.buffer
                else:
                    b[self._row(0) : self._row(n)] = b[self._row(f) : self._row(f + n)].copy()
                f = 0
            n += 1
        row = self._row(f + n - 1)
        b[row] = float(time)
        b[row + 1 : row + 1 + c] = value
        # drop breakpoints no lookup can reach (keep the last one before the horizon)
        cut = time - self.horizon - 1.0
        while n > 1 and b.item(self._row(f + 1)) <= cut:
            b[2 : 2 + c] = b[self._row(f) + 1 : self._row(f) + w]
            f += 1
            n -= 1
        b[0] = f
        b[1] = n

    def at(self, time: float) -> np.ndarray:
        """The value at ``time``: that of the last breakpoint at or before it (to the
        slack; a bisection, as :func:`bisect.bisect_right`), or the initial value."""
        b, c = self.buffer, self.channels
        f, n = int(b[0]), int(b[1])
        reach = time + time_slack(time)
        low, high = 0, n
        while low < high:
            middle = (low + high) // 2
            if reach < b.item(self._row(f + middle)):
                high = middle
            else:
                low = middle + 1
        if low == 0:
            return b[2 : 2 + c].copy()
        start = self._row(f + low - 1) + 1
        return b[start : start + c].copy()

    def state(self) -> dict:
        return {
            "initial": self.initial.tolist(),
            "times": self.times,
            "values": [v.tolist() for v in self.values],
        }

    def restore(self, state: dict) -> None:
        initial = np.array(state["initial"], dtype=float).ravel()
        times = [float(t) for t in state["times"]]
        values = [np.array(v, dtype=float).ravel() for v in state["values"]]
        if (
            initial.size != self.channels
            or len(values) != len(times)
            or any(v.size != self.channels for v in values)
        ):
            raise ValueError("a command history of another size")
        self.buffer = np.zeros(self._row(max(16, 2 * len(times))))
        self.buffer[1] = len(times)
        self.buffer[2 : 2 + self.channels] = initial
        for r, (t, v) in enumerate(zip(times, values)):
            self.buffer[self._row(r)] = t
            self.buffer[self._row(r) + 1 : self._row(r + 1)] = v
