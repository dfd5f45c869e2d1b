"""Scenarios: the engineer's truck, drive and manoeuvre, given once and in units.

A :class:`Scenario` says what an engineer knows about *their* truck: the fork
height and the payload, the drive's lag, the manoeuvre, and, for every
component designed for an operating point (the scheduled dashpot, shaper and
proof mass), the point it is told (by default the truck's; another one
models a height or load sensor that is wrong). :meth:`Scenario.overrides`
turns it into the parameter values of every component of a variant that
needs them, the mode switches included (the plant's
``mast_parameter_source = 2``, the operator's ``manoeuvre_source``), so that
nothing has to be given twice or in SI by hand. An option that cannot act on
the variant is refused in one line naming it; so is a ``--set`` of a
parameter the scenario owns, or one that would not act
(:func:`check_acting`, from :data:`mastsway.interfaces.ACTS_WHEN`).

Values carry their unit (``"250in"``, ``"1000lb"``, ``"100ms"``): a bare
number is refused, so that inches are never read as metres.

What ran is read back from the FMUs after initialization
(:attr:`cosim.master.Result.parameters`) and described by :func:`what_ran`,
in SI and in the user's units: that, not the request, names every output.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from mastsway.interfaces import acts, acts_when, all_interfaces
from mastsway.lumped import DriveMode
from mastsway.manoeuvre import NAMED, CommandTable, Manoeuvre
from mastsway.parameters import SEED_DEFAULT_CONDITION, ParameterError, TruckParameters
from mastsway.units import KG_PER_LB, M_PER_IN, parse_decimal

from .fmu import CosimError
from .variants import DEFAULT_BUILD_DIR, PLANT_MODELS, Run, Variant, drive_lag_models, run_variant

__all__ = [
    "DEFAULT_BUILD_DIR",
    "ManoeuvreSpec",
    "Quantity",
    "Run",
    "Scenario",
    "check_acting",
    "manoeuvre_spec",
    "quantity",
    "read_manoeuvre_csv",
    "run_open_loop",
    "what_ran",
]

# --- quantities with units ----------------------------------------------------------
#: Units accepted for each kind of value: name -> factor to SI.
UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": M_PER_IN, "ft": 12.0 * M_PER_IN},
    "mass": {"kg": 1.0, "t": 1000.0, "lb": KG_PER_LB},
    "time": {"s": 1.0, "ms": 1e-3},
}
#: The SI unit of each kind.
SI_UNIT = {"length": "m", "mass": "kg", "time": "s"}
#: Other spellings of the units, by kind, taken as the unit they name (the case of a
#: unit does not matter either: ``250IN``, ``1000Lb``; no two units here differ only
#: by case).
ALIASES: dict[str, dict[str, str]] = {
    "length": {
        "inch": "in",
        "inches": "in",
        "foot": "ft",
        "feet": "ft",
        "metre": "m",
        "meter": "m",
        "metres": "m",
        "meters": "m",
    },
    "mass": {"lbs": "lb", "pound": "lb", "pounds": "lb", "kgs": "kg", "tonne": "t", "tonnes": "t"},
    "time": {"sec": "s", "secs": "s", "second": "s", "seconds": "s", "msec": "ms"},
}
_NUMBER = re.compile(
    r"^[ \t]*([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)[ \t]*([A-Za-z]+)[ \t]*$",
    re.ASCII,
)


@dataclass(frozen=True)
class Quantity:
    """A value as the user gave it: a number in a unit of a kind (length, mass, time)."""

    value: float
    unit: str
    kind: str

    @property
    def si(self) -> float:
        """The value in SI (m, kg, s)."""
        return self.value * UNITS[self.kind][self.unit]

    def shown(self, si_value: float | None = None) -> str:
        """``si_value`` (default: this one) in the user's unit, and in SI if that differs.

        >>> Quantity(250.0, "in", "length").shown()
        '250 in (6.35 m)'
        >>> Quantity(0.1, "s", "time").shown()
        '0.1 s'
        """
        si = self.si if si_value is None else si_value
        mine = si / UNITS[self.kind][self.unit]
        text = f"{mine:.6g} {self.unit}"
        if self.unit != SI_UNIT[self.kind]:
            text += f" ({si:.6g} {SI_UNIT[self.kind]})"
        return text

    def tag(self, si_value: float | None = None) -> str:
        """Compact for a folder name: ``250in``, ``100ms``."""
        si = self.si if si_value is None else si_value
        return f"{si / UNITS[self.kind][self.unit]:.6g}{self.unit}"


def quantity(text: str | Quantity, kind: str, option: str) -> Quantity:
    """Parse ``"250in"`` or ``"250 in"`` as a :class:`Quantity` of ``kind``.

    Raises
    ------
    CosimError
        Naming ``option`` and the value: no unit, an unknown unit, or not finite.

    >>> quantity("250in", "length", "--fork-height").si
    6.35
    >>> quantity("100 ms", "time", "--drive-lag").si
    0.1
    """
    if isinstance(text, Quantity):
        if text.kind != kind:
            raise CosimError(f"{option}: a {text.kind} is not a {kind}")
        return text
    units = ", ".join(UNITS[kind])
    shown = str(text) if len(str(text)) <= 40 else str(text)[:40] + "..."
    if isinstance(text, bool) or not isinstance(text, str):
        raise CosimError(
            f"{option} {shown}: give the unit with the value, e.g. '{_example(kind)}' ({units})"
        )
    try:
        float(text)
    except ValueError:
        pass
    else:
        raise CosimError(
            f"{option} {shown}: give the unit with the value, e.g. '{_example(kind)}' ({units})"
        )
    match = _NUMBER.match(text)
    if match is None:
        raise CosimError(
            f"{option} {shown!r}: expected a number and a unit, e.g. '{_example(kind)}' ({units})"
        )
    value, unit = float(match.group(1)), canonical_unit(match.group(2), kind)
    if unit is None:
        raise CosimError(
            f"{option} {shown!r}: unit {match.group(2)!r} is not one of {units}"
            + _suggestion(match.group(2), kind)
        )
    if not math.isfinite(value):
        raise CosimError(f"{option} {shown!r}: not a finite number")
    return Quantity(value, unit, kind)


def canonical_unit(text: str, kind: str) -> str | None:
    """The unit of ``kind`` that ``text`` spells (``"lbs"``, ``"IN"``, ``"Lb"``), or None.

    >>> canonical_unit("lbs", "mass"), canonical_unit("IN", "length"), canonical_unit("g", "mass")
    ('lb', 'in', None)
    """
    lower = text.lower()
    if lower in UNITS[kind]:
        return lower
    return ALIASES[kind].get(lower)


def _suggestion(text: str, kind: str) -> str:
    """``; did you mean 'lb'?`` for a unit of another kind or a near miss, else ''."""
    import difflib

    for other in UNITS:
        if other != kind and canonical_unit(text, other) is not None:
            return f" ({text} is a {other}; this option takes a {kind})"
    near = difflib.get_close_matches(text.lower(), [*UNITS[kind], *ALIASES[kind]], n=1)
    return f"; did you mean {canonical_unit(near[0], kind)!r}?" if near else ""


def _example(kind: str) -> str:
    return {"length": "250in", "mass": "1000lb", "time": "100ms"}[kind]


# --- manoeuvres -------------------------------------------------------------------
#: Largest manoeuvre CSV read, bytes (a 100 000-row table is about 3 MB).
MAX_MANOEUVRE_FILE = 8 * 2**20


@dataclass(frozen=True)
class ManoeuvreSpec:
    """A manoeuvre by name (:data:`mastsway.manoeuvre.NAMED`) or from a table file."""

    name: str
    command: Manoeuvre | CommandTable
    source: str = "named"

    def overrides(self) -> dict[str, float | int | str]:
        """The Operator's parameters that play it."""
        if isinstance(self.command, Manoeuvre):
            m = self.command
            return {
                "manoeuvre_source": 0,
                "acceleration": m.acceleration,
                "acceleration_start": m.acceleration_start,
                "acceleration_duration": m.acceleration_duration,
                "deceleration": m.deceleration,
                "braking_start": m.braking_start,
                "braking_duration": m.braking_duration,
            }
        return {"manoeuvre_source": 1, "manoeuvre_table": self.command.to_text()}


