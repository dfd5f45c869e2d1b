"""The one source of truth for the truck's parameters.

Every FMU default, every SSP parameter set, every test reference and every
benchmark reads its numbers from here. Values are SI; each field says where
its number comes from in the seed document (``shared/seed``, a 2013 Cornell
report on the Raymond reach truck):

* **Table A1** ("Summary of inputs used for Matlab code"): masses, second
  moments of area, the bottom telescope length, Young's modulus, and the
  default natural frequency and damping ratio.
* **The seed's Matlab script**: the middle and top telescope lengths
  (106.5 in each, absent from Table A1) and the 115 kg added to the carriage.
* **Table A2** (measurements by F. Goncalves): natural frequency and damping
  ratio at 12 fork heights and loads, see :data:`TABLE_A2`.

Examples
--------
>>> from mastsway.parameters import TruckParameters
>>> p = TruckParameters()
>>> round(p.tip_mass, 2)
1404.56
>>> p.replace(payload_mass=0.0).payload_mass
0.0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from .units import hz_to_rad_per_s, in4_to_m4, in_to_m, kg_to_lb, lb_to_kg, m_to_in


class ParameterError(ValueError):
    """A parameter value that the model cannot use.

    The message always names the parameter and the offending value, so that
    an FMU can pass it on verbatim to the importing tool's log.
    """


class NumericalError(ParameterError):
    """Parameter values that are each valid, for which a computation of the model fails
    in floating point (an overflow, a matrix exponential or a Riccati equation that
    does not converge). The message says what failed; the caller, who knows the
    parameters' names, names them (:func:`numerically`)."""


def numerically(what: str, function, *args):
    """``function(*args)``, with numpy's overflow, invalid-value and division errors
    and every warning raised as errors, and each array or number of the result
    checked finite.

    A value inside a parameter's declared range can still make a model's numbers
    overflow; such a value is refused where the model is built, never met mid-run or
    as a warning printed on stderr.

    Raises
    ------
    NumericalError
        ``"{what} fails (the reason)"``.
    """
    import warnings

    import numpy as np

    try:
        with warnings.catch_warnings(), np.errstate(over="raise", invalid="raise", divide="raise"):
            warnings.simplefilter("error")
            result = function(*args)
    except ParameterError:
        raise
    except (ArithmeticError, ValueError, Warning, np.linalg.LinAlgError) as error:
        reason = " ".join(str(error).split()) or type(error).__name__
        raise NumericalError(f"{what} fails ({type(error).__name__}: {reason})") from None
    if not _finite(result):
        raise NumericalError(f"{what} fails (a result that is not finite)")
    return result


def _finite(result) -> bool:
    """Every number of ``result`` (an array, a number, or tuples of them) finite."""
    import numpy as np

    if isinstance(result, tuple):
        return all(_finite(part) for part in result)
    return bool(np.all(np.isfinite(result)))


