r"""Operating-point scheduling: f_n and zeta for any fork height and load.

This module is the one source of operating points: the SSP parameter sets,
the test fixtures and the benchmarks take their conditions from
:func:`table_a2_points` (and any other grid from :func:`operating_points`),
never from copies of the table.

Physical model
--------------
At each measured fork height h_i the mast is a spring k_i carrying an
effective tip mass m_i plus the load L,

.. math:: \omega_n^2(h_i, L) = \frac{k_i}{m_i + L},
          \qquad k_i > 0,\; m_i \ge 0,

i.e. 1/omega^2 = (m_i + L)/k_i is affine in the load. k_i and m_i minimise
the largest relative error of f_n over the rows at that height (a minimax
fit: bisection on the error bound, each step a linear feasibility problem in
(m/k, 1/k) in two unknowns, solved exactly), with the seed's default
row (360 in, 1500 lb) held exact. Between heights k and m are interpolated
linearly in h.

Why the physical model alone cannot meet 2 % at 360 in
------------------------------------------------------
f = (a + b L)^{-1/2} / (2 pi) is convex in L for every a >= 0, b > 0
(f'' = 3 b^2 (a + b L)^{-5/2} / (8 pi) > 0), so at three loads L1 < L2 < L3
the middle value lies on or below the chord:
f(L2) <= (1 - lam) f(L1) + lam f(L3), lam = (L2 - L1)/(L3 - L1). Table A2's
360 in rows (0.616, 0.626, 0.5812 Hz at 0, 750, 1500 lb) lie far above their
chord, so every such law misses one of them by at least
:func:`convexity_bound`: 2.93 % with the seed default exact (2.24 % even
if it may move); the minimax fit reaches 3.13 %. The fitted 360 in effective
mass (3.5 t, 4.8 times the unloaded tip mass) says the same: the measured
frequency barely falls with load.

Calibrated schedule (the default)
---------------------------------
:func:`operating_point` multiplies the physical model by the measured
correction r = f_table / f_model, interpolated linearly in the load at each
measured height (held constant beyond its loads) and then linearly in h. It
reproduces every Table A2 row (to rounding), keeps the physical trend between
the rows, and is what the plant FMU follows with ``mast_parameter_source = 2``.
The damping ratio is interpolated the same way from the table (no model).

Defined for 180 in <= h <= 360 in and 0 <= L <= 3000 lb; outside, every
function raises :class:`~mastsway.parameters.ParameterError`. Table A2
measured 0-1500 lb at 300 and 360 in: above 1500 lb there the frequency is
the physical model's extrapolation (correction and zeta held at their
1500 lb values), see :func:`measured_load_range`.

Examples
--------
>>> from mastsway.schedule import operating_point
>>> from mastsway.units import in_to_m, lb_to_kg
>>> f, zeta = operating_point(in_to_m(360), lb_to_kg(1500))   # the seed default
>>> round(f, 9), round(zeta, 9)
(0.5812, 0.0239)
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .parameters import (
    SEED_DEFAULT_CONDITION,
    TABLE_A2,
    OperatingPoint,
    ParameterError,
    check_finite,
)
from .units import in_to_m, kg_to_lb, lb_to_kg, m_to_in

#: Range of the schedule, as Table A2 measured it: fork height (m), load (kg).
HEIGHT_RANGE = (in_to_m(180.0), in_to_m(360.0))
LOAD_RANGE = (0.0, lb_to_kg(3000.0))


@dataclass(frozen=True)
class HeightFit:
    """The physical fit at one measured fork height.

    Attributes
    ----------
    fork_height : float
        Measured fork height, m.
    stiffness : float
        k_i, N/m.
    effective_mass : float
        m_i, the mass at the tip without the load, kg.
    max_error : float
        Largest relative error of f_n over this height's rows, 1.
    loads : tuple of float
        The measured loads at this height, kg, ascending.
    corrections : tuple of float
        f_table / f_model at those loads, 1.
    damping_ratios : tuple of float
        The measured damping ratios at those loads, 1.
    """

    fork_height: float
    stiffness: float
    effective_mass: float
    max_error: float
    loads: tuple[float, ...]
    corrections: tuple[float, ...]
    damping_ratios: tuple[float, ...]


def _frequency(stiffness: float, effective_mass: float, load: float) -> float:
    """f_n = sqrt(k / (m + L)) / 2 pi, Hz."""
    return math.sqrt(stiffness / (effective_mass + load)) / (2 * math.pi)


def _rows_by_height() -> dict[float, list[OperatingPoint]]:
    heights: dict[float, list[OperatingPoint]] = {}
    for p in TABLE_A2:
        heights.setdefault(p.fork_height, []).append(p)
    return {h: sorted(rows, key=lambda p: p.load) for h, rows in sorted(heights.items())}


#: Least 1/k of a fit, m/N (the lower bound keeps k finite).
_LEAST_COMPLIANCE = 1e-12


def _feasible(w2: np.ndarray, loads: np.ndarray, error: float, exact: int | None):
    """(a, b) = (m/k, 1/k) with |f_model/f_i - 1| <= error at every row, or None.

    f_model/f_i = u_i^{-1/2} with u_i = w_i^2 (a + b L_i), linear in (a, b);
    the error bound is (1 + error)^{-2} <= u_i <= (1 - error)^{-2}, with
    a >= 0 and b >= 1e-12. A linear feasibility problem in two unknowns,
    solved exactly here (no LP solver, so a run does not import
    scipy.optimize; ``tests/test_schedule.py`` checks it against
    :func:`scipy.optimize.linprog`):

    - with row j held exact, a = 1/w_j^2 - b L_j and every bound is an
      interval on b alone: feasible when the intervals meet (their midpoint);
    - otherwise the feasible set is a bounded convex polygon (u_i <= bound
      with a, b >= 0 and some L_i > 0), non-empty exactly when one of the
      pairwise intersections of its edge lines satisfies every bound (the
      mean of those vertices).
    """
    low, high = (1.0 + error) ** -2, (1.0 - error) ** -2
    w2s, loads_ = [float(x) for x in w2], [float(x) for x in loads]
    if exact is not None:
        wj, lj = w2s[exact], loads_[exact]
        b_low, b_high = _LEAST_COMPLIANCE, math.inf
        if lj > 0.0:
            b_high = 1.0 / (wj * lj)  # a >= 0
        for wi, li in zip(w2s, loads_):
            c0, c1 = wi / wj, wi * (li - lj)  # u_i = c0 + c1 b
            if c1 == 0.0:
                if not low * (1 - 1e-12) <= c0 <= high * (1 + 1e-12):
                    return None
            elif c1 > 0.0:
                b_low, b_high = max(b_low, (low - c0) / c1), min(b_high, (high - c0) / c1)
            else:
                b_low, b_high = max(b_low, (high - c0) / c1), min(b_high, (low - c0) / c1)
        if not b_low <= b_high * (1 + 1e-12):
            return None
        b = b_low if math.isinf(b_high) else 0.5 * (b_low + b_high)
        return (1.0 / wj - b * lj, b)
    # edges p a + q b <= r
    edges = [(-1.0, 0.0, 0.0), (0.0, -1.0, -_LEAST_COMPLIANCE)]
    for wi, li in zip(w2s, loads_):
        edges += [(wi, wi * li, high), (-wi, -wi * li, -low)]

    def inside(a: float, b: float) -> bool:
        return all(
            p * a + q * b <= r + 1e-12 * (abs(p * a) + abs(q * b) + abs(r)) for p, q, r in edges
        )

    vertices = []
    for i, (p1, q1, r1) in enumerate(edges):
        for p2, q2, r2 in edges[i + 1 :]:
            det = p1 * q2 - p2 * q1
            if det != 0.0:
                a, b = (r1 * q2 - r2 * q1) / det, (p1 * r2 - p2 * r1) / det
                if inside(a, b):
                    vertices.append((a, b))
    if not vertices:
        return None
    a = sum(v[0] for v in vertices) / len(vertices)
    b = sum(v[1] for v in vertices) / len(vertices)
    return (max(a, 0.0), max(b, _LEAST_COMPLIANCE))


def _minimax_fit(rows: list[OperatingPoint], exact: int | None) -> tuple[float, float, float]:
    """(k, m, max error) minimising the largest relative error of f_n."""
    loads = np.array([p.load for p in rows])
    w2 = np.array([(2 * math.pi * p.natural_frequency) ** 2 for p in rows])
    lo, hi = 0.0, 0.5
    best = _feasible(w2, loads, hi, exact)
    if best is None:
        raise ParameterError("no k / (m + L) law fits the rows within 50 %")
    # Bisection: 30 halvings of 0.5 reach 5e-10; the error reported below is
    # recomputed from the fitted law, not taken from the bisection.
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        x = _feasible(w2, loads, mid, exact)
        if x is None:
            lo = mid
        else:
            hi, best = mid, x
    a, b = best
    k, m = 1.0 / b, a / b
    error = max(abs(_frequency(k, m, p.load) / p.natural_frequency - 1.0) for p in rows)
    return k, m, error


@lru_cache(maxsize=1)
def fits() -> tuple[HeightFit, ...]:
    """The per-height physical fits, by ascending fork height."""
    out = []
    for h, rows in _rows_by_height().items():
        exact = rows.index(SEED_DEFAULT_CONDITION) if SEED_DEFAULT_CONDITION in rows else None
        k, m, error = _minimax_fit(rows, exact)
        model = [_frequency(k, m, p.load) for p in rows]
        out.append(
            HeightFit(
                h,
                k,
                m,
                error,
                tuple(p.load for p in rows),
                tuple(p.natural_frequency / f for p, f in zip(rows, model)),
                tuple(p.damping_ratio for p in rows),
            )
        )
    return tuple(out)


def convexity_bound(seed_default_exact: bool = True) -> tuple[float, float]:
    r"""Least possible worst-row error of any law with f_n convex in the load.

    For three rows at one height with loads L1 < L2 < L3 and measured
    frequencies f1, f2, f3, a convex law satisfies
    f(L2) <= (1 - lam) f(L1) + lam f(L3), lam = (L2 - L1)/(L3 - L1). When the
    measured f2 lies above that chord, the law is best placed with every row
    off by the same relative error e: e below f2, e above f1 and f3. The
    smallest such e is

    .. math:: e = \frac{f_2 - (1-\lambda) f_1 - \lambda f_3}
                         {s_2 f_2 + s_1 (1-\lambda) f_1 + s_3 \lambda f_3},

    with s_i = 0 for the row held exact (the seed default, when
    ``seed_default_exact``) and 1 otherwise. Every k / (m + L) law is convex
    in L, so none does better than the largest e.

    Returns
    -------
    (bound, fork height m)
        The largest bound over all heights and consecutive row triples.

    Raises
    ------
    ParameterError
        If no height has three rows.
    """
    worst: tuple[float, float] | None = None
    for h, rows in _rows_by_height().items():
        for triple in zip(rows, rows[1:], rows[2:]):
            p1, p2, p3 = triple
            lam = (p2.load - p1.load) / (p3.load - p1.load)
            s1, s2, s3 = (
                0.0 if seed_default_exact and p == SEED_DEFAULT_CONDITION else 1.0 for p in triple
            )
            f1, f2, f3 = (p.natural_frequency for p in triple)
            e = (f2 - (1 - lam) * f1 - lam * f3) / (s2 * f2 + s1 * (1 - lam) * f1 + s3 * lam * f3)
            worst = max(worst or (e, h), (e, h))
    if worst is None:
        raise ParameterError("convexity bound: no fork height has three rows in Table A2")
    return worst


def measured_load_range(fork_height: float) -> tuple[float, float]:
    """(lowest, highest) load measured at the heights around ``fork_height``, kg.

    Outside it, the schedule extrapolates the physical model in load.
    """
    h, _ = _check_range(fork_height, 0.0)
    heights = [f.fork_height for f in fits()]
    i = bisect_left(heights, h)
    exact = i < len(heights) and heights[i] == h
    near = fits()[i : i + 1] if exact else fits()[max(i - 1, 0) : i + 1]
    return max(f.loads[0] for f in near), min(f.loads[-1] for f in near)


def _check_range(fork_height: float, load: float) -> tuple[float, float]:
    h = check_finite("fork_height", fork_height, "m")
    L = check_finite("payload_mass", load, "kg")
    lo, hi = HEIGHT_RANGE
    # relative tolerance: a value converted from inches or pounds may round
    if not (lo * (1 - 1e-12) <= h <= hi * (1 + 1e-12)):
        raise ParameterError(
            f"fork_height = {h!r} m ({m_to_in(h):.10g} in): the schedule "
            f"covers {lo:.4f} to {hi:.4f} m (180 to 360 in, Table A2)"
        )
    if not (LOAD_RANGE[0] <= L <= LOAD_RANGE[1] * (1 + 1e-12)):
        raise ParameterError(
            f"payload_mass = {L!r} kg ({kg_to_lb(L):.10g} lb): the "
            f"schedule covers 0 to {LOAD_RANGE[1]:.2f} kg (0 to 3000 lb, "
            "Table A2)"
        )
    return h, L


def _across_heights(h: float, values: Iterable[float]) -> float:
    return float(np.interp(h, [f.fork_height for f in fits()], list(values)))


def operating_point(
    fork_height: float, load: float, calibrated: bool = True
) -> tuple[float, float]:
    """(natural frequency Hz, damping ratio) of the clamped sway at (h, L).

    Parameters
    ----------
    fork_height : float
        Fork height, m (180 to 360 in).
    load : float
        Load on the forks, kg (0 to 3000 lb).
    calibrated : bool
        True (default): the physical model times the measured correction,
        exact at every Table A2 row. False: the physical model alone.

    Raises
    ------
    ParameterError
        Outside 180-360 in or 0-3000 lb, naming the value.
    """
    h, L = _check_range(fork_height, load)
    k = _across_heights(h, (f.stiffness for f in fits()))
    m = _across_heights(h, (f.effective_mass for f in fits()))
    f_n = _frequency(k, m, L)
    if calibrated:
        f_n *= _across_heights(h, (float(np.interp(L, f.loads, f.corrections)) for f in fits()))
    zeta = _across_heights(h, (float(np.interp(L, f.loads, f.damping_ratios)) for f in fits()))
    return f_n, zeta


def residuals(calibrated: bool = False) -> list[tuple[str, float, float]]:
    """(row, relative error of f_n, of zeta) at every Table A2 row.

    By default those of the physical model; ``calibrated=True`` checks the
    calibrated schedule (zero to rounding).
    """
    out = []
    for p in TABLE_A2:
        f, z = operating_point(p.fork_height, p.load, calibrated)
        out.append((p.name, f / p.natural_frequency - 1.0, z / p.damping_ratio - 1.0))
    return out


def point(fork_height: float, load: float) -> OperatingPoint:
    """The scheduled operating point at (h, L), named like ``h270in_load1000lb``."""
    f_n, zeta = operating_point(fork_height, load)
    return OperatingPoint(float(fork_height), float(load), f_n, zeta)


def table_a2_points() -> tuple[OperatingPoint, ...]:
    """The schedule at Table A2's fork heights and loads, in the table's order.

    The conditions every parameter set, fixture and benchmark uses; equal to
    the table's measured values to rounding (``residuals(calibrated=True)``).
    """
    return tuple(point(p.fork_height, p.load) for p in TABLE_A2)


def operating_points(
    heights: Iterable[float], loads: Iterable[float]
) -> tuple[OperatingPoint, ...]:
    """The schedule on a grid of fork heights (m) x loads (kg), height-major."""
    loads = list(loads)
    return tuple(point(h, L) for h in heights for L in loads)
