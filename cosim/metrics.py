"""Figures of merit of one run, the same function for every variant.

All take the recorded time (s) and deflection (m) arrays and the end of the
manoeuvre (s); the sway after it is what the operator waits for.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Metrics:
    """Figures of merit, SI units; ``None`` where a run has no such signal.

    Attributes
    ----------
    peak_deflection : float
        max |y| over the whole run, m.
    residual_amplitude : float or None
        max |y| after the manoeuvre ends, m: the residual sway. ``None`` if
        the run stops before the manoeuvre ends.
    settling_time : float or None
        Time after the manoeuvre ends until |y| stays within 5% of
        ``peak_deflection``, s; ``inf`` if it never does within the run,
        ``None`` if the run stops before the manoeuvre ends.
    peak_controller_force : float or None
        max |controller force|, N.
    peak_stroke : float or None
        max |proof-mass stroke|, m.
    """

    peak_deflection: float
    residual_amplitude: float | None
    settling_time: float | None
    peak_controller_force: float | None = None
    peak_stroke: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def compute_metrics(time: np.ndarray, deflection: np.ndarray, manoeuvre_end: float,
                    controller_force: np.ndarray | None = None,
                    stroke: np.ndarray | None = None, band: float = 0.05) -> Metrics:
    """Compute :class:`Metrics` for one run.

    Parameters
    ----------
    time, deflection : array
        s and m, same length.
    manoeuvre_end : float
        End of the operator's command, s (end of braking).
    controller_force, stroke : array, optional
        N and m.
    band : float
        Settling band as a fraction of the peak deflection (default 5%).
    """
    time = np.asarray(time, dtype=float)
    y = np.abs(np.asarray(deflection, dtype=float))
    if time.shape != y.shape or time.size == 0:
        raise ValueError("time and deflection must be non-empty arrays of one length")
    if not np.all(np.isfinite(y)):
        raise ValueError("deflection contains NaN or infinity")
    after = time >= manoeuvre_end - 1e-9
    peak = float(y.max())
    residual = float(y[after].max()) if np.any(after) else None
    outside = np.nonzero(after & (y > band * peak))[0]
    if residual is None:
        settling = None
    elif outside.size == 0:
        settling = 0.0
    elif outside[-1] == time.size - 1:
        settling = float("inf")
    else:
        settling = float(time[outside[-1] + 1] - manoeuvre_end)
    return Metrics(
        peak_deflection=peak,
        residual_amplitude=residual,
        settling_time=None if settling is None else max(settling, 0.0),
        peak_controller_force=None if controller_force is None
        else float(np.max(np.abs(controller_force))),
        peak_stroke=None if stroke is None else float(np.max(np.abs(stroke))),
    )
