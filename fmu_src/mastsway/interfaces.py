"""FMU interfaces as plain data: the stable contract with importing tools.

Each FMU's variables (name, causality, type, unit, description, start, min,
max) are declared here once. The FMU slave classes register exactly these
variables, the build step writes units, descriptions and the model structure
from them, README's variable tables are checked against them, and the
co-simulation masters connect FMUs by these names. Start values come from
:class:`mastsway.parameters.TruckParameters` and
:class:`mastsway.manoeuvre.Manoeuvre`, the one parameter source.

Renaming or re-uniting a variable here is an interface change for every user:
add new variables instead, and keep the old ones working.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from .dashpot import (
    DEFAULT_ACCELERATION_LIMIT,
    DEFAULT_DESIGN_LAG,
    DEFAULT_RETURN_FREQUENCY,
    Dashpot,
)
from .lumped import DriveMode, LumpedMast, state_space
from .manoeuvre import Manoeuvre
from .parameters import TruckParameters
from .proof_mass import (
    ControlMode,
    ProofMass,
    TuningRule,
    lqr_gains,
    target_mode,
    tuned_spring_and_damper,
)
from .shaper import DEFAULT_VIBRATION_TOLERANCE, ShaperType
from .stiffness import identified_damping, identified_stiffness

#: SI units used by the FMUs: name -> exponents of the SI base units
#: (kg, m, s, A, K, mol, cd, rad), as FMI 2.0's BaseUnit element takes them.
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "kg.m/s": {"kg": 1, "m": 1, "s": -1},
    "m/s3": {"m": 1, "s": -3},
    "s2": {"s": 2},
    "1/s2": {"s": -2},
    # power spectral densities: of an acceleration (m/s2)^2/Hz, of its rate (m/s2)^2/(1/s)
    "m2/s3": {"m": 2, "s": -3},
    "m2/s5": {"m": 2, "s": -5},
    # the reach ram's hydraulics
    "m2": {"m": 2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m3/s": {"m": 3, "s": -1},
}


#: Physically meaningful ranges of the plants' parameters (each variable's min/max,
#: refused by the FMU outside them): masses up to 100 t (a loaded reach truck is a few
#: tonnes), sway frequencies up to 1 kHz, damping ratios up to 10 (heavily overdamped),
#: initial tip deflections up to 10 m (longer than the tallest mast's sway) and initial
#: speeds up to 100 m/s. Beyond these the results overflow or mean nothing.
MAX_MASS = 1.0e5
MAX_FREQUENCY = 1.0e3
MAX_DAMPING_RATIO = 10.0
MAX_DEFLECTION = 10.0
MAX_SPEED = 100.0


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    ``variability`` defaults to ``fixed`` for parameters and calculated
    parameters, ``continuous`` for Real inputs and outputs and ``discrete``
    for Integer ones.
    """

    name: str
    causality: str
    unit: str
    description: str
    type: str = "Real"
    start: float | int | str | None = None
    min: float | int | None = None
    max: float | int | None = None
    variability: str | None = None

    def __post_init__(self):
        if self.causality not in {"parameter", "calculatedParameter", "input", "output"}:
            raise ValueError(f"{self.name}: unknown causality {self.causality!r}")
        if self.type not in {"Real", "Integer", "String"}:
            raise ValueError(f"{self.name}: unknown type {self.type!r}")
        if self.unit not in UNITS:
            raise ValueError(f"{self.name}: unit {self.unit!r} is not in UNITS")
        if self.causality in {"parameter", "input"} and self.start is None:
            raise ValueError(f"{self.name}: a {self.causality} needs a start value")

    @property
    def effective_variability(self) -> str:
        """The variability written to the model description."""
        if self.variability is not None:
            return self.variability
        if self.causality in {"parameter", "calculatedParameter"}:
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"


@dataclass(frozen=True)
class FmuInterface:
    """The variables and metadata of one FMU.

    Parameters
    ----------
    model_identifier : str
        FMI model identifier, also the FMU's file name stem and the name of the
        slave class.
    description : str
        One sentence for the model description.
    variables : tuple of Variable
        In value-reference order.
    feedthrough : dict
        Output name -> names of the inputs it depends on directly (within the
        same communication point). Outputs not listed have none.
    default_experiment : tuple
        (start time s, stop time s, communication step s).
    can_interpolate_inputs : bool
        The FMU accepts first input derivatives (fmi2SetRealInputDerivatives)
        and integrates linearly varying inputs exactly.
    """

    model_identifier: str
    description: str
    variables: tuple[Variable, ...]
    feedthrough: dict[str, tuple[str, ...]] = field(default_factory=dict)
    default_experiment: tuple[float, float, float] = (0.0, 20.0, 1e-3)
    can_interpolate_inputs: bool = False

    def __post_init__(self):
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.model_identifier}: duplicate variable names")
        inputs = {v.name for v in self.variables if v.causality == "input"}
        for out, deps in self.feedthrough.items():
            if out not in names or not set(deps) <= inputs:
                raise ValueError(f"{self.model_identifier}: bad feedthrough entry {out}")

    def __getitem__(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"{self.model_identifier} has no variable {name!r}")

    def names(self, causality: str) -> tuple[str, ...]:
        """Names of the variables with ``causality``, in order."""
        return tuple(v.name for v in self.variables if v.causality == causality)

    def start_values(self) -> dict[str, float | int | str]:
        """Start values of parameters and inputs."""
        return {v.name: v.start for v in self.variables if v.start is not None}


def _p(name, unit, description, start, type="Real", min=None, max=None):
    return Variable(name, "parameter", unit, description, type=type, start=start, min=min, max=max)


def _cp(name, unit, description):
    return Variable(name, "calculatedParameter", unit, description)


def _in(name, unit, description):
    return Variable(name, "input", unit, description, start=0.0)


def _out(name, unit, description):
    return Variable(name, "output", unit, description)


#: Values of the InputShaper's ``input_timing``.
INPUT_AT_STEP_END, INPUT_AT_STEP_START = 0, 1

#: Values of the plant parameter ``mast_parameter_source``.
MAST_FROM_MEASURED_FREQUENCY = 0
MAST_FROM_STIFFNESS_AND_DAMPING = 1
MAST_FROM_OPERATING_POINT = 2


#: Values of the controllers' ``gain_source``, ``force_limit_source`` and
#: ``design_source``, and of the shaper's ``tuning_source``.
GIVEN = 0
SCHEDULED = 1
#: The input shaper's ``tuning_source``: the closed-loop sway pole of the scheduled dashpot.
SCHEDULED_DASHPOT_POLE = 2
#: Largest |frequency_error| accepted: a design more than a factor 2 off is not a design.
FREQUENCY_ERROR_RANGE = (-0.5, 1.0)


def _operating_point_variables(truck: TruckParameters | None = None) -> tuple[Variable, ...]:
    """Parameters a scheduled controller needs to know its plant (appended to each).

    The same names, units and defaults as the lumped plant's, so that one SSP
    parameter set can bind them all.
    """
    from .parameters import SEED_DEFAULT_CONDITION as SEED_DEFAULT

    truck = TruckParameters() if truck is None else truck
    lo, hi = FREQUENCY_ERROR_RANGE
    return (
        _p(
            "fork_height",
            "m",
            "Fork height of the operating point the design follows (180 to 360 in)",
            SEED_DEFAULT.fork_height,
            min=0.0,
        ),
        _p(
            "payload_mass",
            "kg",
            "Load on the forks at the operating point (0 to 3000 lb)",
            truck.payload_mass,
            min=0.0,
        ),
        _p(
            "tractor_mass",
            "kg",
            "Tractor mass of the plant designed for (seed: 4000 lb)",
            truck.tractor_mass,
            min=0.0,
        ),
        _p(
            "carriage_mass",
            "kg",
            "Carriage mass of the plant designed for (seed: 1088 lb + 115 kg)",
            truck.carriage_mass,
            min=0.0,
        ),
        _p(
            "mast_mass",
            "kg",
            "Mast mass of the plant designed for (seed: 765 lb)",
            truck.mast_mass,
            min=0.0,
        ),
        _p(
            "mast_tip_mass_fraction",
            "1",
            "Fraction of the mast mass at the tip in the plant designed for (seed: 1/3)",
            truck.mast_tip_mass_fraction,
            min=0.0,
            max=1.0,
        ),
        _p(
            "drive_mode",
            "1",
            "Drive mode of the plant designed for (as the plant's drive_mode)",
            int(DriveMode.ACCELERATION),
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "frequency_error",
            "1",
            "Relative error of the design's sway frequency: the design "
            "uses (1 + frequency_error) times the schedule's f_n (0 = exact; for robustness "
            "studies)",
            0.0,
            min=lo,
            max=hi,
        ),
    )


