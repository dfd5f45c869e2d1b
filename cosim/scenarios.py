"""Shortcuts over :mod:`cosim.variants` used by tests and the command line."""

from __future__ import annotations

from pathlib import Path

from mastsway.lumped import DriveMode

from .variants import DEFAULT_BUILD_DIR, Run, run_variant

__all__ = ["DEFAULT_BUILD_DIR", "Run", "run_open_loop"]


def run_open_loop(
    step_size: float = 1e-3,
    stop_time: float = 20.0,
    drive_mode: DriveMode = DriveMode.ACCELERATION,
    build_dir: str | Path = DEFAULT_BUILD_DIR,
    plant_parameters: dict | None = None,
    operator_parameters: dict | None = None,
) -> Run:
    """The ``open_loop`` variant with a drive mode and parameter overrides."""
    overrides: dict[str, float] = {"plant.drive_mode": int(DriveMode(drive_mode))}
    overrides.update({f"plant.{k}": v for k, v in (plant_parameters or {}).items()})
    overrides.update({f"operator.{k}": v for k, v in (operator_parameters or {}).items()})
    return run_variant(
        "open_loop",
        step_size,
        stop_time,
        build_dir,
        overrides,
        name=f"open_loop_{DriveMode(drive_mode).name.lower()}",
    )
