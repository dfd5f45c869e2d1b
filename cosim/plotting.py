"""Figures of co-simulation results, in one style (matplotlib, no display needed).

Every figure of the project is made with :func:`new_figure` and written with
:func:`save`, so that sizes, fonts, grids and resolution agree.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure  # not pyplot: files only, and a third of its import time

from .outputs import Part, atomic_file

#: The project's figure style (matplotlib rc parameters).
STYLE: dict[str, Any] = {
    "figure.dpi": 120,
    "savefig.dpi": 120,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.grid": True,
    "grid.alpha": 0.4,
    "legend.fontsize": 8,
    "legend.framealpha": 0.9,
}


def new_figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (9, 4.5), **kwargs):
    """(figure, axes) in the project's style, constrained layout."""
    with matplotlib.rc_context(STYLE):  # type: ignore[arg-type]  # rc keys are typed as Literals
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)  # drawn off screen, as pyplot's Agg backend would
        axes = fig.subplots(nrows, ncols, **kwargs)
    for ax in axes.ravel() if hasattr(axes, "ravel") else [axes]:
        ax.grid(True, alpha=STYLE["grid.alpha"])
    return fig, axes


def save(fig, path: str | Path | Part) -> Path:
    """Write ``fig`` as PNG to ``path`` (folders made; whole or not at all).

    ``path`` may be a :class:`cosim.outputs.Part` of a set of files written together.
    """
    # A Figure outside pyplot is freed with its last reference: nothing to close.
    if isinstance(path, Part):
        with path.open("wb") as handle, matplotlib.rc_context(STYLE):  # type: ignore[arg-type]
            fig.savefig(handle, format="png")
        return path.final
    with atomic_file(path, "wb") as handle, matplotlib.rc_context(STYLE):  # type: ignore[arg-type]
        fig.savefig(handle, format="png")
    return Path(path)


def shade_command(ax, manoeuvre, end: float) -> None:
    """Shade the stretches of non-zero command (a go-stop or a table), up to ``end`` s:
    light where the truck speeds up (forward or in reverse), dark where it brakes."""
    import math

    labelled = set()
    for start, stop, value in manoeuvre.phases():
        if start >= end:
            continue
        # braking: the command against the motion (a reverse's first phase accelerates)
        middle = 0.5 * (start + (stop if math.isfinite(stop) else start + 2.0))
        kind = "braking" if value * manoeuvre.velocity_at(middle) < 0 else "accelerating"
        ax.axvspan(
            start,
            min(stop, end),
            color="0.93" if kind == "accelerating" else "0.85",
            label=None if kind in labelled else kind,
        )
        labelled.add(kind)


def plot_deflection(
    runs,
    path: str | Path | Part,
    title: str = "Mast deflection",
    manoeuvre=None,
    reference=None,
    stops=None,
) -> Path:
    """Plot ``plant.deflection`` of each run (objects with .name and .result).

    Parameters
    ----------
    runs : iterable
        Runs to overlay.
    path : path
        PNG file to write.
    manoeuvre : Manoeuvre or CommandTable, optional
        Shades the stretches of acceleration and braking.
    reference : cosim.metrics.SwayReference, optional
        Draws the settling band (5% of a/w^2) from release on and marks the
        residual's instant (release + 2 s).
    stops : sequence of dict, optional
        Per-stop figures (:attr:`cosim.metrics.Metrics.stops`): the band and the
        residual's instant of each stop, over its stand (instead of ``reference``).
    """
    fig, ax = new_figure(size=(9, 4.6))
    end = max(float(run.result.time[-1]) for run in runs)
    if manoeuvre is not None:
        shade_command(ax, manoeuvre, end)
    if stops:
        marked = False
        for i, stop in enumerate(stops):
            band = 1e3 * 0.05 * stop["braking_deflection"]
            ax.fill_between(
                [stop["release_time"], stop["stand_end"]],
                -band,
                band,
                color="C2",
                alpha=0.3,
                lw=0,
                label=None if i else "settling band (5% of a/w² of each stop)",
            )
            if stop["measured"]:
                ax.axvline(
                    stop["release_time"] + 2.0,
                    color="0.3",
                    lw=0.8,
                    ls="--",
                    label=None if marked else "residual measured (release + 2 s)",
                )
                marked = True
    elif reference is not None:
        band = 1e3 * reference.band
        ax.fill_between(
            [reference.release_time, end],
            -band,
            band,
            color="C2",
            alpha=0.3,
            lw=0,
            label=f"settling band ±{band:.2g} mm (5% of a/w²)",
        )
        ax.axvline(
            reference.evaluation_time,
            color="0.3",
            lw=0.8,
            ls="--",
            label="residual measured (release + 2 s)",
        )
    for run in runs:
        ax.plot(run.result.time, 1e3 * run.result["plant.deflection"], label=run.name, lw=1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(DEFLECTION_LABEL)
    ax.set_xlim(0.0, end)
    head, _, rest = title.partition("\n")
    fig.suptitle(head, fontsize=10)  # over the whole figure: the legend is beside the axes
    if rest:
        ax.set_title(rest, fontsize=7.5, loc="left")
    # beside the axes: inside, it hid the sway it labels
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7.5, borderaxespad=0.0)
    return save(fig, path)