def read_manoeuvre_csv(path: str | Path) -> CommandTable:
    """A (time, acceleration) table from a CSV file, checked as untrusted input.

    The first line is a header naming the two columns (``time``, then
    ``acceleration``; a unit in brackets must be ``[s]`` and ``[m/s2]``);
    lines starting with ``#`` are skipped; then one row per line. Each
    acceleration holds until the next row's time (:class:`CommandTable`).

    Raises
    ------
    CosimError
        One line naming the file and what is wrong (size, header, a row that
        is not two numbers, times that do not increase, values out of range).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if not path.is_file():
            raise CosimError(f"--manoeuvre {path}: not a file")
        if size > MAX_MANOEUVRE_FILE:
            raise CosimError(
                f"--manoeuvre {path}: {size} bytes, more than {MAX_MANOEUVRE_FILE} "
                "(a table of at most 100 000 rows)"
            )
        with path.open("rb") as f:
            data = f.read(MAX_MANOEUVRE_FILE + 1)
    except OSError as error:
        raise CosimError(f"--manoeuvre {path}: cannot be read ({error.strerror})") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise CosimError(f"--manoeuvre {path}: not UTF-8 text") from None
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines())]
    lines = [(n, line) for n, line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise CosimError(f"--manoeuvre {path}: empty (a header 'time,acceleration' and rows)")
    (n0, header), rows = lines[0], lines[1:]
    names = [c.strip().lower() for c in next(csv.reader(io.StringIO(header)))]
    expected = (("time", "[s]"), ("acceleration", "[m/s2]"))
    if len(names) != 2 or not all(
        name.startswith(word) and (name == word or name.replace(" ", "") == word + unit)
        for name, (word, unit) in zip(names, expected)
    ):
        raise CosimError(
            f"--manoeuvre {path} line {n0}: header {header.strip()[:60]!r}: expected "
            "'time [s],acceleration [m/s2]' (or 'time,acceleration')"
        )
    times, accelerations = [], []
    for n, line in rows:
        fields = line.split(",")
        try:
            if len(fields) != 2:
                raise ValueError
            times.append(parse_decimal(fields[0]))
            accelerations.append(parse_decimal(fields[1]))
        except ValueError:
            shown = line.strip() if len(line.strip()) <= 40 else line.strip()[:40] + "..."
            raise CosimError(
                f"--manoeuvre {path} line {n}: {shown!r}: expected two numbers, time and "
                "acceleration, each a plain decimal (ASCII digits, '.', an exponent)"
            ) from None
        if len(times) > 100_000:
            break  # the table's own check names the limit
    try:
        return CommandTable(tuple(times), tuple(accelerations))
    except ParameterError as error:
        raise CosimError(f"--manoeuvre {path}: {error}") from None


def manoeuvre_spec(spec: str | Path | Manoeuvre | CommandTable | ManoeuvreSpec) -> ManoeuvreSpec:
    """A named manoeuvre (``seed``, ``harsh``, ``double``, ``warehouse``, ``jerk_limited``,
    ``joystick``, ``inching``), a ``.csv``
    table file, or a command object.

    >>> manoeuvre_spec("harsh").command.acceleration
    1.0
    """
    if isinstance(spec, ManoeuvreSpec):
        return spec
    if isinstance(spec, (Manoeuvre, CommandTable)):
        check_ends_at_rest(spec, f"--manoeuvre {_name_of(spec) or 'custom'}")
        return ManoeuvreSpec(_name_of(spec) or "custom", spec, "object")
    text = str(spec)
    if text in NAMED:
        return ManoeuvreSpec(text, NAMED[text])
    if text.lower().endswith(".csv"):
        table = read_manoeuvre_csv(text)
        check_ends_at_rest(table, f"--manoeuvre {text}")
        return ManoeuvreSpec(Path(text).stem, table, text)
    shown = text if len(text) <= 60 else text[:60] + "..."
    raise CosimError(
        f"--manoeuvre {shown!r}: choose from {', '.join(NAMED)}, or give a .csv file "
        "of time [s], acceleration [m/s2]"
    )


def command_stops(command: Manoeuvre | CommandTable) -> tuple[float, ...]:
    """The exact times of the command's stops, s: where a stretch of non-zero command
    ends and the truck it drives is at rest (from the rows, exactly, not from a sampled
    record; :func:`cosim.metrics.stops` finds the same stops in a run).

    >>> command_stops(NAMED["double"])
    (7.49, 15.18)
    """
    table = command if isinstance(command, CommandTable) else command.table()
    out, velocity, scale, previous = [], 0.0, 0.0, 0.0
    for i, (t, a) in enumerate(zip(table.times, table.accelerations)):
        if i:
            velocity += previous * (t - table.times[i - 1])
            scale = max(scale, abs(velocity))
        # a rest within rounding of the rows' sums (1e-9 of the largest speed)
        if a == 0.0 and previous != 0.0 and abs(velocity) <= 1e-9 * max(scale, 1.0):
            out.append(t)
        previous = a
    return tuple(out)


def check_ends_at_rest(command: Manoeuvre | CommandTable, what: str) -> None:
    """Refuse, in one CosimError line naming ``what``, a command that does not leave the
    truck at rest: a last row that holds a non-zero acceleration for ever, or a last
    stretch at zero acceleration that is cruising, not standing. (Its last move has no
    stop to score: the metrics score stops.)"""
    table = command if isinstance(command, CommandTable) else command.table()
    t, a = table.times[-1], table.accelerations[-1]
    if a != 0.0:
        raise CosimError(
            f"{what}: does not end at rest: its last row ({t:g} s, {a:g} m/s2) holds "
            f"{a:g} m/s2 for ever (a table holds its last value); end it with a row "
            "time,0 once the truck stands"
        )
    speeds = [abs(table.velocity_at(row)) for row in table.times]
    velocity = table.velocity_at(t)
    if abs(velocity) > 1e-9 * max(*speeds, 1.0):  # rest within the rows' rounding
        stops = command_stops(table)
        after = f", after its last stop at {stops[-1]:g} s" if stops else ""
        raise CosimError(
            f"{what}: does not end at rest: from {t:g} s the truck cruises at "
            f"{velocity:.4g} m/s{after} (the accelerations times their durations do not "
            "sum to zero); the metrics score the stops of a command, so its last move "
            "must stop"
        )


def cut_stops(command: Manoeuvre | CommandTable, stop_time: float) -> tuple[float, ...]:
    """The command's stops (:func:`command_stops`) that a run ending at ``stop_time`` s
    does not reach: not scored (the ``ran:`` line names them)."""
    from mastsway.manoeuvre import time_slack

    return tuple(t for t in command_stops(command) if t > stop_time + time_slack(stop_time))


def _name_of(command) -> str | None:
    """The name of a command that is one of :data:`NAMED` (or plays the same)."""
    for name, named in NAMED.items():
        if command == named:
            return name
    return None


# --- the scenario -------------------------------------------------------------------
@dataclass(frozen=True)
class Scenario:
    """What is known about the engineer's truck, given once (module docstring).

    ``None`` leaves the variant as it is: the seed default point (360 in,
    1500 lb), the variant's drive lag, the seed manoeuvre. Giving only one of
    fork height and payload takes the other from the seed default.
    """

    fork_height: Quantity | None = None
    payload: Quantity | None = None
    drive_lag: Quantity | None = None
    design_fork_height: Quantity | None = None
    design_payload: Quantity | None = None
    manoeuvre: ManoeuvreSpec | None = None
    #: Where a value came from (e.g. "--parameters h180in_load0lb"), for messages.
    origin: dict = field(default_factory=dict, compare=False)

    @classmethod
    def from_options(
        cls,
        fork_height=None,
        payload=None,
        drive_lag=None,
        design_fork_height=None,
        design_payload=None,
        manoeuvre=None,
    ) -> Scenario:
        """From values with units (``"250in"``), as the command line and the API take them."""

        def q(value, kind, option):
            return None if value is None else quantity(value, kind, option)

        return cls(
            fork_height=q(fork_height, "length", "--fork-height"),
            payload=q(payload, "mass", "--payload"),
            drive_lag=q(drive_lag, "time", "--drive-lag"),
            design_fork_height=q(design_fork_height, "length", "--design-fork-height"),
            design_payload=q(design_payload, "mass", "--design-payload"),
            manoeuvre=None if manoeuvre is None else manoeuvre_spec(manoeuvre),
        )

    @classmethod
    def from_parameter_set(cls, name: str) -> Scenario:
        """The truck at a named parameter set (``seed_default``, a Table A2 row)."""
        from mastsway.schedule import table_a2_points

        points = {p.name: p for p in table_a2_points()}
        points["seed_default"] = SEED_DEFAULT_CONDITION
        if name not in points:
            raise CosimError(f"--parameters {name!r}: choose from {', '.join(points)}")
        point = points[name]
        return cls(
            fork_height=Quantity(point.fork_height / M_PER_IN, "in", "length"),
            payload=Quantity(point.load / KG_PER_LB, "lb", "mass"),
            origin={"point": f"--parameters {name}"},
        )

    # -- points -----------------------------------------------------------------
    @property
    def gives_point(self) -> bool:
        return self.fork_height is not None or self.payload is not None

    @property
    def gives_design(self) -> bool:
        return self.design_fork_height is not None or self.design_payload is not None

    def truck_point(self) -> tuple[float, float]:
        """(fork height m, payload kg) of the truck (seed default for what is not given)."""
        h = SEED_DEFAULT_CONDITION.fork_height if self.fork_height is None else self.fork_height.si
        L = SEED_DEFAULT_CONDITION.load if self.payload is None else self.payload.si
        return h, L

    def design_point(self) -> tuple[float, float]:
        """(fork height m, payload kg) the scheduled components are told (default: the truck's)."""
        h, L = self.truck_point()
        if self.design_fork_height is not None:
            h = self.design_fork_height.si
        if self.design_payload is not None:
            L = self.design_payload.si
        return h, L

    def is_empty(self) -> bool:
        return not (
            self.gives_point or self.gives_design or self.drive_lag or self.manoeuvre is not None
        )

    # -- applied to a variant ------------------------------------------------------
    def overrides(self, variant: Variant) -> dict[str, float | int | str]:
        """``instance.parameter`` -> value for every component of ``variant`` the scenario
        concerns, mode switches included.

        Raises
        ------
        CosimError
            One line naming an option that would not act on ``variant`` (a drive
            lag without a drive model, a design point without a scheduled
            component, a manoeuvre without an operator), or a point outside the
            schedule (180-360 in, 0-3000 lb).
        """
        self._check_points()
        interfaces = all_interfaces()
        out: dict[str, float | int | str] = {}
        acted = {"drive_lag": False, "design": False, "manoeuvre": False}
        h, L = self.truck_point()
        dh, dL = self.design_point()
        point_given = self.gives_point or self.gives_design
        lagging = drive_lag_models(model for _, model, _ in variant.components)
        for name, model, file_params in variant.components:
            values = {**interfaces[model].start_values(), **file_params}

            def put(parameter, value, model=model, name=name, values=values):
                out[f"{name}.{parameter}"] = value
                values[parameter] = value

            if model in PLANT_MODELS and self.gives_point:
                put("mast_parameter_source", 2)
                put("fork_height", h)
                put("payload_mass", L)
            elif model == "Operator":
                if self.gives_point:
                    put("vehicle_mass", TruckParameters().replace(payload_mass=L).total_mass)
                if self.manoeuvre is not None:
                    for key, value in self.manoeuvre.overrides().items():
                        put(key, value)
                    acted["manoeuvre"] = True
            elif model == "Dashpot":
                if point_given and acts(model, "fork_height", values):
                    put("fork_height", dh)
                    put("payload_mass", dL)
                    acted["design"] = True
                if self.drive_lag is not None and model in lagging:
                    put("lag_time_constant", self.drive_lag.si)
                    acted["drive_lag"] = True
            elif model == "TractionDrive":
                if self.drive_lag is not None and acts(model, "lag_time_constant", values):
                    put("lag_time_constant", self.drive_lag.si)
                    acted["drive_lag"] = True
            elif model in ("SwayObserver", "ReachLqg"):
                if point_given:  # always scheduled: it designs itself at the point it is told
                    put("fork_height", dh)
                    put("payload_mass", dL)
                    acted["design"] = True
            elif model == "InputShaper":
                if point_given and acts(model, "fork_height", values):
                    put("fork_height", dh)
                    put("payload_mass", dL)
                    acted["design"] = True
            elif model == "ProofMassActuator" and point_given:
                if acts(model, "fork_height", values):  # designs itself (design_source = 1)
                    put("fork_height", dh)
                    put("payload_mass", dL)
                else:  # tuned for the point, as the archives' parameter sets are
                    for key, value in _tuned_proof_mass(dh, dL).items():
                        if acts(model, key, values):
                            put(key, value)
                acted["design"] = True
        self._refuse_what_did_not_act(variant, acted)
        return out

    def _check_points(self) -> None:
        from mastsway.schedule import HEIGHT_RANGE, LOAD_RANGE

        for name, q, (lo, hi) in (
            ("--fork-height", self.fork_height, HEIGHT_RANGE),
            ("--payload", self.payload, LOAD_RANGE),
            ("--design-fork-height", self.design_fork_height, HEIGHT_RANGE),
            ("--design-payload", self.design_payload, LOAD_RANGE),
        ):
            if q is None:
                continue
            truck = name in ("--fork-height", "--payload")
            option = self.origin.get("point", name) if truck else name
            if not lo * (1 - 1e-12) <= q.si <= hi * (1 + 1e-12):
                low = Quantity(lo / UNITS[q.kind][q.unit], q.unit, q.kind).shown()
                high = Quantity(hi / UNITS[q.kind][q.unit], q.unit, q.kind).shown()
                raise CosimError(
                    f"{option} {q.shown()}: outside the operating-point schedule, "
                    f"{low} to {high} (seed Table A2)"
                )
        if self.drive_lag is not None and not 0.0 <= self.drive_lag.si <= 10.0:
            raise CosimError(f"--drive-lag {self.drive_lag.shown()}: must be between 0 and 10 s")

    def _refuse_what_did_not_act(self, variant: Variant, acted: dict) -> None:
        if self.drive_lag is not None and not acted["drive_lag"]:
            if any(model == "TractionDrive" for _, model, _ in variant.components):
                reason = (
                    f"variant {variant.name}'s TractionDrive is second order (drive_order = "
                    "2): its bandwidth and damping_ratio set its response, not a lag"
                )
            else:
                reason = (
                    f"variant {variant.name} has no drive model (its operator's command "
                    "reaches the wheels ideally)"
                )
            raise CosimError(f"--drive-lag {self.drive_lag.shown()}: {reason}; " + lag_setters())
        if self.gives_design and not acted["design"]:
            option = "--design-fork-height" if self.design_fork_height else "--design-payload"
            raise CosimError(
                f"{option}: variant {variant.name} has no component designed for an "
                "operating point (the scheduled variants have one); --fork-height and "
                "--payload set the truck"
            )
        if self.manoeuvre is not None and not acted["manoeuvre"]:
            raise CosimError(
                f"--manoeuvre {self.manoeuvre.name}: variant {variant.name} has no Operator "
                "component to play it"
            )

    # -- naming ------------------------------------------------------------------
    def as_dict(self) -> dict:
        """The scenario as asked, in SI and in the user's units (JSON)."""
        out: dict = {}
        for key in ("fork_height", "payload", "drive_lag", "design_fork_height", "design_payload"):
            q = getattr(self, key)
            if q is not None:
                out[key] = {SI_UNIT[q.kind]: q.si, q.unit: q.value}
        if self.manoeuvre is not None:
            out["manoeuvre"] = {"name": self.manoeuvre.name, "source": self.manoeuvre.source}
        return out


def lag_setters() -> str:
    """What ``--drive-lag`` sets in each shipped variant that takes it, as one phrase
    (from :func:`cosim.variants.drive_lag_models`: the TractionDrive where there is one,
    else the Dashpot)."""
    from .variants import load_variant, variant_names

    by_model: dict[str, list[str]] = {}
    for name in variant_names():
        models = [model for _, model, _ in load_variant(name).components]
        for model in sorted(drive_lag_models(models)):
            by_model.setdefault(model, []).append(name)
    parts = [
        f"the {model}'s lag_time_constant in {', '.join(names)}"
        for model, names in sorted(by_model.items(), key=lambda kv: kv[0] != "TractionDrive")
    ]
    return "--drive-lag sets " + " and ".join(parts) if parts else "no variant takes --drive-lag"


def _tuned_proof_mass(fork_height: float, payload: float) -> dict[str, float]:
    """The proof mass's tuning and LQR gains for a point (as a parameter set gives them)."""
    from mastsway.configure import operating_point_parameters
    from mastsway.parameters import OperatingPoint
    from mastsway.schedule import operating_point

    f_n, zeta = operating_point(fork_height, payload)
    tuned = operating_point_parameters(OperatingPoint(fork_height, payload, f_n, zeta))
    own = tuned["ProofMassActuator"]
    return {k: v for k, v in own.items() if k not in ("fork_height", "payload_mass")}


def check_acting(
    variant: Variant,
    user: dict[str, float | int | str],
    owned: dict[str, float | int | str],
    what: str = "--set",
) -> None:
    """Refuse a user-given value the scenario owns or that would not act.

    ``user``: ``instance.parameter`` -> value given by hand (``--set``, a
    study's ``sweep`` key); ``owned``: what the scenario sets
    (:meth:`Scenario.overrides`). Raises :class:`CosimError` in one line
    naming the key and what to use instead.
    """
    interfaces = all_interfaces()
    models = {name: model for name, model, _ in variant.components}
    merged: dict[str, dict] = {
        name: {**interfaces[model].start_values(), **params}
        for name, model, params in variant.components
    }
    for key, value in {**owned, **user}.items():
        instance, _, parameter = key.partition(".")
        if instance in merged:
            merged[instance][parameter] = value
    for key, value in user.items():
        if not isinstance(key, str):
            raise CosimError(f"{what} {key!r}: a key is 'instance.parameter' text")
        if key in owned:
            raise CosimError(f"{what} {key}: set by the scenario ({_owner(key)}); give it there")
        instance, _, parameter = key.partition(".")
        model = models.get(instance)
        if model is None or parameter not in merged[instance]:
            continue  # the master names an unknown instance or parameter
        check_value_type(interfaces[model], parameter, value, f"{what} {key}")
        if not acts(model, parameter, merged[instance]):
            condition = acts_when(model, parameter) or ""
            now = ", ".join(
                f"{instance}.{s} = {merged[instance][s]!r}" for s in _switches(condition)
            )
            raise CosimError(
                f"{what} {key} = {_short(value)}: does not act in this run: it acts when "
                f"{_qualified(instance, condition)}, and {now}" + _hint(model, parameter)
            )
    # a switch given by hand may stop a scenario option from acting anywhere: refused
    idle: dict[str, list[str]] = {}
    for key in owned:
        instance, _, parameter = key.partition(".")
        model = models.get(instance)
        acting = model is None or acts(model, parameter, merged[instance])
        idle.setdefault(_owner(key), []).append("" if acting else key)
    for keys in idle.values():
        if not keys or any(k == "" for k in keys):
            continue  # the option acts on some component
        key = keys[0]
        instance, _, parameter = key.partition(".")
        condition = acts_when(models[instance], parameter) or ""
        switches = [s for s in _switches(condition) if f"{instance}.{s}" in user]
        now = ", ".join(f"{what} {instance}.{s} = {merged[instance][s]!r}" for s in switches)
        raise CosimError(
            f"{_owner(key).split(',')[0]} (sets {key}): does not act in this run: it acts "
            f"when {_qualified(instance, condition)}, and {now or 'it does not'}"
        )


def check_value_type(interface, parameter: str, value, what: str) -> None:
    """Refuse ``value`` for ``parameter`` of ``interface`` unless it is of its type.

    Real: a finite int or float (not a bool); Integer: an int (or an integral
    float); Boolean: a bool; String: a str. One CosimError line naming ``what``.
    """
    var = next((v for v in interface.variables if v.name == parameter), None)
    if var is None:
        return
    shown = _short(value)
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if var.type == "Real" and not (number and math.isfinite(value)):
        raise CosimError(
            f"{what} = {shown}: {parameter} is a Real ({var.unit}): give a finite number"
        )
    if var.type == "Integer" and not (number and math.isfinite(value) and value == int(value)):
        raise CosimError(f"{what} = {shown}: {parameter} is an Integer: give a whole number")
    if var.type == "Boolean" and not isinstance(value, bool):
        raise CosimError(f"{what} = {shown}: {parameter} is a Boolean: give true or false")
    if var.type == "String" and not isinstance(value, str):
        raise CosimError(f"{what} = {shown}: {parameter} is a String: give text")


def _switches(condition: str) -> list[str]:
    names = []
    for alternative in condition.split(" or "):
        for clause in alternative.split(" and "):
            name = clause.replace(" in ", " = ").partition(" = ")[0].strip()
            if name not in names:
                names.append(name)
    return names


def _qualified(instance: str, condition: str) -> str:
    return re.sub(r"\b([a-z_]+) (=|in) ", rf"{instance}.\1 \2 ", condition)


def _hint(model: str, parameter: str) -> str:
    if parameter in ("fork_height", "payload_mass"):
        return "; --fork-height and --payload set the point on every component"
    if model == "Operator":
        return "; --manoeuvre plays a named manoeuvre or a table"
    return ""


def _owner(key: str) -> str:
    parameter = key.partition(".")[2]
    if parameter in ("fork_height", "payload_mass", "mast_parameter_source", "vehicle_mass"):
        return "--fork-height, --payload, --design-fork-height, --design-payload"
    if parameter == "lag_time_constant":
        return "--drive-lag"
    return "--manoeuvre"


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:40] + "..."


