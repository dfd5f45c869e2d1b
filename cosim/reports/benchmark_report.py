"""Tables and figures of the benchmark (:mod:`cosim.studies.benchmark`)."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from ..studies.benchmark import FREQUENCY_ERRORS, TARGETS, applicable, summary, verdict


def _num(value, digits=3, scale=1.0) -> str:
    if value is None:
        return "-"
    if math.isinf(value):
        return "> run"
    return f"{scale * value:.{digits}g}" if abs(scale * value) < 1e4 else f"{scale * value:.0f}"


def _rest_target() -> str:
    limits = TARGETS["all"]
    return f"<= {1e3 * limits['rest_speed']:g}/{1e3 * limits['rest_position_error']:g}"


def _rest_cell(figures: dict) -> str:
    speed, error = figures.get("rest_speed"), figures.get("rest_position_error")
    if speed is None or speed.worst is None or error is None or error.worst is None:
        return "-"
    return f"{_num(speed.worst, 2, 1e3)}/{_num(error.worst, 2, 1e3)}"


def summary_table(rows: list[dict]) -> str:
    """One line per variant: worst (and median) of the figures each target is set on."""
    stats = summary(rows)
    t = TARGETS
    points = {r["condition"] for r in rows}
    head = [
        "residual: % of the braking deflection a/w^2 at release + 2 s; settling: s from "
        "release into 5% of a/w^2; worst over the runs (median in brackets)",
        "release: the end of the driver's command, for every variant; a shaper's 'delay' "
        "(how much later the command the plant received ends) is inside its settling",
        "at rest: the worst tractor speed (mm/s) and position error against the driver's "
        "command integrated twice (mm) at the end of a scored stand, over every run",
        "settling is the operator's wait from their own release; stroke: the proof mass's, "
        "or the payload's travel on the reach ram relative to the mast top (worst run)",
        f"{'':<22} {f'nominal, {len(points)} points':^27} {'freq. error +-25%':^19} "
        f"{'lag 40-120':^10} "
        f"{'continuous':^10} {'faults':^8} {'all runs':^31} {'':>7} {'at rest':>13}",
        f"{'variant':<22} {'residual':>16} {'settling':>10} {'residual':>9} {'settling':>9} "
        f"{'residual':>10} {'residual':>10} {'residual':>8} {'acc. m/s2':>10} {'peak/(a/w2)':>11} "
        f"{'stroke mm':>9} {'delay s':>7} {'mm/s / mm':>13}  target",
        f"{'target':<22} {'<= ' + str(t['nominal']['residual_percent_of_braking']):>16} "
        f"{'<= ' + str(t['nominal']['settling_time']):>10} "
        f"{'<= ' + str(t['frequency_error']['residual_percent_of_braking']):>9} "
        f"{'<= ' + str(t['frequency_error']['settling_time']):>9} "
        f"{'<= ' + str(t['drive_lag']['residual_percent_of_braking']):>10} "
        f"{'<= ' + str(t['continuous']['residual_percent_of_braking']):>10} "
        f"{'<= ' + str(t['faults']['residual_percent_of_braking']):>8} "
        f"{'<= ' + str(t['all']['peak_corrective_acceleration']):>10} {'':>11} {'':>9} "
        f"{'':>7} {_rest_target():>13}",
    ]
    lines = list(head)
    for variant, per in stats.items():
        need = applicable(variant)

        def cell(study, key, width, median=False, per=per, need=need):
            if study not in per:
                return f"{('n/a' if study not in need else 'not run'):>{width}}"
            f = per[study][key]
            text = _num(f.worst)
            if median:
                text += f" ({_num(f.median, 2)})"
            return f"{text:>{width}}"

        ok, _ = verdict(variant, per)
        mine = [r for r in rows if r["variant"] == variant]
        peak = max(r["peak_deflection"] / r["braking_deflection"] for r in mine)
        delays = [r["command_end_delay"] for r in mine if r.get("command_end_delay") is not None]
        delay = _num(max(delays), 2) if delays else "-"
        # the proof mass's stroke, or the payload's travel on the reach ram relative to
        # the mast top (the reach variants' metrics stroke, cosim/variants/reach_*.toml)
        strokes = [r["peak_stroke"] for r in mine if r.get("peak_stroke") is not None]
        stroke = _num(max(strokes), 3, 1e3) if strokes else "-"
        lines.append(
            f"{variant:<22} {cell('nominal', 'residual_percent_of_braking', 16, True)} "
            f"{cell('nominal', 'settling_time', 10)} "
            f"{cell('frequency_error', 'residual_percent_of_braking', 9)} "
            f"{cell('frequency_error', 'settling_time', 9)} "
            f"{cell('drive_lag', 'residual_percent_of_braking', 10)} "
            f"{cell('continuous', 'residual_percent_of_braking', 10)} "
            f"{cell('faults', 'residual_percent_of_braking', 8)} "
            f"{cell('all', 'peak_corrective_acceleration', 10)} {peak:>11.2f} {stroke:>9} "
            f"{delay:>7} "
            f"{_rest_cell(per.get('all', {})):>13}  {'meets' if ok else 'misses'}"
        )
    return "\n".join(lines)


def worst_cases(rows: list[dict], variant: str) -> str:
    """Where ``variant`` is worst, metric by metric and study by study."""
    per = summary(rows).get(variant, {})
    lines = [f"{variant}: worst cases"]
    for study, figures in per.items():
        if study == "all":
            continue
        parts = []
        for key, label in (
            ("residual_percent_of_braking", "residual %"),
            ("settling_time", "settling s"),
            ("peak_corrective_acceleration", "acc. m/s2"),
            ("peak_deflection", "peak mm"),
        ):
            f = figures[key]
            if f.worst is not None:
                scale = 1e3 if key == "peak_deflection" else 1.0
                parts.append(f"{label} {_num(f.worst, 3, scale)} at {f.where}")
        lines.append(f"  {study:<16} " + "; ".join(parts))
    _, missed = verdict(variant, per)
    lines.append("  meets every target" if not missed else "  misses: " + "; ".join(missed))
    return "\n".join(lines)


def point_table(rows: list[dict], study: str = "nominal") -> str:
    """Residual (% of a/w^2) and settling (s) at every point, one column per variant."""
    chosen = [r for r in rows if r["study"] == study]
    variants = list(dict.fromkeys(r["variant"] for r in chosen))
    conditions = list(dict.fromkeys(r["condition"] for r in chosen))
    by = {(r["condition"], r["variant"]): r for r in chosen}
    lines = [
        f"{study}: residual % of a/w^2 / settling s",
        f"{'condition':<19}" + "".join(f" {v[:15]:>15}" for v in variants),
    ]
    for c in conditions:
        line = f"{c:<19}"
        for v in variants:
            r = by.get((c, v))
            cell = (
                "-"
                if r is None
                else (f"{_num(r['residual_percent_of_braking'], 2)}/{_num(r['settling_time'], 2)}")
            )
            line += f" {cell:>15}"
        lines.append(line)
    return "\n".join(lines)


def _label(value: float) -> str:
    """A residual in % as a short label: 156, 8.2, 0.069, 3e-12."""
    if value >= 10:
        return f"{value:.0f}"
    if value >= 0.01:
        return f"{value:.2g}"
    return f"{value:.0e}".replace("e-0", "e-")


def plot_point_map(rows: list[dict], path: Path) -> Path:
    """Residual of each variant over fork height x load (nominal, lumped plant)."""
    from mastsway.units import kg_to_lb, m_to_in

    from ..plotting import new_figure, save

    nominal = [r for r in rows if r["study"] == "nominal"]
    # one square per variant and point: the worst of its noise draws (--noise-seeds)
    worst: dict[tuple[str, str], dict] = {}
    for r in nominal:
        key = (r["variant"], r["condition"])
        if key not in worst or (
            r["residual_percent_of_braking"] > worst[key]["residual_percent_of_braking"]
        ):
            worst[key] = r
    chosen = list(worst.values())
    draws = max(Counter((r["variant"], r["condition"]) for r in nominal).values())
    variants = list(dict.fromkeys(r["variant"] for r in chosen))
    cols = min(4, len(variants))
    nrows = math.ceil(len(variants) / cols)
    fig, axes = new_figure(
        nrows, cols, size=(max(3.3 * cols, 5.2), 2.9 * nrows + 0.8), sharex=True, sharey=True
    )
    axes = np.atleast_1d(axes).ravel()
    import matplotlib.colors as mcolors

    values = [max(r["residual_percent_of_braking"], 1e-4) for r in chosen]
    norm = mcolors.LogNorm(vmin=max(min(values), 1e-4), vmax=max(values))
    for ax, variant in zip(axes, variants):
        mine = [r for r in chosen if r["variant"] == variant]
        x = [kg_to_lb(r["payload_mass"]) for r in mine]
        y = [m_to_in(r["fork_height"]) for r in mine]
        v = [max(r["residual_percent_of_braking"], 1e-4) for r in mine]
        scatter = ax.scatter(x, y, c=v, norm=norm, cmap="viridis", s=520, marker="s")
        for xi, yi, vi, r in zip(x, y, v, mine):
            ax.annotate(
                _label(r["residual_percent_of_braking"]),
                (xi, yi),
                ha="center",
                va="center",
                fontsize=6.2,
                color="white" if norm(vi) < 0.6 else "black",
            )
        ax.set_title(variant, fontsize=9)
        ax.set_xlim(-400, 3400)
        ax.set_ylim(160, 380)
    for ax in axes[len(variants) :]:
        ax.set_visible(False)
    for ax in axes[::cols]:
        ax.set_ylabel("fork height [in]")
    for ax in axes[-cols:]:
        ax.set_xlabel("load [lb]")
    # two lines: one line is longer than a one-row figure is high
    fig.colorbar(
        scatter,
        ax=axes.tolist(),
        label="residual at release + 2 s [% of a/w²]\n(colours below 1e-4 as 1e-4)",
        shrink=0.8,
    )
    points = len({r["condition"] for r in chosen})
    # two lines: a figure of one panel is narrower than the title on one line
    drawn = f", the worst of {draws} noise draws" if draws > 1 else ""
    fig.suptitle(
        f"Residual sway at {points} operating points{drawn}\n(lumped plant, nominal design; "
        "python -m cosim benchmark)"
    )
    return save(fig, path)


def plot_sensitivity(rows: list[dict], path: Path) -> Path:
    """Residual against frequency-estimate error, per scheduled variant (worst and median)."""
    from ..plotting import new_figure, save

    fig, ax = new_figure(size=(8, 4.8))
    errors = sorted({0.0, *FREQUENCY_ERRORS})
    variants = list(dict.fromkeys(r["variant"] for r in rows if r["study"] == "frequency_error"))
    clamped = False
    for i, variant in enumerate(variants):
        worst, median = [], []
        for e in errors:
            study = "nominal" if e == 0.0 else "frequency_error"
            vals = [
                max(r["residual_percent_of_braking"], 1e-5)
                for r in rows
                if r["variant"] == variant
                and r["study"] == study
                and math.isclose(r["frequency_error"], e)
            ]
            clamped |= any(v <= 1e-5 for v in vals)
            worst.append(max(vals) if vals else np.nan)
            median.append(float(np.median(vals)) if vals else np.nan)
        color = f"C{i}"
        pct = [100 * e for e in errors]
        ax.plot(pct, worst, "-o", color=color, ms=4, label=f"{variant} (worst)")
        ax.plot(pct, median, "--", color=color, lw=1, alpha=0.8)
    target = TARGETS["frequency_error"]["residual_percent_of_braking"]
    ax.axhline(target, color="k", lw=0.8, ls=":")
    ax.annotate(
        f"target {target:g}% at +-25%",
        (-25, target),
        xytext=(2, 3),
        textcoords="offset points",
        fontsize=8,
    )
    if clamped:  # exact shapers at 0% leave ~1e-12%: drawn on a floor, said so
        ax.axhline(1e-5, color="0.6", lw=0.6)
        ax.annotate(
            "below 1e-5 (exact shapers at 0%): drawn at 1e-5",
            (-25, 1e-5),
            xytext=(2, 4),
            textcoords="offset points",
            fontsize=7.5,
            color="0.35",
        )
    ax.set_yscale("log")
    ax.set_xlabel("error of the design's sway frequency [%] (schedule off, plant not)")
    ax.set_ylabel("residual at release + 2 s [% of a/w²]")
    points = len({r["condition"] for r in rows})
    seeds = {r.get("noise_seed") for r in rows if r["study"] == "frequency_error"} - {None}
    over = f"{points} points" if not seeds else f"{points} points x their noise draws"
    ax.set_title(
        f"Sensitivity to the frequency estimate (solid: worst of {over}, dashed: median)",
        fontsize=10,
    )
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    return save(fig, path)


def _stands(rows: list[dict], variant: str) -> bool:
    """Whether every run of ``variant`` ended each scored stop at rest (or did not say)."""
    return all(r.get("at_rest") is not False for r in rows if r["variant"] == variant)


def noise_table(rows: list[dict]) -> str:
    """The noise as a distribution: for each variant run at several accelerometer
    seeds, per study, the residual and the settling time over every run (each case
    at each of its seeds): median, 95th percentile, worst and where."""
    from ..studies.benchmark import NOISE_STUDIES

    noisy = [r for r in rows if r.get("noise_seed") is not None]
    if not noisy:
        return ""
    seeds: dict[tuple, int] = {}
    for r in noisy:  # draws per case: the case's rows without their seed
        key = (r["variant"], r["study"], r["condition"], r["frequency_error"], r["fault"])
        seeds[key] = seeds.get(key, 0) + 1
    per_case = sorted(set(seeds.values()))
    stats = summary(noisy)
    lines = [
        f"noise as a distribution: {'/'.join(map(str, per_case))} accelerometer seeds per "
        "case (independent streams), residual % of a/w^2 and settling s over every run",
        f"  {'variant':<18} {'study':<16} {'runs':>5} {'residual median':>15} {'p95':>7} "
        f"{'worst':>7} {'target':>7} {'settling median':>15} {'p95':>6} {'worst':>6}  "
        "worst residual at",
    ]
    for variant, per in stats.items():
        for study in NOISE_STUDIES:
            if study not in per:
                continue
            res, settle = per[study]["residual_percent_of_braking"], per[study]["settling_time"]
            limit = TARGETS[study]["residual_percent_of_braking"]
            lines.append(
                f"  {variant:<18} {study:<16} {res.runs:>5} {_num(res.median):>15} "
                f"{_num(res.p95):>7} {_num(res.worst):>7} {'<= ' + str(limit):>7} "
                f"{_num(settle.median):>15} {_num(settle.p95):>6} {_num(settle.worst):>6}  "
                f"{res.where}"
            )
    return "\n".join(lines)


def verdicts_text(rows: list[dict], per_point: bool = False) -> str:
    """The summary table, which variants meet every target (and every one but the
    continuous plant's), the worst cases of the first that meets them, and with
    ``per_point`` every point's nominal row: what ``cosim benchmark`` prints."""
    stats = summary(rows)
    meeting = [v for v, per in stats.items() if verdict(v, per)[0]]
    lumped = [
        v
        for v, per in stats.items()
        if verdict(v, {k: f for k, f in per.items() if k != "continuous"}, skip=("continuous",))[0]
    ]
    lines = [
        summary_table(rows),
        "variants that meet every target: " + (", ".join(meeting) or "none"),
        "... every target but the continuous plant's: " + (", ".join(lumped) or "none"),
        "trucks not at rest after a stop (1 mm/s, 10 mm against the driver's command): "
        + (", ".join(v for v in stats if not _stands(rows, v)) or "none"),
    ]
    lines += [worst_cases(rows, variant) for variant in (meeting or lumped or list(stats))[:1]]
    noise = noise_table(rows)
    if noise:
        lines.append(noise)
    if per_point:
        lines.append(point_table(rows))
    return "\n".join(lines)


def write_outputs(rows: list[dict], out: Path) -> list[Path]:
    """``benchmark.csv`` and the figures its studies have (the point map, the
    sensitivity to a frequency error) in ``out``."""
    from ..studies.benchmark import write_csv

    paths = [write_csv(rows, out / "benchmark.csv")]
    if any(r["study"] == "nominal" for r in rows):
        paths.append(plot_point_map(rows, out / "benchmark_points.png"))
    if any(r["study"] == "frequency_error" for r in rows):
        paths.append(plot_sensitivity(rows, out / "benchmark_sensitivity.png"))
    return paths


def main(argv: list[str] | None = None) -> int:
    """``python -m cosim.reports.benchmark_report results/benchmark.csv``: the tables again.

    The summary, the verdicts and the recommended variant's worst cases, from
    a benchmark's CSV (no run).
    """
    import argparse
    import sys

    from ..fmu import CosimError
    from ..studies.benchmark import read_csv

    parser = argparse.ArgumentParser(prog="python -m cosim.reports.benchmark_report")
    parser.add_argument("csv", type=Path, help="a benchmark.csv (python -m cosim benchmark)")
    parser.add_argument("--per-point", action="store_true", help="also every point's row")
    args = parser.parse_args(argv)
    try:
        rows = read_csv(args.csv)
    except CosimError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    manoeuvres = sorted({r["manoeuvre"] for r in rows})
    print(f"{', '.join(manoeuvres)} manoeuvre, {len(rows)} runs from {args.csv}")
    print(verdicts_text(rows, args.per_point))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
