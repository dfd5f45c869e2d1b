"""A study as data: a TOML file that names the cases, checked before any work.

A study file (examples in this folder: ``monte_carlo.toml``, ``gain_sweep.toml``)::

    name = "gain_sweep"
    variants = ["dashpot_scheduled"]          # names in cosim/variants
    plants = ["LumpedPlant"]                  # optional; default the variants' own
    step_size = 1e-3                          # s
    stop_time = 13.0                          # s
    metrics = ["residual_percent_of_braking", "settling_time"]   # optional; default all
    seed = 14                                 # for every random draw
    samples = 1                               # draws of the distributions per grid case

    [points]                                  # the operating points, one of:
    kind = "table_a2"                         # the 12 rows of Table A2
    rows = ["h360in_load0lb", "h180in_load3000lb"]  # optional: only these rows
    # kind = "grid";   fork_height = ["180in", "270in", "360in"];  payload = ["0lb", "3000lb"]
    # kind = "random"; count = 1000
    #     fork_height = { distribution = "uniform", low = "180in", high = "360in" }
    #     payload = { distribution = "uniform", low = "0lb", high = "3000lb" }
    # (fork_height_in and payload_lb take plain numbers in inches and pounds)

    [scenario]                                # the rest of the scenario (cosim.scenarios):
    drive_lag = ["40ms", "120ms"]             # a value, a list, or a distribution
    manoeuvre = ["seed", "harsh"]             # named manoeuvres or .csv tables
    # design_fork_height, design_payload      # what the scheduled designs are told

    [sweep]                                   # FMU parameters, instance.parameter:
    "controller.gain_source" = [0]            # a list of values
    "controller.gain" = { start = 2000, stop = 8000, num = 4 }      # a range (linspace)
    "controller.frequency_error" = { distribution = "uniform", low = -0.25, high = 0.25 }
    "controller+shaper.frequency_error" = [0.1]                   # one value, two instances
    "accelerometer.seed" = { distribution = "integers", low = 1, high = 1000 }  # inclusive

The cases are the product of the variants, plants, points, scenario lists and
every list or range sweep (in that order, the last sweep varying fastest),
each repeated ``samples`` times; a distribution is drawn once per case.
Random points and draws come from one :class:`numpy.random.Generator`
seeded with ``seed``, so a study file always gives the same cases.

Operating points and the scenario. Every point (a Table A2 row, a grid or a
random point) and the ``[scenario]`` values go through
:class:`cosim.scenarios.Scenario`, as ``cosim run --fork-height ...`` does:
the plant follows the schedule (``mast_parameter_source = 2``), every
scheduled design is told the point (or the design point given), the proof
mass of the unscheduled variants is tuned to it as the archives' parameter
sets tune it, the operator gets the truck's mass and the manoeuvre. A sweep
key the scenario owns (``plant.fork_height``, ``controller.lag_time_constant``
when ``drive_lag`` is given, ...) or one that would not act is refused in one
line; a key naming a component or parameter a variant does not have is
skipped for that variant, and the summary says so (``Study.notes``). Each
row also holds what ran, read back from the FMUs (``ran_*`` columns).

Distributions: ``uniform`` (low < high), ``normal`` (mean, std > 0),
``loguniform`` (0 < low < high), ``choice`` (values, a non-empty list).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from ..fmu import CosimError
from ..metrics import Metrics
from ..variants import DEFAULT_BUILD_DIR, PLANTS, load_variant, run_variant, variant_names

METRICS = tuple(k for k in Metrics.__dataclass_fields__ if k != "stops")  # the scalars
POINT_KINDS = ("table_a2", "grid", "random")
DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "loguniform": ("low", "high"),
    "integers": ("low", "high"),  # every integer from low to high alike (noise seeds)
    "choice": ("values",),
}
_TOP_KEYS = {
    "name",
    "description",
    "variants",
    "plants",
    "step_size",
    "stop_time",
    "metrics",
    "seed",
    "samples",
    "points",
    "scenario",
    "sweep",
}
#: The [scenario] keys besides the point: kind of value (cosim.scenarios.quantity).
SCENARIO_KEYS = {
    "drive_lag": "time",
    "design_fork_height": "length",
    "design_payload": "mass",
    "manoeuvre": None,
}


@dataclass(frozen=True)
class StudyCase:
    """One co-simulation of a study: a variant and plant at a point, with parameters.

    ``point`` is a Table A2 row name, or ``None`` with ``fork_height`` (m) and
    ``payload_mass`` (kg) for a grid or random point; ``parameters`` are the
    swept ``instance.parameter`` values, sorted by name; ``scenario`` the
    [scenario] values (drive_lag s, design_fork_height m, design_payload kg,
    manoeuvre name or table file), sorted by name.
    """

    variant: str
    plant: str
    point: str | None
    fork_height: float
    payload_mass: float
    parameters: tuple[tuple[str, float], ...] = ()
    scenario: tuple[tuple[str, float | str], ...] = ()

    def as_scenario(self):
        """The case's :class:`cosim.scenarios.Scenario` (values in SI)."""
        from ..scenarios import Quantity, Scenario, manoeuvre_spec

        given = dict(self.scenario)

        def q(key, unit, kind):
            return None if key not in given else Quantity(float(given[key]), unit, kind)

        return Scenario(
            fork_height=Quantity(self.fork_height, "m", "length"),
            payload=Quantity(self.payload_mass, "kg", "mass"),
            drive_lag=q("drive_lag", "s", "time"),
            design_fork_height=q("design_fork_height", "m", "length"),
            design_payload=q("design_payload", "kg", "mass"),
            manoeuvre=None if "manoeuvre" not in given else manoeuvre_spec(given["manoeuvre"]),
        )

    def overrides(self) -> dict:
        """Every parameter value of the case: the scenario's, then the swept ones."""
        variant = load_variant(self.variant).with_plant(self.plant)
        out = self.as_scenario().overrides(variant)
        out.update(dict(self.parameters))
        return out

    def inputs(self) -> dict:
        """The case as flat columns: variant, plant, point, h, L, one per parameter."""
        return {
            "variant": self.variant,
            "plant": self.plant,
            "point": self.point,
            "fork_height": self.fork_height,
            "payload_mass": self.payload_mass,
            **dict(self.scenario),
            **dict(self.parameters),
        }