def lumped_plant_interface(truck: TruckParameters | None = None) -> FmuInterface:
    """Interface of the lumped two-mass plant FMU ``LumpedPlant``."""
    from .parameters import SEED_DEFAULT_CONDITION as SEED_DEFAULT

    truck = TruckParameters() if truck is None else truck
    k0 = identified_stiffness(truck.tip_mass, truck.natural_frequency)
    c0 = identified_damping(truck.tip_mass, truck.natural_frequency, truck.damping_ratio)
    variables = (
        _p(
            "drive_mode",
            "1",
            "How the drive acts: 0 = force on the tractor (input drive_force), "
            "1 = prescribed tractor acceleration (input drive_acceleration, base excitation)",
            int(DriveMode.ACCELERATION),
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "mast_parameter_source",
            "1",
            "Where k and c come from: 0 = identified from natural_frequency and damping_ratio "
            "(k = m_tip w^2, c = 2 m_tip zeta w, clamped base), 1 = parameters stiffness and "
            "damping, 2 = f_n and zeta from the operating-point schedule at fork_height and "
            "payload_mass (exact at every Table A2 row)",
            MAST_FROM_MEASURED_FREQUENCY,
            type="Integer",
            min=0,
            max=2,
        ),
        _p(
            "tractor_mass",
            "kg",
            "Tractor mass (seed Table A1: 4000 lb)",
            truck.tractor_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "payload_mass",
            "kg",
            "Load on the forks (seed Table A1: 1500 lb)",
            truck.payload_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "carriage_mass",
            "kg",
            "Carriage mass (seed Table A1: 1088 lb, plus 115 kg as in the seed's script)",
            truck.carriage_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "mast_mass",
            "kg",
            "Mast mass (seed Table A1: 765 lb)",
            truck.mast_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "mast_tip_mass_fraction",
            "1",
            "Fraction of the mast mass lumped at the tip; the rest moves with the tractor "
            "(seed: 1/3; Rayleigh: 33/140)",
            truck.mast_tip_mass_fraction,
            min=0.0,
            max=1.0,
        ),
        _p(
            "natural_frequency",
            "Hz",
            "Measured clamped-base (braked truck) sway frequency, "
            "used when mast_parameter_source = 0",
            truck.natural_frequency,
            min=0.0,
            max=MAX_FREQUENCY,
        ),
        _p(
            "damping_ratio",
            "1",
            "Measured damping ratio, used when mast_parameter_source = 0",
            truck.damping_ratio,
            min=0.0,
            max=MAX_DAMPING_RATIO,
        ),
        _p(
            "stiffness", "N/m", "Mast stiffness k, used when mast_parameter_source = 1", k0, min=0.0
        ),
        _p("damping", "N.s/m", "Mast damping c, used when mast_parameter_source = 1", c0, min=0.0),
        _p(
            "initial_deflection",
            "m",
            "Deflection x_tip - x_tractor at the start time",
            0.0,
            min=-MAX_DEFLECTION,
            max=MAX_DEFLECTION,
        ),
        _p(
            "initial_deflection_rate",
            "m/s",
            "Deflection rate at the start time",
            0.0,
            min=-MAX_SPEED,
            max=MAX_SPEED,
        ),
        _p(
            "initial_tractor_velocity",
            "m/s",
            "Tractor velocity at the start time",
            0.0,
            min=-MAX_SPEED,
            max=MAX_SPEED,
        ),
        _in("drive_force", "N", "Traction drive force on the tractor (drive_mode = 0)"),
        _in("drive_acceleration", "m/s2", "Prescribed tractor acceleration (drive_mode = 1)"),
        _in(
            "tractor_control_force",
            "N",
            "Controller force on the tractor through the drive, e.g. the electronic dashpot "
            "(in drive_mode = 1 it adds tractor_control_force / m_t to the acceleration)",
        ),
        _in("tip_force", "N", "External force on the mast tip, e.g. a proof-mass actuator"),
        _out("tractor_position", "m", "Tractor position x_t"),
        _out("tractor_velocity", "m/s", "Tractor velocity"),
        _out("tractor_acceleration", "m/s2", "Tractor acceleration (with the inputs now held)"),
        _out("tip_position", "m", "Mast-tip position x_tip (effective tip mass)"),
        _out("tip_velocity", "m/s", "Mast-tip velocity"),
        _out("tip_acceleration", "m/s2", "Mast-tip acceleration (with the inputs now held)"),
        _out("deflection", "m", "Mast deflection y = x_tip - x_tractor (negative: tip behind)"),
        _out("deflection_rate", "m/s", "Rate of the mast deflection"),
        _out(
            "drive_force_applied",
            "N",
            "Force the traction drive applies to the tractor (in drive_mode = 1, the force needed "
            "to hold the prescribed acceleration)",
        ),
        _out(
            "mechanical_energy", "J", "Kinetic energy of both masses plus strain energy of the mast"
        ),
        _out("momentum", "kg.m/s", "Linear momentum of the truck"),
        _cp("lumped_tractor_mass", "kg", "Mass moving with the tractor: tractor + (1 - f) mast"),
        _cp("tip_mass", "kg", "Effective tip mass: payload + carriage + f mast"),
        _cp("mast_stiffness", "N/m", "Mast stiffness k in use"),
        _cp("mast_damping", "N.s/m", "Mast damping c in use"),
        _cp(
            "sway_frequency", "Hz", "Undamped sway frequency of the model in the chosen drive mode"
        ),
        _cp("sway_damping_ratio", "1", "Damping ratio of the sway mode in the chosen drive mode"),
        *_carriage_outputs(),
        _p(
            "fork_height",
            "m",
            "Fork height, used when mast_parameter_source = 2 (180 to 360 in)",
            SEED_DEFAULT.fork_height,
            min=0.0,
        ),
    )
    return FmuInterface(
        model_identifier="LumpedPlant",
        description="Reach-truck mast sway: lumped two-mass model (tractor and mast tip), "
        "exact integration (inputs held, or ramped by input derivatives)",
        variables=variables,
        feedthrough=_lumped_feedthrough(truck),
        default_experiment=(0.0, 20.0, 1e-3),
        can_interpolate_inputs=True,
    )


def reach_plant_interface(truck: TruckParameters | None = None) -> FmuInterface:
    """Interface of the reach plant FMU ``ReachPlant`` (:mod:`mastsway.reach`): the
    lumped plant's parameters, inputs and first nine outputs (its tip the mast top),
    the reach carriage's mass, the ram force as a fifth input, and the reach
    carriage's motion, the stroke and the ram's force as outputs."""
    from .reach import REACH_CARRIAGE_MASS

    lumped = lumped_plant_interface(truck)
    keep = [v for v in lumped.variables if v.causality in ("parameter", "input")]
    rename = {
        "tip_position": ("m", "Mast-top position x_m (the mast's own top and lift carriage)"),
        "tip_velocity": ("m/s", "Mast-top velocity"),
        "tip_acceleration": ("m/s2", "Mast-top acceleration (with the inputs now held)"),
        "deflection": ("m", "Mast deflection y = x_m - x_tractor (negative: top behind)"),
    }
    outputs = []
    for v in lumped.variables:
        if v.causality == "output" and v.name in rename:
            outputs.append(_out(v.name, *rename[v.name]))
        elif v.causality == "output" and v.name in (
            "tractor_position",
            "tractor_velocity",
            "tractor_acceleration",
            "deflection_rate",
            "drive_force_applied",
        ):
            outputs.append(v)
    variables = (
        *keep,
        _p(
            "reach_carriage_mass",
            "kg",
            "Reach carriage and forks without the load, moved by the ram (the 115 kg the "
            "seed's script adds to the carriage: an assumption); the payload rides on it",
            REACH_CARRIAGE_MASS,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "ram_locked",
            "1",
            "1: the ram holds the reach carriage on the mast top (the lumped plant); "
            "0: it moves under ram_force",
            0,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "initial_stroke",
            "m",
            "Stroke of the ram from its working position at the start time",
            0.0,
            min=-MAX_DEFLECTION,
            max=MAX_DEFLECTION,
        ),
        _p(
            "initial_stroke_rate",
            "m/s",
            "Stroke rate at the start time",
            0.0,
            min=-MAX_SPEED,
            max=MAX_SPEED,
        ),
        _in(
            "ram_force",
            "N",
            "Reach ram force on the reach carriage, forward positive (its reaction on the mast "
            "top); acts only when ram_locked = 0",
        ),
        *outputs,
        _out("reach_position", "m", "Reach carriage position x_r = x_m + stroke"),
        _out("reach_velocity", "m/s", "Reach carriage velocity"),
        _out(
            "reach_acceleration", "m/s2", "Reach carriage acceleration (with the inputs now held)"
        ),
        _out("stroke", "m", "Ram stroke x_r - x_m from its working position"),
        _out("stroke_rate", "m/s", "Ram stroke rate"),
        _out(
            "ram_force_applied",
            "N",
            "Force the ram applies to the reach carriage (locked: the force that carries it "
            "with the mast top)",
        ),
        _cp("mast_top_mass", "kg", "m_m: the lumped tip mass less the reach mass"),
        _cp("reach_mass", "kg", "m_r: reach carriage, forks and payload"),
        _cp("mast_stiffness", "N/m", "Mast stiffness k in use (the lumped plant's)"),
        _cp("mast_damping", "N.s/m", "Mast damping c in use (the lumped plant's)"),
    )
    return FmuInterface(
        model_identifier="ReachPlant",
        description="Reach-truck mast sway with the reach ram: tractor, mast top and reach "
        "carriage (the lumped plant's tip split), exact integration (inputs held, or ramped)",
        variables=variables,
        feedthrough=_reach_feedthrough(truck),
        default_experiment=(0.0, 20.0, 1e-3),
        can_interpolate_inputs=True,
    )


def _reach_feedthrough(truck: TruckParameters | None) -> dict[str, tuple[str, ...]]:
    """Direct input-to-output dependencies of the reach plant: its D matrix's nonzero
    entries in both drive modes, free and locked."""
    from .reach import reach_mast
    from .reach import state_space as reach_state_space

    mast = reach_mast(TruckParameters() if truck is None else truck)
    feed: dict[str, set[str]] = {}
    for mode in DriveMode:
        for locked in (False, True):
            ss = reach_state_space(mast, mode, locked)
            for i, out in enumerate(ss.outputs):
                for j, inp in enumerate(ss.inputs):
                    if ss.D[i, j] != 0.0:
                        feed.setdefault(out, set()).add(inp)
    inputs = ss.inputs
    return {out: tuple(i for i in inputs if i in deps) for out, deps in feed.items()}


def _carriage_outputs() -> tuple[Variable, ...]:
    return (
        _out("carriage_position", "m", "Position of the carriage (with the payload)"),
        _out("carriage_velocity", "m/s", "Velocity of the carriage"),
        _out(
            "carriage_acceleration",
            "m/s2",
            "Acceleration of the carriage (with the inputs now held)",
        ),
        _out("carriage_deflection", "m", "Deflection at the carriage: x_carriage - x_tractor"),
    )


def _lumped_feedthrough(truck: TruckParameters) -> dict[str, tuple[str, ...]]:
    """Direct input-to-output dependencies, read off the D matrix of both modes."""
    mast = LumpedMast.from_truck(truck)
    feed: dict[str, set[str]] = {}
    for mode in DriveMode:
        ss = state_space(mast, mode)
        for i, out in enumerate(ss.outputs):
            for j, inp in enumerate(ss.inputs):
                if ss.D[i, j] != 0.0:
                    feed.setdefault(out, set()).add(inp)
    # Energy and momentum are functions of the state only.
    return {out: tuple(i for i in ss.inputs if i in deps) for out, deps in feed.items()}