#: The deflection axis's label, with its sign (in the label: a note inside the axes
#: was crossed by the release line and the curves).
DEFLECTION_LABEL = "deflection y = x_tip - x_tractor [mm]\ny < 0: tip behind, y > 0: ahead"
#: Line styles of the variants in the comparison figure: the recommended ones wide and
#: drawn last, the shapers dashed, so that curves that coincide stay visible.
VARIANT_STYLES: dict[str, dict[str, Any]] = {
    "open_loop": {"color": "C0", "lw": 1.0},
    "dashpot": {"color": "C1", "lw": 1.0},
    "pma_active_scheduled": {"color": "C4", "lw": 1.0},
    "shaper_zv": {"color": "C8", "lw": 1.3, "ls": (0, (1, 1.5))},
    "shaper_dashpot": {"color": "C6", "lw": 1.3, "ls": "--"},
    "dashpot_scheduled": {"color": "k", "lw": 2.2, "zorder": 6},
    "observer_lqg": {"color": "C3", "lw": 2.2, "zorder": 5},
}
#: The recommended variants (README) and why, for the legend.
RECOMMENDED = {
    "dashpot_scheduled": "recommended",
    "observer_lqg": "recommended on a truck's own sensors",
}


def plot_variants(
    runs,
    path: str | Path | Part,
    title: str,
    manoeuvre=None,
    reference=None,
    zoom: float = 4.5,
) -> Path:
    """The deflection of several variants: the whole run, and a zoom after release.

    The recommended variants (:data:`RECOMMENDED`) are drawn wide and last, the
    shapers dashed (:data:`VARIANT_STYLES`): several curves coincide while the truck
    brakes and differ only after release, which the lower panel shows (from 0.5 s
    before release to ``zoom`` s after it, the band at its scale).

    Parameters
    ----------
    runs : iterable
        Runs (objects with .name and .result) to overlay.
    path : path
        PNG file to write.
    title : str
        First line over the figure; further lines over the upper panel.
    manoeuvre : Manoeuvre or CommandTable, optional
        Shades the stretches of acceleration and braking.
    reference : cosim.metrics.SwayReference, optional
        The settling band and the residual's instant (release + 2 s).
    """
    runs = sorted(runs, key=lambda r: VARIANT_STYLES.get(r.name, {}).get("zorder", 2))
    fig, (top, low) = new_figure(2, 1, size=(9, 7.4), height_ratios=(3, 2))
    end = max(float(run.result.time[-1]) for run in runs)
    release = reference.release_time if reference is not None else 0.0
    window = (max(release - 0.5, 0.0), min(release + zoom, end))
    for ax in (top, low):
        if manoeuvre is not None:
            shade_command(ax, manoeuvre, end)
        if reference is not None:
            band = 1e3 * reference.band
            ax.fill_between(
                [reference.release_time, end],
                -band,
                band,
                color="C2",
                alpha=0.3,
                lw=0,
                label=f"settling band ±{band:.2g} mm (5% of a/w²)",
            )
            ax.axvline(
                reference.evaluation_time,
                color="0.3",
                lw=0.8,
                ls="--",
                label="residual measured (release + 2 s)",
            )
        for run in runs:
            style = {"lw": 1.2, **VARIANT_STYLES.get(run.name, {})}
            why = RECOMMENDED.get(run.name)
            ax.plot(
                run.result.time,
                1e3 * run.result["plant.deflection"],
                label=run.name + (f" ({why})" if why else ""),
                **style,
            )
        ax.set_ylabel(DEFLECTION_LABEL)
    top.set_xlim(0.0, end)
    low.set_xlim(*window)
    if reference is not None:
        # the band's scale (8 half-widths): the controllers settling into it; the
        # braking deflection and open loop's swing run off it
        half = 8e3 * reference.band
        low.set_ylim(-half, half)
    low.set_xlabel("time [s]")
    low.set_title(
        f"after release at {release:g} s (the end of the driver's command), at the "
        "settling band's scale",
        fontsize=8,
        loc="left",
    )
    head, _, rest = title.partition("\n")
    fig.suptitle(head, fontsize=10)
    if rest:
        top.set_title(rest, fontsize=7.5, loc="left")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7.5, borderaxespad=0.0)
    return save(fig, path)
