r"""Natural frequency and damping ratio from a measured free decay.

A free-decay record of the sway (deflection, or tip acceleration: both decay
as one damped sinusoid) is

.. math:: y(t) = a\, e^{-\zeta\omega_n t} \cos(\omega_d t + \varphi) + y_0 + \text{noise},
          \qquad \omega_d = \omega_n \sqrt{1 - \zeta^2}.

Five methods, each returning w_n and zeta with a standard uncertainty:

``log_decrement``
    The seed's method: zeta from the decay of successive positive peaks,
    delta = ln(y_i / y_{i+1}), zeta = delta / sqrt(4 pi^2 + delta^2) (a
    regression of ln y_i on i over all peaks), w_d from their spacing.
``damped_period``
    w_d from the zero crossings (two per cycle, linear interpolation), zeta
    from all extrema (half-period decrement), w_n = w_d / sqrt(1 - zeta^2).
``half_power``
    Peak of the amplitude spectrum and the half-power (1/sqrt 2) bandwidth:
    zeta = (f_2 - f_1) / (2 f_peak).
``least_squares``
    A least-squares fit of the damped sinusoid above (scipy), started from
    ``log_decrement``; uncertainties from the fit's covariance. The
    recommended method.
``era``
    python-control's eigensystem realization (``eigensys_realization``) of
    the samples as the free response of a 2nd-order discrete system (one
    mode: higher orders fit the noise with spurious modes). Uncertainty: the
    spread over the two halves of the record.

With the tip mass m: k = m w_n^2 and c = 2 m zeta w_n (clamped base, as the
seed). Bad records (too few cycles, no decay, not uniformly sampled, non-
finite) raise :class:`mastsway.parameters.ParameterError` with the reason.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import scipy.optimize
import scipy.signal
import scipy.stats

from .parameters import ParameterError

METHODS = ("log_decrement", "damped_period", "half_power", "least_squares", "era")
RECOMMENDED = "least_squares"
MIN_PEAKS = 3


@dataclass(frozen=True)
class Estimate:
    """One method's result: SI units; uncertainties are one standard deviation."""

    method: str
    natural_frequency: float  # Hz
    natural_frequency_uncertainty: float
    damping_ratio: float
    damping_ratio_uncertainty: float
    stiffness: float | None = None  # N/m, with a tip mass
    damping: float | None = None  # N s/m

    @property
    def angular_frequency(self) -> float:
        return 2.0 * math.pi * self.natural_frequency

    def as_dict(self) -> dict:
        return asdict(self)


