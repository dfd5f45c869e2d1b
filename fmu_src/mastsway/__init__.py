"""mastsway: physics of reach-truck mast sway.

Pure functions and data classes in SI units; this package imports numpy and
scipy only (never pythonfmu or fmpy), so that it can be bundled into every
FMU's resources and used by masters and tests alike.

Modules
-------
units
    Conversions from the seed's US units.
parameters
    :class:`TruckParameters` (seed Table A1 and script), Table A2 as data.
stiffness
    Cantilever and series stiffness, k and c identified from f_n and zeta.
lumped
    The two-mass model: M, C, K, state space, exact ZOH discretization.
manoeuvre
    The operator's accelerate-coast-brake command.
interfaces
    Every FMU's variables, units and descriptions as data.
"""

__version__ = "0.1.0"
