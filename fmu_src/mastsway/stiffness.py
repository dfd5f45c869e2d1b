"""Mast stiffness and damping: from geometry, and identified from measurements.

Two routes lead to the lumped mast spring (seed, "Effective Stiffness and
Damping Calculations" and Table 1):

* **Geometry.** Each telescope is a cantilever of length L with a tip load;
  its tip stiffness is

  .. math:: k_i = \\frac{3 E I_i}{L_i^3}

  (the seed's text prints the reciprocal, L^3 / 3EI; its script is right).
  The three telescopes in series give

  .. math:: \\frac{1}{k_{geom}} = \\sum_i \\frac{1}{k_i}.

* **Identification.** A measured natural frequency w_n and damping ratio
  zeta of the mast on a braked truck (clamped base) give, for the effective
  tip mass m,

  .. math:: k = m \\omega_n^2, \\qquad c = 2 m \\zeta \\omega_n.

The geometric stiffness is about ten times the identified one (the natural
frequency about 3.2 times): the beam model misses the compliance of the
loading legs, the mast root and the rollers between the telescopes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .parameters import TruckParameters, check_nonnegative, check_positive


def cantilever_tip_stiffness(youngs_modulus: float, second_moment: float, length: float) -> float:
    """Tip stiffness of a uniform cantilever under a tip load, N/m.

    .. math:: k = 3 E I / L^3

    Parameters
    ----------
    youngs_modulus : float
        E, Pa.
    second_moment : float
        I, m^4.
    length : float
        L, m.
    """
    check_positive("youngs_modulus", youngs_modulus, "Pa")
    check_positive("second_moment", second_moment, "m4")
    check_positive("length", length, "m")
    return 3.0 * youngs_modulus * second_moment / length**3


def series_stiffness(stiffnesses: Sequence[float]) -> float:
    """Stiffness of springs in series, N/m: 1 / sum(1 / k_i)."""
    if len(stiffnesses) == 0:
        raise ValueError("series_stiffness needs at least one stiffness")
    for i, k in enumerate(stiffnesses):
        check_positive(f"stiffnesses[{i}]", k, "N/m")
    return 1.0 / math.fsum(1.0 / k for k in stiffnesses)


def telescope_stiffnesses(truck: TruckParameters) -> tuple[float, ...]:
    """Tip stiffness 3EI/L^3 of each telescope (bottom, middle, top), N/m."""
    return tuple(
        cantilever_tip_stiffness(truck.youngs_modulus, second_moment, length)
        for second_moment, length in zip(
            truck.telescope_second_moments, truck.telescope_lengths, strict=True
        )
    )


def geometric_stiffness(truck: TruckParameters) -> float:
    """Mast stiffness from geometry: the telescopes in series, N/m.

    Each telescope is taken as clamped to the one below (zero slope and
    deflection at each joint), as the seed does.
    """
    return series_stiffness(telescope_stiffnesses(truck))


def identified_stiffness(tip_mass: float, natural_frequency: float) -> float:
    """Stiffness from a measured clamped-base natural frequency, N/m.

    .. math:: k = m \\omega_n^2, \\quad \\omega_n = 2 \\pi f_n

    Parameters
    ----------
    tip_mass : float
        Effective tip mass m, kg.
    natural_frequency : float
        f_n, Hz.
    """
    check_positive("tip_mass", tip_mass, "kg")
    check_positive("natural_frequency", natural_frequency, "Hz")
    return tip_mass * (2.0 * math.pi * natural_frequency) ** 2


def identified_damping(tip_mass: float, natural_frequency: float, damping_ratio: float) -> float:
    """Damping coefficient from a measured natural frequency and ratio, N s/m.

    .. math:: c = 2 m \\zeta \\omega_n
    """
    check_positive("tip_mass", tip_mass, "kg")
    check_positive("natural_frequency", natural_frequency, "Hz")
    check_nonnegative("damping_ratio", damping_ratio)
    return 2.0 * tip_mass * damping_ratio * 2.0 * math.pi * natural_frequency


def clamped_natural_frequency(stiffness: float, tip_mass: float) -> float:
    """Natural frequency of the tip mass on the mast spring, base fixed, Hz.

    .. math:: f = \\frac{1}{2\\pi} \\sqrt{k / m}
    """
    check_positive("stiffness", stiffness, "N/m")
    check_positive("tip_mass", tip_mass, "kg")
    return math.sqrt(stiffness / tip_mass) / (2.0 * math.pi)


def free_free_natural_frequency(stiffness: float, tractor_mass: float, tip_mass: float) -> float:
    """Sway frequency of the free two-mass truck (no brake, no drive), Hz.

    The relative coordinate y = x_tip - x_tractor obeys
    y'' = -k (1/m_t + 1/m_tip) y, so

    .. math:: f = \\frac{1}{2\\pi} \\sqrt{k \\left(\\frac{1}{m_t} + \\frac{1}{m_{tip}}\\right)}.

    At the seed default this is about 1.3 times the clamped frequency.
    """
    check_positive("stiffness", stiffness, "N/m")
    check_positive("tractor_mass", tractor_mass, "kg")
    check_positive("tip_mass", tip_mass, "kg")
    return math.sqrt(stiffness * (1.0 / tractor_mass + 1.0 / tip_mass)) / (2.0 * math.pi)