# --- what ran -----------------------------------------------------------------------
def what_ran(
    models: dict[str, str],
    parameters: dict,
    scenario: Scenario | None = None,
    coupling: str | None = None,
    stop_time: float | None = None,
) -> dict:
    """What a run ran with, from the parameters read back from its FMUs.

    ``models``: instance -> model identifier; ``parameters``:
    :attr:`cosim.master.Result.parameters`; ``coupling``: the master's
    (:attr:`cosim.master.Result.coupling`), added last; ``stop_time``: where the
    run ended, s (the manoeuvre's stops after it are named: cut, not scored).
    Values in SI, and in the scenario's units where it gave them. Returns a dict
    (JSON, Parquet rows) with a one-line ``text``.
    """
    scenario = Scenario() if scenario is None else scenario
    out: dict = {}
    parts: list[str] = []
    plant = next((n for n, m in models.items() if m in PLANT_MODELS), None)
    if plant is not None:
        p = _of(parameters, plant)
        source = int(p.get("mast_parameter_source", 0))
        out["plant"] = models[plant]
        out["mast_parameter_source"] = source
        uses_height = models[plant] == "ContinuousPlant" or source == 2
        fh = scenario.fork_height or Quantity(p["fork_height"] / M_PER_IN, "in", "length")
        pl = scenario.payload or Quantity(p["payload_mass"] / KG_PER_LB, "lb", "mass")
        if uses_height:
            out["fork_height"] = {"m": p["fork_height"], "in": p["fork_height"] / M_PER_IN}
            parts.append(f"fork height {fh.shown(p['fork_height'])}")
        out["payload"] = {"kg": p["payload_mass"], "lb": p["payload_mass"] / KG_PER_LB}
        parts.append(f"payload {pl.shown(p['payload_mass'])}")
        beyond = extrapolation(p["fork_height"], p["payload_mass"]) if uses_height else None
        if beyond is not None:
            out["extrapolated"] = beyond
        if "sway_frequency" in p:
            out["sway_frequency_hz"] = p["sway_frequency"]
            zeta = p.get("sway_damping_ratio", p.get("applied_damping_ratio"))
            out["sway_damping_ratio"] = zeta
            parts.append(
                f"sway {p['sway_frequency']:.4g} Hz"
                + ("" if zeta is None else f", zeta {zeta:.3g}")
                + ("" if beyond is None else f" ({beyond['text']})")
            )
        elif beyond is not None:
            parts[-1] += f" ({beyond['text']})"
        if not uses_height:
            parts.append(f"mast from {_SOURCES.get(source, source)}")
        out["drive_mode"] = DriveMode(int(p.get("drive_mode", 1))).name.lower()
    design, lags = {}, {}
    for name, model in models.items():
        p = _of(parameters, name)
        if model == "SwayObserver" or (
            model in ("Dashpot", "InputShaper", "ProofMassActuator")
            and acts(model, "fork_height", p)
        ):
            design[name] = {
                "fork_height": {"m": p["fork_height"], "in": p["fork_height"] / M_PER_IN},
                "payload": {"kg": p["payload_mass"], "lb": p["payload_mass"] / KG_PER_LB},
            }
        if model in drive_lag_models(models.values()) and (
            model == "Dashpot" or int(p["drive_order"]) == 1
        ):
            lags[name] = p["lag_time_constant"]
        if model == "TractionDrive":
            out["corrective_budget"] = p["corrective_budget"]
            if int(p["drive_order"]) == 2:
                parts.append(
                    f"second-order drive {p['bandwidth']:g} Hz, zeta {p['damping_ratio']:g}"
                )
    if lags:
        lag = next(iter(lags.values()))
        out["drive_lag"] = {"s": lag, "ms": 1e3 * lag}
        shown = (scenario.drive_lag or Quantity(lag * 1e3, "ms", "time")).shown(lag)
        parts.append(f"drive lag {shown}" if lag > 0 else "ideal drive (no lag)")
    if design:
        out["design_point"] = design
        fh = scenario.design_fork_height or scenario.fork_height or Quantity(0.0, "in", "length")
        pl = scenario.design_payload or scenario.payload or Quantity(0.0, "lb", "mass")
        points: dict[str, list[str]] = {}
        for name, d in design.items():  # one phrase per point, naming who was told it
            told = f"{fh.shown(d['fork_height']['m'])}, {pl.shown(d['payload']['kg'])}"
            if extrapolation(d["fork_height"]["m"], d["payload"]["kg"]) is not None:
                told += " (extrapolated: outside the loads measured there)"
            points.setdefault(told, []).append(name)
        for told, names in points.items():
            parts.append(f"{' and '.join(names)} designed for {told}")
    operator = next((n for n, m in models.items() if m == "Operator"), None)
    if operator is not None:
        from mastsway.configure import operator_from_parameters

        p = _of(parameters, operator)
        settable = {k: v for k, v in p.items() if k in _OPERATOR_PARAMETERS}
        command, _ = operator_from_parameters(settable)
        manoeuvre_name = _name_of(command)
        if manoeuvre_name is None and scenario.manoeuvre is not None:
            manoeuvre_name = scenario.manoeuvre.name
        table = command if isinstance(command, CommandTable) else command.table()
        stops = command_stops(table)
        out["manoeuvre"] = {
            "name": manoeuvre_name or "custom",
            "rows": len(table.times),
            "last_change": table.times[-1],
            "stops": list(stops),
        }
        text = f"manoeuvre {manoeuvre_name or 'custom'}"
        cut = () if stop_time is None else cut_stops(table, stop_time)
        if cut:
            out["manoeuvre"]["cut_stops"] = list(cut)
            times = ", ".join(f"{t:.4g}" for t in cut)
            text += (
                f" (cut: the run stops at {stop_time:g} s, before {len(cut)} of its "
                f"{len(stops)} stops, at {times} s: not scored)"
            )
        parts.append(text)
    if coupling is not None:
        out["coupling"] = coupling
        parts.append(f"coupling {coupling}")
    out["text"] = "; ".join(parts)
    return out