def check_positive(name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float if it is finite and > 0, else raise.

    Raises
    ------
    ParameterError
        Naming ``name`` and ``value``.
    """
    return _check(name, value, unit, lambda v: v > 0.0, "a finite number > 0")


def check_nonnegative(name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float if it is finite and >= 0, else raise."""
    return _check(name, value, unit, lambda v: v >= 0.0, "a finite number >= 0")


def check_finite(name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float if it is finite, else raise."""
    return _check(name, value, unit, lambda v: True, "a finite number")


def check_fraction(name: str, value: float) -> float:
    """Return ``value`` if it is finite and in the closed interval [0, 1]."""
    return _check(name, value, "1", lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")


def enum_from_value(enum_type, name: str, value):
    """Convert an FMU parameter value to ``enum_type`` or raise ParameterError."""
    try:
        return enum_type(int(value))
    except (TypeError, ValueError, OverflowError):
        allowed = ", ".join(f"{m.value} ({m.name.lower()})" for m in enum_type)
        raise ParameterError(f"{name} = {value!r}: must be one of {allowed}") from None


def _check(name, value, unit, condition, requirement) -> float:
    try:
        if isinstance(value, (str, bytes, bool)):  # float("6"), float(True) would pass
            raise TypeError
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} = {value!r}: must be {requirement}") from None
    if not math.isfinite(v) or not condition(v):
        suffix = f" {unit}" if unit and unit != "1" else ""
        # the float, so that a numpy scalar reads 4.0, not np.float64(4.0)
        raise ParameterError(f"{name} = {v!r}{suffix}: must be {requirement}")
    return v


@dataclass(frozen=True)
class TruckParameters:
    """Physical parameters of the reach truck, in SI units.

    The defaults are the seed's default condition: fork height 360 in, load
    1500 lb (Table A1 and the seed's script).

    Parameters
    ----------
    tractor_mass : float
        Tractor (chassis, battery, drive) mass, kg. Table A1: 4000 lb.
    payload_mass : float
        Load on the forks, kg. Table A1: 1500 lb.
    carriage_mass : float
        Carriage mass, kg. Table A1 gives 1088 lb; the seed's script adds
        115 kg (presumably forks and reach mechanism). The script's value is
        kept so that the seed's Table 1 is reproduced.
    mast_mass : float
        Mass of the telescoping mast, kg. Table A1: 765 lb.
    mast_tip_mass_fraction : float
        Fraction of the mast mass lumped at the tip in the two-mass model;
        the rest moves with the tractor. The seed uses 1/3; Rayleigh's
        energy argument for a uniform cantilever gives 33/140 (about 0.236).
    telescope_second_moments : tuple of float
        Second moments of area of the bottom, middle and top telescope, m^4.
        Table A1: 93, 70.67 and 55.8 in^4.
    telescope_lengths : tuple of float
        Lengths of the bottom, middle and top telescope, m. Table A1 gives
        153 in for the bottom one; the script uses 106.5 in for the others.
    youngs_modulus : float
        Young's modulus of the mast steel, Pa. Table A1: 200 GPa.
    natural_frequency : float
        Measured first natural frequency of the mast sway, Hz, on a braked
        truck (clamped base). Table A1 / Table A2 default row: 0.5812 Hz.
    damping_ratio : float
        Measured damping ratio of that mode, 1. Table A1: 0.0239.
    """

    tractor_mass: float = lb_to_kg(4000.0)
    payload_mass: float = lb_to_kg(1500.0)
    carriage_mass: float = lb_to_kg(1088.0) + 115.0
    mast_mass: float = lb_to_kg(765.0)
    mast_tip_mass_fraction: float = 1.0 / 3.0
    telescope_second_moments: tuple[float, float, float] = field(
        default=(in4_to_m4(93.0), in4_to_m4(70.67), in4_to_m4(55.8))
    )
    telescope_lengths: tuple[float, float, float] = field(
        default=(in_to_m(153.0), in_to_m(106.5), in_to_m(106.5))
    )
    youngs_modulus: float = 200e9
    natural_frequency: float = 0.5812
    damping_ratio: float = 0.0239

    def __post_init__(self):
        check_positive("tractor_mass", self.tractor_mass, "kg")
        check_nonnegative("payload_mass", self.payload_mass, "kg")
        check_nonnegative("carriage_mass", self.carriage_mass, "kg")
        check_nonnegative("mast_mass", self.mast_mass, "kg")
        check_fraction("mast_tip_mass_fraction", self.mast_tip_mass_fraction)
        check_positive("youngs_modulus", self.youngs_modulus, "Pa")
        check_positive("natural_frequency", self.natural_frequency, "Hz")
        check_nonnegative("damping_ratio", self.damping_ratio)
        for i, (second_moment, length) in enumerate(
            zip(self.telescope_second_moments, self.telescope_lengths, strict=True)
        ):
            check_positive(f"telescope_second_moments[{i}]", second_moment, "m4")
            check_positive(f"telescope_lengths[{i}]", length, "m")
        if self.tip_mass <= 0.0:
            raise ParameterError(
                f"tip_mass = {self.tip_mass!r} kg: payload_mass = {self.payload_mass!r} kg, "
                f"carriage_mass = {self.carriage_mass!r} kg and the tip share of "
                f"mast_mass = {self.mast_mass!r} kg (mast_tip_mass_fraction = "
                f"{self.mast_tip_mass_fraction!r}) leave the mast tip no mass"
            )

    # Derived quantities: properties, so they can never disagree with the fields.
    @property
    def tip_mass(self) -> float:
        """Effective mass at the mast tip, kg: payload + carriage + f * mast."""
        return self.payload_mass + self.carriage_mass + self.mast_tip_mass_fraction * self.mast_mass

    @property
    def lumped_tractor_mass(self) -> float:
        """Mass moving with the tractor, kg: tractor + (1 - f) * mast.

        The part of the mast not lumped at the tip moves with the tractor, so
        the two lumped masses add up to :attr:`total_mass` and the model's
        momentum is the truck's momentum.
        """
        return self.tractor_mass + (1.0 - self.mast_tip_mass_fraction) * self.mast_mass

    @property
    def total_mass(self) -> float:
        """Mass of the whole truck with its load, kg."""
        return self.tractor_mass + self.payload_mass + self.carriage_mass + self.mast_mass

    @property
    def natural_angular_frequency(self) -> float:
        """Measured natural frequency as an angular frequency, rad/s."""
        return hz_to_rad_per_s(self.natural_frequency)

    def replace(self, **changes) -> TruckParameters:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class OperatingPoint:
    """One measured condition of the seed's Table A2.

    Parameters
    ----------
    fork_height : float
        Fork height, m (Table A2 gives inches).
    load : float
        Load on the forks, kg (Table A2 gives pounds).
    natural_frequency : float
        Measured natural frequency, Hz. (Table A2's column head says
        omega_n but its unit, and the value the script uses, are Hz.)
    damping_ratio : float
        Measured damping ratio, 1.
    """

    fork_height: float
    load: float
    natural_frequency: float
    damping_ratio: float

    @property
    def name(self) -> str:
        """A stable identifier such as ``h360in_load1500lb``."""
        return f"h{round(m_to_in(self.fork_height)):d}in_load{round(kg_to_lb(self.load)):d}lb"

    def truck(self, base: TruckParameters | None = None) -> TruckParameters:
        """The truck at this condition: the load and the measured f_n and zeta."""
        base = TruckParameters() if base is None else base
        return base.replace(
            payload_mass=self.load,
            natural_frequency=self.natural_frequency,
            damping_ratio=self.damping_ratio,
        )


def _row(height_in, load_lb, f_hz, zeta) -> OperatingPoint:
    return OperatingPoint(in_to_m(height_in), lb_to_kg(load_lb), f_hz, zeta)


#: Seed Table A2: (fork height in, load lb, natural frequency Hz, damping ratio).
TABLE_A2: tuple[OperatingPoint, ...] = (
    _row(360, 0, 0.616, 0.0329),
    _row(360, 750, 0.626, 0.0283),
    _row(360, 1500, 0.5812, 0.0239),
    _row(300, 0, 1.0055, 0.0299),
    _row(300, 750, 0.8582, 0.0287),
    _row(300, 1500, 0.7925, 0.0378),
    _row(240, 0, 1.4448, 0.0363),
    _row(240, 1500, 1.0814, 0.0577),
    _row(240, 3000, 0.8836, 0.0573),
    _row(180, 0, 1.8701, 0.1497),
    _row(180, 1500, 1.4652, 0.0629),
    _row(180, 3000, 1.2750, 0.0500),
)

#: The seed's default condition (360 in, 1500 lb), the third row of Table A2.
SEED_DEFAULT_CONDITION: OperatingPoint = TABLE_A2[2]
