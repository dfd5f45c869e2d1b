"""Benchmark: every variant at every Table A2 point, and its robustness.

``python -m cosim benchmark --workers 2 --out results`` co-simulates each
variant (``cosim/variants``) at the 12 Table A2 operating points (the
schedule's :func:`mastsway.schedule.table_a2_points`) in four studies:

``nominal``
    The lumped plant, the variant as it is.
``frequency_error``
    Scheduled variants only: the controllers' and the shaper's schedule off
    by -25 %, -10 %, +10 %, +25 % (their ``frequency_error``) while the plant is not.
``drive_lag``
    Variants with a dashpot: the drive's true lag 40 and 120 ms, the design
    unchanged (80 ms for the scheduled ones).
``continuous``
    The continuous Euler-Bernoulli plant in place of the lumped one, the
    controllers designed on the schedule as before.
``faults``
    Variants whose controller reads sensors: each sensor fault of
    :data:`FAULTS` (a stuck accelerometer, a bias step, twice and three times
    the noise, a lost encoder), timed against the manoeuvre's release.

With ``noise_seeds`` N > 1 (``cosim benchmark --noise-seeds 20``) every case of a
variant that reads the accelerometer in the nominal, frequency-error and fault
studies runs N times, each with an accelerometer noise seed of its own
(:func:`noise_seed`: independent streams per case and per draw), so that the
summary judges the noise as a distribution: its median, 95th percentile and
worst (:class:`Figure`).

A row holds the case, the operating point, every metric of
:mod:`cosim.metrics` and the residual in % of the open loop at the same point
and plant. :func:`summary` reduces the rows to the worst and median of each
metric per variant and study and checks them against :data:`TARGETS`.

A benchmark is a list of :class:`Case` values and one pure function,
:func:`run_case`, from a case to a row of plain values: both pickle, and
:func:`run_cases` runs them with the machinery of every study
(:mod:`cosim.studies.sweep`: in-process, a dask ``LocalCluster`` with
``--workers``, or a cluster with ``--scheduler``).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, fields
from functools import partial
from pathlib import Path

import numpy as np

from ..fmu import CosimError
from ..metrics import REST_POSITION, REST_SPEED, Metrics
from ..variants import (
    DEFAULT_BUILD_DIR,
    PLANTS,
    Variant,
    drive_lag_models,
    load_variant,
    run_variant,
    variant_names,
)

#: The studies, in report order.
STUDIES = ("nominal", "frequency_error", "drive_lag", "continuous", "faults")
#: Frequency-estimate errors of the ``frequency_error`` study (0 is the nominal run).
FREQUENCY_ERRORS = (-0.25, -0.10, 0.10, 0.25)
#: True drive lags of the ``drive_lag`` study, s (80 ms is the nominal run).
DRIVE_LAGS = (0.04, 0.12)
#: Stop time of a benchmark run, s: release at 7.49 s, residual at 9.49 s and
#: 5.5 s after release for the settling band to be seen held.
STOP_TIME = 13.0
#: The sway target (issue 11), per study: residual in % of the braking
#: deflection, settling time s; and the corrective acceleration in every run.
TARGETS = {
    "nominal": {"residual_percent_of_braking": 0.2, "settling_time": 1.0},
    "frequency_error": {"residual_percent_of_braking": 1.5, "settling_time": 1.5},
    "drive_lag": {"residual_percent_of_braking": 2.0},
    "continuous": {"residual_percent_of_braking": 1.0},
    "faults": {"residual_percent_of_braking": 0.5},
    # and in every run the truck stands where the driver's command puts it after each
    # scored stop (cosim.metrics, "truck at rest"): a sway controller never moves it
    "all": {
        "peak_corrective_acceleration": 0.45,
        "rest_speed": REST_SPEED,
        "rest_position_error": REST_POSITION,
    },
}
#: Models whose design follows the schedule, and their source parameter.
_SCHEDULED_SOURCES = {
    "Dashpot": "gain_source",
    "ProofMassActuator": "design_source",
    "InputShaper": "tuning_source",
}
#: Models that always design themselves from the schedule (no source switch).
_SELF_SCHEDULED = {"SwayObserver", "ReachLqg"}
#: Models that simulate the drive's lag (``lag_time_constant``).
_DRIVE_MODELS = {"Dashpot", "TractionDrive"}

#: The sensor faults of the ``faults`` study (issue 22): model -> its fault parameters;
#: ``fault_time`` in seconds *before the release* of the manoeuvre (the sway event),
#: negative: after the start. The stuck accelerometer holds for its 0.5 s across the
#: release; the bias step comes during braking; the noise doubles from the start; the
#: encoder is lost during braking.
FAULTS: dict[str, dict[str, dict[str, float | None]]] = {
    "stuck accelerometer": {"Accelerometer": {"fault": 1, "fault_time": 0.3}},
    "bias step 0.05 m/s2": {"Accelerometer": {"fault": 2, "fault_time": 0.5}},
    "twice the noise": {"Accelerometer": {"fault": 3, "fault_time": None}},
    # the noise's standard deviation three times (its amplitude density; issue 35)
    "three times the noise": {
        "Accelerometer": {"fault": 3, "fault_time": None, "fault_noise_factor": 3.0}
    },
    "lost encoder": {"WheelEncoder": {"fault": 1, "fault_time": 1.5}},
}
#: Models a ``faults`` study needs in a variant (sensors).
_SENSORS = {"Accelerometer", "WheelEncoder"}

METRIC_COLUMNS = tuple(f.name for f in fields(Metrics) if f.name != "stops")  # scalars
#: Columns of a benchmark row, in CSV order (SI units, % where named; empty where None).
COLUMNS = (
    (
        "variant",
        "study",
        "condition",
        "plant",
        "frequency_error",
        "drive_lag",
        "manoeuvre",
        "fork_height",
        "payload_mass",
        "natural_frequency",
        "damping_ratio",
        "linear_sway_damping",
    )
    + METRIC_COLUMNS
    + ("residual_percent_of_open_loop", "fault", "noise_seed")
)
#: The studies whose cases of a sensor-based variant run once per noise seed.
NOISE_STUDIES = ("nominal", "frequency_error", "faults")
#: Entropy of the benchmark's noise seeds (:func:`noise_seed`).
NOISE_ENTROPY = 35


@dataclass(frozen=True)
class Case:
    """One co-simulation: a variant at an operating point, with a perturbation.

    ``frequency_error`` is set on every scheduled component; ``drive_lag``
    (s), if given, replaces the simulated ``lag_time_constant`` of the
    ``TractionDrive``, or of every dashpot in a variant without one.
    """

    variant: str
    condition: str
    plant: str = "LumpedPlant"
    frequency_error: float = 0.0
    drive_lag: float | None = None
    #: A named manoeuvre (cosim.scenarios) instead of the seed's; None: the seed's.
    manoeuvre: str | None = None
    #: A sensor fault of :data:`FAULTS`, by name.
    fault: str | None = None
    #: Further parameter values, ("instance.parameter", value) pairs, set last (a
    #: design tried by a tuning study such as :mod:`cosim.studies.observer_tuning`).
    parameters: tuple[tuple[str, float], ...] = ()
    #: The accelerometer's noise seed; None: its default (one draw for every case).
    noise_seed: int | None = None

    @property
    def study(self) -> str:
        if self.fault is not None:
            return "faults"
        if self.plant != "LumpedPlant":
            return "continuous"
        if self.frequency_error:
            return "frequency_error"
        if self.drive_lag is not None:
            return "drive_lag"
        return "nominal"

    def overrides(self, variant: Variant) -> dict:
        """The condition's parameter set and the perturbation, as overrides."""
        out: dict = variant.condition(self.condition)
        lagging = drive_lag_models(m for _, m, _ in variant.components)
        for name, model, _ in variant.components:
            if self.frequency_error and (model in _SCHEDULED_SOURCES or model in _SELF_SCHEDULED):
                out[f"{name}.frequency_error"] = self.frequency_error
            if self.drive_lag is not None and model in lagging:
                out[f"{name}.lag_time_constant"] = self.drive_lag
            if self.fault is not None and model in FAULTS[self.fault]:
                release = _release_time(self.manoeuvre)
                for key, given in FAULTS[self.fault][model].items():
                    # fault_time: before the release; None: from the start
                    timed = (
                        (0.0 if given is None else release - given)
                        if key == "fault_time"
                        else given
                    )
                    out[f"{name}.{key}"] = timed
            if self.noise_seed is not None and model == "Accelerometer":
                out[f"{name}.seed"] = int(self.noise_seed)
            if self.manoeuvre is not None and model == "Operator":
                from ..scenarios import manoeuvre_spec

                for key, value in manoeuvre_spec(self.manoeuvre).overrides().items():
                    out[f"{name}.{key}"] = value
        self.check_parameters(variant)
        out.update(dict(self.parameters))
        return out

    def check_parameters(self, variant: Variant) -> None:
        """Refuse a ``parameters`` key that names no parameter of ``variant``'s FMUs.

        Raises
        ------
        CosimError
            Naming the key and what the component takes.
        """
        from mastsway.interfaces import all_interfaces

        models = {name: model for name, model, _ in variant.components}
        for key, _ in self.parameters:
            instance, _, parameter = key.partition(".")
            if instance not in models:
                raise CosimError(
                    f"case parameter {key}: {variant.name} has no component {instance!r} "
                    f"(it has {', '.join(models)})"
                )
            names = [
                v.name
                for v in all_interfaces()[models[instance]].variables
                if v.causality == "parameter"
            ]
            if parameter not in names:
                raise CosimError(
                    f"case parameter {key}: {models[instance]} has no parameter {parameter!r}"
                )