def operator_interface(
    manoeuvre: Manoeuvre | None = None, truck: TruckParameters | None = None
) -> FmuInterface:
    """Interface of the operator FMU ``Operator`` (the driver's command)."""
    m = Manoeuvre() if manoeuvre is None else manoeuvre
    truck = TruckParameters() if truck is None else truck
    variables = (
        _p(
            "acceleration",
            "m/s2",
            "Acceleration during the first phase (seed: 0.5)",
            m.acceleration,
        ),
        _p(
            "acceleration_start",
            "s",
            "Start of the acceleration phase (seed: 0)",
            m.acceleration_start,
        ),
        _p(
            "acceleration_duration",
            "s",
            "Length of the acceleration phase (seed: 2)",
            m.acceleration_duration,
            min=0.0,
        ),
        _p(
            "deceleration",
            "m/s2",
            "Deceleration while braking, positive (seed: 0.5)",
            m.deceleration,
        ),
        _p("braking_start", "s", "Start of braking (seed: 5.49)", m.braking_start),
        _p("braking_duration", "s", "Length of braking (seed: 2)", m.braking_duration, min=0.0),
        _p(
            "vehicle_mass",
            "kg",
            "Mass the drive force accelerates: drive_force = vehicle_mass * drive_acceleration "
            "(default: the whole truck with its load)",
            truck.total_mass,
            min=0.0,
        ),
        Variable(
            "drive_acceleration",
            "output",
            "m/s2",
            "Commanded tractor acceleration (piecewise constant)",
            variability="discrete",
        ),
        Variable(
            "drive_force",
            "output",
            "N",
            "Drive force that gives the whole truck the "
            "commanded acceleration (piecewise constant)",
            variability="discrete",
        ),
        _out("reference_velocity", "m/s", "Velocity of a rigid truck following the command"),
        # appended (value references of the variables above unchanged)
        _p(
            "manoeuvre_source",
            "1",
            "Which command: 0 = the go-stop of the parameters acceleration to "
            "braking_duration, 1 = manoeuvre_table",
            0,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "manoeuvre_table",
            "1",
            "The command as rows 'time,acceleration' (s, m/s2) separated by ';', each "
            "acceleration held until the next row's time, zero before the first row, "
            "the last value after the last (manoeuvre_source = 1)",
            "",
            type="String",
        ),
    )
    return FmuInterface(
        model_identifier="Operator",
        description="The operator's drive command: a go-stop (default: the seed's "
        "manoeuvre) or any table of time and acceleration",
        variables=variables,
        default_experiment=(0.0, 20.0, 1e-3),
    )


def dashpot_interface(dashpot: Dashpot | None = None) -> FmuInterface:
    """Interface of the electronic-dashpot controller FMU ``Dashpot``."""
    d = Dashpot() if dashpot is None else dashpot
    variables = (
        _p(
            "gain",
            "N.s/m",
            "Dashpot gain g: force g (tip_velocity - tractor_velocity) on the tractor; g > 0 adds "
            "damping (default: the seed's 5000 N s/m with the corrected sign)",
            d.gain,
        ),
        _p(
            "force_limit", "N", "Largest force the drive may add, magnitude", d.force_limit, min=0.0
        ),
        _p(
            "lag_time_constant",
            "s",
            "First-order lag of the traction drive; 0 = ideal drive",
            d.lag_time_constant,
            min=0.0,
        ),
        _p("initial_force", "N", "Drive force at the start time (only with a lag)", 0.0),
        _in("tractor_velocity", "m/s", "Measured tractor velocity"),
        _in("tip_velocity", "m/s", "Measured mast-tip velocity"),
        _out(
            "tractor_control_force",
            "N",
            "Force the drive adds on the tractor (connect to the plant's tractor_control_force)",
        ),
        _out("force_command", "N", "Saturated command g (v_tip - v_tractor), before the drive lag"),
        # appended: gain scheduling and the limit as an acceleration (value references above stay)
        _p(
            "gain_source",
            "1",
            f"Where the gain comes from: {GIVEN} = parameter gain, {SCHEDULED} = the gain that "
            "maximises the closed-loop sway damping for design_lag_time_constant, at the "
            "operating point (fork_height, payload_mass) of the schedule, for the lumped plant "
            "with the truck's masses below",
            GIVEN,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "design_lag_time_constant",
            "s",
            "Drive lag the scheduled gain is designed for "
            "(gain_source = 1); the simulated drive has lag_time_constant",
            DEFAULT_DESIGN_LAG,
            min=0.0,
            max=10.0,
        ),
        _p(
            "force_limit_source",
            "1",
            f"How the force is limited: {GIVEN} = force_limit, {SCHEDULED} = acceleration_limit "
            "times the mass moving with the tractor (corrective acceleration F/m_t)",
            GIVEN,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "acceleration_limit",
            "m/s2",
            "Largest corrective tractor acceleration F/m_t (force_limit_source = 1)",
            DEFAULT_ACCELERATION_LIMIT,
            min=0.0,
            max=20.0,
        ),
        *_operating_point_variables(),
        _cp("applied_gain", "N.s/m", "Gain in use: the parameter, or the scheduled one"),
        _cp("applied_force_limit", "N", "Force limit in use"),
        _cp(
            "design_damping_ratio",
            "1",
            "Sway damping ratio of the linear closed loop with "
            "the gain in use and design_lag_time_constant (limit inactive)",
        ),
        _cp(
            "design_pole_frequency",
            "Hz",
            "Undamped frequency of that closed-loop sway pole "
            "(what an input shaper in the same loop is tuned to)",
        ),
        # appended: the impulse return (issue 35: the truck ends at rest)
        _p(
            "return_frequency",
            "Hz",
            "Impulse return: the impulse the force limit withheld is given back through the "
            "command on four poles at -2 pi return_frequency, so that the truck ends at rest "
            "where the driver's command puts it; 0 = off (the limit keeps it)",
            DEFAULT_RETURN_FREQUENCY,
            min=0.0,
            max=100.0,
        ),
        _out(
            "return_force",
            "N",
            "Impulse-return term r in the command clip(g (v_tip - v_tractor) + r), held over "
            "each step; 0 while the limit has never acted",
        ),
        _out(
            "excess_impulse",
            "kg.m/s",
            "J: integral of the command minus g (v_tip - v_tractor), what the limit and the "
            "return have added beyond the linear law (0 once given back)",
        ),
        # appended: the return on estimated velocities (issue 35: observer_dashpot at rest)
        _p(
            "impulse_reference_source",
            "1",
            "How the impulse return counts the linear law's impulse: 0 = g times the integral "
            "of tip_velocity - tractor_velocity; 1 = g times the change of the deflection "
            "input since the start (for estimated velocities, whose difference need not "
            "integrate to the estimated deflection); 1 needs return_frequency > 0",
            0,
            type="Integer",
            min=0,
            max=1,
        ),
        _in(
            "deflection",
            "m",
            "Deflection y the impulse return counts the linear law's impulse from "
            "(impulse_reference_source = 1; an observer's deflection_estimate)",
        ),
    )
    return FmuInterface(
        model_identifier="Dashpot",
        description="Electronic dashpot: sway damping through the traction drive, with force "
        "limit and drive lag",
        variables=variables,
        feedthrough={
            "tractor_control_force": ("tractor_velocity", "tip_velocity"),
            "force_command": ("tractor_velocity", "tip_velocity"),
        },
        default_experiment=(0.0, 20.0, 1e-3),
        can_interpolate_inputs=True,
    )


#: Default proof mass, kg: 5% of the default tip mass (mass ratio 0.05), rounded.
DEFAULT_PROOF_MASS = 70.0


def default_proof_mass(truck: TruckParameters | None = None) -> tuple[ProofMass, float, float]:
    """The default actuator for the default plant: (pma, target Hz, modal mass kg).

    Tuned to the plant's sway mode in the plant's default drive mode by the
    equal-modal-damping rule; LQR gains for that plant (weights:
    :class:`mastsway.proof_mass.LqrWeights`).
    """
    truck = TruckParameters() if truck is None else truck
    mast = LumpedMast.from_truck(truck)
    mode = DriveMode.ACCELERATION
    f0, modal = target_mode(mast, mode)
    kp, cp = tuned_spring_and_damper(TuningRule.EQUAL_MODAL_DAMPING, DEFAULT_PROOF_MASS, modal, f0)
    passive = ProofMass(DEFAULT_PROOF_MASS, kp, cp)
    gains = lqr_gains(mast, mode, passive)
    return ProofMass(DEFAULT_PROOF_MASS, kp, cp, state_gains=gains), f0, modal


def proof_mass_interface(truck: TruckParameters | None = None) -> FmuInterface:
    """Interface of the proof-mass actuator FMU ``ProofMassActuator``."""
    pma, f0, modal = default_proof_mass(truck)
    g = pma.state_gains
    variables = (
        _p("proof_mass", "kg", "Proof mass m_p (default: 5% of the tip mass)", pma.mass, min=0.0),
        _p(
            "tuning_rule",
            "1",
            "How k_p and c_p are chosen: 0 = spring_stiffness and damper_coefficient as given, "
            "1 = Den Hartog, 2 = Warburton, 3 = equal modal damping (tuned to target_frequency "
            "and target_modal_mass)",
            int(TuningRule.EQUAL_MODAL_DAMPING),
            type="Integer",
            min=0,
            max=3,
        ),
        _p(
            "target_frequency",
            "Hz",
            "Frequency of the sway mode the absorber is tuned to",
            f0,
            min=0.0,
        ),
        _p(
            "target_modal_mass",
            "kg",
            "Modal mass of that mode at the tip (m_tip with the tractor held)",
            modal,
            min=0.0,
        ),
        _p(
            "spring_stiffness",
            "N/m",
            "k_p between tip and proof mass, used when tuning_rule = 0",
            pma.stiffness,
            min=0.0,
        ),
        _p(
            "damper_coefficient",
            "N.s/m",
            "c_p between tip and proof mass, used when tuning_rule = 0",
            pma.damping,
            min=0.0,
        ),
        _p(
            "control_mode",
            "1",
            "Force generator: 0 = passive (F_g = 0), 1 = velocity feedback F_g = -velocity_gain "
            "deflection_rate, 2 = full-state feedback F_g = -(gains . (y, y', s, s'))",
            int(ControlMode.PASSIVE),
            type="Integer",
            min=0,
            max=2,
        ),
        _p("velocity_gain", "N.s/m", "Gain of the velocity feedback (control_mode = 1)", 0.0),
        _p("gain_deflection", "N/m", "Full-state gain on the deflection y (default: LQR)", g[0]),
        _p("gain_deflection_rate", "N.s/m", "Full-state gain on the deflection rate (LQR)", g[1]),
        _p("gain_stroke", "N/m", "Full-state gain on the stroke s (LQR)", g[2]),
        _p("gain_stroke_rate", "N.s/m", "Full-state gain on the stroke rate (LQR)", g[3]),
        _p("force_limit", "N", "Largest force generator magnitude", pma.force_limit, min=0.0),
        _p("stroke_limit", "m", "End stops at stroke = +-stroke_limit", pma.stroke_limit, min=0.0),
        _p(
            "restitution",
            "1",
            "Coefficient of restitution of the end stops (0 = dead stop)",
            pma.restitution,
            min=0.0,
            max=1.0,
        ),
        _p("initial_stroke", "m", "Stroke x_p - x_tip at the start time", 0.0),
        _p("initial_stroke_rate", "m/s", "Stroke rate at the start time", 0.0),
        _in("tip_acceleration", "m/s2", "Mast-tip acceleration (from the plant)"),
        _in("deflection", "m", "Mast deflection x_tip - x_tractor (feedback)"),
        _in("deflection_rate", "m/s", "Mast deflection rate (feedback)"),
        _out(
            "tip_force",
            "N",
            "Force of the actuator on the mast tip (connect to the plant's tip_force)",
        ),
        _out("stroke", "m", "Proof-mass stroke x_p - x_tip"),
        _out("stroke_rate", "m/s", "Proof-mass stroke rate"),
        _out(
            "generator_force",
            "N",
            "Force generator F_g (on the tip; its reaction on the proof mass)",
        ),
        Variable(
            "end_stop_impacts", "output", "1", "Number of end-stop impacts so far", type="Integer"
        ),
        _cp("tuned_stiffness", "N/m", "k_p in use"),
        _cp("tuned_damping", "N.s/m", "c_p in use"),
        # appended: scheduling (value references above stay)
        _p(
            "design_source",
            "1",
            f"Where the tuning target and the LQR gains come from: {GIVEN} = target_frequency, "
            f"target_modal_mass and the gain_* parameters, {SCHEDULED} = the sway mode of the "
            "lumped plant at the operating point (fork_height, payload_mass) of the schedule, "
            "and LQR gains designed for it",
            GIVEN,
            type="Integer",
            min=0,
            max=1,
        ),
        *_operating_point_variables(),
        _cp("applied_target_frequency", "Hz", "Tuning target in use"),
        _cp("applied_target_modal_mass", "kg", "Modal mass of the tuning target in use"),
        _cp("applied_gain_deflection", "N/m", "Full-state gain on y in use"),
        _cp("applied_gain_deflection_rate", "N.s/m", "Full-state gain on y' in use"),
        _cp("applied_gain_stroke", "N/m", "Full-state gain on s in use"),
        _cp("applied_gain_stroke_rate", "N.s/m", "Full-state gain on s' in use"),
    )
    return FmuInterface(
        model_identifier="ProofMassActuator",
        description="Proof-mass actuator at the mast tip: tuned-mass damper or active control, "
        "with force limit and end stops",
        variables=variables,
        feedthrough={
            "tip_force": ("tip_acceleration", "deflection", "deflection_rate"),
            "generator_force": ("deflection", "deflection_rate"),
        },
        default_experiment=(0.0, 20.0, 1e-3),
        can_interpolate_inputs=True,
    )