def extrapolation(fork_height: float, payload: float) -> dict | None:
    """What the schedule extrapolates at (h m, L kg), or None inside the measured loads.

    Table A2 measured 0-1500 lb at 300 and 360 in (:func:`mastsway.schedule.
    measured_load_range`); beyond the loads measured at the heights around h the
    frequency is the physical model k / (m + L) with its correction, and zeta, held at
    the last measured load (``cosim schedule`` marks such a point ``*``). Returns the
    limiting load (kg, lb), the measured heights that limit it (in) and a ``text`` for
    the ``ran:`` line.

    >>> extrapolation(290 * 0.0254, 2400 * 0.45359)["text"][:62]
    'extrapolated: 2400 lb is above the 1500 lb Table A2 measured a'
    >>> extrapolation(290 * 0.0254, 1000 * 0.45359) is None
    True
    """
    from bisect import bisect_left

    from mastsway.schedule import fits, measured_load_range

    try:
        low, high = measured_load_range(fork_height)
    except ParameterError:
        return None  # outside the schedule: refused where it is given
    slack = 1e-9 * max(1.0, high)
    if low - slack <= payload <= high + slack:
        return None
    above = payload > high
    bound = high if above else low
    heights = [f.fork_height for f in fits()]
    i = bisect_left(heights, fork_height)
    exact = i < len(heights) and abs(heights[i] - fork_height) <= 1e-9
    near = fits()[i : i + 1] if exact else fits()[max(i - 1, 0) : i + 1]
    limiting = [
        f.fork_height / M_PER_IN for f in near if (f.loads[-1] if above else f.loads[0]) == bound
    ]
    at = " and ".join(f"{h:g} in" for h in limiting)
    text = (
        f"extrapolated: {payload / KG_PER_LB:.6g} lb is {'above' if above else 'below'} the "
        f"{bound / KG_PER_LB:.6g} lb Table A2 measured at {at}; there the schedule holds "
        f"the correction to f_n and zeta at their {bound / KG_PER_LB:.6g} lb values"
    )
    return {
        "limit": {"kg": bound, "lb": bound / KG_PER_LB},
        "measured_at": {"in": limiting},
        "text": text,
    }


