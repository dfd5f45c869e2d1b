"""Plots of co-simulation results (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no screen on CI
import matplotlib.pyplot as plt  # noqa: E402


def plot_deflection(runs, path: str | Path, title: str = "Mast deflection",
                    manoeuvre=None) -> Path:
    """Plot ``plant.deflection`` of each run (objects with .name and .result).

    Parameters
    ----------
    runs : iterable
        Runs to overlay.
    path : path
        PNG file to write.
    manoeuvre : mastsway.manoeuvre.Manoeuvre, optional
        Shades the acceleration and braking phases.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    if manoeuvre is not None:
        ax.axvspan(manoeuvre.acceleration_start, manoeuvre.acceleration_end, color="0.92",
                   label="accelerating")
        ax.axvspan(manoeuvre.braking_start, manoeuvre.braking_end, color="0.85", label="braking")
    for run in runs:
        ax.plot(run.result.time, 1e3 * run.result["plant.deflection"], label=run.name, lw=1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("deflection x_tip - x_tractor [mm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.4)
    ax.legend(loc="upper right", fontsize="small")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