def continuous_plant_interface(truck: TruckParameters | None = None) -> FmuInterface:
    """Interface of the continuous (Euler-Bernoulli) plant FMU ``ContinuousPlant``.

    The lumped plant's inputs and outputs (``tip`` is the mast tip), plus the
    carriage's motion, the root rotation and the first modal coordinates.
    """
    from .continuous import (
        MAX_MODES,
        N_MODAL_OUTPUTS,
        calibrate_root_stiffness,
        continuous_outputs,
        reach_truck_mast,
    )
    from .continuous import state_space as cont_ss
    from .parameters import SEED_DEFAULT_CONDITION

    truck = TruckParameters() if truck is None else truck
    k_root = calibrate_root_stiffness(SEED_DEFAULT_CONDITION, truck)
    lumped = lumped_plant_interface(truck)
    keep_inputs = [v for v in lumped.variables if v.causality == "input"]
    described = {v.name: v for v in lumped.variables if v.causality == "output"}
    extra_out = {
        "root_rotation": _out(
            "root_rotation", "1", "Rotation of the mast at its root spring, rad (as a ratio)"
        ),
        **{
            f"modal_coordinate_{i}": _out(
                f"modal_coordinate_{i}",
                "m",
                f"Bending coordinate q_{i} of cantilever mode {i} (0 when n_modes < {{i}})".replace(
                    "{i}", str(i)
                ),
            )
            for i in range(1, N_MODAL_OUTPUTS + 1)
        },
    }
    outputs = []
    for name in continuous_outputs():
        base = described.get(name) or extra_out[name]
        if name.startswith("tip_"):
            base = Variable(
                name,
                "output",
                base.unit,
                base.description.replace("Mast-tip", "Mast tip (top of the mast)").replace(
                    " (effective tip mass)", ""
                ),
            )
        outputs.append(base)
    variables = (
        lumped["drive_mode"],
        _p(
            "tractor_mass",
            "kg",
            "Tractor mass, without the mast (seed Table A1: 4000 lb)",
            truck.tractor_mass,
            min=0.0,
        ),
        _p(
            "payload_mass",
            "kg",
            "Load on the forks (seed Table A1: 1500 lb)",
            truck.payload_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "carriage_mass",
            "kg",
            "Carriage mass (Table A1's 1088 lb plus the script's 115 kg)",
            truck.carriage_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "mast_mass",
            "kg",
            "Mast mass, spread over its height (Table A1: 765 lb)",
            truck.mast_mass,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "fork_height",
            "m",
            "Fork height; the mast extends to 6 in above it (Table A2: 180 to 360 in)",
            SEED_DEFAULT_CONDITION.fork_height,
            min=0.0,
        ),
        _p(
            "carriage_rotary_inertia",
            "kg.m2",
            "Rotary inertia of payload and carriage about the horizontal axis through them",
            0.0,
            min=0.0,
        ),
        _p(
            "root_stiffness",
            "N.m/rad",
            "Rotational spring at the mast root (loading legs, "
            "rollers), used when mast_parameter_source = 0 or 1; default: calibrated to the seed "
            "default's 0.5812 Hz",
            k_root,
            min=0.0,
        ),
        _p(
            "damping_ratio",
            "1",
            "Modal damping ratio of every bending mode, used when "
            "mast_parameter_source = 0 or 1 (seed: 0.0239)",
            truck.damping_ratio,
            min=0.0,
            max=MAX_DAMPING_RATIO,
        ),
        _p(
            "n_modes",
            "1",
            f"Number of cantilever modes in the Ritz basis (1 to {MAX_MODES})",
            4,
            type="Integer",
            min=1,
            max=MAX_MODES,
        ),
        _p(
            "initial_deflection",
            "m",
            "Tip deflection at the start time, in the shape of mode 1",
            0.0,
            min=-MAX_DEFLECTION,
            max=MAX_DEFLECTION,
        ),
        _p(
            "initial_tractor_velocity",
            "m/s",
            "Tractor velocity at the start time",
            0.0,
            min=-MAX_SPEED,
            max=MAX_SPEED,
        ),
        *keep_inputs,
        *outputs,
        _out(
            "mechanical_energy",
            "J",
            "Kinetic energy of tractor, mast and carriage plus strain energy",
        ),
        _out("momentum", "kg.m/s", "Linear momentum of the truck"),
        _cp("sway_frequency", "Hz", "First natural frequency in the chosen drive mode"),
        _cp("mast_height", "m", "Height of the extended mast"),
        # appended last, so that the value references above stay as they were
        _p(
            "mast_parameter_source",
            "1",
            f"Where root stiffness and damping come from: {MAST_FROM_MEASURED_FREQUENCY} or "
            f"{MAST_FROM_STIFFNESS_AND_DAMPING} = the parameters root_stiffness and "
            f"damping_ratio, {MAST_FROM_OPERATING_POINT} = "
            "calibrated so that the first clamped frequency and the damping ratio are the "
            "operating-point schedule's at fork_height and payload_mass (as the lumped plant's "
            "value 2)",
            MAST_FROM_MEASURED_FREQUENCY,
            type="Integer",
            min=0,
            max=2,
        ),
        _cp(
            "applied_root_stiffness",
            "N.m/rad",
            "Root stiffness in use: the parameter, or the calibrated one (inf: clamped root)",
        ),
        _cp("applied_damping_ratio", "1", "Modal damping ratio in use"),
    )
    feed: dict[str, set[str]] = {}
    mast = reach_truck_mast(
        SEED_DEFAULT_CONDITION.fork_height, truck.payload_mass, truck, k_root, truck.damping_ratio
    )
    for mode in DriveMode:
        ss = cont_ss(mast, mode)
        for i, out in enumerate(ss.outputs):
            for j, inp in enumerate(ss.inputs):
                if abs(ss.D[i, j]) > 0.0:
                    feed.setdefault(out, set()).add(inp)
    return FmuInterface(
        model_identifier="ContinuousPlant",
        description="Reach-truck mast sway: continuous Euler-Bernoulli mast (assumed modes, "
        "stepped telescopes, root spring), exact integration (inputs held, or ramped)",
        variables=variables,
        feedthrough={o: tuple(i for i in ss.inputs if i in d) for o, d in feed.items()},
        default_experiment=(0.0, 20.0, 1e-3),
        can_interpolate_inputs=True,
    )


