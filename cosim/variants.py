"""Variants: which FMUs, with which parameters, connected how, as data.

A variant is a TOML file in ``cosim/variants/`` (see ``open_loop.toml``):
components in Gauss-Seidel order (``name``, ``fmu`` model identifier,
optional ``parameters``), ``connections`` (``from`` output, ``to`` input, as
``instance.variable``) and the signals the metrics read. Adding a variant is
adding a file; no Python changes.

Parameter overrides (``{"plant.payload_mass": 0.0}``) apply on top of the
file's values, which apply on top of the FMUs' defaults (the parameter
source).
"""

from __future__ import annotations

import argparse
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from mastsway.manoeuvre import CommandTable, Manoeuvre
from mastsway.parameters import OperatingPoint, ParameterError
from mastsway.schedule import HEIGHT_RANGE, LOAD_RANGE, operating_points
from mastsway.units import in_to_m, kg_to_lb, lb_to_kg, m_to_in

from .fmu import CosimError
from .master import ComponentSpec, Connection, Result, System, cosimulate
from .metrics import Metrics, SwayReference, compute_metrics

VARIANT_DIR = Path(__file__).resolve().parent / "variants"
#: Plant FMUs that can stand in for one another, with a short name for variants.
PLANTS = {"LumpedPlant": "lumped", "ContinuousPlant": "continuous"}
#: Every plant FMU: those and the reach plant, whose ram input no other plant has (a
#: variant's plant is its component of one of these models).
PLANT_MODELS = {**PLANTS, "ReachPlant": "reach"}
#: Where ``make build`` puts the FMUs.
DEFAULT_BUILD_DIR = Path(__file__).resolve().parent.parent / "build"


@dataclass(frozen=True)
class Variant:
    """A variant read from its TOML file."""

    name: str
    description: str
    components: tuple[tuple[str, str, dict], ...]  # (instance, model identifier, parameters)
    connections: tuple[Connection, ...]
    metrics: dict[str, str] = field(default_factory=dict)

    def with_plant(self, model: str) -> Variant:
        """The same variant with its plant FMU swapped (e.g. ``ContinuousPlant``).

        Plants share their inputs and outputs, so the controllers and the
        connections stay as they are. A variant on the reach plant (a lumped mast with
        the ram's input) stays as it is for ``LumpedPlant`` and refuses another.
        """
        if model not in PLANTS:
            raise CosimError(f"plant {model!r}: choose from {', '.join(PLANTS)}")
        if self.plant_model() not in PLANTS:
            if model == "LumpedPlant":  # the reach plant's mast is the lumped one
                return self
            raise CosimError(
                f"variant {self.name}: its plant {self.plant_model()} has inputs no "
                f"{model} has (the reach ram's): it cannot be swapped"
            )
        components = tuple((n, model if m in PLANTS else m, p) for n, m, p in self.components)
        suffix = "" if model == "LumpedPlant" else "_" + PLANTS[model]
        return Variant(
            self.name + suffix, self.description, components, self.connections, self.metrics
        )

    def condition(self, set_name: str) -> dict[str, float]:
        """Overrides that put this variant at a named parameter set (Table A2 row)."""
        from mastsway.configure import parameter_sets

        sets = parameter_sets()
        if set_name not in sets:
            raise CosimError(f"parameter set {set_name!r}: choose from {', '.join(sets)}")
        return {
            f"{name}.{k}": v
            for name, model, _ in self.components
            for k, v in sets[set_name].get(model, {}).items()
        }

    def merged_parameters(self, overrides: dict[str, float] | None = None) -> dict[str, dict]:
        """Instance -> the file's parameters with ``overrides`` (instance.parameter) on top."""
        params = {name: dict(p) for name, _, p in self.components}
        for key, value in (overrides or {}).items():
            instance, dot, variable = key.partition(".")
            if not dot or instance not in params:
                raise CosimError(
                    f"parameter override {key!r}: expected <instance>.<parameter> "
                    f"with instance one of {', '.join(params)}"
                )
            params[instance][variable] = value
        return params

    def parameters_of(self, model: str, overrides: dict[str, float] | None = None) -> dict:
        """Merged parameters of the component whose FMU is ``model`` ({} if none)."""
        merged = self.merged_parameters(overrides)
        return next((merged[name] for name, m, _ in self.components if m == model), {})

    def system(
        self, build_dir: str | Path = DEFAULT_BUILD_DIR, overrides: dict[str, float] | None = None
    ) -> System:
        """The runnable system: FMU paths in ``build_dir``, parameters merged."""
        build_dir = Path(build_dir)
        params = self.merged_parameters(overrides)
        return System(
            components=tuple(
                ComponentSpec(name, build_dir / f"{model}.fmu", params[name])
                for name, model, _ in self.components
            ),
            connections=self.connections,
        )

    def plant_model(self) -> str:
        """Model identifier of the plant component."""
        return next(m for _, m, _ in self.components if m in PLANT_MODELS)

    def reference(self, overrides: dict[str, float] | None = None) -> SwayReference:
        """What this variant's metrics are measured against (:mod:`cosim.metrics`)."""
        return sway_reference(
            self.plant_model(),
            self.parameters_of(self.plant_model(), overrides),
            self.manoeuvre(overrides),
        )

    def manoeuvre(self, overrides: dict | None = None) -> Manoeuvre | CommandTable:
        """The operator's command in this variant (a go-stop or a table)."""
        from mastsway.configure import operator_from_parameters

        return operator_from_parameters(self.parameters_of("Operator", overrides))[0]


