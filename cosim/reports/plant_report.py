"""Reports on the continuous mast model: calibration, convergence, and the
lumped-against-continuous comparison under every controller variant.

``python -m cosim continuous`` prints the calibration and convergence tables;
``python -m cosim compare-plants --out results`` runs every variant with both
plants at three Table A2 conditions, prints the table and writes
``results/plant_comparison.png``.
"""

from __future__ import annotations

import math
from pathlib import Path

from mastsway.continuous import calibrate_root_stiffness, reach_truck_mast
from mastsway.parameters import SEED_DEFAULT_CONDITION
from mastsway.schedule import table_a2_points
from mastsway.stiffness import clamped_natural_frequency, geometric_stiffness

from ..variants import DEFAULT_BUILD_DIR, load_variant, run_variant

CONDITIONS = ("seed_default", "h300in_load750lb", "h180in_load3000lb")
VARIANTS = ("open_loop", "dashpot", "pma_passive", "pma_active")


def calibration_table() -> str:
    """Per Table A2 row: geometric frequencies (lumped, continuous) and k_theta."""
    lines = [
        "condition           f_n [Hz]  lumped geom. ratio  beam clamped [Hz]  ratio  "
        "k_theta [N m/rad]  f2 calibrated [Hz]"
    ]
    for p in table_a2_points():
        truck = p.truck()
        lumped = clamped_natural_frequency(geometric_stiffness(truck), truck.tip_mass)
        clamped = reach_truck_mast(p.fork_height, p.load).clamped_frequencies()[0]
        k = calibrate_root_stiffness(p)
        f2 = reach_truck_mast(p.fork_height, p.load, root_stiffness=k).clamped_frequencies()[1]
        lines.append(
            f"{p.name:<19} {p.natural_frequency:>8.4f} {lumped / p.natural_frequency:>19.2f}"
            f" {clamped:>18.3f} {clamped / p.natural_frequency:>6.2f} {k:>18.3e}"
            f" {f2:>19.2f}"
        )
    return "\n".join(lines)


def convergence_table() -> str:
    """First three clamped frequencies at the seed default against N."""
    p = SEED_DEFAULT_CONDITION
    k = calibrate_root_stiffness(p, n_modes=8)
    lines = [
        f"seed default (360 in, 1500 lb), root stiffness {k:.4e} N m/rad (calibrated with N = 8)",
        "  N     f1 [Hz]     f2 [Hz]     f3 [Hz]",
    ]
    for n in range(1, 9):
        f = reach_truck_mast(
            p.fork_height, p.load, root_stiffness=k, n_modes=n
        ).clamped_frequencies()
        cells = [f"{x:>11.5f}" for x in f[:3]] + ["          -"] * (3 - min(3, len(f)))
        lines.append(f"  {n}" + " " + " ".join(cells))
    return "\n".join(lines)


def compare_plants(
    out: Path, step: float = 1e-3, stop: float = 30.0, build_dir: Path = DEFAULT_BUILD_DIR
) -> tuple[str, Path]:
    """Run every variant with both plants at :data:`CONDITIONS`; table and figure."""
    from ..progress import progress

    rows: list[tuple] = []
    traces = {}
    cases = [
        (name, condition, plant)
        for name in VARIANTS
        for condition in CONDITIONS
        for plant in ("LumpedPlant", "ContinuousPlant")
    ]
    for name, condition, plant in progress(cases, len(cases), "compare-plants"):
        base = load_variant(name)
        variant = base.with_plant(plant)
        run = run_variant(variant, step, stop, build_dir, variant.condition(condition))
        m = run.metrics
        rows.append(
            (
                name,
                condition,
                plant.replace("Plant", "").lower(),
                m.peak_deflection,
                m.residual_amplitude,
                m.residual_percent_of_braking,
                m.settling_time,
            )
        )
        if condition == "seed_default":
            traces[(name, plant)] = (run.result.time, run.result["plant.deflection"])
    lines = [
        f"{'variant':<12} {'condition':<18} {'plant':<10} {'peak [mm]':>9} "
        f"{'residual [mm]':>13} {'% a/w2':>7} {'settling [s]':>12}"
    ]
    for v, c, p, peak, res, share, settle in rows:
        settle_text = "> run" if math.isinf(settle) else f"{settle:.2f}"
        lines.append(
            f"{v:<12} {c:<18} {p:<10} {1e3 * peak:>9.2f} {1e3 * res:>13.3f} "
            f"{share:>7.3f} {settle_text:>12}"
        )
    from ..plotting import new_figure, save, shade_command

    fig, axes = new_figure(2, 2, size=(11, 7), sharex=True)
    seed = load_variant("open_loop")
    manoeuvre, reference = seed.manoeuvre(), seed.reference()
    for ax, name in zip(axes.flat, VARIANTS):
        shade_command(ax, manoeuvre, stop)
        band = 1e3 * reference.band
        ax.fill_between(
            [reference.release_time, stop],
            -band,
            band,
            color="C2",
            alpha=0.15,
            lw=0,
            label=f"settling band ±{band:.2g} mm",
        )
        for plant, style in (("LumpedPlant", "-"), ("ContinuousPlant", "--")):
            t, y = traces[(name, plant)]
            ax.plot(t, 1e3 * y, style, lw=1.1, label=plant.replace("Plant", " plant").lower())
        ax.set_title(name)
        ax.set_ylabel("deflection y = x_tip - x_tractor [mm]")
        ax.set_xlim(0.0, stop)
        if ax is axes.flat[0]:  # one legend: every panel draws the same things
            ax.legend(fontsize=7.5, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    from mastsway import __version__

    fig.suptitle(
        "Seed manoeuvre at the seed default (360 in, 1500 lb): lumped against "
        f"continuous plant\nmastsway {__version__}, step {step:g} s; y > 0: mast tip "
        "ahead of the tractor"
    )
    png = save(fig, out / "plant_comparison.png")
    return "\n".join(lines), png
