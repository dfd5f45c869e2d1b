"""Unit conversions to SI.

Everything inside :mod:`mastsway` is SI (kg, m, s, N, Pa, rad/s). Values that
the seed document gives in US units enter through these helpers, so that every
conversion factor is written once.

The pound factor is the seed script's ``0.45359`` kg/lb rather than the exact
international value 0.45359237 kg/lb: the relative difference (5e-6) is far
below the three significant figures of the seed's Table 1, and keeping the
seed's factor lets its figures be reproduced digit for digit.
"""

from __future__ import annotations

import math
import re

#: kilograms per pound (avoirdupois), the factor used by the seed's script
KG_PER_LB: float = 0.45359
#: metres per inch (exact by definition)
M_PER_IN: float = 0.0254


def lb_to_kg(mass_lb: float) -> float:
    """Convert a mass in pounds to kilograms (seed factor 0.45359 kg/lb)."""
    return mass_lb * KG_PER_LB


def kg_to_lb(mass_kg: float) -> float:
    """Convert a mass in kilograms to pounds (seed factor 0.45359 kg/lb)."""
    return mass_kg / KG_PER_LB


def in_to_m(length_in: float) -> float:
    """Convert a length in inches to metres."""
    return length_in * M_PER_IN


def m_to_in(length_m: float) -> float:
    """Convert a length in metres to inches."""
    return length_m / M_PER_IN


def in4_to_m4(second_moment_in4: float) -> float:
    """Convert a second moment of area from in^4 to m^4."""
    return second_moment_in4 * M_PER_IN**4


def hz_to_rad_per_s(frequency_hz: float) -> float:
    """Convert a frequency in Hz to an angular frequency in rad/s (w = 2 pi f)."""
    return 2.0 * math.pi * frequency_hz


def rad_per_s_to_hz(angular_frequency: float) -> float:
    """Convert an angular frequency in rad/s to a frequency in Hz (f = w / 2 pi)."""
    return angular_frequency / (2.0 * math.pi)


#: A plain decimal number in ASCII: an optional sign, digits with an optional
#: decimal point (or a point and digits), an optional exponent. No underscores
#: (Python's ``float("1_0")`` is 10), no other scripts' digits, no ``nan``/``inf``.
DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)


def parse_decimal(text: str) -> float:
    """``text`` (spaces and tabs around it allowed) as a finite float, strictly.

    Raises
    ------
    ValueError
        If ``text`` is not a plain decimal number (:data:`DECIMAL`) or is out of
        the range of a double.

    Examples
    --------
    >>> parse_decimal(" -2.5e-1 ")
    -0.25
    >>> parse_decimal("1_0")
    Traceback (most recent call last):
    ...
    ValueError: '1_0' is not a plain decimal number
    """
    stripped = text.strip(" \t") if isinstance(text, str) else None
    if stripped is None or DECIMAL.fullmatch(stripped) is None:
        raise ValueError(f"{text!r} is not a plain decimal number")
    value = float(stripped)
    if not math.isfinite(value):
        raise ValueError(f"{text!r} is out of the range of a double")
    return value