def _release_time(manoeuvre: str | None) -> float:
    """When the manoeuvre's command ends, s (the seed's 7.49 s by default)."""
    from mastsway.manoeuvre import Manoeuvre

    from ..scenarios import manoeuvre_spec

    command = Manoeuvre() if manoeuvre is None else manoeuvre_spec(manoeuvre).command
    table = command if not isinstance(command, Manoeuvre) else command.table()
    return float(table.times[-1])


def has_sensors(variant: Variant) -> bool:
    return any(model in _SENSORS for _, model, _ in variant.components)


def is_scheduled(variant: Variant) -> bool:
    """True if a component of ``variant`` designs itself from the schedule."""
    return any(
        model in _SELF_SCHEDULED
        or (
            model in _SCHEDULED_SOURCES
            and variant.parameters_of(model).get(_SCHEDULED_SOURCES[model], 0) >= 1
        )
        for _, model, _ in variant.components
    )


def has_dashpot(variant: Variant) -> bool:
    return any(model in _DRIVE_MODELS for _, model, _ in variant.components)


def default_conditions() -> list[str]:
    """The 12 Table A2 operating points, by parameter-set name."""
    from mastsway.schedule import table_a2_points

    return [p.name for p in table_a2_points()]


def noise_seed(case: Case, draw: int) -> int:
    """The accelerometer seed of draw ``draw`` (0, 1, ...) of ``case``: 1 to 2^31 - 1.

    numpy's SeedSequence of :data:`NOISE_ENTROPY` spawned by the case (variant,
    point, study, frequency error, fault, manoeuvre: a CRC-32 of their text) and the
    draw: every case and every draw an independent stream, the same in every run of
    the benchmark.
    """
    import zlib

    key = "|".join(
        str(v)
        for v in (
            case.variant,
            case.condition,
            case.study,
            case.frequency_error,
            case.fault,
            case.manoeuvre,
            case.plant,
        )
    )
    sequence = np.random.SeedSequence(NOISE_ENTROPY, spawn_key=(zlib.crc32(key.encode()), draw))
    return 1 + int(sequence.generate_state(1, dtype=np.uint32)[0]) % (2**31 - 2)


