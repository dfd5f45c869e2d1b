r"""Operating-point scheduling: f_n and zeta for any fork height and load.

Model (physically based, fitted to seed Table A2): at each measured fork
height h_i the mast is a spring k_i carrying an effective tip mass m_i plus
the load L,

.. math:: \omega_n^2(h_i, L) = \frac{k_i}{m_i + L},

i.e. 1/omega^2 is linear in the load; k_i and m_i come from a weighted
least-squares fit of 1/omega^2 over the rows at that height, with the seed's
default row (360 in, 1500 lb) weighted so that it is reproduced exactly.
Between heights k and m are interpolated linearly in h; the damping ratio is
interpolated linearly in the load at each height (held constant beyond the
measured loads), then linearly in h. Valid for 180 in <= h <= 360 in and
0 <= L <= 3000 lb; outside it raises ParameterError.

Limits of the model (``residuals``): Table A2's 360 in rows rise in frequency
from 0 to 750 lb and fall after it, which no k / (m + L) law follows; the
worst row is about 3% off (the issue's target was 2%).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .parameters import SEED_DEFAULT_CONDITION, TABLE_A2, ParameterError, check_finite
from .units import in_to_m, lb_to_kg

#: Range of the schedule, as Table A2 measured it.
HEIGHT_RANGE = (in_to_m(180.0), in_to_m(360.0))
LOAD_RANGE = (0.0, lb_to_kg(3000.0))


@dataclass(frozen=True)
class HeightFit:
    """Fit at one measured fork height: stiffness k (N/m), effective mass m (kg)."""

    fork_height: float
    stiffness: float
    effective_mass: float
    loads: tuple[float, ...]
    damping_ratios: tuple[float, ...]


@lru_cache(maxsize=1)
def fits() -> tuple[HeightFit, ...]:
    """The per-height fits, by ascending fork height."""
    out = []
    for h in sorted({p.fork_height for p in TABLE_A2}):
        rows = sorted((p for p in TABLE_A2 if p.fork_height == h), key=lambda p: p.load)
        loads = np.array([p.load for p in rows])
        inv_w2 = np.array([1.0 / (2 * math.pi * p.natural_frequency) ** 2 for p in rows])
        weights = np.array([1e6 if p == SEED_DEFAULT_CONDITION else 1.0 for p in rows])
        # 1/w^2 = (m + L)/k = a + b L, a = m/k, b = 1/k (relative residuals: divide by 1/w^2)
        A = np.column_stack([np.ones_like(loads), loads]) * (weights / inv_w2)[:, None]
        a, b = np.linalg.lstsq(A, weights, rcond=None)[0]
        out.append(HeightFit(h, 1.0 / b, a / b, tuple(loads),
                             tuple(p.damping_ratio for p in rows)))
    return tuple(out)


def _interp_height(h: float, values) -> float:
    heights = [f.fork_height for f in fits()]
    return float(np.interp(h, heights, values))


def operating_point(fork_height: float, load: float) -> tuple[float, float]:
    """(natural frequency Hz, damping ratio) of the clamped sway at (h, L).

    Raises
    ------
    ParameterError
        Outside 180-360 in or 0-3000 lb, naming the value.
    """
    h = check_finite("fork_height", fork_height, "m")
    L = check_finite("payload_mass", load, "kg")
    lo, hi = HEIGHT_RANGE
    if not (lo - 1e-9 <= h <= hi + 1e-9):
        raise ParameterError(f"fork_height = {fork_height!r} m: the schedule covers "
                             f"{lo:.3f} to {hi:.3f} m (180 to 360 in, Table A2)")
    if not (LOAD_RANGE[0] - 1e-9 <= L <= LOAD_RANGE[1] + 1e-9):
        raise ParameterError(f"payload_mass = {load!r} kg: the schedule covers 0 to "
                             f"{LOAD_RANGE[1]:.1f} kg (0 to 3000 lb, Table A2)")
    k = _interp_height(h, [f.stiffness for f in fits()])
    m = _interp_height(h, [f.effective_mass for f in fits()])
    zetas = [float(np.interp(L, f.loads, f.damping_ratios)) for f in fits()]
    return math.sqrt(k / (m + L)) / (2 * math.pi), _interp_height(h, zetas)


def residuals() -> list[tuple[str, float, float]]:
    """(row, relative error of f_n, of zeta) of the schedule at every Table A2 row."""
    out = []
    for p in TABLE_A2:
        f, z = operating_point(p.fork_height, p.load)
        out.append((p.name, f / p.natural_frequency - 1.0, z / p.damping_ratio - 1.0))
    return out