def _check_record(time, signal) -> tuple[np.ndarray, np.ndarray, float]:
    t = np.asarray(time, dtype=float)
    y = np.asarray(signal, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 16:
        raise ParameterError(
            f"record: need matching time and signal arrays of at least 16 "
            f"samples, got {t.size} and {y.size}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ParameterError("record: contains NaN or infinite values")
    dt = np.diff(t)
    h = float(np.median(dt))
    if h <= 0 or np.max(np.abs(dt - h)) > 1e-6 * max(h, 1e-12) + 1e-9:
        raise ParameterError("record: time must increase in uniform steps")
    return t - t[0], y, h


def _smoothed(y, h):
    """The record low-pass filtered at 4 times its spectral peak (zero-phase).

    Peak and zero-crossing methods count noise wiggles as cycles otherwise; a
    zero-phase Butterworth filter that far above the mode leaves its decay
    and period intact (the tests check the methods against the truth).
    """
    n = len(y)
    spectrum = np.abs(np.fft.rfft(y - np.mean(y), 1 << math.ceil(math.log2(8 * n))))
    freq = np.fft.rfftfreq(1 << math.ceil(math.log2(8 * n)), h)
    f_peak = freq[int(np.argmax(spectrum[1:])) + 1]
    cutoff = min(4.0 * f_peak, 0.45 / h)
    b, a = scipy.signal.butter(4, cutoff * 2.0 * h)
    smooth = scipy.signal.filtfilt(b, a, y)
    # Noise left after filtering (white noise keeps the passband's share of its power);
    # peaks below five times it are not used.
    sigma = 1.4826 * np.median(np.abs(y - smooth - np.median(y - smooth)))
    floor = 5.0 * sigma * math.sqrt(min(1.0, 2.0 * cutoff * h))
    return smooth, floor


def _peaks(t, y, sign=1.0):
    """Times and heights of the extrema of sign*y, refined by a parabola."""
    z = sign * y
    noise = np.median(np.abs(np.diff(z))) * 3.0
    prominence = max(noise, 1e-6 * np.max(np.abs(z)) if np.max(np.abs(z)) > 0 else 0.0)
    idx, _ = scipy.signal.find_peaks(z, prominence=prominence * 4)
    idx = idx[(idx > 0) & (idx < len(z) - 1)]
    a, b, c = z[idx - 1], z[idx], z[idx + 1]
    denom = a - 2 * b + c
    shift = np.where(denom != 0, 0.5 * (a - c) / np.where(denom != 0, denom, 1.0), 0.0)
    h = t[1] - t[0]
    return t[idx] + shift * h, b - 0.25 * (a - c) * shift


def _decay_regression(times, heights, cycles_per_step, floor=0.0):
    """zeta (and its sd) from ln(heights) decreasing linearly with the index.

    Only the peaks before the first one below ``floor`` (the noise) are used.
    """
    below = np.nonzero(heights <= max(floor, 0.0))[0]
    end = below[0] if below.size else heights.size
    heights, times = heights[:end], times[:end]
    if heights.size < MIN_PEAKS:
        raise ParameterError(
            f"record: only {heights.size} usable peaks; at least {MIN_PEAKS} "
            "cycles of decay are needed"
        )
    k = np.arange(heights.size)
    fit = scipy.stats.linregress(k, np.log(heights))
    delta = -fit.slope / cycles_per_step  # per full cycle
    if not delta > 0:
        raise ParameterError(
            f"record: the oscillation does not decay (logarithmic decrement {delta:.3g} <= 0)"
        )
    zeta = delta / math.sqrt(4 * math.pi**2 + delta**2)
    dzeta = (4 * math.pi**2 / (4 * math.pi**2 + delta**2) ** 1.5) * fit.stderr / cycles_per_step
    return zeta, dzeta


def log_decrement(time, signal) -> Estimate:
    """The seed's method: peak decay and peak spacing (module docstring)."""
    t, y, h = _check_record(time, signal)
    smooth, floor = _smoothed(y, h)
    times, heights = _peaks(t, smooth)
    below = np.nonzero(heights <= floor)[0]
    times = times[: below[0]] if below.size else times
    zeta, dzeta = _decay_regression(times, heights[: len(times)], 1.0, floor)
    periods = np.diff(times)
    period = float(np.mean(periods))
    dperiod = float(np.std(periods, ddof=1) / math.sqrt(len(periods))) if len(periods) > 1 else 0
    return _estimate("log_decrement", 1.0 / period, dperiod / period**2, zeta, dzeta)


def damped_period(time, signal) -> Estimate:
    """Zero-crossing period and the half-period decrement of all extrema."""
    t, y, h = _check_record(time, signal)
    y, floor = _smoothed(y, h)
    pt, ph = _peaks(t, y, 1.0)
    nt, nh = _peaks(t, y, -1.0)
    times = np.concatenate([pt, nt])
    order = np.argsort(times)
    times, heights = times[order], np.concatenate([ph, nh])[order]
    # Only while the oscillation stands out of the noise: up to the last extremum
    # before the first one below the noise floor.
    below = np.nonzero(heights <= floor)[0]
    end = below[0] if below.size else heights.size
    zeta, dzeta = _decay_regression(times, heights, 0.5, floor)
    last_time = times[end - 1] if end > 0 else t[-1]
    s = np.sign(y[t <= last_time])
    idx = np.nonzero(s[:-1] * s[1:] < 0)[0]
    if idx.size < 2 * MIN_PEAKS:
        raise ParameterError(
            f"record: only {idx.size} zero crossings; at least {2 * MIN_PEAKS} are needed"
        )
    crossings = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    half = np.diff(crossings)
    period = 2.0 * float(np.mean(half))
    dperiod = 2.0 * float(np.std(half, ddof=1) / math.sqrt(len(half)))
    fd = 1.0 / period
    fn = fd / math.sqrt(1 - zeta**2)
    return _estimate("damped_period", fn, fn * dperiod / period, zeta, dzeta)


def half_power(time, signal) -> Estimate:
    """Spectrum peak and half-power bandwidth (zero-padded FFT, no window)."""
    _, y, h = _check_record(time, signal)
    n = len(y)
    pad = 1 << math.ceil(math.log2(16 * n))
    spectrum = np.abs(np.fft.rfft(y - np.mean(y), pad))
    freq = np.fft.rfftfreq(pad, h)
    k = int(np.argmax(spectrum[1:])) + 1
    peak = spectrum[k]
    level = peak / math.sqrt(2.0)
    lo = k
    while lo > 0 and spectrum[lo] > level:
        lo -= 1
    hi = k
    while hi < len(spectrum) - 1 and spectrum[hi] > level:
        hi += 1
    if lo == 0 or hi == len(spectrum) - 1:
        raise ParameterError("record: the spectrum has no clear resonance peak")

    def cross(i, j):  # linear interpolation of the half-power crossing between bins i, j
        return freq[i] + (level - spectrum[i]) * (freq[j] - freq[i]) / (spectrum[j] - spectrum[i])

    f1, f2 = cross(lo, lo + 1), cross(hi - 1, hi)
    # refine the peak by a parabola through three bins
    a, b, c = spectrum[k - 1], spectrum[k], spectrum[k + 1]
    fp = freq[k] + 0.5 * (a - c) / (a - 2 * b + c) * (freq[1] - freq[0])
    zeta = (f2 - f1) / (2 * fp)
    resolution = 1.0 / (n * h)  # of the record itself, not of the padding
    fn = fp / math.sqrt(1 - zeta**2) if zeta < 1 else fp
    return _estimate("half_power", fn, resolution / 2, zeta, resolution / (2 * fp))


def least_squares(time, signal) -> Estimate:
    """Least-squares fit of a damped sinusoid with an offset (recommended)."""
    t, y, _ = _check_record(time, signal)
    try:
        start = log_decrement(t, y)
    except ParameterError:
        start = half_power(t, y)  # noisier records: start from the spectrum
    wn0, z0 = start.angular_frequency, start.damping_ratio
    wd0 = wn0 * math.sqrt(1 - z0**2)
    # amplitude and phase from a linear fit with the starting frequency and decay
    env = np.exp(-z0 * wn0 * t)
    basis = np.column_stack([env * np.cos(wd0 * t), env * np.sin(wd0 * t), np.ones_like(t)])
    (ca, cb, y0), *_ = np.linalg.lstsq(basis, y, rcond=None)
    x0 = np.array([math.hypot(ca, cb), math.atan2(-cb, ca), wn0, z0, y0])

    def residual(p):
        a, phi, wn, zeta, off = p
        wd = wn * math.sqrt(max(1 - zeta**2, 1e-12))
        return a * np.exp(-zeta * wn * t) * np.cos(wd * t + phi) + off - y

    fit = scipy.optimize.least_squares(residual, x0, x_scale="jac", method="lm")
    _, _, wn, zeta, _ = fit.x
    dof = max(len(y) - len(x0), 1)
    sigma2 = float(fit.fun @ fit.fun) / dof
    try:
        cov = np.linalg.inv(fit.jac.T @ fit.jac) * sigma2
        dwn, dzeta = math.sqrt(abs(cov[2, 2])), math.sqrt(abs(cov[3, 3]))
    except np.linalg.LinAlgError:
        dwn = dzeta = float("nan")
    if not (zeta > 0):
        raise ParameterError(f"record: the fit finds no decay (damping ratio {zeta:.3g})")
    return _estimate("least_squares", wn / (2 * math.pi), dwn / (2 * math.pi), float(zeta), dzeta)


def era(time, signal, order: int = 2) -> Estimate:
    """python-control's eigensystem realization; least-damped oscillatory pole."""
    import control

    _, y, h = _check_record(time, signal)

    def pole_of(samples):
        rows = min(len(samples) // 2 - 1, 400)
        sysd, _ = control.eigensys_realization(samples, order, m=rows, n=rows)
        z = np.linalg.eigvals(sysd.A)
        s = np.log(z.astype(complex)) / h
        s = s[np.abs(s.imag) > 1e-9]
        if s.size == 0:
            raise ParameterError("record: ERA finds no oscillatory mode")
        best = s[np.argmin(-s.real / np.abs(s))]
        return abs(best), -best.real / abs(best)

    wn, zeta = pole_of(y)
    halves = [pole_of(y[: len(y) // 2]), pole_of(y[len(y) // 2 :])]
    dwn = float(np.std([w for w, _ in halves]))
    dzeta = float(np.std([z for _, z in halves]))
    if not zeta > 0:
        raise ParameterError("record: the oscillation does not decay (ERA)")
    return _estimate("era", wn / (2 * math.pi), dwn / (2 * math.pi), float(zeta), dzeta)


def _estimate(method, fn, dfn, zeta, dzeta) -> Estimate:
    return Estimate(method, float(fn), float(dfn), float(zeta), float(dzeta))


def with_tip_mass(estimate: Estimate, tip_mass: float) -> Estimate:
    """Add k = m w_n^2 and c = 2 m zeta w_n (clamped base)."""
    from .parameters import check_positive

    m = check_positive("tip_mass", tip_mass, "kg")
    w = estimate.angular_frequency
    return Estimate(
        **{
            **estimate.as_dict(),
            "stiffness": m * w**2,
            "damping": 2.0 * m * estimate.damping_ratio * w,
        }
    )


def identify(time, signal, tip_mass: float | None = None) -> dict[str, Estimate]:
    """Every method on one record; a method that cannot cope is left out.

    The seed's method runs first and decides whether the record is usable at
    all: with fewer than three cycles of decay above the noise, or a signal
    that does not decay, ParameterError says so and no number is returned.
    """
    functions = {
        "log_decrement": log_decrement,
        "damped_period": damped_period,
        "half_power": half_power,
        "least_squares": least_squares,
        "era": era,
    }
    results = {"log_decrement": log_decrement(time, signal)}  # raises for a bad record
    for name in METHODS[1:]:
        try:
            results[name] = functions[name](time, signal)
        except ParameterError:
            continue
    if tip_mass:
        results = {name: with_tip_mass(e, tip_mass) for name, e in results.items()}
    return {name: results[name] for name in METHODS if name in results}


def input_settled_time(time, drive, relative_tolerance: float = 1e-9) -> float | None:
    """The first sample time after the last change of an input (None: it never changes).

    A record of a manoeuvre is a free decay from the instant its drive input
    (e.g. the operator's commanded acceleration) last changes on. A change is
    a step between samples larger than ``relative_tolerance`` times the
    input's largest magnitude (float noise of a constant input is not one).

    >>> input_settled_time([0.0, 1.0, 2.0, 3.0], [0.5, 0.5, 0.0, 0.0])
    2.0
    >>> input_settled_time([0.0, 1.0], [1.0, 1.0]) is None
    True
    """
    t = np.asarray(time, dtype=float)
    u = np.asarray(drive, dtype=float)
    scale = float(np.max(np.abs(u))) if u.size else 0.0
    changes = np.flatnonzero(np.abs(np.diff(u)) > relative_tolerance * scale + 1e-300)
    if changes.size == 0:
        return None
    return float(t[changes[-1] + 1])


def longest_decay(time, signal) -> tuple[float, float]:
    """(start, stop) of the longest run of positive peaks each lower than the last.

    The peaks of ``signal`` minus its median (so that a static offset does not
    hide them); a free decay is a run of strictly decreasing peaks, and a forced
    stretch (the truck accelerating, braking) breaks it. The window starts at
    the run's first peak and ends at the first peak after the run (the end of
    the record if the run reaches it); the run's first peak is dropped when
    more than :data:`MIN_PEAKS` remain (it is often still forced, the last
    peak of a braking). ParameterError if no run has
    :data:`MIN_PEAKS` peaks.

    >>> t = np.linspace(0.0, 20.0, 2001)
    >>> y = np.where(t < 5, np.sin(2 * np.pi * t), np.exp(-0.2 * (t - 5)) * np.sin(2 * np.pi * t))
    >>> start, stop = longest_decay(t, y)
    >>> 4.0 < start < 6.5 and stop == 20.0
    True
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(signal, dtype=float)
    times, heights = _peaks(t, y - np.median(y))
    best, first = (0, 0), 0
    for i in range(1, len(heights) + 1):
        if i == len(heights) or not heights[i] < heights[i - 1]:
            if i - first > best[1] - best[0]:
                best = (first, i)
            first = i
    if best[1] - best[0] < MIN_PEAKS:
        raise ParameterError(
            f"record: no run of {MIN_PEAKS} decreasing peaks (a free decay) "
            "found; choose the window with --start/--stop"
        )
    first = best[0] + (1 if best[1] - best[0] > MIN_PEAKS else 0)
    start = float(times[first])
    stop = float(t[-1]) if best[1] == len(heights) else float(times[best[1]])
    return start, stop