def input_shaper_interface(truck: TruckParameters | None = None) -> FmuInterface:
    """Interface of the input-shaper FMU ``InputShaper`` (between operator and plant)."""
    truck = TruckParameters() if truck is None else truck
    variables = (
        _p(
            "shaper_type",
            "1",
            f"Shaper: {int(ShaperType.NONE)} = none (the command passes), "
            f"{int(ShaperType.ZV)} = ZV, {int(ShaperType.ZVD)} = ZVD, {int(ShaperType.EI)} = EI "
            "(extra insensitive)",
            int(ShaperType.ZV),
            type="Integer",
            min=0,
            max=3,
        ),
        _p(
            "vibration_tolerance",
            "1",
            "EI only: residual vibration allowed at the design mode, as a fraction",
            DEFAULT_VIBRATION_TOLERANCE,
            min=0.0,
            max=1.0,
        ),
        _p(
            "tuning_source",
            "1",
            f"What the shaper is tuned to: {GIVEN} = frequency and damping_ratio, {SCHEDULED} = "
            "the plant's sway mode at the operating point (fork_height, payload_mass) of the "
            f"schedule, {SCHEDULED_DASHPOT_POLE} = the closed-loop sway pole of a scheduled "
            "dashpot (Dashpot.fmu with gain_source = 1) designed for dashpot_lag_time_constant",
            SCHEDULED,
            type="Integer",
            min=0,
            max=2,
        ),
        _p(
            "frequency",
            "Hz",
            "Undamped frequency of the mode to cancel (tuning_source = 0)",
            truck.natural_frequency,
            min=0.0,
        ),
        _p(
            "damping_ratio",
            "1",
            "Damping ratio of the mode to cancel (tuning_source = 0)",
            truck.damping_ratio,
            min=0.0,
            max=1.0,
        ),
        _p(
            "dashpot_lag_time_constant",
            "s",
            "Design drive lag of the dashpot whose "
            "closed-loop pole the shaper cancels (tuning_source = 2)",
            DEFAULT_DESIGN_LAG,
            min=0.0,
            max=10.0,
        ),
        *_operating_point_variables(truck),
        _p(
            "initial_command_acceleration",
            "m/s2",
            "The acceleration command before the start "
            "time (0: the truck stood; what the shaper's delayed impulses see before t0)",
            0.0,
        ),
        _p("initial_command_force", "N", "The drive-force command before the start time", 0.0),
        _in(
            "command_acceleration",
            "m/s2",
            "Commanded tractor acceleration (connect the operator's drive_acceleration)",
        ),
        _in("command_force", "N", "Commanded drive force (connect the operator's drive_force)"),
        Variable(
            "shaped_acceleration",
            "output",
            "m/s2",
            "Shaped acceleration command "
            "sum A_i u(t - t_i) (connect to the plant's drive_acceleration)",
            variability="discrete",
        ),
        Variable(
            "shaped_force",
            "output",
            "N",
            "Shaped drive force (connect to the plant's drive_force)",
            variability="discrete",
        ),
        _cp("design_frequency", "Hz", "Undamped frequency the shaper is tuned to"),
        _cp("design_damping_ratio", "1", "Damping ratio the shaper is tuned to"),
        _cp(
            "shaper_duration",
            "s",
            "Time of the last impulse: how much later the shaped command ends",
        ),
        # appended (issue 35): a Jacobi-read shaper must not lengthen its first segment
        _p(
            "input_timing",
            "1",
            f"When the input reaches the shaper: {INPUT_AT_STEP_END} = the value the input "
            "has at the end of a step is the command from then on, and at the start time "
            "the value it has when initialization ends (a master that steps the shaper after "
            f"its source: no delay); {INPUT_AT_STEP_START} = the input reaches it one step "
            "late (a Jacobi master, or the observer_lqg order): the output at the start time "
            "is the command before it, so that the first command is not held one step longer",
            INPUT_AT_STEP_END,
            type="Integer",
            min=0,
            max=1,
        ),
    )
    return FmuInterface(
        model_identifier="InputShaper",
        description="Input shaper (ZV, ZVD, EI) for the drive command, tuned to the sway "
        "mode or a closed-loop pole and scheduled over fork height and load",
        variables=variables,
        # no direct feedthrough after the start: the output is a function of the
        # input's history (fmu_src/input_shaper/README.md)
        default_experiment=(0.0, 20.0, 1e-3),
    )


# --- the truck's own hardware: drive, sensors and the observer (issue 22) ------------
def traction_drive_interface() -> FmuInterface:
    """Interface of the traction drive FMU ``TractionDrive`` (:mod:`mastsway.drive`)."""
    from .drive import TractionDrive

    d = TractionDrive()
    m_t = TruckParameters().lumped_tractor_mass
    variables = (
        _p(
            "drive_order",
            "1",
            "Drive dynamics: 1 = first-order lag lag_time_constant, "
            "2 = second order (bandwidth, damping_ratio)",
            int(d.order),
            type="Integer",
            min=1,
            max=2,
        ),
        _p(
            "lag_time_constant",
            "s",
            "First-order lag of the drive (drive_order = 1); 0 = the request is delivered at once",
            d.lag_time_constant,
            min=0.0,
            max=10.0,
        ),
        _p(
            "bandwidth",
            "Hz",
            "Natural frequency of the second-order drive (drive_order = 2)",
            d.bandwidth,
            min=0.0,
            max=MAX_FREQUENCY,
        ),
        _p(
            "damping_ratio",
            "1",
            "Damping ratio of the second-order drive (drive_order = 2)",
            d.damping_ratio,
            min=0.0,
            max=MAX_DAMPING_RATIO,
        ),
        _p(
            "rate_limit",
            "m/s3",
            "Largest rate of change of the delivered acceleration (current rise, jerk); 0 = none",
            d.rate_limit,
            min=0.0,
        ),
        _p(
            "max_acceleration",
            "m/s2",
            "The truck's acceleration and braking limit",
            d.max_acceleration,
            min=0.0,
            max=100.0,
        ),
        _p(
            "friction_coefficient",
            "1",
            "Tyre-floor friction coefficient mu (polyurethane on dry concrete about 0.5-0.8)",
            d.friction_coefficient,
            min=0.0,
            max=10.0,
        ),
        _p(
            "driven_fraction",
            "1",
            "Fraction of the truck's weight on the driven wheels "
            "(friction limit mu g driven_fraction)",
            d.driven_fraction,
            min=0.0,
            max=1.0,
        ),
        _p(
            "corrective_budget",
            "m/s2",
            "Largest acceleration the controllers together may ask (the corrective budget)",
            d.corrective_budget,
            min=0.0,
            max=100.0,
        ),
        _p(
            "driven_mass",
            "kg",
            "Mass a corrective force accelerates: corrective_force / "
            "driven_mass is added to the controllers' request (the plants' lumped tractor "
            "mass)",
            m_t,
            min=0.0,
            max=MAX_MASS,
        ),
        _in("command_acceleration", "m/s2", "The operator's (or a shaper's) acceleration command"),
        _in(
            "corrective_request",
            "m/s2",
            "Acceleration a controller asks for (e.g. the observer's state feedback)",
        ),
        _in(
            "corrective_force",
            "N",
            "Force a controller asks for (e.g. the dashpot's "
            "tractor_control_force), turned into corrective_force / driven_mass",
        ),
        _out(
            "tractor_acceleration",
            "m/s2",
            "Acceleration the drive delivers (connect to the "
            "plant's drive_acceleration, drive_mode = 1)",
        ),
        _out(
            "operator_acceleration",
            "m/s2",
            "What the command alone would have been given by the same drive",
        ),
        _out(
            "corrective_acceleration",
            "m/s2",
            "The controllers' share of the delivered "
            "acceleration: tractor_acceleration - operator_acceleration",
        ),
        _out(
            "requested_acceleration",
            "m/s2",
            "The drive's request now: command plus the "
            "controllers' request within the budget (what an observer's drive model takes)",
        ),
        _cp(
            "acceleration_limit",
            "m/s2",
            "Limit in use: min(max_acceleration, mu g driven_fraction)",
        ),
        _cp(
            "equivalent_lag",
            "s",
            "First-order lag with the same low-frequency delay "
            "(the lag itself, or 2 zeta / omega for the second order)",
        ),
        # appended: value references stay as they were
        _p(
            "corrective_timing",
            "1",
            "0 = corrective_request acts over the step it is received for; 1 = it is "
            "time-stamped (corrective_request_time): over a step from t the drive acts on "
            "the last request stamped at or before t, so a master that steps the controller "
            "before the drive (Gauss-Seidel) and one that steps all from t (Jacobi: libcosim, "
            "ecos) give the drive the same requests at the same times",
            0,
            type="Integer",
            min=0,
            max=1,
        ),
        _in(
            "corrective_request_time",
            "s",
            "The time corrective_request is for (the SwayObserver's state_feedback_time); "
            "used when corrective_timing = 1",
        ),
    )
    return FmuInterface(
        model_identifier="TractionDrive",
        description="Traction drive: the operator's command and the controllers' correction "
        "through the drive's dynamics, rate limit, acceleration and friction limits",
        variables=variables,
        feedthrough={
            "requested_acceleration": (
                "command_acceleration",
                "corrective_request",
                "corrective_force",
            )
        },
        default_experiment=(0.0, 20.0, 1e-3),
    )


def accelerometer_interface() -> FmuInterface:
    """Interface of the mast-head accelerometer FMU ``Accelerometer`` (:mod:`mastsway.sensors`)."""
    from .sensors import Accelerometer

    a = Accelerometer()
    variables = (
        _p(
            "noise_psd",
            "m2/s3",
            "White-noise power spectral density n_a^2, one-sided "
            "(ADXL355 class: n_a = 25 ug/sqrt(Hz)); one sample has sigma = n_a "
            "sqrt(sample_rate / 2)",
            a.noise_density**2,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "bias",
            "m/s2",
            "Bias at the start time (2 mg: what is left after a calibration at rest)",
            a.bias,
            min=-100.0,
            max=100.0,
        ),
        _p(
            "bias_drift_psd",
            "m2/s5",
            "Power spectral density of the bias rate (random walk of 20 ug/sqrt(s))",
            a.bias_drift**2,
            min=0.0,
            max=1.0e4,
        ),
        _p("sample_rate", "Hz", "Output data rate", a.sample_rate, min=0.0, max=1.0e5),
        _p(
            "bandwidth",
            "Hz",
            "First-order low-pass of the sensing element",
            a.bandwidth,
            min=0.0,
            max=1.0e5,
        ),
        _p(
            "measurement_range",
            "m/s2",
            "Full scale: the output saturates at +-range (+-2 g)",
            a.measurement_range,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "resolution",
            "m/s2",
            "Least significant bit (20 bit over the range); 0 = none",
            a.resolution,
            min=0.0,
            max=100.0,
        ),
        _p(
            "seed",
            "1",
            "Seed of the noise (numpy PCG64): the same seed gives the same "
            "noise in every engine and at every step size",
            int(a.seed),
            type="Integer",
            min=0,
            max=2**31 - 1,
        ),
        _p(
            "fault",
            "1",
            "Fault from fault_time on: 0 = none, 1 = output stuck for "
            "fault_duration, 2 = bias step fault_bias_step, 3 = noise times "
            "fault_noise_factor",
            int(a.fault),
            type="Integer",
            min=0,
            max=3,
        ),
        _p("fault_time", "s", "When the fault starts", a.fault_time, min=-1.0e9, max=1.0e9),
        _p(
            "fault_duration",
            "s",
            "How long the output stays stuck (fault = 1)",
            a.fault_duration,
            min=0.0,
            max=1.0e9,
        ),
        _p(
            "fault_bias_step",
            "m/s2",
            "Bias step (fault = 2)",
            a.fault_bias_step,
            min=-100.0,
            max=100.0,
        ),
        _p(
            "fault_noise_factor",
            "1",
            "Noise multiplier (fault = 3)",
            a.fault_noise_factor,
            min=0.0,
            max=1.0e3,
        ),
        _in(
            "true_acceleration", "m/s2", "Acceleration at the sensor (the plant's tip_acceleration)"
        ),
        _out(
            "measured_acceleration",
            "m/s2",
            "The last sample: filtered, biased, noisy, saturated and quantized",
        ),
        _cp("noise_std", "m/s2", "Standard deviation of one sample's noise"),
        # appended: value references stay as they were
        _out(
            "sample_time",
            "s",
            "Time of the input the last sample was made from: the start of the "
            "communication step it fell in (a sensor holds its input over a step)",
        ),
        _out("samples", "1", "Samples made so far, the one at the start time included"),
    )
    return FmuInterface(
        model_identifier="Accelerometer",
        description="Mast-head accelerometer: bandwidth, seeded noise, bias and drift, "
        "sample rate, range, quantization and faults",
        variables=variables,
        default_experiment=(0.0, 20.0, 1e-3),
    )


