"""Report on the operating-point schedule (``python -m cosim schedule``).

Prints the physical fit per fork height, the lower bound that convexity puts
on any k / (m + L) law, the residual of the physical model and of the
calibrated schedule at every Table A2 row, and optionally the schedule on a
grid of fork heights and loads.
"""

from __future__ import annotations

from mastsway.parameters import TABLE_A2
from mastsway.schedule import convexity_bound, fits, measured_load_range, residuals
from mastsway.units import m_to_in

from ..variants import grid_points


def fit_table() -> str:
    """Per height: k, m and the largest error of the minimax fit."""
    lines = ["physical model, minimax fit per fork height: w_n^2 = k / (m + load)"]
    for f in fits():
        lines.append(
            f"  {m_to_in(f.fork_height):5.0f} in: k = {f.stiffness:9.0f} N/m, "
            f"m = {f.effective_mass:6.0f} kg, worst row {100 * f.max_error:5.2f}%"
        )
    bound, h = convexity_bound(True)
    free, _ = convexity_bound(False)
    lines.append(
        f"  lower bound for any law convex in the load ({m_to_in(h):.0f} in rows): "
        f"{100 * bound:.2f}% with the seed default exact, {100 * free:.2f}% without"
    )
    return "\n".join(lines)


def residual_table() -> str:
    """Residual of f_n at every Table A2 row: physical model and calibrated schedule."""
    physical = residuals(calibrated=False)
    calibrated = residuals(calibrated=True)
    lines = [
        "residual of f_n at every Table A2 row (zeta is interpolated from the table):",
        f"  {'row':<20} {'measured [Hz]':>13} {'physical':>9} {'calibrated':>11}",
    ]
    for p, (name, dp, _), (_, dc, _) in zip(TABLE_A2, physical, calibrated):
        lines.append(
            f"  {name:<20} {p.natural_frequency:>13.4f} {100 * dp:>+8.2f}% {100 * dc:>+10.1e}%"
        )
    worst = max(physical, key=lambda r: abs(r[1]))
    lines.append(
        f"  worst row of the physical model: {worst[0]} ({100 * worst[1]:+.2f}%); "
        f"of the calibrated schedule: {100 * max(abs(r[1]) for r in calibrated):.1e}%"
    )
    return "\n".join(lines)


def grid_table(heights_in, loads_lb) -> str:
    """The calibrated schedule (f_n Hz / zeta) on a grid of heights (in) x loads (lb)."""
    points = grid_points(heights_in, loads_lb)
    width = 18
    lines = [
        "calibrated schedule, f_n [Hz] / zeta (* extrapolated: load above the "
        "measured ones at that height):",
        f"  {'height / load':<14}" + "".join(f"{f'{w:g} lb':>{width}}" for w in loads_lb),
    ]
    for i, h in enumerate(heights_in):
        row = points[i * len(loads_lb) : (i + 1) * len(loads_lb)]
        cells = []
        for p in row:
            mark = "*" if p.load > measured_load_range(p.fork_height)[1] + 1e-9 else " "
            cells.append(f"{p.natural_frequency:.4f} / {p.damping_ratio:.4f}{mark}")
        lines.append((f"  {f'{h:g} in':<14}" + "".join(f"{c:>{width}}" for c in cells)).rstrip())
    return "\n".join(lines)


def report(heights_in=None, loads_lb=None) -> str:
    """The whole report; the grid when both heights and loads are given."""
    parts = [fit_table(), residual_table()]
    if heights_in and loads_lb:
        parts.append(grid_table(heights_in, loads_lb))
    return "\n\n".join(parts)
