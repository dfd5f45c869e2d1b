"""Ready-made systems and runs: the plant driven by the operator.

``run_open_loop`` is what ``python -m cosim run`` and ``make demo`` call;
tests call it too, so the command line cannot drift from what is tested.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mastsway.lumped import DriveMode
from mastsway.manoeuvre import Manoeuvre

from .master import ComponentSpec, Connection, Result, System, cosimulate
from .metrics import Metrics, compute_metrics

#: Where ``make build`` puts the FMUs, relative to the repository root.
DEFAULT_BUILD_DIR = Path(__file__).resolve().parent.parent / "build"


def open_loop_system(build_dir: str | Path = DEFAULT_BUILD_DIR,
                     drive_mode: DriveMode = DriveMode.ACCELERATION,
                     plant_parameters: dict | None = None,
                     operator_parameters: dict | None = None) -> System:
    """Operator -> plant, no controller.

    Both drive signals are connected; the plant's ``drive_mode`` picks the
    one it uses. Order: plant, then operator (see :mod:`cosim.master`).
    """
    build_dir = Path(build_dir)
    plant = {"drive_mode": int(DriveMode(drive_mode)), **(plant_parameters or {})}
    return System(
        components=(
            ComponentSpec("plant", build_dir / "LumpedPlant.fmu", plant),
            ComponentSpec("operator", build_dir / "Operator.fmu", dict(operator_parameters or {})),
        ),
        connections=(
            Connection("operator.drive_force", "plant.drive_force"),
            Connection("operator.drive_acceleration", "plant.drive_acceleration"),
        ),
    )


@dataclass
class Run:
    """A finished run: its recorded outputs and its figures of merit."""

    name: str
    result: Result
    metrics: Metrics


def run_open_loop(step_size: float = 1e-3, stop_time: float = 20.0,
                  drive_mode: DriveMode = DriveMode.ACCELERATION,
                  build_dir: str | Path = DEFAULT_BUILD_DIR,
                  plant_parameters: dict | None = None,
                  operator_parameters: dict | None = None) -> Run:
    """Co-simulate the operator driving the plant; compute the metrics."""
    system = open_loop_system(build_dir, drive_mode, plant_parameters, operator_parameters)
    result = cosimulate(system, step_size=step_size, stop_time=stop_time)
    manoeuvre = Manoeuvre(**{k: v for k, v in (operator_parameters or {}).items()
                             if k in Manoeuvre.__dataclass_fields__})
    metrics = compute_metrics(result.time, result["plant.deflection"], manoeuvre.braking_end)
    name = f"open_loop_{DriveMode(drive_mode).name.lower()}"
    return Run(name, result, metrics)