def wheel_encoder_interface() -> FmuInterface:
    """Interface of the drive's wheel encoder FMU ``WheelEncoder`` (:mod:`mastsway.sensors`)."""
    from .sensors import WheelEncoder

    e = WheelEncoder()
    variables = (
        _p(
            "counts_per_revolution",
            "1",
            "Counts per motor revolution, quadrature included (a 64-pulse bearing sensor: 256)",
            e.counts_per_revolution,
            min=0.0,
            max=1.0e9,
        ),
        _p(
            "gear_ratio",
            "1",
            "Motor revolutions per wheel revolution",
            e.gear_ratio,
            min=0.0,
            max=1.0e4,
        ),
        _p("wheel_radius", "m", "Drive wheel radius", e.wheel_radius, min=0.0, max=10.0),
        _p(
            "sample_rate",
            "Hz",
            "Rate the drive reads the counter",
            e.sample_rate,
            min=0.0,
            max=1.0e5,
        ),
        _p(
            "velocity_window",
            "s",
            "Window of the count difference the velocity is taken over",
            e.velocity_window,
            min=0.0,
            max=100.0,
        ),
        _p(
            "fault",
            "1",
            "Fault from fault_time on: 0 = none, 1 = encoder lost (no more "
            "counts, signal_valid = 0)",
            int(e.fault),
            type="Integer",
            min=0,
            max=1,
        ),
        _p("fault_time", "s", "When the fault starts", e.fault_time, min=-1.0e9, max=1.0e9),
        _in("true_position", "m", "The tractor's travel (the plant's tractor_position)"),
        _out("measured_position", "m", "Counted travel: counts times distance_per_count"),
        _out("measured_velocity", "m/s", "Count difference over velocity_window"),
        _out("signal_valid", "1", "1 while the encoder counts, 0 once it is lost"),
        _cp(
            "distance_per_count",
            "m",
            "Travel per count: 2 pi wheel_radius / (counts_per_revolution gear_ratio)",
        ),
        # appended: value references stay as they were
        _out(
            "sample_time",
            "s",
            "Time of the input the last sample was made from: the start of the "
            "communication step it fell in (a sensor holds its input over a step)",
        ),
        _out("samples", "1", "Samples made so far, the one at the start time included"),
    )
    return FmuInterface(
        model_identifier="WheelEncoder",
        description="Wheel encoder of the traction drive: counts, sample rate, velocity "
        "from counts, loss",
        variables=variables,
        default_experiment=(0.0, 20.0, 1e-3),
    )


def sway_observer_interface() -> FmuInterface:
    """Interface of the Kalman observer and 2-DOF feedback FMU ``SwayObserver``."""
    from .observer import (
        DEFAULT_ACCELEROMETER_DELAY,
        DEFAULT_ACCELEROMETER_TIME_CONSTANT,
        DEFAULT_BIAS_JUMP_SAMPLES,
        DEFAULT_DELIVERED_NOISE,
        DEFAULT_DRIVE_NOISE,
        DEFAULT_EFFORT_WEIGHT,
        DEFAULT_ENCODER_DELAY,
        DEFAULT_ENCODER_NOISE_FACTOR,
        DEFAULT_OUTLIER_THRESHOLD,
        DEFAULT_POSITION_WEIGHT,
        DEFAULT_STUCK_DETECTION,
        DEFAULT_SWAY_NOISE,
        DEFAULT_VELOCITY_WEIGHT,
    )
    from .sensors import Accelerometer, WheelEncoder

    a, e = Accelerometer(), WheelEncoder()
    variables = (
        _p(
            "design_lag_time_constant",
            "s",
            "Drive lag the observer's drive model assumes",
            DEFAULT_DESIGN_LAG,
            min=0.0,
            max=10.0,
        ),
        _p(
            "accelerometer_noise",
            "m/s2",
            "Standard deviation of one accelerometer sample (the Accelerometer's noise_std)",
            a.noise_std,
            min=0.0,
            max=100.0,
        ),
        _p(
            "accelerometer_bias_drift_psd",
            "m2/s5",
            "Power spectral density of its bias rate (the Accelerometer's bias_drift_psd)",
            a.bias_drift**2,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "encoder_resolution",
            "m",
            "Travel per encoder count (the WheelEncoder's distance_per_count)",
            e.distance_per_count,
            min=0.0,
            max=10.0,
        ),
        _p(
            "encoder_noise_factor",
            "1",
            "Encoder noise taken as this many times the "
            "white-noise value of its quantization, d/sqrt(12): quantization errors are "
            "correlated at low speed",
            DEFAULT_ENCODER_NOISE_FACTOR,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "drive_noise_psd",
            "m2/s5",
            "Process noise of the drive model: power spectral "
            "density of the delivered acceleration's unmodelled rate",
            DEFAULT_DRIVE_NOISE**2,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "sway_noise_psd",
            "m2/s3",
            "Process noise of the sway (unmodelled forces and "
            "modes): power spectral density of an acceleration",
            DEFAULT_SWAY_NOISE**2,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "effort_weight",
            "s2",
            "LQR weight rho on the corrective request",
            DEFAULT_EFFORT_WEIGHT,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "position_weight",
            "1/s2",
            "LQR weight on the tractor's position deviation",
            DEFAULT_POSITION_WEIGHT,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "velocity_weight",
            "1",
            "LQR weight on the tractor's velocity deviation",
            DEFAULT_VELOCITY_WEIGHT,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "stuck_detection_time",
            "s",
            "An accelerometer value unchanged this long is not used",
            DEFAULT_STUCK_DETECTION,
            min=0.0,
            max=1.0e3,
        ),
        _p("initial_bias", "m/s2", "Bias estimate at the start time", 0.0, min=-100.0, max=100.0),
        _p("initial_bias_std", "m/s2", "Its standard deviation", 0.05, min=0.0, max=100.0),
        _p(
            "accelerometer_delay",
            "s",
            "How old an accelerometer sample is taken to be, "
            "relative to the step's start: its low-pass 1 / (2 pi 250 Hz), less the 1 ms step "
            "a Gauss-Seidel master that steps the plant first gives it",
            DEFAULT_ACCELEROMETER_DELAY,
            min=-1.0,
            max=1.0,
        ),
        _p(
            "encoder_delay",
            "s",
            "How old an encoder sample is taken to be, relative to the "
            "step's start (as accelerometer_delay)",
            DEFAULT_ENCODER_DELAY,
            min=-1.0,
            max=1.0,
        ),
        _p(
            "delivered_acceleration_noise",
            "m/s2",
            "Standard deviation of the drive's report of its delivered acceleration",
            DEFAULT_DELIVERED_NOISE,
            min=0.0,
            max=100.0,
        ),
        _p(
            "outlier_threshold",
            "1",
            "An accelerometer sample this many standard deviations off the prediction is not "
            "used (a tip acceleration cannot step)",
            DEFAULT_OUTLIER_THRESHOLD,
            min=0.0,
            max=1.0e3,
        ),
        _p(
            "bias_jump_samples",
            "1",
            "That many such samples in a row, of one sign, are a jump of the accelerometer's "
            "bias: their mean innovation is added to the bias estimate",
            DEFAULT_BIAS_JUMP_SAMPLES,
            type="Integer",
            min=1,
            max=100000,
        ),
        _p(
            "deflection_weight",
            "1",
            "LQR weight on the deflection deviation, in units of "
            "omega^2 (1: the sway's potential and kinetic energy weighed alike)",
            1.0,
            min=0.0,
            max=1.0e6,
        ),
        *_operating_point_variables(),
        _in("measured_acceleration", "m/s2", "The mast-head accelerometer's output"),
        _in("encoder_position", "m", "The wheel encoder's measured_position"),
        _in("encoder_valid", "1", "The wheel encoder's signal_valid (< 0.5: not used)"),
        _in(
            "feedforward_acceleration",
            "m/s2",
            "The feedforward command (the shaped operator command); the drive is taken to be "
            "asked it plus this observer's state_feedback_acceleration",
        ),
        _in(
            "delivered_acceleration",
            "m/s2",
            "The acceleration the drive reports it delivers (its tractor_acceleration: motor "
            "current times the torque constant)",
        ),
        _out("tractor_velocity_estimate", "m/s", "Estimated tractor velocity"),
        _out("tip_velocity_estimate", "m/s", "Estimated mast-tip velocity"),
        _out("deflection_estimate", "m", "Estimated deflection y"),
        _out("deflection_rate_estimate", "m/s", "Estimated deflection rate"),
        _out("drive_acceleration_estimate", "m/s2", "Estimated delivered acceleration"),
        _out("bias_estimate", "m/s2", "Estimated accelerometer bias"),
        _out(
            "deflection_reference",
            "m",
            "Deflection the reference model predicts: what the delivered acceleration less "
            "the correction's share does",
        ),
        _out(
            "unpredicted_tip_velocity",
            "m/s",
            "tractor_velocity_estimate plus the "
            "unpredicted deflection rate (estimate minus reference): fed with "
            "tractor_velocity_estimate to a Dashpot, its force acts on what the model did "
            "not predict",
        ),
        _out(
            "state_feedback_acceleration",
            "m/s2",
            "LQG correction -K (estimate - reference) (connect to the drive's corrective_request)",
        ),
        _out(
            "accelerometer_used",
            "1",
            "1 if the last accelerometer value was used, 0 if it was taken as stuck",
        ),
        _out("bias_jumps", "1", "How many jumps of the accelerometer's bias were taken so far"),
        _cp("design_frequency", "Hz", "Clamped sway frequency the observer is designed for"),
        _cp("design_damping_ratio", "1", "Sway damping ratio it is designed for"),
        # appended: value references stay as they were
        _p(
            "feedback_source",
            "1",
            "1 = its LQG correction (state_feedback_acceleration; the drive is taken to be "
            "asked feedforward_acceleration plus it); 0 = none: an estimator for another "
            "controller (a Dashpot on the estimates), state_feedback_acceleration is 0 and "
            "feedforward_acceleration must be the drive's whole request (its "
            "requested_acceleration)",
            1,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "sample_age_source",
            "1",
            "0 = every sample is taken to be accelerometer_delay / encoder_delay old, "
            "relative to the step's start; 1 = its age is learnt from the sensors' "
            "sample_time (accelerometer_sample_time, encoder_sample_time): the step's start "
            "less it, plus what the accelerometer's low-pass adds to it (with "
            "accelerometer_filter_time_constant), and a sample is "
            "used once however many steps it is held for",
            0,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "accelerometer_filter_time_constant",
            "s",
            "Time constant tau of the accelerometer's low-pass, 1 / (2 pi bandwidth): with "
            "sample_age_source = 1 a sample made from an input held over steps of h is "
            "taken to be h / (e^(h/tau) - 1) older than its input",
            DEFAULT_ACCELEROMETER_TIME_CONSTANT,
            min=0.0,
            max=1.0,
        ),
        _in(
            "accelerometer_sample_time",
            "s",
            "The Accelerometer's sample_time (used when sample_age_source = 1)",
        ),
        _in("encoder_sample_time", "s", "The WheelEncoder's sample_time (likewise)"),
        _in(
            "accelerometer_samples",
            "1",
            "The Accelerometer's samples (when sample_age_source = 1: more than one new "
            "sample in a step, a step longer than its sample period, is refused)",
        ),
        _in("encoder_samples", "1", "The WheelEncoder's samples (likewise)"),
        _out(
            "state_feedback_time",
            "s",
            "The time state_feedback_acceleration is for: the end of the observer's last "
            "step (connect to the drive's corrective_request_time)",
        ),
    )
    return FmuInterface(
        model_identifier="SwayObserver",
        description="Kalman observer of the sway and the accelerometer bias from the truck's "
        "sensors and the drive request, scheduled by fork height and load, with the LQG "
        "feedback on what the feedforward model did not predict",
        variables=variables,
        default_experiment=(0.0, 20.0, 1e-3),
    )