def schedule_point_overrides(variant, fork_height: float, payload_mass: float) -> dict:
    """Overrides that put ``variant`` at (h m, L kg) of the schedule (module docstring)."""
    from ..scenarios import Quantity, Scenario

    scenario = Scenario(
        fork_height=Quantity(fork_height, "m", "length"),
        payload=Quantity(payload_mass, "kg", "mass"),
    )
    return scenario.overrides(variant)


def run_study_case(
    case: StudyCase,
    step_size: float,
    stop_time: float,
    build_dir: str | Path = DEFAULT_BUILD_DIR,
    metrics: tuple[str, ...] = METRICS,
    timings: dict | None = None,
) -> dict:
    """Co-simulate one case: its :meth:`StudyCase.inputs` and the ``metrics`` kept.

    ``timings``: filled as :func:`cosim.master.cosimulate` fills it (benchmarks).
    """
    from ..scenarios import what_ran

    variant = load_variant(case.variant).with_plant(case.plant)
    run = run_variant(variant, step_size, stop_time, build_dir, case.overrides(), timings=timings)
    values = run.metrics.as_dict()
    models = {name: model for name, model, _ in variant.components}
    return {
        **case.inputs(),
        **{k: values[k] for k in metrics},
        **ran_columns(
            what_ran(
                models,
                run.result.parameters,
                case.as_scenario(),
                stop_time=float(run.result.time[-1]),
            )
        ),
    }


#: The columns a row gets from what ran (read back from the FMUs), SI.
RAN_COLUMNS = (
    "ran_fork_height",
    "ran_payload_mass",
    "ran_mast_parameter_source",
    "ran_sway_frequency",
    "ran_drive_lag",
    "ran_design_fork_height",
    "ran_design_payload_mass",
    "ran_manoeuvre",
)