_SOURCES = {0: "natural_frequency, damping_ratio", 1: "stiffness, damping"}
_OPERATOR_PARAMETERS = set(all_interfaces()["Operator"].names("parameter"))


def _of(parameters: dict, instance: str) -> dict:
    prefix = instance + "."
    return {k[len(prefix) :]: v for k, v in parameters.items() if k.startswith(prefix)}


def folder_tag(ran: dict, scenario: Scenario) -> str:
    """What names a run's folder beyond the variant: ``h250in_load1000lb-lag100ms-harsh``."""
    parts = []
    if "fork_height" in ran or scenario.gives_point:
        fh = scenario.fork_height or Quantity(0.0, "in", "length")
        pl = scenario.payload or Quantity(0.0, "lb", "mass")
        height = ran.get("fork_height", {}).get("m")
        if height is not None:
            parts.append(f"h{fh.tag(height)}_load{pl.tag(ran['payload']['kg'])}")
    if scenario.drive_lag is not None and "drive_lag" in ran:
        parts.append(f"lag{scenario.drive_lag.tag(ran['drive_lag']['s'])}")
    if scenario.gives_design and "design_point" in ran:
        d = next(iter(ran["design_point"].values()))
        fh = scenario.design_fork_height or scenario.fork_height or Quantity(0.0, "in", "length")
        pl = scenario.design_payload or scenario.payload or Quantity(0.0, "lb", "mass")
        parts.append(f"told_h{fh.tag(d['fork_height']['m'])}_load{pl.tag(d['payload']['kg'])}")
    if scenario.manoeuvre is not None and "manoeuvre" in ran:
        parts.append(ran["manoeuvre"]["name"])
    return "-".join(parts)