def sway_reference(
    plant_model: str, plant_parameters: dict, manoeuvre: Manoeuvre | CommandTable
) -> SwayReference:
    """The :class:`~cosim.metrics.SwayReference` of a plant with parameters and a manoeuvre.

    Lumped plant: the sway mode of :func:`mastsway.lumped.sway_mode` in the
    plant's drive mode, w_n^2 = k / m_tip (clamped), m_t the lumped tractor
    mass. Continuous plant: the slowest oscillatory pole of its linear model,
    w_n its first clamped frequency, and the mass the drive's corrective
    force accelerates (its ``control_mass``: the lumped plant's m_t).
    """
    import numpy as np

    from mastsway.configure import (
        continuous_plant_from_parameters,
        plant_from_parameters,
        reach_plant_from_parameters,
    )
    from mastsway.lumped import sway_mode

    if plant_model == "ContinuousPlant":
        from mastsway import continuous

        mast, mode, _ = continuous_plant_from_parameters(plant_parameters)
        poles = np.linalg.eigvals(continuous.state_space(mast, mode).A)
        osc = poles[np.abs(poles.imag) > 1e-9]
        slowest = osc[np.argmin(np.abs(osc))]
        omega, zeta = float(abs(slowest)), float(-slowest.real / abs(slowest))
        omega_n = 2.0 * np.pi * float(mast.clamped_frequencies()[0])
        control_mass = (
            float(mast.matrices()[0][0, 0]) if mast.control_mass is None else mast.control_mass
        )
    else:
        if plant_model == "ReachPlant":  # its sway as with the ram locked: the lumped plant's
            reach, mode, _, _ = reach_plant_from_parameters(plant_parameters)
            mast = reach.locked()
        else:
            mast, mode, _ = plant_from_parameters(plant_parameters)
        omega, zeta = sway_mode(mast, mode)
        omega_n = float(np.sqrt(mast.stiffness / mast.tip_mass))
        control_mass = mast.tractor_mass
    phases = manoeuvre.phases()
    a = max((abs(value) for _, _, value in phases), default=0.0)
    ends = [end for _, end, _ in phases if math.isfinite(end)]
    return SwayReference(
        release_time=max(ends, default=0.0),
        sway_frequency=omega,
        sway_damping_ratio=zeta,
        braking_deflection=a / omega_n**2,
        braking_acceleration=a,
        control_mass=control_mass,
        clamped_frequency=omega_n,
    )