def cases(
    variants: Iterable[str] | None = None,
    conditions: Iterable[str] | None = None,
    studies: Iterable[str] = STUDIES,
    manoeuvre: str | None = None,
    noise_seeds: int = 1,
) -> list[Case]:
    """Every case of the studies, study-major, then condition, then variant.

    Defaults: every variant (open loop first), the 12 Table A2 points, the
    seed manoeuvre (``manoeuvre``: a named one or a CSV table instead).
    ``noise_seeds`` N > 1: each case of a variant that reads the accelerometer, in
    the studies of :data:`NOISE_STUDIES`, N times with the seeds of
    :func:`noise_seed` (1: every case once, with the accelerometer's default seed).

    Raises
    ------
    CosimError
        Naming an unknown or missing variant, condition or study, or a count of
        noise seeds below 1.
    """
    if not (isinstance(noise_seeds, int) and noise_seeds >= 1):
        raise CosimError(f"--noise-seeds {noise_seeds!r}: must be an integer >= 1")
    from mastsway.configure import parameter_sets

    known_sets = list(parameter_sets())
    variants = (
        sorted(variant_names(), key=lambda v: (v != "open_loop", v))
        if variants is None
        else list(dict.fromkeys(variants))
    )  # repeated names once
    conditions = default_conditions() if conditions is None else list(dict.fromkeys(conditions))
    studies = list(dict.fromkeys(studies))
    for kind, given, known in (
        ("variant", variants, variant_names()),
        ("condition", conditions, known_sets),
        ("study", studies, list(STUDIES)),
    ):
        if not given:
            raise CosimError(f"no {kind} given: choose from {', '.join(known)}")
        for name in given:
            if name not in known:
                raise CosimError(f"{kind} {name!r}: choose from {', '.join(known)}")
    loaded = {v: load_variant(v) for v in variants}
    if manoeuvre is not None:
        from ..scenarios import manoeuvre_spec

        manoeuvre_spec(manoeuvre)  # refused here, in one line, if it is not one
    out: list[Case] = []
    for study in STUDIES:
        if study not in studies:
            continue
        for c in conditions:
            for v in variants:
                if study == "nominal":
                    out.append(Case(v, c, manoeuvre=manoeuvre))
                elif study == "continuous" and loaded[v].plant_model() in PLANTS:
                    # (a reach variant's plant has the ram: no continuous mast beneath it)
                    out.append(Case(v, c, "ContinuousPlant", manoeuvre=manoeuvre))
                elif study == "frequency_error" and is_scheduled(loaded[v]):
                    out += [
                        Case(v, c, frequency_error=e, manoeuvre=manoeuvre) for e in FREQUENCY_ERRORS
                    ]
                elif study == "drive_lag" and has_dashpot(loaded[v]):
                    out += [Case(v, c, drive_lag=lag, manoeuvre=manoeuvre) for lag in DRIVE_LAGS]
                elif study == "faults" and has_sensors(loaded[v]):
                    models = {m for _, m, _ in loaded[v].components}
                    out += [
                        Case(v, c, fault=f, manoeuvre=manoeuvre)
                        for f, parts in FAULTS.items()
                        if set(parts) <= models
                    ]
    if noise_seeds == 1:
        return out
    noisy = {v for v in variants if "Accelerometer" in {m for _, m, _ in loaded[v].components}}
    expanded: list[Case] = []
    for case in out:
        if case.variant in noisy and case.study in NOISE_STUDIES:
            expanded += [
                dataclasses.replace(case, noise_seed=noise_seed(case, k))
                for k in range(noise_seeds)
            ]
        else:
            expanded.append(case)
    return expanded