def predicted_tag(scenario: Scenario, parameters: str | None = None) -> str:
    """:func:`folder_tag` of what the scenario asks for (before a run: the folder to claim)."""
    if parameters is not None and not scenario.gives_point:
        point = Scenario.from_parameter_set(parameters)
        from dataclasses import replace

        scenario = replace(scenario, fork_height=point.fork_height, payload=point.payload)
    asked: dict = {}
    if scenario.gives_point:
        h, L = scenario.truck_point()
        asked["fork_height"], asked["payload"] = {"m": h}, {"kg": L}
    if scenario.drive_lag is not None:
        asked["drive_lag"] = {"s": scenario.drive_lag.si}
    if scenario.gives_design:
        h, L = scenario.design_point()
        asked["design_point"] = {"design": {"fork_height": {"m": h}, "payload": {"kg": L}}}
    if scenario.manoeuvre is not None:
        asked["manoeuvre"] = {"name": scenario.manoeuvre.name}
    return folder_tag(asked, scenario)


def cut_note(variant: Variant, overrides: dict, stop: float) -> str:
    """``; its default experiment stops at 30 s, before ...`` when an archive's stop time
    cuts stops of its manoeuvre (:func:`cut_stops`), else ''."""
    if not any(model == "Operator" for _, model, _ in variant.components):
        return ""
    command = variant.manoeuvre(overrides)
    cut = cut_stops(command, stop)
    if not cut:
        return ""
    return (
        f"; its default experiment stops at {stop:g} s, before {len(cut)} of the "
        f"manoeuvre's {len(command_stops(command))} stops, at "
        f"{', '.join(f'{t:.4g}' for t in cut)} s (--stop)"
    )