def reach_ram_interface() -> FmuInterface:
    """Interface of the reach ram FMU ``ReachRam`` (:mod:`mastsway.reach_ram`): a
    valve-controlled cylinder between the mast top and the reach carriage."""
    from .reach_ram import ReachRam

    r = ReachRam()
    variables = (
        _p(
            "piston_area",
            "m2",
            "Piston area A (a 50 mm bore: an assumption)",
            r.piston_area,
            min=0.0,
            max=1.0,
        ),
        _p(
            "supply_pressure",
            "Pa",
            "Supply pressure p_s, the relief valve's: the ram's force limit is p_s A",
            r.supply_pressure,
            min=0.0,
            max=1.0e9,
        ),
        _p(
            "max_flow",
            "m3/s",
            "Most flow the valve passes, Q_max: the ram's speed limit is Q_max / A",
            r.max_flow,
            min=0.0,
            max=1.0,
        ),
        _p(
            "valve_order",
            "1",
            "Valve dynamics: 1 = first order (valve_time_constant), 2 = "
            "second order (valve_frequency, valve_damping)",
            r.valve_order,
            type="Integer",
            min=1,
            max=2,
        ),
        _p(
            "valve_time_constant",
            "s",
            "First-order valve: time constant tau_v",
            r.valve_time_constant,
            min=0.0,
            max=10.0,
        ),
        _p(
            "valve_frequency",
            "Hz",
            "Second-order valve: natural frequency",
            r.valve_frequency,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "valve_damping",
            "1",
            "Second-order valve: damping ratio",
            r.valve_damping,
            min=0.0,
            max=10.0,
        ),
        _p(
            "oil_stiffness",
            "N/m",
            "Oil column's stiffness k_h = 4 beta A^2 / V_t (beta 1 GPa, "
            "V_t 1 litre: an assumption)",
            r.oil_stiffness,
            min=0.0,
            max=1.0e12,
        ),
        _p(
            "ram_damping",
            "N.s/m",
            "Viscous friction of the seals and the oil, c_r",
            r.ram_damping,
            min=0.0,
            max=1.0e9,
        ),
        _p(
            "stroke_limit",
            "m",
            "End stops at +-stroke_limit around the working position",
            r.stroke_limit,
            min=0.0,
            max=10.0,
        ),
        _p(
            "end_stop_stiffness",
            "N/m",
            "End stops' stiffness k_s",
            r.end_stop_stiffness,
            min=0.0,
            max=1.0e12,
        ),
        _p(
            "end_stop_damping",
            "N.s/m",
            "End stops' damping c_s (they only push back)",
            r.end_stop_damping,
            min=0.0,
            max=1.0e9,
        ),
        _p(
            "position_resolution",
            "m",
            "The ram's stroke sensor: resolution; 0 = none",
            r.position_resolution,
            min=0.0,
            max=1.0,
        ),
        _p(
            "position_noise",
            "m",
            "The ram's stroke sensor: noise, standard deviation",
            r.position_noise,
            min=0.0,
            max=1.0,
        ),
        _p(
            "seed",
            "1",
            "Seed of the stroke sensor's noise (numpy PCG64)",
            1,
            type="Integer",
            min=0,
            max=2**31 - 1,
        ),
        _in("speed_command", "m/s", "Ram speed asked of the valve (its flow per piston area)"),
        _in("stroke", "m", "Stroke from the working position (the reach plant's stroke)"),
        _in("stroke_rate", "m/s", "Stroke rate (the reach plant's stroke_rate)"),
        _out(
            "ram_force",
            "N",
            "Force on the reach carriage, its reaction on the mast top "
            "(connect to the reach plant's ram_force)",
        ),
        _out("hydraulic_force", "N", "Oil column's force F_h, within +-p_s A"),
        _out(
            "flow_speed",
            "m/s",
            "The valve's mean flow over the last step as a ram speed, within the flow limit",
        ),
        _out(
            "measured_stroke",
            "m",
            "The ram's stroke sensor: the stroke at the last step's "
            "start, with noise, rounded to the resolution",
        ),
        _out("flow_limited", "1", "1 when the flow limit cut the last step's flow"),
        _out(
            "pressure_limited",
            "1",
            "1 when the relief valve spilled in the last step or holds the force at p_s A now",
        ),
        _out("end_stop_contact", "1", "1 while the stroke is beyond an end stop"),
        _cp("force_limit", "N", "p_s A"),
        _cp("speed_limit", "m/s", "Q_max / A"),
    )
    return FmuInterface(
        model_identifier="ReachRam",
        description="Reach ram: a valve-controlled hydraulic cylinder with valve dynamics, "
        "flow and pressure limits, oil column, end stops and a stroke sensor",
        variables=variables,
        feedthrough={
            "ram_force": ("stroke", "stroke_rate"),
            "hydraulic_force": ("stroke",),
            "pressure_limited": ("stroke",),
            "end_stop_contact": ("stroke",),
        },
        default_experiment=(0.0, 20.0, 1e-3),
    )


def reach_lqg_interface() -> FmuInterface:
    """Interface of the scheduled LQG through the reach ram, FMU ``ReachLqg``
    (:mod:`mastsway.reach_lqg`): the mast-head accelerometer, the ram's stroke sensor and
    the drive's report in, the ram's speed out."""
    from .reach import REACH_CARRIAGE_MASS
    from .reach_control import DEFAULT_FORCE_BANDWIDTH
    from .reach_lqg import (
        DEFAULT_EFFORT_WEIGHT,
        DEFAULT_FLOW_NOISE,
        DEFAULT_STROKE_WEIGHT,
        DEFAULT_SWAY_NOISE,
    )
    from .reach_ram import ReachRam
    from .sensors import Accelerometer

    a, r = Accelerometer(), ReachRam()
    variables = (
        *_operating_point_variables(),
        _p(
            "reach_carriage_mass",
            "kg",
            "Reach carriage and forks without the load in the plant designed for "
            "(the ReachPlant's)",
            REACH_CARRIAGE_MASS,
            min=0.0,
            max=MAX_MASS,
        ),
        _p(
            "piston_area",
            "m2",
            "The ram's piston area (the ReachRam's)",
            r.piston_area,
            min=0.0,
            max=1.0,
        ),
        _p(
            "max_flow",
            "m3/s",
            "The ram's valve flow limit (the ReachRam's): the command "
            "is kept within max_flow / piston_area",
            r.max_flow,
            min=0.0,
            max=1.0,
        ),
        _p(
            "valve_time_constant",
            "s",
            "The ram's first-order valve (the ReachRam's)",
            r.valve_time_constant,
            min=0.0,
            max=10.0,
        ),
        _p(
            "oil_stiffness",
            "N/m",
            "The ram's oil column (the ReachRam's)",
            r.oil_stiffness,
            min=0.0,
            max=1.0e12,
        ),
        _p(
            "ram_damping",
            "N.s/m",
            "The ram's seal damping (the ReachRam's)",
            r.ram_damping,
            min=0.0,
            max=1.0e9,
        ),
        _p(
            "position_noise",
            "m",
            "Standard deviation of the ram's stroke sensor (the ReachRam's)",
            r.position_noise,
            min=0.0,
            max=1.0,
        ),
        _p(
            "position_resolution",
            "m",
            "Resolution of the ram's stroke sensor (the ReachRam's)",
            r.position_resolution,
            min=0.0,
            max=1.0,
        ),
        _p(
            "accelerometer_noise",
            "m/s2",
            "Standard deviation of one accelerometer sample (the Accelerometer's noise_std)",
            a.noise_std,
            min=0.0,
            max=100.0,
        ),
        _p(
            "accelerometer_bias_drift_psd",
            "m2/s5",
            "Power spectral density of its bias rate (the Accelerometer's bias_drift squared)",
            a.bias_drift**2,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "accelerometer_bandwidth",
            "Hz",
            "Bandwidth of its first-order low-pass (the Accelerometer's bandwidth)",
            a.bandwidth,
            min=0.0,
            max=1.0e6,
        ),
        _p(
            "sway_noise_psd",
            "m2/s3",
            "Filter: white sway acceleration the model misses",
            DEFAULT_SWAY_NOISE**2,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "flow_noise_psd",
            "m2/s3",
            "Filter: white rate of the valve's flow mismatch, as a ram speed",
            DEFAULT_FLOW_NOISE**2,
            min=0.0,
            max=1.0e4,
        ),
        _p("initial_bias", "m/s2", "Bias estimate at the start time", 0.0, min=-100.0, max=100.0),
        _p("initial_bias_std", "m/s2", "Its standard deviation", 0.05, min=0.0, max=100.0),
        _p(
            "effort_weight",
            "1",
            "LQR weight rho on the ram's speed and the oil column's "
            "compression (mastsway.reach_control)",
            DEFAULT_EFFORT_WEIGHT,
            min=0.0,
        ),
        _p(
            "stroke_weight",
            "1",
            "LQR weight q_s on the stroke's return to the working position",
            DEFAULT_STROKE_WEIGHT,
            min=0.0,
        ),
        _p(
            "feedback_law",
            "1",
            "0 = LQR on the reach plant with the ram (effort_weight, stroke_weight); 1 = the "
            "payload as a tuned absorber: the ram's force follows a Den Hartog spring and "
            "damper against the mast top (force_loop_bandwidth)",
            0,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "force_loop_bandwidth",
            "Hz",
            "Tuned absorber: bandwidth of the loop that makes the ram's force follow the "
            "virtual spring and damper",
            DEFAULT_FORCE_BANDWIDTH,
            min=0.0,
            max=1.0e4,
        ),
        _p(
            "sample_delay",
            "1",
            "Steps the samples read at a step's start are old: 0 = "
            "of the step's start (the sensors stepped after the plant, before this FMU, in "
            "a Gauss-Seidel loop), 1 = of the step before (a Jacobi master; the default: "
            "a loop that is fresher than the filter assumes costs little, a staler one "
            "makes it unstable)",
            1,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "force_hold",
            "1",
            "1 = the accelerometer's sample has the ram's force of the "
            "step's start, as a plant that holds its ram_force input over a step reports it "
            "(co-simulation); 0 = the force of the sample's instant (a truck, or a plant "
            "coupled to its ram continuously)",
            1,
            type="Integer",
            min=0,
            max=1,
        ),
        _p(
            "command_timing",
            "1",
            "0 = the ram applies the command a step publishes over "
            "that step (stepped after this FMU, Gauss-Seidel); 1 = over the next step "
            "(Jacobi; the default, as sample_delay)",
            1,
            type="Integer",
            min=0,
            max=1,
        ),
        _in("measured_acceleration", "m/s2", "The mast-head accelerometer's output"),
        _in("measured_stroke", "m", "The ReachRam's measured_stroke"),
        _in(
            "delivered_acceleration",
            "m/s2",
            "The acceleration the traction drive reports it delivers (its tractor_acceleration)",
        ),
        _out(
            "speed_command",
            "m/s",
            "The ram speed asked of the valve (connect to the "
            "ReachRam's speed_command): for this step or the next (command_timing)",
        ),
        _out("deflection_estimate", "m", "Estimated deflection y"),
        _out("deflection_rate_estimate", "m/s", "Estimated deflection rate"),
        _out("stroke_estimate", "m", "Estimated stroke"),
        _out("stroke_rate_estimate", "m/s", "Estimated stroke rate"),
        _out("bias_estimate", "m/s2", "Estimated accelerometer bias"),
        _cp(
            "design_frequency",
            "Hz",
            "f_n the design uses (the schedule's, times 1 + frequency_error)",
        ),
        _cp("design_damping_ratio", "1", "zeta the design uses"),
        _cp("speed_limit", "m/s", "max_flow / piston_area: the command's bound"),
    )
    return FmuInterface(
        model_identifier="ReachLqg",
        description="Scheduled LQG through the reach ram: a Kalman filter on the mast-head "
        "accelerometer, the ram's stroke sensor and the drive's report, and LQR on the reach "
        "plant with the ram's valve and oil column, scheduled by fork height and load",
        variables=variables,
        default_experiment=(0.0, 20.0, 1e-3),
    )