#: Components that pass the driver's command on to the plant: model -> output -> the
#: input that output carries the command from (a drive adds only its correction, a
#: shaper only reshapes the command).
COMMAND_PATHS = {
    "TractionDrive": {"tractor_acceleration": "command_acceleration"},
    "InputShaper": {
        "shaped_acceleration": "command_acceleration",
        "shaped_force": "command_force",
    },
}


def plant_command(models: dict[str, str], connections, result: Result):
    """The tractor acceleration the plant was commanded, m/s^2, from the recorded run.

    The source of the connection into the plant's drive input
    (``drive_acceleration`` in drive mode 1, ``drive_force`` divided by the
    truck's mass in mode 0), with the connection's factor and offset, followed
    back through a ``TractionDrive`` to its command (the drive's output carries the
    controllers' correction); None if the plant's drive input is not connected
    or its source not recorded. A shaper's output is what the plant received.
    """
    return _command(models, connections, result, ("TractionDrive",))


def driver_command(models: dict[str, str], connections, result: Result):
    """The driver's command, m/s^2: :func:`plant_command` followed back through every
    ``TractionDrive`` and ``InputShaper`` (:data:`COMMAND_PATHS`) to what the driver
    (the Operator, or whatever fills the first one's command input) commanded.

    Its stops are every variant's releases (:mod:`cosim.metrics`, "Release and
    delay"): a shaper's release is the operator's, and its delay is inside its
    settling.
    """
    return _command(models, connections, result, tuple(COMMAND_PATHS))


def _command(models: dict[str, str], connections, result: Result, through: tuple[str, ...]):
    plant = next((name for name, model in models.items() if model in PLANT_MODELS), None)
    if plant is None:
        return None
    mode = int(result.parameters.get(f"{plant}.drive_mode", 1))
    target = f"{plant}.{'drive_acceleration' if mode == 1 else 'drive_force'}"
    link = next((c for c in connections if c.target == target), None)
    link = _upstream(models, connections, link, through)
    if link is None or link.source not in result.columns:
        return None
    command = link.factor * result[link.source] + link.offset
    if mode == 1:
        return command
    mass = sum(
        float(result.parameters.get(f"{plant}.{part}", 0.0))
        for part in ("tractor_mass", "payload_mass", "carriage_mass", "mast_mass")
    )
    return command / mass


def _upstream(models: dict[str, str], connections, link, through: tuple[str, ...]):
    """``link`` followed back through the components of ``through`` (:data:`COMMAND_PATHS`)
    to the connection that carries the command into the first of them; None where
    such a component's command input is not connected."""
    for _ in range(len(models) + 1):  # each component at most once: no loop runs for ever
        if link is None:
            return None
        instance, _, port = link.source.partition(".")
        model = models.get(instance)
        inner_port = COMMAND_PATHS.get(model, {}).get(port) if model in through else None
        if inner_port is None:
            return link
        inner = next((c for c in connections if c.target == f"{instance}.{inner_port}"), None)
        if inner is None:
            return None
        link = type(link)(
            inner.source,
            link.target,
            link.factor * inner.factor,
            link.factor * inner.offset + link.offset,
        )
    return link


def drive_lag_models(models) -> frozenset[str]:
    """Of the FMU models ``models`` (of one variant), those whose ``lag_time_constant``
    is the drive's lag: the TractionDrive when there is one (a Dashpot's own lag then
    stays as the variant set it, else the lag would count twice), else every Dashpot."""
    models = set(models)
    return frozenset({"TractionDrive"} if "TractionDrive" in models else {"Dashpot"} & models)


def variant_names() -> list[str]:
    """Names of the variants shipped in ``cosim/variants``."""
    return sorted(p.stem for p in VARIANT_DIR.glob("*.toml"))


#: Variant files parsed in this process: their text -> the parsed TOML (a study's
#: worker reads the same file for every case). The file is read again each time and
#: only its very text finds its entry; each caller gets its own copy.
_PARSED: dict[str, dict] = {}
#: Texts :data:`_PARSED` keeps (the oldest dropped beyond).
MAX_PARSED = 64


