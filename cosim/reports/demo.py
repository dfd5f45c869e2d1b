"""``make demo``: every variant under the seed manoeuvre at the seed default point, a
table, one CSV each and one comparison figure (``cosim demo``)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["DEMO_PLOTTED", "demo"]

#: Variants drawn in the demo's figure (the table has every variant): open loop, the
#: seed's dashpot, the recommended ones (README), a proof mass and two shapers.
DEMO_PLOTTED = (
    "open_loop",
    "dashpot",
    "dashpot_scheduled",
    "observer_lqg",
    "shaper_zv",
    "shaper_dashpot",
    "pma_active_scheduled",
)


def demo(out: Path, step: float, stop: float, build: Path, overrides: dict) -> str:
    """Run every variant, write ``out/<variant>.csv`` and ``out/deflection.png``
    together, and return the text ``cosim demo`` prints."""
    from ..analysis import linear_variant
    from ..outputs import atomic_paths, check_out_dir, output_lock
    from ..progress import progress
    from ..run_outputs import describe_run
    from ..variants import load_variant, run_variant, variant_names
    from .run_report import METRICS_NOTE, metrics_table

    check_out_dir(out)  # before simulating
    names = sorted(variant_names(), key=lambda v: (v != "open_loop", v))
    runs = [
        run_variant(name, step, stop, build, overrides)
        for name in progress(names, len(names), "demo")
    ]
    linear = {run.name: linear_variant(run.name, overrides) for run in runs}
    damping = {name: lv.sway_damping() for name, lv in linear.items()}
    marked = frozenset(name for name, lv in linear.items() if lv.note)
    base = load_variant("open_loop")
    manoeuvre = base.manoeuvre(overrides)
    png = out / "deflection.png"
    with (
        output_lock(out),
        atomic_paths(*[out / f"{r.name}.csv" for r in runs], png) as parts,
    ):
        for run, part in zip(runs, parts):
            run.result.write_csv(part, comment=describe_run(run.name, None, overrides, step))
        from ..plotting import plot_variants

        plotted = [r for r in runs if r.name in DEMO_PLOTTED]
        plot_variants(
            plotted,
            parts[-1],
            title=f"Seed manoeuvre at the seed default (360 in, 1500 lb): mast deflection of "
            f"{len(plotted)} of the {len(runs)} variants (the table has every one)\n"
            + describe_run(f"{len(runs)} variants run", None, overrides, step, kind=""),
            manoeuvre=manoeuvre,
            reference=base.reference(overrides),
        )
    braking = manoeuvre.phases()[-1]
    lines = [
        f"Seed manoeuvre (0.5 m/s^2 for 2 s, braking {braking[0]:g}-"
        f"{braking[1]:g} s), seed default point, step {step:g} s, {stop:g} s",
        METRICS_NOTE,
        metrics_table(runs, damping, marked),
    ]
    if marked:
        lines.append(
            f"* {', '.join(sorted(marked))}: sway zeta of a linear model without the "
            "sensors, the observer and the drive (`cosim analyze` says what it holds)"
        )
    lines.append(
        f"wrote {len(runs)} CSV files ({', '.join(r.name for r in runs[:2])}, ...) and {png}"
    )
    return "\n".join(lines)