def ran_columns(ran: dict) -> dict:
    """:func:`cosim.scenarios.what_ran` as the flat ``ran_*`` columns of a row."""
    design = next(iter(ran.get("design_point", {}).values()), None)
    return {
        "ran_fork_height": ran.get("fork_height", {}).get("m"),
        "ran_payload_mass": ran.get("payload", {}).get("kg"),
        "ran_mast_parameter_source": ran.get("mast_parameter_source"),
        "ran_sway_frequency": ran.get("sway_frequency_hz"),
        "ran_drive_lag": ran.get("drive_lag", {}).get("s"),
        "ran_design_fork_height": None if design is None else design["fork_height"]["m"],
        "ran_design_payload_mass": None if design is None else design["payload"]["kg"],
        "ran_manoeuvre": ran.get("manoeuvre", {}).get("name"),
    }


@dataclass(frozen=True)
class Study:
    """A checked study file (see the module docstring)."""

    name: str
    description: str
    cases: tuple[StudyCase, ...]
    step_size: float
    stop_time: float
    metrics: tuple[str, ...]
    swept: tuple[str, ...]  # the sweep keys, for reports
    source: str = field(default="", repr=False)  # the file's text
    #: Sweep keys skipped for some variants (they have no such component or parameter).
    notes: tuple[str, ...] = ()

    @property
    def settings(self) -> dict:
        """What, besides a case, decides its row (part of its id)."""
        return {
            "step_size": self.step_size,
            "stop_time": self.stop_time,
            "metrics": list(self.metrics),
        }

    def task(self, build_dir: str | Path = DEFAULT_BUILD_DIR):
        """The picklable function from a case to its row."""
        from functools import partial

        return partial(
            run_study_case,
            step_size=self.step_size,
            stop_time=self.stop_time,
            build_dir=str(build_dir),
            metrics=self.metrics,
        )