def _parsed(text: str) -> dict:
    """``tomllib.loads(text)``, a copy of the one parsed before for the same text."""
    data = _PARSED.get(text)
    if data is None:
        data = tomllib.loads(text)
        _PARSED[text] = data
        while len(_PARSED) > MAX_PARSED:
            _PARSED.pop(next(iter(_PARSED)))
    return _copied(data)


def _copied(value):
    """A copy of parsed TOML: its tables and arrays new, its leaves (strings, numbers,
    booleans, dates: immutable) shared."""
    if isinstance(value, dict):
        return {k: _copied(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copied(v) for v in value]
    return value


def load_variant(name_or_path: str | Path) -> Variant:
    """Read a variant by name (``dashpot``) or from a TOML file path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = VARIANT_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise CosimError(
                f"unknown variant {name_or_path!r}; known: {', '.join(variant_names())}"
            )
    try:
        data = _parsed(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise CosimError(f"variant file {path}: {error}") from None
    try:
        components = tuple(
            (c["name"], c["fmu"], dict(c.get("parameters", {}))) for c in data["components"]
        )
        connections = tuple(
            Connection(c["from"], c["to"], float(c.get("factor", 1.0)), float(c.get("offset", 0.0)))
            for c in data.get("connections", ())
        )
    except (KeyError, TypeError) as error:
        raise CosimError(f"variant file {path}: missing or malformed entry {error}") from None
    return Variant(
        path.stem,
        data.get("description", ""),
        components,
        connections,
        dict(data.get("metrics", {"deflection": "plant.deflection"})),
    )


@dataclass
class Run:
    """A finished run: its recorded outputs and its figures of merit."""

    name: str
    result: Result
    metrics: Metrics


def run_variant(
    variant: str | Variant,
    step_size: float = 1e-3,
    stop_time: float = 30.0,
    build_dir: str | Path = DEFAULT_BUILD_DIR,
    overrides: dict[str, float] | None = None,
    name: str | None = None,
    input_extrapolation: bool = True,
    algorithm: str = "gauss-seidel",
    timings: dict | None = None,
) -> Run:
    """Co-simulate a variant and compute its metrics.

    ``input_extrapolation`` (default on here) ramps the controller forces
    into the plant over each step (:mod:`cosim.master`); off gives plain
    Gauss-Seidel. ``timings``: :func:`cosim.master.cosimulate`'s.
    """
    variant = load_variant(variant) if not isinstance(variant, Variant) else variant
    result = cosimulate(
        variant.system(build_dir, overrides),
        step_size=step_size,
        stop_time=stop_time,
        input_extrapolation=input_extrapolation,
        algorithm=algorithm,
        timings=timings,
    )
    return Run(name or variant.name, result, variant_metrics(variant, result, overrides))


def variant_metrics(
    variant: Variant, result: Result, overrides: dict[str, float] | None = None
) -> Metrics:
    """The metrics of a finished run, from the signals its variant file names."""
    signals = {
        "deflection": "plant.deflection",
        "deflection_rate": "plant.deflection_rate",
        "command": "operator.drive_acceleration",
        **variant.metrics,
    }

    def signal(key):
        name = signals.get(key)
        return None if name is None or name not in result.columns else result[name]

    models = {name: model for name, model, _ in variant.components}
    return compute_metrics(
        result.time,
        result[signals["deflection"]],
        result[signals["deflection_rate"]],
        variant.reference(overrides),
        corrective_force=signal("corrective_force"),
        corrective_acceleration=signal("corrective_acceleration"),
        controller_force=signal("controller_force"),
        stroke=signal("stroke"),
        command=signal("command"),
        shaped_command=signal("shaped_command"),
        plant_command=plant_command(models, variant.connections, result),
        driver_command=driver_command(models, variant.connections, result),
        **tractor_record(models, result),
    )


def tractor_record(models: dict[str, str], result: Result) -> dict:
    """The plant's tractor velocity and position as recorded (``compute_metrics``'s
    tractor_velocity and tractor_position: whether the truck ends each stop at rest),
    or {} where the run has no plant or did not record them."""
    plant = next((name for name, model in models.items() if model in PLANT_MODELS), None)
    names = {key: f"{plant}.{key}" for key in ("tractor_velocity", "tractor_position")}
    if plant is None or any(name not in result.columns for name in names.values()):
        return {}
    return {key: result[name] for key, name in names.items()}


# --- operating points named on a command line (inches and pounds, as Table A2) ------
def parse_numbers(text: str) -> list[float]:
    """``"180,270,360"`` -> [180.0, 270.0, 360.0]; an argparse type."""
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected numbers separated by commas"
        ) from None


_UNIT_NAMES = {"in": "inches", "lb": "pounds"}


def _parse_axis(text: str, kind: str, unit: str, option: str) -> list[float]:
    """Comma-separated values in ``unit`` (a bare number) or with any unit of ``kind``
    (``290in``, ``7.366m``, ``1000lbs``: :func:`cosim.scenarios.quantity`), in ``unit``."""
    from mastsway.units import parse_decimal

    from .scenarios import _NUMBER, UNITS, quantity

    out = []
    for item in text.split(","):
        try:
            out.append(parse_decimal(item.strip()))
            continue
        except ValueError:
            pass
        try:
            # rounded to 1e-9: 7.366 m is 290 in, not 290.00000000000006 (a set's name)
            out.append(round(quantity(item, kind, option).si / UNITS[kind][unit], 9))
        except CosimError as error:
            if _NUMBER.match(item):  # a number with a unit this kind does not know
                raise argparse.ArgumentTypeError(
                    f"{error} (or a bare number in {_UNIT_NAMES[unit]}, as Table A2 gives it)"
                ) from None
            shown = item.strip() if len(item.strip()) <= 40 else item.strip()[:40] + "..."
            raise argparse.ArgumentTypeError(
                f"{option} {shown!r}: expected numbers separated by commas, in "
                f"{_UNIT_NAMES[unit]} (Table A2's unit) or each with its unit "
                f"({', '.join(UNITS[kind])})"
            ) from None
    return out


def parse_heights(text: str) -> list[float]:
    """``"180,270in,7.366m"`` -> fork heights in inches; an argparse type.

    A bare number is in inches (Table A2's unit); a value with a unit is converted
    (every unit ``--fork-height`` takes).

    >>> [round(h, 9) for h in parse_heights("180,290in,7.366m")]
    [180.0, 290.0, 290.0]
    """
    return _parse_axis(text, "length", "in", "--heights")


def parse_loads(text: str) -> list[float]:
    """``"0,1000lb,453.59kg"`` -> loads in pounds (a bare number is in pounds); an
    argparse type, as :func:`parse_heights`."""
    return _parse_axis(text, "mass", "lb", "--loads")


def grid_points(heights_in, loads_lb) -> tuple[OperatingPoint, ...]:
    """The scheduled points of a grid given in inches and pounds (as Table A2).

    Raises
    ------
    ParameterError
        Naming ``--heights`` or ``--loads`` and the value outside 180-360 in
        or 0-3000 lb.
    """
    # the schedule's own ranges, in Table A2's units (rounded: 180 in, not 180.00000000000003)
    heights = tuple(round(m_to_in(h), 6) for h in HEIGHT_RANGE)
    loads = tuple(round(kg_to_lb(w), 6) for w in LOAD_RANGE)
    for option, values, (lo, hi), unit in (
        ("--heights", heights_in, heights, "in"),
        ("--loads", loads_lb, loads, "lb"),
    ):
        for v in values:
            if not lo <= v <= hi:
                raise ParameterError(
                    f"{option}: {v:g} {unit} is outside the schedule, "
                    f"{lo:g} to {hi:g} {unit} (Table A2)"
                )
    return operating_points([in_to_m(h) for h in heights_in], [lb_to_kg(w) for w in loads_lb])