#: Each FMU's model identifier and the function that describes it, in build order.
_DESCRIBERS: dict[str, Callable[[], FmuInterface]] = {
    "LumpedPlant": lumped_plant_interface,
    "Operator": operator_interface,
    "Dashpot": dashpot_interface,
    "ProofMassActuator": proof_mass_interface,
    "ContinuousPlant": continuous_plant_interface,
    "InputShaper": input_shaper_interface,
    "TractionDrive": traction_drive_interface,
    "Accelerometer": accelerometer_interface,
    "WheelEncoder": wheel_encoder_interface,
    "SwayObserver": sway_observer_interface,
    "ReachPlant": reach_plant_interface,
    "ReachRam": reach_ram_interface,
    "ReachLqg": reach_lqg_interface,
}


class _Interfaces(Mapping):
    """Model identifier -> :class:`FmuInterface`, each described on first access.

    A run reads the interfaces of its own components only; the continuous plant's
    (a root stiffness calibrated by root finding) costs a third of a second, which a
    run of the lumped plant should not pay.
    """

    def __iter__(self):
        return iter(_DESCRIBERS)

    def __len__(self) -> int:
        return len(_DESCRIBERS)

    def __getitem__(self, model: str) -> FmuInterface:
        if model not in _DESCRIBERS:
            raise KeyError(model)
        return _interface(model)


@functools.cache
def _interface(model: str) -> FmuInterface:
    interface = _DESCRIBERS[model]()
    if interface.model_identifier != model:  # the table above and the describer disagree
        raise AssertionError(f"{model}: described as {interface.model_identifier}")
    return interface


def all_interfaces() -> Mapping[str, FmuInterface]:
    """Every FMU interface the project builds, by model identifier (read-only).

    Each is made once per process, when first read (the defaults include an LQR design
    and the continuous plant's calibration); interfaces are frozen.
    """
    return _Interfaces()


_DESIGN = (
    "fork_height",
    "payload_mass",
    "tractor_mass",
    "carriage_mass",
    "mast_mass",
    "mast_tip_mass_fraction",
    "drive_mode",
    "frequency_error",
)
_GO_STOP = (
    "acceleration",
    "acceleration_start",
    "acceleration_duration",
    "deceleration",
    "braking_start",
    "braking_duration",
)
#: When a parameter acts, by model identifier: a parameter listed here changes
#: the run only when its condition holds (``switch = v``, ``switch in (v, w)``,
#: joined by ``and`` and ``or``, ``and`` binding tighter); one not listed always
#: acts. The masters refuse a value given for a parameter whose condition fails
#: (cosim.scenarios.check_acting): a value that would be silently ignored.
ACTS_WHEN: dict[str, dict[str, str]] = {
    "LumpedPlant": {
        "natural_frequency": "mast_parameter_source = 0",
        "damping_ratio": "mast_parameter_source = 0",
        "stiffness": "mast_parameter_source = 1",
        "damping": "mast_parameter_source = 1",
        "fork_height": "mast_parameter_source = 2",
    },
    "ReachPlant": {
        "natural_frequency": "mast_parameter_source = 0",
        "damping_ratio": "mast_parameter_source = 0",
        "stiffness": "mast_parameter_source = 1",
        "damping": "mast_parameter_source = 1",
        "fork_height": "mast_parameter_source = 2",
        "initial_stroke": "ram_locked = 0",
        "initial_stroke_rate": "ram_locked = 0",
    },
    "ContinuousPlant": {
        "root_stiffness": "mast_parameter_source in (0, 1)",
        "damping_ratio": "mast_parameter_source in (0, 1)",
    },
    "Operator": {
        **{name: "manoeuvre_source = 0" for name in _GO_STOP},
        "manoeuvre_table": "manoeuvre_source = 1",
    },
    "Dashpot": {
        "gain": "gain_source = 0",
        "design_lag_time_constant": "gain_source = 1",
        "force_limit": "force_limit_source = 0",
        "acceleration_limit": "force_limit_source = 1",
        **{name: "gain_source = 1 or force_limit_source = 1" for name in _DESIGN},
    },
    "ProofMassActuator": {
        "spring_stiffness": "tuning_rule = 0",
        "damper_coefficient": "tuning_rule = 0",
        "target_frequency": "design_source = 0 and tuning_rule in (1, 2, 3)",
        "target_modal_mass": "design_source = 0 and tuning_rule in (1, 2, 3)",
        "velocity_gain": "control_mode = 1",
        **{
            f"gain_{name}": "control_mode = 2 and design_source = 0"
            for name in ("deflection", "deflection_rate", "stroke", "stroke_rate")
        },
        **{name: "design_source = 1" for name in _DESIGN},
    },
    "InputShaper": {
        "vibration_tolerance": "shaper_type = 3",
        "frequency": "tuning_source = 0",
        "damping_ratio": "tuning_source = 0",
        "dashpot_lag_time_constant": "tuning_source = 2",
        **{name: "tuning_source in (1, 2)" for name in _DESIGN},
    },
    "TractionDrive": {
        "lag_time_constant": "drive_order = 1",
        "bandwidth": "drive_order = 2",
        "damping_ratio": "drive_order = 2",
    },
    "Accelerometer": {
        "fault_time": "fault in (1, 2, 3)",
        "fault_duration": "fault = 1",
        "fault_bias_step": "fault = 2",
        "fault_noise_factor": "fault = 3",
    },
    "WheelEncoder": {"fault_time": "fault = 1"},
    "ReachRam": {
        "valve_time_constant": "valve_order = 1",
        "valve_frequency": "valve_order = 2",
        "valve_damping": "valve_order = 2",
    },
    "ReachLqg": {
        "effort_weight": "feedback_law = 0",
        "stroke_weight": "feedback_law = 0",
        "force_loop_bandwidth": "feedback_law = 1",
    },
    "SwayObserver": {
        "accelerometer_delay": "sample_age_source = 0",
        "encoder_delay": "sample_age_source = 0",
        "accelerometer_filter_time_constant": "sample_age_source = 1",
    },
}


def _holds(clause: str, values) -> bool:
    name, _, allowed = clause.replace(" in ", " = ").partition(" = ")
    options = {int(v) for v in allowed.strip().strip("()").split(",")}
    value = values[name.strip()]
    return not isinstance(value, str) and float(value) in options


def acts(model: str, name: str, values) -> bool:
    """Whether parameter ``name`` of ``model`` acts, given every parameter's value.

    ``values``: name -> value of at least the switches the condition names
    (:data:`ACTS_WHEN`; a parameter not listed always acts).

    Examples
    --------
    >>> acts("LumpedPlant", "fork_height", {"mast_parameter_source": 0})
    False
    >>> acts("Dashpot", "payload_mass", {"gain_source": 0, "force_limit_source": 1})
    True
    """
    condition = ACTS_WHEN.get(model, {}).get(name)
    if condition is None:
        return True
    return any(
        all(_holds(clause, values) for clause in alternative.split(" and "))
        for alternative in condition.split(" or ")
    )


def acts_when(model: str, name: str) -> str | None:
    """The condition under which ``name`` acts (:data:`ACTS_WHEN`), None if always."""
    return ACTS_WHEN.get(model, {}).get(name)


def _check_acts_when() -> None:
    """Every entry names a parameter and switches of its model (run at import)."""
    interfaces = all_interfaces()
    for model, table in ACTS_WHEN.items():
        names = set(interfaces[model].names("parameter"))
        for name, condition in table.items():
            switches = {
                c.replace(" in ", " = ").partition(" = ")[0].strip()
                for alternative in condition.split(" or ")
                for c in alternative.split(" and ")
            }
            if name not in names or not switches <= names:
                raise ValueError(f"ACTS_WHEN[{model!r}][{name!r}]: unknown parameter or switch")
