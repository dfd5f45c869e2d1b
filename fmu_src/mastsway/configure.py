"""FMU parameter values -> physics objects, the one mapping used everywhere.

The FMU slaves call these with their parameter values; the linear analysis
and the tests call them with a variant's parameters, so a co-simulation and
its monolithic reference can never be configured differently. Missing
values take the interface's start values (the parameter source).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from functools import lru_cache

import numpy as np

from .dashpot import (
    Dashpot,
    DashpotDesign,
    ImpulseReturn,
    best_gain,
    oscillatory_damping,
    sway_poles,
)
from .interfaces import (
    FREQUENCY_ERROR_RANGE,
    GIVEN,
    INPUT_AT_STEP_END,
    INPUT_AT_STEP_START,
    MAST_FROM_MEASURED_FREQUENCY,
    MAST_FROM_OPERATING_POINT,
    MAST_FROM_STIFFNESS_AND_DAMPING,
    SCHEDULED,
    SCHEDULED_DASHPOT_POLE,
    dashpot_interface,
    default_proof_mass,
    input_shaper_interface,
    lumped_plant_interface,
    operator_interface,
    proof_mass_interface,
)
from .lumped import DriveMode, LumpedMast, drive_mode_from_value, sway_mode
from .manoeuvre import CommandTable, Manoeuvre
from .parameters import (
    NumericalError,
    OperatingPoint,
    ParameterError,
    TruckParameters,
    check_finite,
    check_nonnegative,
    check_positive,
    enum_from_value,
)
from .proof_mass import (
    ControlMode,
    ProofMass,
    TuningRule,
    lqr_gains,
    target_mode,
    tuned_spring_and_damper,
)
from .shaper import Shaper, ShaperType
from .shaper import design as design_shaper

_DEFAULTS: dict[str, dict] = {}


def _values(kind: str, interface_factory, given: Mapping) -> dict:
    defaults = _DEFAULTS.get(kind)
    if defaults is None:
        interface = interface_factory()
        defaults = _DEFAULTS[kind] = {
            v.name: v.start for v in interface.variables if v.causality == "parameter"
        }
    unknown = set(given) - set(defaults)
    if unknown:
        raise ParameterError(f"unknown {kind} parameter(s): {', '.join(sorted(unknown))}")
    return {**defaults, **given}


def _fields(cls, p: Mapping, **renamed):
    """An instance of the dataclass ``cls`` from the parameters ``p``: each field from
    the parameter of its name, or of the name ``renamed`` gives it (``field="param"``);
    a field no parameter names keeps its default."""
    import dataclasses

    values = {}
    for f in dataclasses.fields(cls):
        name = renamed.get(f.name, f.name)
        if f.init and name in p:
            values[f.name] = p[name]
    return cls(**values)


#: The truck's parameters every FMU that models or designs for the mast has.
_TRUCK = ("tractor_mass", "payload_mass", "carriage_mass", "mast_mass")


def _truck(p: Mapping, *more: str) -> TruckParameters:
    """The :class:`TruckParameters` of the parameters ``p``: its masses and ``more``."""
    return TruckParameters(**{name: p[name] for name in (*_TRUCK, *more)})


def plant_from_parameters(given: Mapping) -> tuple[LumpedMast, DriveMode, np.ndarray]:
    """(model, drive mode, initial state x_t, v_t, y, y') of ``LumpedPlant``."""
    p = _values("LumpedPlant", lumped_plant_interface, given)
    truck = _truck(p, "mast_tip_mass_fraction", "natural_frequency", "damping_ratio")
    drive_mode = drive_mode_from_value(p["drive_mode"])
    source = p["mast_parameter_source"]
    if source == MAST_FROM_OPERATING_POINT:
        from .schedule import operating_point

        f_n, zeta = operating_point(p["fork_height"], p["payload_mass"])
        mast = LumpedMast.from_truck(truck.replace(natural_frequency=f_n, damping_ratio=zeta))
    elif source == MAST_FROM_MEASURED_FREQUENCY:
        mast = LumpedMast.from_truck(truck)
    elif source == MAST_FROM_STIFFNESS_AND_DAMPING:
        mast = LumpedMast(truck.lumped_tractor_mass, truck.tip_mass, p["stiffness"], p["damping"])
    else:
        raise ParameterError(
            f"mast_parameter_source = {source!r}: must be {MAST_FROM_MEASURED_FREQUENCY} "
            f"(natural_frequency, damping_ratio), {MAST_FROM_STIFFNESS_AND_DAMPING} "
            f"(stiffness, damping) or {MAST_FROM_OPERATING_POINT} (fork_height, payload_mass)"
        )
    initial = np.array(
        [
            0.0,
            check_finite("initial_tractor_velocity", p["initial_tractor_velocity"], "m/s"),
            check_finite("initial_deflection", p["initial_deflection"], "m"),
            check_finite("initial_deflection_rate", p["initial_deflection_rate"], "m/s"),
        ]
    )
    return mast, drive_mode, initial


def reach_plant_from_parameters(given: Mapping):
    """(model, drive mode, locked, initial state) of ``ReachPlant``.

    The lumped plant of the same parameters (:func:`plant_from_parameters`), its tip
    split by :meth:`mastsway.reach.ReachMast.from_lumped` with the reach mass
    ``reach_carriage_mass + payload_mass``; the initial state (x_t, v_t, y, y', s, s'),
    the last two 0 when the ram is locked.
    """
    from .interfaces import reach_plant_interface
    from .reach import ReachMast

    p = _values("ReachPlant", reach_plant_interface, given)
    lumped_names = set(_values("LumpedPlant", lumped_plant_interface, {}))
    mast, drive_mode, initial = plant_from_parameters(
        {k: v for k, v in p.items() if k in lumped_names}
    )
    locked = _source("ram_locked", p["ram_locked"], (0, 1)) == 1
    reach_mass = check_nonnegative("reach_carriage_mass", p["reach_carriage_mass"], "kg")
    model = ReachMast.from_lumped(mast, reach_mass + p["payload_mass"])
    stroke = (
        [0.0, 0.0]
        if locked
        else [
            check_finite("initial_stroke", p["initial_stroke"], "m"),
            check_finite("initial_stroke_rate", p["initial_stroke_rate"], "m/s"),
        ]
    )
    return model, drive_mode, locked, np.concatenate([initial, stroke])


def operator_from_parameters(given: Mapping) -> tuple[Manoeuvre | CommandTable, float]:
    """(command, vehicle mass kg) of ``Operator``.

    ``manoeuvre_source`` 0: the go-stop of the parameters (:class:`Manoeuvre`);
    1: ``manoeuvre_table`` (:class:`CommandTable`, checked row by row).
    """
    p = _values("Operator", operator_interface, given)
    vehicle_mass = check_positive("vehicle_mass", p.pop("vehicle_mass"), "kg")
    source = _source("manoeuvre_source", p.pop("manoeuvre_source"), (0, 1))
    table = p.pop("manoeuvre_table")
    if source == 1:
        return CommandTable.from_text(table), vehicle_mass
    return Manoeuvre(**p), vehicle_mass


def _source(name: str, value, allowed: tuple[int, ...]) -> int:
    if isinstance(value, bool) or value not in allowed:
        raise ParameterError(
            f"{name} = {value!r}: must be one of {', '.join(str(a) for a in allowed)}"
        )
    return int(value)


def designed_plant(p: Mapping) -> tuple[LumpedMast, DriveMode]:
    """The lumped plant a scheduled controller designs for, from its parameters.

    The truck's masses (``tractor_mass``, ``carriage_mass``, ``mast_mass``,
    ``mast_tip_mass_fraction``, ``payload_mass``), f_n and zeta of the
    schedule at (``fork_height``, ``payload_mass``), with f_n multiplied by
    1 + ``frequency_error`` (what a wrong frequency estimate does to a design).
    """
    from .schedule import operating_point

    error = check_finite("frequency_error", p["frequency_error"])
    lo, hi = FREQUENCY_ERROR_RANGE
    if not lo <= error <= hi:
        raise ParameterError(f"frequency_error = {error!r}: must lie in [{lo}, {hi}]")
    truck = _truck(p, "mast_tip_mass_fraction")
    f_n, zeta = operating_point(p["fork_height"], p["payload_mass"])
    mast = LumpedMast.from_truck(
        truck.replace(natural_frequency=f_n * (1.0 + error), damping_ratio=zeta)
    )
    mode = drive_mode_from_value(p["drive_mode"])
    omega, damping = sway_mode(mast, mode)
    if not (0.0 < omega < math.inf and math.isfinite(damping)):  # masses near 0 kg
        masses = ", ".join(
            f"{name} = {p[name]!r} kg"
            if name != "mast_tip_mass_fraction"
            else f"{name} = {p[name]!r}"
            for name in (
                "tractor_mass",
                "payload_mass",
                "carriage_mass",
                "mast_mass",
                "mast_tip_mass_fraction",
            )
        )
        raise ParameterError(
            f"{masses}: a sway mode of the plant designed for that is not finite "
            f"({omega!r} rad/s, damping ratio {damping!r})"
        )
    return mast, mode


def dashpot_configuration(given: Mapping) -> tuple[Dashpot, float, DashpotDesign]:
    """(dashpot, initial drive force N, its design) of ``Dashpot``.

    ``gain_source`` 1 takes the gain from :func:`mastsway.dashpot.best_gain`
    for ``design_lag_time_constant`` at the operating point
    (:func:`designed_plant`); ``force_limit_source`` 1 limits the force to
    ``acceleration_limit`` times the designed plant's tractor mass. The
    design's damping and pole are those of the linear loop with the gain in
    use and the design lag.
    """
    p = _values("Dashpot", dashpot_interface, given)
    gain_source = _source("gain_source", p["gain_source"], (GIVEN, SCHEDULED))
    limit_source = _source("force_limit_source", p["force_limit_source"], (GIVEN, SCHEDULED))
    design_lag = check_nonnegative("design_lag_time_constant", p["design_lag_time_constant"], "s")
    needs_plant = gain_source == SCHEDULED or limit_source == SCHEDULED
    mast, mode = designed_plant(p) if needs_plant else plant_from_parameters({})[:2]
    if gain_source == SCHEDULED:
        design = best_gain(mast, mode, design_lag)
        gain = design.gain
    else:
        gain = check_finite("gain", p["gain"], "N.s/m")
        zeta, w = oscillatory_damping(sway_poles(mast, mode, gain, design_lag))
        design = DashpotDesign(gain, zeta, w / (2.0 * np.pi))
    if limit_source == SCHEDULED:
        limit = (
            check_positive("acceleration_limit", p["acceleration_limit"], "m/s2")
            * mast.tractor_mass
        )
    else:
        limit = p["force_limit"]
    dashpot = Dashpot(gain, limit, p["lag_time_constant"])
    f0 = check_finite("initial_force", p["initial_force"], "N")
    return dashpot, min(max(f0, -dashpot.force_limit), dashpot.force_limit), design


def dashpot_return(given: Mapping) -> ImpulseReturn | None:
    """The impulse return of ``Dashpot`` (:class:`mastsway.dashpot.ImpulseReturn`), or
    None for ``return_frequency`` = 0 (off).

    Raises
    ------
    ParameterError
        For a ``return_frequency`` that is negative or not finite, naming it, and
        for an ``impulse_reference_source`` other than 0 or 1 or of 1 without a
        return.
    """
    p = _values("Dashpot", dashpot_interface, given)
    frequency = check_nonnegative("return_frequency", p["return_frequency"], "Hz")
    reference = p["impulse_reference_source"]
    if reference not in (0, 1):
        raise ParameterError(
            f"impulse_reference_source = {reference!r}: 0 (the velocity inputs) or 1 (the "
            "deflection input)"
        )
    if frequency == 0.0:
        if reference == 1:
            raise ParameterError(
                "impulse_reference_source = 1 with return_frequency = 0: there is no impulse "
                "return to count for (set return_frequency > 0, or the source to 0)"
            )
        return None
    return ImpulseReturn(frequency, deflection_reference=reference == 1)


def dashpot_from_parameters(given: Mapping) -> tuple[Dashpot, float]:
    """(dashpot, initial drive force N) of ``Dashpot`` (see :func:`dashpot_configuration`)."""
    dashpot, f0, _ = dashpot_configuration(given)
    return dashpot, f0


def proof_mass_from_parameters(given: Mapping) -> tuple[ProofMass, np.ndarray]:
    """(actuator, initial stroke and stroke rate) of ``ProofMassActuator``.

    ``design_source`` 1 tunes the absorber to the sway mode of the scheduled
    plant (:func:`designed_plant`) and, in full-state mode, designs the LQR
    gains for it (:func:`mastsway.proof_mass.lqr_gains`), as
    :func:`mastsway.interfaces.default_proof_mass` does for the seed default.
    """
    p = _values("ProofMassActuator", proof_mass_interface, given)
    rule = enum_from_value(TuningRule, "tuning_rule", p["tuning_rule"])
    control_mode = enum_from_value(ControlMode, "control_mode", p["control_mode"])
    source = _source("design_source", p["design_source"], (GIVEN, SCHEDULED))
    gains = (
        p["gain_deflection"],
        p["gain_deflection_rate"],
        p["gain_stroke"],
        p["gain_stroke_rate"],
    )
    target_f, modal = p["target_frequency"], p["target_modal_mass"]
    if source == SCHEDULED:
        mast, mode = designed_plant(p)
        target_f, modal = target_mode(mast, mode)
    if rule is TuningRule.GIVEN:
        kp, cp = p["spring_stiffness"], p["damper_coefficient"]
    else:
        kp, cp = tuned_spring_and_damper(rule, p["proof_mass"], modal, target_f)
    if source == SCHEDULED and control_mode is ControlMode.FULL_STATE:
        gains = lqr_gains(mast, mode, ProofMass(p["proof_mass"], kp, cp))
    pma = ProofMass(
        mass=p["proof_mass"],
        stiffness=kp,
        damping=cp,
        control_mode=control_mode,
        velocity_gain=p["velocity_gain"],
        state_gains=gains,
        force_limit=p["force_limit"],
        stroke_limit=p["stroke_limit"],
        restitution=p["restitution"],
    )
    s0 = check_finite("initial_stroke", p["initial_stroke"], "m")
    v0 = check_finite("initial_stroke_rate", p["initial_stroke_rate"], "m/s")
    if abs(s0) > pma.stroke_limit:
        raise ParameterError(
            f"initial_stroke = {s0!r} m: beyond stroke_limit = {pma.stroke_limit!r} m"
        )
    return pma, np.array([s0, v0])


def proof_mass_design(given: Mapping) -> tuple[float, float]:
    """(tuning target Hz, its modal mass kg) in use by ``ProofMassActuator``."""
    p = _values("ProofMassActuator", proof_mass_interface, given)
    if _source("design_source", p["design_source"], (GIVEN, SCHEDULED)) == SCHEDULED:
        return target_mode(*designed_plant(p))
    return p["target_frequency"], p["target_modal_mass"]


def input_shaper_timing(given: Mapping) -> int:
    """``input_timing`` of ``InputShaper`` (:data:`mastsway.interfaces.INPUT_AT_STEP_END`
    or ``INPUT_AT_STEP_START``), refused in one line naming it otherwise."""
    p = _values("InputShaper", input_shaper_interface, given)
    return _source("input_timing", p["input_timing"], (INPUT_AT_STEP_END, INPUT_AT_STEP_START))


def input_shaper_from_parameters(given: Mapping) -> tuple[ShaperType, Shaper, float, float]:
    """(type, continuous-time shaper, design frequency Hz, design damping ratio) of ``InputShaper``.

    ``tuning_source`` 0 tunes to ``frequency`` and ``damping_ratio``; 1 to the
    sway mode of the scheduled plant (:func:`designed_plant`); 2 to the
    closed-loop sway pole of the dashpot that :func:`dashpot_configuration`
    schedules for ``dashpot_lag_time_constant`` at the same point.
    """
    from .lumped import sway_mode

    p = _values("InputShaper", input_shaper_interface, given)
    kind = enum_from_value(ShaperType, "shaper_type", p["shaper_type"])
    source = _source(
        "tuning_source", p["tuning_source"], (GIVEN, SCHEDULED, SCHEDULED_DASHPOT_POLE)
    )
    if source == GIVEN:
        frequency = check_positive("frequency", p["frequency"], "Hz")
        zeta = check_nonnegative("damping_ratio", p["damping_ratio"])
    elif source == SCHEDULED:
        omega, zeta = sway_mode(*designed_plant(p))
        frequency = omega / (2.0 * np.pi)
    else:
        design = best_gain(
            *designed_plant(p),
            check_nonnegative("dashpot_lag_time_constant", p["dashpot_lag_time_constant"], "s"),
        )
        frequency, zeta = design.pole_frequency, design.damping_ratio
    tolerance = check_finite("vibration_tolerance", p["vibration_tolerance"])
    check_finite("initial_command_acceleration", p["initial_command_acceleration"], "m/s2")
    check_finite("initial_command_force", p["initial_command_force"], "N")
    return kind, design_shaper(kind, frequency, zeta, tolerance), frequency, zeta


def operating_point_parameters(point: OperatingPoint | None = None) -> dict[str, dict]:
    """FMU parameter values that follow an operating point, by model identifier.

    ``point`` None is the seed default (Table A1 and script). For an
    operating point (from :mod:`mastsway.schedule`, e.g. a Table A2 row): the
    load on the forks and the point's f_n and zeta (lumped plant);
    the load, the fork height and the root stiffness calibrated to f_n
    (continuous plant); the
    truck's total mass (operator), and for the proof-mass actuator the
    clamped sway mode it is tuned to and LQR gains designed for that plant
    (:func:`mastsway.interfaces.default_proof_mass`); the fork height and
    load for the controllers and the shaper that follow the schedule
    themselves (``gain_source``, ``design_source``, ``tuning_source`` = 1), and the
    reach plant's as the lumped plant's (its tip split by the same load).
    """
    # Copies: the values are cached (a root-spring calibration and an LQR
    # design per point) and callers may change what they get.
    return {model: dict(values) for model, values in _point_parameters(point).items()}


@lru_cache(maxsize=256)
def _point_parameters(point: OperatingPoint | None) -> dict[str, dict]:
    from .continuous import calibrate_root_stiffness
    from .parameters import SEED_DEFAULT_CONDITION

    truck = TruckParameters() if point is None else point.truck()
    pma, f0, modal = default_proof_mass(truck)
    gains = pma.state_gains
    where = SEED_DEFAULT_CONDITION if point is None else point
    # what a scheduled controller or shaper needs to follow the point
    follow = {"fork_height": where.fork_height, "payload_mass": truck.payload_mass}
    return {
        "LumpedPlant": {
            "payload_mass": truck.payload_mass,
            "natural_frequency": truck.natural_frequency,
            "damping_ratio": truck.damping_ratio,
        },
        "ContinuousPlant": {
            "payload_mass": truck.payload_mass,
            "fork_height": where.fork_height,
            "root_stiffness": calibrate_root_stiffness(where, truck),
            "damping_ratio": truck.damping_ratio,
        },
        "Operator": {"vehicle_mass": truck.total_mass},
        "Dashpot": dict(follow),
        "ProofMassActuator": {
            "target_frequency": f0,
            "target_modal_mass": modal,
            "gain_deflection": gains[0],
            "gain_deflection_rate": gains[1],
            "gain_stroke": gains[2],
            "gain_stroke_rate": gains[3],
            **follow,
        },
        "InputShaper": dict(follow),
        "SwayObserver": dict(follow),
        # the reach plant: the lumped plant's mast, its tip split by the load
        "ReachPlant": {
            "payload_mass": truck.payload_mass,
            "natural_frequency": truck.natural_frequency,
            "damping_ratio": truck.damping_ratio,
        },
        "ReachLqg": dict(follow),
    }


def parameter_sets(points: Iterable[OperatingPoint] | None = None) -> dict[str, dict[str, dict]]:
    """Every named parameter set: ``seed_default`` and one per operating point.

    ``points`` defaults to the schedule at Table A2's rows
    (:func:`mastsway.schedule.table_a2_points`, equal to the table); pass a
    grid from :func:`mastsway.schedule.operating_points` for more. A point
    repeated (same fork height and load) is kept once.

    Raises
    ------
    ParameterError
        If two different points have the same name (names round to whole
        inches and pounds).
    """
    from .schedule import table_a2_points

    sets = {"seed_default": operating_point_parameters(None)}
    seen: dict[str, OperatingPoint] = {}
    for point in table_a2_points() if points is None else points:
        other = seen.setdefault(point.name, point)
        if other is not point:
            if (
                abs(other.fork_height - point.fork_height) > 1e-9
                or abs(other.load - point.load) > 1e-9
            ):
                raise ParameterError(
                    f"operating point {point.name}: fork height "
                    f"{point.fork_height!r} m and load {point.load!r} kg "
                    f"repeat the name of {other.fork_height!r} m, "
                    f"{other.load!r} kg"
                )
            continue
        sets[point.name] = operating_point_parameters(point)
    return sets


def continuous_plant_from_parameters(given: Mapping):
    """(mast, drive mode, initial state) of ``ContinuousPlant``."""
    from .continuous import cantilever_modes, reach_truck_mast
    from .interfaces import continuous_plant_interface

    p = _values("ContinuousPlant", continuous_plant_interface, given)
    truck = _truck(p)
    if float(p["n_modes"]) != int(p["n_modes"]):
        raise ParameterError(f"n_modes = {p['n_modes']!r}: must be an integer")
    source = p["mast_parameter_source"]
    if source == MAST_FROM_OPERATING_POINT:
        from .continuous import calibrate_root_stiffness
        from .schedule import point

        where = point(p["fork_height"], p["payload_mass"])
        root_stiffness = calibrate_root_stiffness(
            where,
            truck,
            int(p["n_modes"]),
            check_nonnegative("carriage_rotary_inertia", p["carriage_rotary_inertia"], "kg.m2"),
        )
        damping_ratio = where.damping_ratio
    elif source in (MAST_FROM_MEASURED_FREQUENCY, MAST_FROM_STIFFNESS_AND_DAMPING):
        # no f_n parameter here: both mean the root spring and damping as given
        root_stiffness, damping_ratio = p["root_stiffness"], p["damping_ratio"]
    else:
        raise ParameterError(
            f"mast_parameter_source = {source!r}: the continuous plant takes "
            f"{MAST_FROM_MEASURED_FREQUENCY} or {MAST_FROM_STIFFNESS_AND_DAMPING} "
            f"(root_stiffness, damping_ratio) or {MAST_FROM_OPERATING_POINT} (schedule at "
            "fork_height, payload_mass)"
        )
    mast = reach_truck_mast(
        p["fork_height"],
        p["payload_mass"],
        truck,
        root_stiffness=root_stiffness,
        damping_ratio=check_nonnegative("damping_ratio", damping_ratio),
        n_modes=int(p["n_modes"]),
        carriage_rotary_inertia=p["carriage_rotary_inertia"],
    )
    drive_mode = drive_mode_from_value(p["drive_mode"])
    y0 = check_finite("initial_deflection", p["initial_deflection"], "m")
    v0 = check_finite("initial_tractor_velocity", p["initial_tractor_velocity"], "m/s")
    ne = mast.n_modes + (0 if mast.clamped_root else 1)
    state = np.zeros(2 + 2 * ne)
    state[1] = v0
    # Mode 1 shape: phi_1(1) = 2 at the tip.
    phi_tip = float(cantilever_modes(1, np.array([1.0]))[0][0, 0])
    state[2 + ne - mast.n_modes] = y0 / phi_tip
    return mast, drive_mode, state


# --- the truck's own hardware (mastsway.drive, mastsway.sensors, mastsway.observer) ---
def traction_drive_from_parameters(given: Mapping):
    """(drive, driven mass kg) of ``TractionDrive``."""
    from .drive import TractionDrive
    from .interfaces import traction_drive_interface

    p = _values("TractionDrive", traction_drive_interface, given)
    drive = _fields(TractionDrive, p, order="drive_order")
    return drive, check_positive("driven_mass", p["driven_mass"], "kg")


def _root_of_psd(name: str, value) -> float:
    return math.sqrt(check_nonnegative(name, value))


def accelerometer_from_parameters(given: Mapping):
    """The :class:`mastsway.sensors.Accelerometer` of ``Accelerometer``."""
    from .interfaces import accelerometer_interface
    from .sensors import Accelerometer

    p = _values("Accelerometer", accelerometer_interface, given)
    return _fields(
        Accelerometer,
        {
            **p,  # the densities as given, the physics' as their roots
            "noise_density": _root_of_psd("noise_psd", p["noise_psd"]),
            "bias_drift": _root_of_psd("bias_drift_psd", p["bias_drift_psd"]),
        },
    )


def wheel_encoder_from_parameters(given: Mapping):
    """The :class:`mastsway.sensors.WheelEncoder` of ``WheelEncoder``."""
    from .interfaces import wheel_encoder_interface
    from .sensors import WheelEncoder

    p = _values("WheelEncoder", wheel_encoder_interface, given)
    return _fields(WheelEncoder, p)


#: The smallest standard deviation of a noise the SwayObserver's filter takes (a
#: variance of 1e-24 in SI units): anything finer is nothing next to the covariance of
#: the truck's state (1e-6 at the start) in double precision, and a measurement
#: without noise makes the filter's matrices singular (a non-finite estimate mid-run).
MIN_NOISE = 1e-12


def _bias_drift(p: Mapping) -> float:
    """The accelerometer's bias drift density, m/s^2/sqrt(s), from a filter's
    ``accelerometer_bias_drift_psd`` (0: a constant bias)."""
    return math.sqrt(
        _noise(
            "accelerometer_bias_drift_psd",
            p["accelerometer_bias_drift_psd"],
            "m2/s5",
            psd=True,
            zero=True,
        )
    )


def _noise(name: str, value, unit: str, psd: bool = False, zero: bool = False) -> float:
    """A noise parameter of the SwayObserver (a standard deviation, or with ``psd`` a
    power spectral density): > 0 (or 0 with ``zero``), and not below
    :data:`MIN_NOISE` (its square with ``psd``)."""
    value = (check_nonnegative if zero else check_positive)(name, value, unit)
    smallest = MIN_NOISE**2 if psd else MIN_NOISE
    if value != 0.0 and value < smallest:
        raise ParameterError(
            f"{name} = {value!r} {unit}: below {smallest!r} {unit}, a noise the filter's "
            "arithmetic cannot tell from none" + (" (0 turns it off)" if zero else "")
        )
    return value


#: The SwayObserver's parameters its LQR gain and its filter's model depend on.
_FEEDBACK_PARAMETERS = (
    "design_lag_time_constant",
    "effort_weight",
    "position_weight",
    "velocity_weight",
    "deflection_weight",
)
_FILTER_PARAMETERS = (
    "design_lag_time_constant",
    "accelerometer_noise",
    "accelerometer_bias_drift_psd",
    "encoder_resolution",
    "encoder_noise_factor",
    "drive_noise_psd",
    "sway_noise_psd",
    "accelerometer_delay",
    "encoder_delay",
    "delivered_acceleration_noise",
    "sample_age_source",
    "accelerometer_filter_time_constant",
)


def _age_source(value) -> int:
    """``sample_age_source``: 0 (fixed ages) or 1 (learnt from the sample times)."""
    from .observer import AGES_FIXED, AGES_FROM_SAMPLE_TIMES

    if value not in (AGES_FIXED, AGES_FROM_SAMPLE_TIMES):
        raise ParameterError(
            f"sample_age_source = {value!r}: 0 (accelerometer_delay and encoder_delay) or 1 "
            "(learnt from the sensors' sample_time)"
        )
    return int(value)


def sway_observer_from_parameters(given: Mapping):
    """(design, stuck time s, initial bias, its std, f_n Hz, zeta, outlier settings,
    own feedback) of ``SwayObserver``; the outlier settings are (threshold, samples of
    a bias jump), own feedback whether ``feedback_source`` is 1 (its LQG correction).

    The sway mode is the schedule's at (``fork_height``, ``payload_mass``) times
    1 + ``frequency_error`` (:func:`designed_plant`), clamped base: the observer
    models an acceleration-driven truck (``drive_mode`` must be 1).
    """
    from .interfaces import sway_observer_interface
    from .observer import ObserverDesign

    p = _values("SwayObserver", sway_observer_interface, given)
    mast, mode = designed_plant(p)
    if mode != DriveMode.ACCELERATION:
        raise ParameterError(
            f"drive_mode = {p['drive_mode']!r}: the observer models the drive "
            "(TractionDrive), which prescribes the acceleration: drive_mode must be 1"
        )
    omega, zeta = sway_mode(mast, mode)
    design = ObserverDesign(
        omega=omega,
        zeta=zeta,
        lag=p["design_lag_time_constant"],
        accelerometer_noise=_noise("accelerometer_noise", p["accelerometer_noise"], "m/s2"),
        encoder_resolution=p["encoder_resolution"],
        bias_drift=_bias_drift(p),
        # > 0: the filter's process noise (named as the parameter, not its root)
        drive_noise=math.sqrt(_noise("drive_noise_psd", p["drive_noise_psd"], "m2/s5", psd=True)),
        sway_noise=math.sqrt(_noise("sway_noise_psd", p["sway_noise_psd"], "m2/s3", psd=True)),
        effort_weight=p["effort_weight"],
        position_weight=check_nonnegative("position_weight", p["position_weight"]),
        velocity_weight=check_nonnegative("velocity_weight", p["velocity_weight"]),
        encoder_noise_factor=check_positive("encoder_noise_factor", p["encoder_noise_factor"]),
        accelerometer_delay=check_finite("accelerometer_delay", p["accelerometer_delay"], "s"),
        encoder_delay=check_finite("encoder_delay", p["encoder_delay"], "s"),
        deflection_weight=check_nonnegative("deflection_weight", p["deflection_weight"]),
        delivered_noise=_noise(
            "delivered_acceleration_noise", p["delivered_acceleration_noise"], "m/s2"
        ),
        sample_age_source=_age_source(p["sample_age_source"]),
        accelerometer_filter_time_constant=check_nonnegative(
            "accelerometer_filter_time_constant", p["accelerometer_filter_time_constant"], "s"
        ),
    )
    encoder_std = design.encoder_noise_factor * design.encoder_resolution / math.sqrt(12.0)
    if design.encoder_resolution > 0.0 and not encoder_std >= MIN_NOISE:
        raise ParameterError(
            f"encoder_resolution = {p['encoder_resolution']!r} m, encoder_noise_factor = "
            f"{p['encoder_noise_factor']!r}: an encoder noise of {encoder_std!r} m, below "
            f"{MIN_NOISE!r} m, is none to the filter's arithmetic and makes it singular"
        )
    # values each in range can still fail in floating point together: refused here,
    # naming them, not mid-run (the model over the DefaultExperiment's step; another
    # step is checked at the first step)
    for names, check in (
        (_FEEDBACK_PARAMETERS, design.checked_feedback_gain),
        (
            _FILTER_PARAMETERS,
            lambda: design.checked_models(sway_observer_interface().default_experiment[2]),
        ),
    ):
        try:
            check()
        except NumericalError as error:
            values = ", ".join(f"{name} = {p[name]!r}" for name in names)
            raise ParameterError(
                f"{values} (sway mode {omega / (2.0 * math.pi)!r} Hz, damping ratio "
                f"{zeta!r}): {error}"
            ) from None
    bias0 = check_finite("initial_bias", p["initial_bias"], "m/s2")
    bias_std = _noise("initial_bias_std", p["initial_bias_std"], "m/s2")
    outliers = (p["outlier_threshold"], p["bias_jump_samples"])
    if p["feedback_source"] not in (0, 1):
        raise ParameterError(
            f"feedback_source = {p['feedback_source']!r}: 1 (its LQG correction) or 0 (none: "
            "an estimator for another controller)"
        )
    return (
        design,
        p["stuck_detection_time"],
        bias0,
        bias_std,
        omega / (2.0 * math.pi),
        zeta,
        outliers,
        p["feedback_source"] == 1,
    )


def reach_ram_from_parameters(given: Mapping):
    """The :class:`mastsway.reach_ram.ReachRam` of ``ReachRam``."""
    from .interfaces import reach_ram_interface
    from .reach_ram import ReachRam

    return _fields(ReachRam, _values("ReachRam", reach_ram_interface, given))


def reach_lqg_from_parameters(given: Mapping):
    """(design, initial bias m/s^2, sample_delay, command_timing, f_n Hz, zeta) of
    ``ReachLqg``.

    The plant designed for: the lumped plant of :func:`designed_plant` (the schedule at
    ``fork_height`` and ``payload_mass``, f_n times 1 + ``frequency_error``) split as the
    ReachPlant splits it (``reach_carriage_mass`` + ``payload_mass`` on the reach
    carriage); the ram from its parameters of the ReachRam's names (valve order 1). The
    design's filter and feedback are computed here at the default step, so that values
    that fail in floating point are refused now, naming them.
    """
    from .interfaces import reach_lqg_interface
    from .reach import ReachMast
    from .reach_lqg import ReachLqgDesign, check_design
    from .reach_ram import ReachRam

    p = _values("ReachLqg", reach_lqg_interface, given)
    mast, mode = designed_plant(p)
    if mode != DriveMode.ACCELERATION:
        raise ParameterError(
            f"drive_mode = {p['drive_mode']!r}: the design takes the tractor's acceleration "
            "from the drive (TractionDrive): drive_mode must be 1"
        )
    reach_mass = check_nonnegative("reach_carriage_mass", p["reach_carriage_mass"], "kg")
    reach = ReachMast.from_lumped(mast, reach_mass + p["payload_mass"])
    ram = ReachRam(
        piston_area=p["piston_area"],
        max_flow=p["max_flow"],
        valve_time_constant=p["valve_time_constant"],
        oil_stiffness=p["oil_stiffness"],
        ram_damping=p["ram_damping"],
    )
    resolution = check_nonnegative("position_resolution", p["position_resolution"], "m")
    stroke_std = math.sqrt(
        check_nonnegative("position_noise", p["position_noise"], "m") ** 2 + resolution**2 / 12.0
    )
    if not stroke_std >= MIN_NOISE:
        raise ParameterError(
            f"position_noise = {p['position_noise']!r} m, position_resolution = "
            f"{p['position_resolution']!r} m: a stroke sensor without noise or rounding "
            "makes the filter singular"
        )
    design = ReachLqgDesign(
        mast=reach,
        ram=ram,
        effort_weight=check_positive("effort_weight", p["effort_weight"]),
        stroke_weight=check_positive("stroke_weight", p["stroke_weight"]),
        accelerometer_noise=_noise("accelerometer_noise", p["accelerometer_noise"], "m/s2"),
        bias_drift=_bias_drift(p),
        stroke_noise=stroke_std,
        sway_noise=math.sqrt(_noise("sway_noise_psd", p["sway_noise_psd"], "m2/s3", psd=True)),
        flow_noise=math.sqrt(_noise("flow_noise_psd", p["flow_noise_psd"], "m2/s3", psd=True)),
        initial_bias_std=_noise("initial_bias_std", p["initial_bias_std"], "m/s2", zero=True),
        force_hold=_source("force_hold", p["force_hold"], (0, 1)) == 1,
        accelerometer_bandwidth=check_positive(
            "accelerometer_bandwidth", p["accelerometer_bandwidth"], "Hz"
        ),
        feedback_law=_source("feedback_law", p["feedback_law"], (0, 1)),
        force_bandwidth=check_positive("force_loop_bandwidth", p["force_loop_bandwidth"], "Hz"),
    )
    check_design(design, reach_lqg_interface().default_experiment[2])
    omega, zeta = sway_mode(reach.locked(), mode)
    return (
        design,
        check_finite("initial_bias", p["initial_bias"], "m/s2"),
        _source("sample_delay", p["sample_delay"], (0, 1)),
        _source("command_timing", p["command_timing"], (0, 1)),
        omega / (2.0 * math.pi),
        zeta,
    )