def run_case(
    case: Case,
    step_size: float = 1e-3,
    stop_time: float = STOP_TIME,
    build_dir: str | Path = DEFAULT_BUILD_DIR,
) -> dict:
    """Co-simulate one case; a row with the keys of :data:`COLUMNS`.

    The linear sway damping (least-damped oscillatory pole of the closed loop,
    python-control model of :mod:`cosim.analysis`) is given for the lumped
    plant only; the residual in % of the open loop is filled in by
    :func:`run_cases` when the open loop ran at the same point and plant.
    """
    from mastsway.configure import parameter_sets

    from ..analysis import linear_variant

    base = load_variant(case.variant)
    variant = base.with_plant(case.plant)
    overrides = case.overrides(variant)
    run = run_variant(variant, step_size, stop_time, build_dir, overrides)
    by_model = parameter_sets()[case.condition]
    # the operating point: fork height from the continuous plant's set, the rest lumped
    point = {**by_model["ContinuousPlant"], **by_model["LumpedPlant"]}
    damping = (
        linear_variant(variant, overrides).sway_damping()
        if case.plant == "LumpedPlant" and not has_sensors(variant)
        else None  # no linear model of a Kalman filter on noisy sensors
    )
    return {
        "variant": case.variant,
        "study": case.study,
        "condition": case.condition,
        "plant": case.plant,
        "frequency_error": case.frequency_error,
        "drive_lag": case.drive_lag,
        "manoeuvre": case.manoeuvre or "seed",
        "fork_height": point["fork_height"],
        "payload_mass": point["payload_mass"],
        "natural_frequency": point["natural_frequency"],
        "damping_ratio": point["damping_ratio"],
        "linear_sway_damping": damping,
        **run.metrics.as_dict(),
        "residual_percent_of_open_loop": None,
        "fault": case.fault,
        # read back from the accelerometer: the seed that ran (None: the default's)
        "noise_seed": (
            None
            if case.noise_seed is None
            else int(_read_back_seed(run.result.parameters, variant))
        ),
    }