def check_scores_last_stop(manoeuvre, stop: float, option: str = "--stop") -> None:
    """Refuse a stop time that ends before the manoeuvre's last stop is scored (its
    residual :data:`cosim.metrics.RESIDUAL_DELAY` after it), in one line naming it."""
    from .metrics import RESIDUAL_DELAY

    spec = manoeuvre_spec(manoeuvre or "seed")
    stops = command_stops(spec.command)
    if stops and stop + 1e-9 < stops[-1] + RESIDUAL_DELAY:
        raise CosimError(
            f"{option} {stop:g} s: manoeuvre {spec.name}'s last stop is at {stops[-1]:.4g} s "
            f"and its residual {RESIDUAL_DELAY:g} s later; give {option} "
            f"{stops[-1] + RESIDUAL_DELAY:.4g} or more"
        )


def archive_manoeuvre(parameters: dict):
    """The Operator's command as an archive's run had it, from the parameter values read
    back from its FMUs (``instance.name`` -> value), or None without an Operator."""
    from mastsway.configure import operator_from_parameters

    by_instance: dict[str, dict] = {}
    for key, value in parameters.items():
        instance, _, name = key.partition(".")
        by_instance.setdefault(instance, {})[name] = value
    for values in by_instance.values():
        if _OPERATOR_PARAMETERS <= set(values):
            return operator_from_parameters({k: values[k] for k in _OPERATOR_PARAMETERS})[0]
    return None


# --- shortcuts used by tests ----------------------------------------------------------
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
