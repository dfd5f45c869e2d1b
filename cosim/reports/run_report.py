"""What ``cosim run`` and ``cosim demo`` print: a run's metrics table, its stops, notes.

Text only: the runs come from :mod:`cosim.api` and :mod:`cosim.variants`, their
figures from :mod:`cosim.metrics` (the definitions); nothing here runs an FMU.
"""

from __future__ import annotations

import math

__all__ = [
    "METRICS_NOTE",
    "archive_json",
    "metrics_table",
    "no_stop_notes",
    "run_text",
    "stops_table",
]

#: The demo's header: what each column of :func:`metrics_table` means.
METRICS_NOTE = (
    "release: the end of the driver's command, for every variant (cosim.metrics); "
    "residual: free-vibration amplitude of the sway at release + 2 s, in mm, % of the "
    "braking deflection a/w^2 and % of the open loop; settling: s from release until |y| "
    "stays within 5% of a/w^2 (a shaper's delay is inside it); 'after rel. max' is max |y| "
    "from release on; delay: how much later the command the plant received ends than the "
    "driver's (informational: inside the settling, not added to it); v end, x err: the "
    "tractor's speed and its position against the driver's command integrated twice at "
    "the end of the worst stand, 'at rest' whether every scored stop ends within 1 mm/s "
    "and 10 mm"
)


def _rest(value) -> str:
    return "-" if value is None else ("yes" if value else "NO")


def _fmt(value, scale=1.0, digits=2) -> str:
    if value is None:
        return "-"
    if math.isinf(value):
        return "> run"
    return f"{scale * value:.{digits}f}"


def metrics_table(runs, damping: dict | None = None, marked: frozenset = frozenset()) -> str:
    """The run's and the demo's table: one row per run (cosim.metrics definitions).

    ``damping``: run name -> the sway damping ratio of its linear model (a last
    column); ``marked``: runs whose linear model is not their loop (a ``*``).
    """
    open_loop = next((r.metrics.residual_amplitude for r in runs if r.name == "open_loop"), None)
    head = (
        f"{'variant':<22} {'residual':>9} {'% a/w2':>8} {'% open':>7} {'settling':>8} "
        f"{'peak':>6} {'peak acc.':>9} {'peak force':>10} {'stroke':>7} {'after rel.':>10} "
        f"{'delay':>5} {'v end':>7} {'x err':>7} {'at rest':>7}"
    )
    units = (
        f"{'':<22} {'[mm]':>9} {'':>8} {'loop':>7} {'[s]':>8} {'[mm]':>6} "
        f"{'[m/s2]':>9} {'[N]':>10} {'[mm]':>7} {'max [mm]':>10} {'[s]':>5} "
        f"{'[mm/s]':>7} {'[mm]':>7} {'':>7}"
    )
    if damping is not None:
        head += f" {'sway':>6}"
        units += f" {'zeta':>6}"
    units = units.rstrip()
    lines = [head, units]
    for run in runs:
        m = run.metrics
        share = (
            None
            if open_loop in (None, 0.0) or m.residual_amplitude is None
            else 100.0 * m.residual_amplitude / open_loop
        )
        line = (
            f"{run.name:<22} {_fmt(m.residual_amplitude, 1e3, 3):>9} "
            f"{_fmt(m.residual_percent_of_braking, 1, 3):>8} {_fmt(share, 1, 2):>7} "
            f"{_fmt(m.settling_time):>8} {_fmt(m.peak_deflection, 1e3, 1):>6} "
            f"{_fmt(m.peak_corrective_acceleration, 1, 3):>9} "
            f"{_fmt(m.peak_controller_force, 1, 0):>10} {_fmt(m.peak_stroke, 1e3, 1):>7} "
            f"{_fmt(m.max_deflection_after_release, 1e3, 1):>10} "
            f"{_fmt(m.command_end_delay):>5} {_fmt(m.rest_speed, 1e3, 3):>7} "
            f"{_fmt(m.rest_position_error, 1e3, 2):>7} {_rest(m.at_rest):>7}"
        )
        if damping is not None:
            line += f" {damping[run.name]:>6.3f}" + ("*" if run.name in marked else "")
        lines.append(line)
    return "\n".join(lines)


def stops_table(metrics) -> str:
    """One line per stop of the command (cosim.metrics: release, stand, residual, settling)."""
    lines = [
        f"{'stop':>4} {'release':>8} {'stand to':>9} {'a [m/s2]':>9} {'residual':>9} "
        f"{'% a/w2':>8} {'settling':>8} {'v [mm/s]':>8} {'x [mm]':>7} {'at rest':>7}  measured"
    ]
    for i, s in enumerate(metrics.stops, 1):
        lines.append(
            f"{i:>4} {s['release_time']:>8.3f} {s['stand_end']:>9.3f} "
            f"{s['braking_acceleration']:>9.3f} {_fmt(s['residual_amplitude'], 1e3, 3):>9} "
            f"{_fmt(s['residual_percent_of_braking'], 1, 3):>8} "
            f"{_fmt(s['settling_time']):>8} {_fmt(s.get('rest_speed'), 1e3, 3):>8} "
            f"{_fmt(s.get('rest_position_error'), 1e3, 2):>7} {_rest(s.get('at_rest')):>7}  "
            + ("yes" if s["measured"] else "no: the stand is shorter than 2 s")
        )
    return "\n".join(lines)


def no_stop_notes(metrics) -> list[str]:
    """One line when the command never left the truck at rest (an archive's table; a
    ``--manoeuvre`` or ``--set`` that does so is refused): what was scored instead."""
    return [
        f"note: the command never leaves the truck at rest: no stop to score; the "
        f"figures are taken from the end of its last command, at "
        f"{stop['release_time']:g} s, with the truck still moving"
        for stop in metrics.stops
        if not stop["stopped"]
    ]


def run_text(ran_text: str, run, written: tuple) -> str:
    """``cosim run``'s report: what ran, the metrics, each stop when there are several,
    the notes, and the files ``written`` (CSV, PNG or None)."""
    lines = [f"ran: {ran_text}", metrics_table([run])]
    if run.metrics.stop_count > 1:
        lines.append(stops_table(run.metrics))
    lines += no_stop_notes(run.metrics)
    lines.append("wrote " + " and ".join(str(p) for p in written if p is not None))
    return "\n".join(lines)


def archive_json(run, ran: dict, warnings: list[str]) -> dict:
    """``cosim run ARCHIVE --json``: the run, what ran (read back), its metrics per stop."""
    return {
        "variant": run.name,
        "step_size": float(run.result.time[1] - run.result.time[0]),
        "stop_time": float(run.result.time[-1]),
        **run.metrics.as_dict(),
        "stops": [dict(s) for s in run.metrics.stops],
        "ran": ran,
        "warnings": warnings,
    }