def _read_back_seed(parameters: dict, variant: Variant) -> int:
    """The accelerometer's ``seed`` as its FMU reported it after initialization."""
    (name,) = [n for n, model, _ in variant.components if model == "Accelerometer"]
    return parameters[f"{name}.seed"]


def add_open_loop_share(rows: list[dict]) -> list[dict]:
    """Fill ``residual_percent_of_open_loop`` from the open-loop rows (same point, plant)."""
    open_loop = {
        (r["condition"], r["plant"]): r["residual_amplitude"]
        for r in rows
        if r["variant"] == "open_loop" and r["study"] in ("nominal", "continuous")
    }
    for r in rows:
        ref = open_loop.get((r["condition"], r["plant"]))
        if ref and r["residual_amplitude"] is not None:
            r["residual_percent_of_open_loop"] = 100.0 * r["residual_amplitude"] / ref
    return rows


def run_cases(
    all_cases: list[Case],
    step_size: float = 1e-3,
    stop_time: float = STOP_TIME,
    build_dir: str | Path = DEFAULT_BUILD_DIR,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool | None = False,
) -> list[dict]:
    """Rows of :func:`run_case` for every case, in the order of ``all_cases``.

    Run by the study machinery (:func:`cosim.studies.sweep.run_cases`):
    ``workers`` 1 in this process, more on a dask ``LocalCluster`` of that
    many processes, or on the cluster at ``scheduler``; each process extracts
    each FMU once.

    Raises
    ------
    CosimError
        Naming the first case that failed and why (a benchmark is complete or
        not at all).
    """
    from .sweep import run_cases as sweep

    task = partial(run_case, step_size=step_size, stop_time=stop_time, build_dir=str(build_dir))
    result = sweep(
        all_cases,
        task,
        {"step_size": step_size, "stop_time": stop_time},
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        fmu_dir=build_dir,
    )
    if result.errors:
        bad = result.errors[0]
        raise CosimError(f"benchmark case {bad['variant']} at {bad['condition']}: {bad['error']}")
    rows = [{k: r[k] for k in COLUMNS} for r in result.rows]
    return add_open_loop_share(rows)


def run_benchmark(
    variants: list[str] | None = None,
    conditions: list[str] | None = None,
    studies=STUDIES,
    manoeuvre: str | None = None,
    step_size: float = 1e-3,
    stop_time: float = STOP_TIME,
    build_dir: str | Path = DEFAULT_BUILD_DIR,
    workers: int = 1,
    scheduler: str | None = None,
    out: Path | None = None,
    noise_seeds: int = 1,
) -> list[dict]:
    """``cosim benchmark``: every case of :func:`cases`, run by :func:`run_cases`.

    Refused before any run, in one line: fewer than one worker, a stop time that cuts
    the manoeuvre's last stop, an ``out`` folder that cannot be made.
    """
    from ..scenarios import check_scores_last_stop

    if workers < 1:
        raise CosimError(f"--workers {workers}: must be at least 1")
    check_scores_last_stop(manoeuvre, stop_time)
    todo = cases(variants, conditions, studies, manoeuvre, noise_seeds)
    if out is not None:
        try:  # before the runs, so that a bad folder does not waste them
            out.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise CosimError(f"--out {out}: {error.strerror}") from None
    return run_cases(todo, step_size, stop_time, build_dir, workers, scheduler, progress=None)


def write_csv(rows: list[dict], path: Path) -> Path:
    """Every row, every column of :data:`COLUMNS`; empty where None."""
    from ..outputs import atomic_file

    path = Path(path)
    with atomic_file(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row[k] is None else row[k]) for k in COLUMNS})
    return path


_TEXT_COLUMNS = {"variant", "study", "condition", "plant", "manoeuvre", "fault"}
_INT_COLUMNS = {"stop_count", "measured_stops", "noise_seed"}
_BOOL_COLUMNS = {"at_rest"}


