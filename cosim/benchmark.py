"""Benchmark: every controller variant at every operating point.

``python -m cosim benchmark --out results`` co-simulates each variant at
``seed_default`` and every Table A2 row (the parameter sets of
:func:`mastsway.configure.parameter_sets`, from the schedule), with the
lumped plant, the continuous one or both; prints the residual sway per
condition and variant and writes ``results/benchmark.csv`` with every
metric.

A benchmark is a list of :class:`Case` objects and one pure function,
:func:`run_case`, from a case to a row of plain values: both pickle, so the
cases can be spread over processes (``--workers``) or over a cluster
(dask.distributed: ``client.gather(client.map(run_case, cases, step_size=...))``)
without changes here.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial
from multiprocessing import get_context
from pathlib import Path

from .fmu import CosimError
from .variants import DEFAULT_BUILD_DIR, PLANTS, load_variant, run_variant, variant_names

#: Columns of a benchmark row, in CSV order (SI units; None where not applicable).
COLUMNS = ("variant", "condition", "plant", "fork_height", "payload_mass", "natural_frequency",
           "damping_ratio", "linear_sway_damping", "peak_deflection", "residual_amplitude",
           "settling_time", "peak_controller_force", "peak_stroke")


@dataclass(frozen=True)
class Case:
    """One co-simulation of the benchmark: a variant at a parameter set, with a plant."""

    variant: str
    condition: str
    plant: str = "LumpedPlant"


def cases(variants: Iterable[str] | None = None, conditions: Iterable[str] | None = None,
          plants: Iterable[str] = ("LumpedPlant",)) -> list[Case]:
    """Every combination, condition-major; defaults: every variant and parameter set.

    Raises
    ------
    CosimError
        Naming an unknown variant, condition or plant.
    """
    from mastsway.configure import parameter_sets

    known_sets = list(parameter_sets())
    variants = sorted(variant_names(), key=lambda v: (v != "open_loop", v)) \
        if variants is None else list(dict.fromkeys(variants))  # repeated names once
    conditions = known_sets if conditions is None else list(dict.fromkeys(conditions))
    plants = list(dict.fromkeys(plants))
    for kind, given, known in (("variant", variants, variant_names()),
                               ("condition", conditions, known_sets),
                               ("plant", plants, list(PLANTS))):
        if not given:
            raise CosimError(f"no {kind} given: choose from {', '.join(known)}")
        for name in given:
            if name not in known:
                raise CosimError(f"{kind} {name!r}: choose from {', '.join(known)}")
    return [Case(v, c, p) for c in conditions for p in plants for v in variants]


def run_case(case: Case, step_size: float = 1e-3, stop_time: float = 30.0,
             build_dir: str | Path = DEFAULT_BUILD_DIR) -> dict:
    """Co-simulate one case; a row with the keys of :data:`COLUMNS`.

    The linear sway damping (smallest damping ratio of the closed loop's
    oscillatory poles, python-control model of :mod:`cosim.analysis`) is
    given for the lumped plant only.
    """
    from mastsway.configure import parameter_sets

    from .analysis import linear_variant

    variant = load_variant(case.variant).with_plant(case.plant)
    overrides = variant.condition(case.condition)
    run = run_variant(variant, step_size, stop_time, build_dir, overrides)
    by_model = parameter_sets()[case.condition]
    # the operating point: fork height from the continuous plant's set, the rest lumped
    point = {**by_model["ContinuousPlant"], **by_model["LumpedPlant"]}
    damping = (linear_variant(variant, overrides).sway_damping()
               if case.plant == "LumpedPlant" else None)
    m = run.metrics
    return {"variant": case.variant, "condition": case.condition, "plant": case.plant,
            "fork_height": point["fork_height"], "payload_mass": point["payload_mass"],
            "natural_frequency": point["natural_frequency"],
            "damping_ratio": point["damping_ratio"], "linear_sway_damping": damping,
            "peak_deflection": m.peak_deflection, "residual_amplitude": m.residual_amplitude,
            "settling_time": m.settling_time, "peak_controller_force": m.peak_controller_force,
            "peak_stroke": m.peak_stroke}


def run_cases(all_cases: list[Case], step_size: float = 1e-3, stop_time: float = 30.0,
              build_dir: str | Path = DEFAULT_BUILD_DIR, workers: int = 1,
              mapper: Callable | None = None) -> list[dict]:
    """Rows of :func:`run_case` for every case, in the order of ``all_cases``.

    ``workers`` > 1 runs them in that many fresh processes (each loads its own
    FMUs); ``mapper`` (a ``map``-like callable) replaces both, e.g. a dask
    client's map followed by gather.
    """
    task = partial(run_case, step_size=step_size, stop_time=stop_time,
                   build_dir=str(build_dir))
    if mapper is not None:
        return list(mapper(task, all_cases))
    if workers <= 1:
        return [task(c) for c in all_cases]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        return list(pool.map(task, all_cases))


def write_csv(rows: list[dict], path: Path) -> Path:
    """Every row, every column of :data:`COLUMNS`, SI units; empty where None."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row[k] is None else row[k]) for k in COLUMNS})
    return path


def table(rows: list[dict]) -> str:
    """Per condition and variant: settling time, residual sway, linear damping."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    keys = list(dict.fromkeys((r["condition"], r["plant"]) for r in rows))
    by = {(r["condition"], r["plant"], r["variant"]): r for r in rows}
    several = len({p for _, p in keys}) > 1
    width = 27
    lines = ["per variant: settling time to 5% of the peak after braking [s], residual sway "
             "max |y| after braking [mm], sway damping ratio of the linear closed loop "
             "(lumped plant)",
             f"{'condition':<19}" + (f" {'plant':<10}" if several else "")
             + "".join(f" {v:>{width}}" for v in variants)]
    for condition, plant in keys:
        line = f"{condition:<19}" + (f" {PLANTS[plant]:<10}" if several else "")
        for v in variants:
            r = by.get((condition, plant, v))
            if r is None or r["residual_amplitude"] is None:
                line += f" {'-':>{width}}"
                continue
            settle = r["settling_time"]
            cell = (("> run" if math.isinf(settle) else f"{settle:.2f} s")
                    + f", {1e3 * r['residual_amplitude']:.1f} mm")
            if r["linear_sway_damping"] is not None:
                cell += f", {r['linear_sway_damping']:.3f}"
            line += f" {cell:>{width}}"
        lines.append(line)
    return "\n".join(lines)


def worst(rows: list[dict], key: str = "settling_time") -> dict[tuple[str, str], dict]:
    """Per (variant, plant), the row with the largest ``key``: the worst operating point."""
    out: dict[tuple[str, str], dict] = {}
    for r in rows:
        v, where = r[key], (r["variant"], r["plant"])
        if v is not None and not math.isnan(v) and (where not in out or v > out[where][key]):
            out[where] = r
    return out


def worst_table(rows: list[dict]) -> str:
    """One line per variant and plant: its longest settling time and where."""
    lines = ["worst operating point (longest settling time):"]
    for (variant, plant), r in worst(rows).items():
        settle = "> run" if math.isinf(r["settling_time"]) else f"{r['settling_time']:.2f} s"
        lines.append(f"  {variant:<12} {PLANTS[plant]:<10} {settle:>8} at {r['condition']}")
    return "\n".join(lines)