def case_id(case, settings: dict | None = None) -> str:
    """A stable id of a case and its settings: 16 hex digits of a SHA-256.

    The same inputs give the same id in any process and on any day, so a
    rerun of a study knows the cases it has already.
    """
    from dataclasses import asdict

    fields = asdict(case)
    # fields added later, at their defaults, leave the ids of older studies as they were
    if not fields.get("scenario", True):
        del fields["scenario"]
    if "manoeuvre" in fields and fields["manoeuvre"] is None:
        del fields["manoeuvre"]
    if "parameters" in fields and not fields["parameters"]:
        del fields["parameters"]
    text = json.dumps(
        {"type": type(case).__name__, "case": fields, "settings": settings or {}},
        sort_keys=True,
        default=repr,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- reading and checking -----------------------------------------------------------
def _fail(key: str, message: str) -> NoReturn:
    raise CosimError(f"study key {key!r}: {message}")


def _number(key: str, value, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(key, f"{value!r} is not a finite number")
    if positive and value <= 0:
        _fail(key, f"{value!r} must be > 0")
    return float(value)


def _distribution(key: str, spec: dict) -> dict:
    kind = spec.get("distribution")
    if not isinstance(kind, str) or kind not in DISTRIBUTIONS:
        _fail(key, f"distribution {kind!r}: choose from {', '.join(DISTRIBUTIONS)}")
    needed = DISTRIBUTIONS[kind]
    extra = set(spec) - set(needed) - {"distribution"}
    missing = [k for k in needed if k not in spec]
    if missing or extra:
        _fail(
            key,
            f"{kind} distribution takes {', '.join(needed)}"
            + (f"; missing {', '.join(missing)}" if missing else "")
            + (f"; unknown {', '.join(sorted(extra))}" if extra else ""),
        )
    if kind == "choice":
        values = spec["values"]
        if not isinstance(values, list) or not values:
            _fail(key, "choice distribution needs a non-empty list of values")
        return {"distribution": kind, "values": [_number(key, v) for v in values]}
    if kind == "integers":
        low, high = spec["low"], spec["high"]
        for name, value in (("low", low), ("high", high)):
            if isinstance(value, bool) or not isinstance(value, int):
                _fail(key, f"integers distribution {name} = {value!r}: must be an integer")
        if not low <= high:
            _fail(key, f"integers distribution low = {low!r}, high = {high!r}: needs low <= high")
        return {"distribution": kind, "low": low, "high": high}
    a, b = (_number(key, spec[k]) for k in needed)
    if kind == "normal" and b <= 0:
        _fail(key, f"normal distribution std = {b!r}: must be > 0")
    if kind in ("uniform", "loguniform") and not a < b:
        _fail(key, f"{kind} distribution low = {a!r}, high = {b!r}: needs low < high")
    if kind == "loguniform" and a <= 0:
        _fail(key, f"loguniform distribution low = {a!r}: must be > 0")
    return {"distribution": kind, needed[0]: a, needed[1]: b}


def _draw(rng: np.random.Generator, spec: dict, n: int) -> np.ndarray:
    kind = spec["distribution"]
    if kind == "uniform":
        return rng.uniform(spec["low"], spec["high"], n)
    if kind == "normal":
        return rng.normal(spec["mean"], spec["std"], n)
    if kind == "loguniform":
        return np.exp(rng.uniform(math.log(spec["low"]), math.log(spec["high"]), n))
    if kind == "integers":
        return rng.integers(spec["low"], spec["high"], n, endpoint=True)
    return rng.choice(np.asarray(spec["values"]), n)


def _values(key: str, spec) -> list[float] | dict:
    """A list sweep, a range (list) or a distribution (dict) from a sweep entry."""
    if isinstance(spec, list):
        if not spec:
            _fail(key, "empty list")
        return [_number(key, v) for v in spec]
    if not isinstance(spec, dict):
        _fail(
            key,
            f"{spec!r}: expected a list, a range {{start, stop, num or step}} or "
            "a distribution {distribution = ...}",
        )
    if "distribution" in spec:
        return _distribution(key, spec)
    unknown = set(spec) - {"start", "stop", "num", "step"}
    if unknown or "start" not in spec or "stop" not in spec or ("num" in spec) == ("step" in spec):
        _fail(key, "a range takes start, stop and one of num or step")
    start, stop = _number(key, spec["start"]), _number(key, spec["stop"])
    if "num" in spec:
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            _fail(key, f"num = {num!r}: must be a whole number >= 1 (empty range)")
        if num > 1 and start == stop:
            _fail(key, f"start = stop = {start!r} with num = {num}: empty range")
        return [float(v) for v in np.linspace(start, stop, num)]
    step = _number(key, spec["step"])
    if step == 0 or (stop - start) / step < 0:
        _fail(key, f"start = {start!r}, stop = {stop!r}, step = {step!r}: empty range")
    n = math.floor((stop - start) / step + 1e-9) + 1
    return [start + i * step for i in range(n)]


def _tied(name: str) -> list[str]:
    """The parameters a sweep key sets: ``instance.parameter``, or one value on several
    instances, ``a+b.parameter`` (e.g. the schedule's frequency error on the observer and
    the shaper alike, as the benchmark sets it)."""
    instances, _, parameter = name.partition(".")
    return [f"{i}.{parameter}" for i in instances.split("+")]


def _check_parameter(name: str, variants, plants, notes: list[str]) -> set:
    """The (variant, plant) pairs a sweep key applies to; a note for each it does not.

    Raises for a key that applies to none, or that a scenario field owns. A tied key
    (:func:`_tied`) applies where every one of its instances has the parameter.
    """
    instance, dot, parameter = name.partition(".")
    if "+" in instance:
        parts = instance.split("+")
        if len(set(parts)) != len(parts) or not all(parts):
            _fail(f"sweep.{name}", "expected a+b.parameter: distinct instance names")
        if not dot or not parameter:
            _fail(f"sweep.{name}", "expected a+b.parameter, e.g. controller+shaper.frequency_error")
        where = None
        for tied in _tied(name):
            here = _check_parameter(tied, variants, plants, notes)
            where = here if where is None else where & here
        if not where:
            _fail(f"sweep.{name}", "no variant has every one of these instances with it")
        return where
    return _check_single(name, variants, plants, notes)


def _check_single(name: str, variants, plants, notes: list[str]) -> set:
    """:func:`_check_parameter` of one ``instance.parameter``."""
    from mastsway.interfaces import all_interfaces

    interfaces = all_interfaces()
    key = f"sweep.{name}"
    instance, dot, parameter = name.partition(".")
    if not dot or not instance or not parameter:
        _fail(key, "expected instance.parameter, e.g. controller.gain")
    owner = _OWNED.get(parameter)
    if owner is not None:
        _fail(key, f"set by the scenario: use {owner} instead")
    where, missing = set(), []
    for variant in variants:
        for plant in plants or [variant.plant_model()]:
            models = {n: m for n, m, _ in variant.with_plant(plant).components}
            names = (
                []
                if instance not in models
                else [
                    v.name
                    for v in interfaces[models[instance]].variables
                    if v.causality == "parameter"
                ]
            )
            if parameter in names:
                where.add((variant.name, plant))
            elif instance not in models:
                missing.append(
                    f"variant {variant.name} has no instance {instance!r} "
                    f"(it has {', '.join(models)})"
                )
            else:
                missing.append(
                    f"unknown parameter {parameter!r} of {models[instance]} "
                    f"(variant {variant.name}); parameters: {', '.join(names)}"
                )
    if not where:
        _fail(key, "; ".join(dict.fromkeys(missing)))
    if missing:
        notes.append(f"sweep key {name}: skipped where {'; '.join(dict.fromkeys(missing))}")
    return where


#: Parameters a study's points or [scenario] set: the key to use instead.
_OWNED = {
    "fork_height": "[points] (or [scenario] design_fork_height)",
    "payload_mass": "[points] (or [scenario] design_payload)",
    "mast_parameter_source": "[points]: every point follows the schedule",
    "vehicle_mass": "[points]: the operator gets the truck's mass at the point's load",
    "manoeuvre_source": "[scenario] manoeuvre",
    "manoeuvre_table": "[scenario] manoeuvre",
}
#: The most cases one study file may hold.
MAX_CASES = 1_000_000


def _acting_scenario_keys(variant, given: dict, notes: list[str]) -> set:
    """The [scenario] keys that act on ``variant``; a note for each that does not."""
    from ..scenarios import Quantity, Scenario

    probe: dict[str, Any] = {
        "drive_lag": Quantity(0.08, "s", "time"),
        "design_fork_height": Quantity(9.144, "m", "length"),
        "design_payload": Quantity(680.385, "kg", "mass"),
    }
    acting = set()
    for key in given:
        if key == "manoeuvre":
            ok = any(model == "Operator" for _, model, _ in variant.components)
        else:
            try:
                Scenario(**{key: probe[key]}).overrides(variant)
                ok = True
            except CosimError:
                ok = False
        if ok:
            acting.add(key)
        else:
            note = f"scenario key {key}: does not act on {variant.name}, which runs without it"
            if note not in notes:
                notes.append(note)
    return acting


def _check_case(case: StudyCase, variant) -> None:
    """Refuse a case whose sweep values the scenario owns or that would not act."""
    from ..scenarios import check_acting

    owned = case.as_scenario().overrides(variant)
    try:
        check_acting(variant, dict(case.parameters), owned, what="sweep key")
    except CosimError as error:
        raise CosimError(f"study: {error}") from None


def _points_in_units(spec: dict) -> dict:
    """[points] with ``fork_height``/``payload`` in units as ``fork_height_in``/``payload_lb``."""
    from mastsway.units import KG_PER_LB, M_PER_IN

    from ..scenarios import quantity

    out = dict(spec)
    for key, old, kind, per in (
        ("fork_height", "fork_height_in", "length", M_PER_IN),
        ("payload", "payload_lb", "mass", KG_PER_LB),
    ):
        if key not in spec:
            continue
        if old in spec:
            _fail(f"points.{key}", f"give {key} or {old}, not both")

        def convert(value, key=key, kind=kind, per=per):
            try:
                return quantity(value, kind, f"points.{key}").si / per
            except CosimError as error:
                raise CosimError(f"study key {error}") from None

        value = out.pop(key)
        if isinstance(value, list):
            out[old] = [convert(v) for v in value]
        elif isinstance(value, dict) and "distribution" in value:
            out[old] = {
                k: convert(v) if k in ("low", "high", "mean") else v for k, v in value.items()
            }
            if "std" in value:
                out[old]["std"] = convert(value["std"])
        else:
            _fail(f"points.{key}", "a list of values with units, or a distribution")
    return out


def _cut_note(manoeuvre: str, stop: float) -> str | None:
    """A note when ``stop_time`` ends a case before the manoeuvre's last stop is scored
    (its residual is taken 2 s after the stop), naming the stops left out; else None."""
    from ..metrics import RESIDUAL_DELAY
    from ..scenarios import command_stops, manoeuvre_spec

    spec = manoeuvre_spec(manoeuvre)
    stops = command_stops(spec.command)
    late = [t for t in stops if t + RESIDUAL_DELAY > stop + 1e-9]
    if not late:
        return None
    return (
        f"stop_time {stop:g} s: manoeuvre {spec.name}'s stops at "
        f"{', '.join(f'{t:.4g}' for t in late)} s are not scored (a residual is taken "
        f"{RESIDUAL_DELAY:g} s after its stop: stop_time {late[-1] + RESIDUAL_DELAY:.4g} "
        "or more scores every stop)"
    )


def _scenario_values(key: str, value, kind: str | None) -> list | dict:
    """A [scenario] entry: one value, a list (a grid axis) or a distribution (SI)."""
    from ..scenarios import manoeuvre_spec, quantity

    def one(v):
        try:
            if kind is None:
                spec = manoeuvre_spec(v)
                return v if spec.source == "named" else str(v)
            return quantity(v, kind, key).si
        except CosimError as error:
            raise CosimError(f"study key {error}") from None

    if isinstance(value, list):
        if not value:
            _fail(key, "empty list")
        return [one(v) for v in value]
    if isinstance(value, dict):
        if kind is None:
            _fail(key, "a manoeuvre name or a list of them, not a distribution")
        converted = {
            k: one(v) if k in ("low", "high", "mean", "std") else v for k, v in value.items()
        }
        return _distribution(key, converted)
    return [one(value)]


def parse_study(text: str, name: str = "study") -> Study:
    """A :class:`Study` from TOML text, every key checked.

    Raises
    ------
    CosimError
        One line naming the first bad key and why.
    """
    from mastsway.units import in_to_m, lb_to_kg

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise CosimError(f"study {name}: not TOML ({error})") from None
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        _fail(unknown[0], f"unknown key; known: {', '.join(sorted(_TOP_KEYS))}")
    names = data.get("variants")
    if not isinstance(names, list) or not names:
        _fail("variants", "a non-empty list of variant names is needed")
    for v in names:
        if v not in variant_names():
            _fail("variants", f"unknown variant {v!r}; known: {', '.join(variant_names())}")
    variants = [load_variant(v) for v in dict.fromkeys(names)]
    plants = data.get("plants")
    if plants is not None:
        if not isinstance(plants, list) or not plants:
            _fail("plants", f"a non-empty list from {', '.join(PLANTS)}")
        for p in plants:
            if p not in PLANTS:
                _fail("plants", f"unknown plant {p!r}; choose from {', '.join(PLANTS)}")
    step = _number("step_size", data.get("step_size", 1e-3), positive=True)
    stop = _number("stop_time", data.get("stop_time", 13.0), positive=True)
    from ..master import MAX_STEPS

    ratio = stop / step
    if not ratio <= MAX_STEPS:  # also inf: 1e300 / 1e-300
        _fail(
            "stop_time",
            f"{stop!r} s at step_size {step!r} s: {ratio:.3g} steps, more "
            f"than {MAX_STEPS:.0e} in one case",
        )
    n = round(ratio)
    if n < 1 or abs(n * step - stop) > 1e-9 * stop:
        _fail("stop_time", f"{stop!r} s is not a whole number of steps of {step!r} s")
    metrics = data.get("metrics", list(METRICS))
    if not isinstance(metrics, list) or not metrics:
        _fail("metrics", "a non-empty list of metric names")
    for m in metrics:
        if m not in METRICS:
            _fail("metrics", f"unknown metric {m!r}; known: {', '.join(METRICS)}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail("seed", f"{seed!r}: a whole number >= 0")
    samples = data.get("samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        _fail("samples", f"{samples!r}: a whole number >= 1")
    rng = np.random.default_rng(seed)

    # points: (table row name or None, h m, L kg)
    points: list[tuple[str | None, float, float]]
    spec = data.get("points", {"kind": "table_a2"})
    if not isinstance(spec, dict):
        _fail("points", "a table with kind = table_a2, grid or random")
    kind = spec.get("kind")
    if kind not in POINT_KINDS:
        _fail("points.kind", f"{kind!r}: choose from {', '.join(POINT_KINDS)}")
    allowed = {
        "table_a2": {"kind", "rows"},
        "grid": {"kind", "fork_height_in", "payload_lb", "fork_height", "payload"},
        "random": {"kind", "count", "fork_height_in", "payload_lb", "fork_height", "payload"},
    }[kind]
    spec = _points_in_units(spec)
    extra = sorted(set(spec) - allowed)
    if extra:
        _fail(
            f"points.{extra[0]}", f"unknown for kind = {kind}; takes {', '.join(sorted(allowed))}"
        )
    from mastsway.schedule import HEIGHT_RANGE, LOAD_RANGE
    from mastsway.units import kg_to_lb, m_to_in

    h_lo, h_hi = m_to_in(HEIGHT_RANGE[0]), m_to_in(HEIGHT_RANGE[1])
    l_lo, l_hi = kg_to_lb(LOAD_RANGE[0]), kg_to_lb(LOAD_RANGE[1])
    if kind == "table_a2":
        from mastsway.schedule import table_a2_points

        points = [(p.name, p.fork_height, p.load) for p in table_a2_points()]
        if "rows" in spec:
            rows = spec["rows"]
            names = [name for name, _, _ in points]
            if not isinstance(rows, list) or not rows or not all(isinstance(r, str) for r in rows):
                _fail("points.rows", "a non-empty list of Table A2 row names")
            unknown = [r for r in rows if r not in names]
            if unknown:
                _fail(
                    "points.rows", f"{unknown[0]!r} is not a Table A2 row; rows: {', '.join(names)}"
                )
            points = [p for p in points if p[0] in rows]
    elif kind == "grid":
        axes = []
        for key, lo, hi in (("fork_height_in", h_lo, h_hi), ("payload_lb", l_lo, l_hi)):
            values = spec.get(key)
            if values is None:
                _fail(f"points.{key}", "missing (a list or a range)")
            values = _values(f"points.{key}", values)
            if isinstance(values, dict):
                _fail(f"points.{key}", "a grid takes a list or a range, not a distribution")
            for v in values:
                if not lo - 1e-6 <= v <= hi + 1e-6:
                    _fail(f"points.{key}", f"{v!r} is outside the schedule's {lo:.0f} to {hi:.0f}")
            axes.append(values)
        points = [(None, in_to_m(h), lb_to_kg(L)) for h in axes[0] for L in axes[1]]
    else:
        count = spec.get("count")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            _fail("points.count", f"{count!r}: a whole number >= 1")
        if count > MAX_CASES:
            _fail("points.count", f"{count}: more than {MAX_CASES} cases in one study")
        drawn = []
        for key, lo, hi in (("fork_height_in", h_lo, h_hi), ("payload_lb", l_lo, l_hi)):
            dist = spec.get(key, {"distribution": "uniform", "low": lo, "high": hi})
            if not isinstance(dist, dict) or "distribution" not in dist:
                _fail(f"points.{key}", "random points take a distribution {distribution = ...}")
            dist = _distribution(f"points.{key}", dist)
            values = np.clip(_draw(rng, dist, count), lo, hi)  # the schedule's range
            drawn.append(values)
        points = [(None, in_to_m(float(h)), lb_to_kg(float(L))) for h, L in zip(*drawn)]

    scenario = data.get("scenario", {})
    if not isinstance(scenario, dict):
        _fail("scenario", "a table of drive_lag, manoeuvre, design_fork_height, design_payload")
    scenario_grids: dict[str, list] = {}
    scenario_dists: dict[str, dict] = {}
    for key, value in scenario.items():
        if key not in SCENARIO_KEYS:
            _fail(
                f"scenario.{key}",
                f"unknown; known: {', '.join(SCENARIO_KEYS)} (the point is [points])",
            )
        parsed = _scenario_values(f"scenario.{key}", value, SCENARIO_KEYS[key])
        if isinstance(parsed, dict):
            scenario_dists[key] = parsed
        else:
            scenario_grids[key] = parsed

    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict):
        _fail("sweep", "a table of instance.parameter = list, range or distribution")
    grids: dict[str, list] = {}
    dists: dict[str, dict] = {}
    applies: dict[str, set] = {}  # key -> (variant, plant) it applies to
    notes: list[str] = []
    for key, value in sweep.items():
        applies[key] = _check_parameter(key, variants, plants, notes)
        values = _values(f"sweep.{key}", value)
        if isinstance(values, dict):
            dists[key] = values
        else:
            grids[key] = values

    for manoeuvre in scenario_grids.get("manoeuvre", ["seed"]):
        note = _cut_note(manoeuvre, stop)
        if note:
            notes.append(note)
    combos = list(itertools.product(*grids.values())) if grids else [()]
    scenario_combos = list(itertools.product(*scenario_grids.values())) if scenario_grids else [()]
    n_cases = (
        len(variants)
        * len(plants or [None])
        * len(points)
        * len(scenario_combos)
        * len(combos)
        * samples
    )
    if n_cases > MAX_CASES:
        _fail("points", f"{n_cases} cases, more than {MAX_CASES} in one study")
    draws = {key: _draw(rng, d, n_cases) for key, d in sorted(dists.items())}
    scenario_draws = {key: _draw(rng, d, n_cases) for key, d in sorted(scenario_dists.items())}
    cases: list = []
    seen: set = set()
    checked: set = set()
    i = -1
    for variant in variants:
        for plant in plants or [variant.plant_model()]:
            mine = {k for k, where in applies.items() if (variant.name, plant) in where}
            acting = _acting_scenario_keys(
                variant.with_plant(plant), {**scenario_grids, **scenario_dists}, notes
            )
            for point, h, L in points:
                for scenario_combo in scenario_combos:
                    for combo in combos:
                        for _ in range(samples):
                            i += 1
                            params = {
                                t: v
                                for k, v in [
                                    *((k, v) for k, v in zip(grids, combo) if k in mine),
                                    # .item(): an int of an integers draw, else a float
                                    *((k, v[i].item()) for k, v in draws.items() if k in mine),
                                ]
                                for t in _tied(k)
                            }
                            given = {
                                k: v
                                for k, v in {
                                    **dict(zip(scenario_grids, scenario_combo)),
                                    **{k: float(v[i]) for k, v in scenario_draws.items()},
                                }.items()
                                if k in acting
                            }
                            case = StudyCase(
                                variant.name,
                                plant,
                                point,
                                float(h),
                                float(L),
                                tuple(sorted(params.items())),
                                tuple(sorted(given.items())),
                            )
                            if case in seen:  # a key skipped for this variant: once
                                continue
                            seen.add(case)
                            checked_key = (variant.name, plant, tuple(given), case.parameters)
                            if checked_key not in checked:  # the point does not change it
                                _check_case(case, variant.with_plant(plant))
                                checked.add(checked_key)
                            cases.append(case)
    return Study(
        name=str(data.get("name", name)),
        description=str(data.get("description", "")),
        cases=tuple(cases),
        step_size=step,
        stop_time=stop,
        metrics=tuple(metrics),
        swept=tuple(t for k in sweep for t in _tied(k)) + tuple(scenario),
        source=text,
        notes=tuple(notes),
    )


def load_study(path: str | Path) -> Study:
    """:func:`parse_study` of a file; a missing file is one line too."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise CosimError(f"study file {path}: {error.strerror}") from None
    return parse_study(text, path.stem)