def read_csv(path: Path) -> list[dict]:
    """The rows :func:`write_csv` wrote (numbers as floats, empty cells as None).

    Raises
    ------
    CosimError
        For a file that is not a benchmark CSV (other columns), naming it.
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            if list(reader.fieldnames or []) != list(COLUMNS):
                raise CosimError(f"{path}: not a benchmark CSV of this version (its columns)")
            rows = []
            for line in reader:
                row: dict = {}
                for key, text in line.items():
                    if text == "":
                        row[key] = None
                    elif key in _TEXT_COLUMNS:
                        row[key] = text
                    elif key in _INT_COLUMNS:
                        row[key] = int(text)
                    elif key in _BOOL_COLUMNS:
                        if text not in ("True", "False"):
                            raise ValueError(f"{key} = {text!r}: expected True or False")
                        row[key] = text == "True"
                    else:
                        row[key] = float(text)
                rows.append(row)
    except (OSError, ValueError) as error:
        raise CosimError(f"{path}: cannot be read as a benchmark CSV ({error})") from None
    return rows


# --- summary -----------------------------------------------------------------------
@dataclass(frozen=True)
class Figure:
    """Worst, median and 95th percentile of one metric over a variant's runs in one
    study (every noise draw of every case among them)."""

    worst: float | None
    median: float | None
    where: str | None  # the case of the worst value
    p95: float | None = None
    runs: int = 0


def _describe(row: dict) -> str:
    where = row["condition"]
    if row["frequency_error"]:
        where += f" {100 * row['frequency_error']:+.0f}%"
    if row["drive_lag"] is not None:
        where += f" lag {1e3 * row['drive_lag']:.0f} ms"
    if row.get("fault"):
        where += f" {row['fault']}"
    if row.get("noise_seed") is not None:
        where += f", noise seed {row['noise_seed']}"
    return where


def reduce(rows: list[dict], key: str) -> Figure:
    """Largest, median and 95th-percentile value of ``key`` over ``rows`` (None values
    skipped; an unsettled run's infinite settling time counts as the largest)."""
    values = [(r[key], r) for r in rows if r[key] is not None and not math.isnan(r[key])]
    if not values:
        return Figure(None, None, None)
    value, row = max(values, key=lambda item: item[0])
    numbers = np.sort([v for v, _ in values])
    # the order statistic at 95 % (no interpolation: inf stays inf, no warning)
    p95 = float(numbers[min(len(numbers) - 1, math.ceil(0.95 * len(numbers)) - 1)])
    middle = len(numbers) // 2
    median = (
        float(numbers[middle])
        if len(numbers) % 2 or not math.isfinite(numbers[middle])
        else float(0.5 * (numbers[middle - 1] + numbers[middle]))
    )
    return Figure(value, median, _describe(row), p95, len(numbers))


def summary(rows: list[dict]) -> dict[str, dict[str, dict[str, Figure]]]:
    """variant -> study -> metric -> :class:`Figure`, for every metric column.

    Study ``all`` gathers every run of the variant.
    """
    out: dict[str, dict[str, dict[str, Figure]]] = {}
    for variant in dict.fromkeys(r["variant"] for r in rows):
        mine = [r for r in rows if r["variant"] == variant]
        per = {}
        for study in STUDIES + ("all",):
            chosen = mine if study == "all" else [r for r in mine if r["study"] == study]
            if chosen:
                per[study] = {
                    key: reduce(chosen, key)
                    for key in METRIC_COLUMNS + ("residual_percent_of_open_loop",)
                    if key not in _BOOL_COLUMNS  # a verdict, not a figure: rest_* are
                }
        out[variant] = per
    return out


def applicable(variant: str) -> set[str]:
    """The studies that perturb something ``variant`` has (the others cannot change it)."""
    v = load_variant(variant)
    return (
        {"nominal", "all"}
        | ({"continuous"} if v.plant_model() in PLANTS else set())  # the reach plant: none
        | ({"frequency_error"} if is_scheduled(v) else set())
        | ({"drive_lag"} if has_dashpot(v) else set())
        | ({"faults"} if has_sensors(v) else set())
    )


def verdict(
    variant: str, per_study: dict[str, dict[str, Figure]], skip: tuple[str, ...] = ()
) -> tuple[bool, list[str]]:
    """(meets every target, the targets it misses) for one variant's summary.

    A study that applies to the variant but was not run counts as missed (the
    target is unproven); one that does not apply (a frequency error for a
    design that does not use the schedule, a drive lag without a dashpot)
    cannot change the nominal runs and is not required. Studies in ``skip``
    are not judged.
    """
    missed = []
    needed = applicable(variant) - set(skip)
    for study, limits in TARGETS.items():
        if study not in needed:
            continue
        for key, limit in limits.items():
            figure = per_study.get(study, {}).get(key)
            if figure is None:
                missed.append(f"{study}: not run")
                break
            if figure.worst is not None and not figure.worst <= limit:
                missed.append(f"{study} {key} {figure.worst:.3g} > {limit:g}")
    return not missed, missed
