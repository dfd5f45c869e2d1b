r"""The reach mechanism: the lumped plant's tip split into the mast top and the reach carriage.

The lumped model (:mod:`mastsway.lumped`) puts payload, carriage and a third of
the mast at one tip mass m_tip. A reach truck's reach ram moves the reach
carriage -- forks and payload -- along the mast's top, relative to the mast. Here
the tip is split in two masses joined by the ram:

- the mast top, m_m: the mast's share at its top and the lift carriage that
  stays on the mast (:func:`reach_split`), at x_m, on the mast spring k and
  damper c against the tractor;
- the reach carriage, m_r: the reach mechanism's moving part, the forks and
  the payload, at x_r = x_m + s, s the ram's stroke from its working position.

With the ram force F_r pushing the reach carriage forward and the mast top back
(its reaction), free-body diagrams give

.. math::

    m_t \ddot x_t = k y + c \dot y + F_d + F_c

    m_m \ddot x_m = -k y - c \dot y - F_r + F_{tip}

    m_r \ddot x_r = F_r

with the mast top's deflection y = x_m - x_t. In the relative coordinates
z = (x_t, v_t, y, y', s, s'):

.. math::

    \ddot y = \frac{-k y - c \dot y - F_r + F_{tip}}{m_m} - a_t, \qquad
    \ddot s = \frac{F_r}{m_r} - \frac{-k y - c \dot y - F_r + F_{tip}}{m_m}

and a_t as in the lumped plant: (k y + c y' + F_d + F_c) / m_t in force mode,
a_d + F_c / m_t in acceleration mode (the controller force through the drive).

**The ram locked** (s'' = 0: s and s' held) makes the ram force the one that
carries the reach carriage with the mast top, F_r = m_r \ddot x_m, and then

.. math:: (m_m + m_r)\, \ddot x_m = -k y - c \dot y + F_{tip},

the lumped plant with m_tip = m_m + m_r (:func:`state_space` with
``locked=True``; ``tests/test_reach.py`` holds it to the lumped plant at every
Table A2 point). k and c are the lumped plant's, identified from the measured
f_n and zeta with the whole tip mass (:meth:`ReachMast.from_lumped`): a locked
ram changes nothing the seed measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import lumped
from .lumped import DriveMode, LumpedMast, StateSpace
from .parameters import ParameterError, TruckParameters, check_positive

#: The reach carriage's own mass without a load, kg: the 115 kg the seed's script
#: adds to Table A1's 1088 lb carriage (``Mc = 115+1088*.45359``), taken here as the
#: reach mechanism's moving part and forks (an assumption: the seed does not say
#: what the 115 kg is; the 1088 lb lift carriage stays on the mast).
REACH_CARRIAGE_MASS = 115.0

#: Inputs, in the column order of B: the lumped plant's, then the ram force.
INPUTS = lumped.INPUTS + ("ram_force",)
#: States of the free ram, in order (the locked ram has the lumped plant's four).
STATES = lumped.STATES + ("stroke", "stroke_rate")
#: Outputs, in the row order of C: the lumped plant's own nine (its tip is the mast
#: top; not its carriage's four, the carriage being the mast top's here), the reach
#: carriage's motion, the stroke and the ram's force.
OUTPUTS = lumped.OUTPUTS[: lumped.OUTPUTS.index("drive_force_applied") + 1] + (
    "reach_position",
    "reach_velocity",
    "reach_acceleration",
    "stroke",
    "stroke_rate",
    "ram_force_applied",
)


@dataclass(frozen=True)
class ReachMast:
    """Parameters of the three-mass reach model, SI units.

    Parameters
    ----------
    tractor_mass : float
        m_t, kg (the lumped plant's: tractor and the mast mass not at its top).
    mast_top_mass : float
        m_m, kg: the mast's top share and the lift carriage.
    reach_mass : float
        m_r, kg: reach carriage, forks and payload.
    stiffness : float
        k, N/m, mast top against the tractor.
    damping : float
        c, N s/m.
    """

    tractor_mass: float
    mast_top_mass: float
    reach_mass: float
    stiffness: float
    damping: float

    def __post_init__(self):
        check_positive("tractor_mass", self.tractor_mass, "kg")
        check_positive("mast_top_mass", self.mast_top_mass, "kg")
        check_positive("reach_mass", self.reach_mass, "kg")
        # the lumped plant's checks of k and c
        LumpedMast(self.tractor_mass, self.tip_mass, self.stiffness, self.damping)

    @property
    def tip_mass(self) -> float:
        """m_m + m_r: the lumped plant's tip mass, kg."""
        return self.mast_top_mass + self.reach_mass

    @classmethod
    def from_lumped(cls, mast: LumpedMast, reach_mass: float) -> ReachMast:
        """The lumped ``mast`` with ``reach_mass`` of its tip on the reach carriage.

        Raises
        ------
        ParameterError
            If ``reach_mass`` is not positive and below the tip mass.
        """
        check_positive("reach_mass", reach_mass, "kg")
        if not reach_mass < mast.tip_mass:
            raise ParameterError(
                f"reach_mass = {reach_mass!r} kg: must be below the tip mass "
                f"{mast.tip_mass!r} kg (the mast top keeps the rest)"
            )
        return cls(
            mast.tractor_mass, mast.tip_mass - reach_mass, reach_mass, mast.stiffness, mast.damping
        )

    def locked(self) -> LumpedMast:
        """The lumped plant the locked ram makes: m_tip = m_m + m_r."""
        return LumpedMast(self.tractor_mass, self.tip_mass, self.stiffness, self.damping)


def reach_split(truck: TruckParameters) -> tuple[float, float]:
    """(m_m, m_r) of ``truck``'s lumped tip mass, kg.

    m_r = :data:`REACH_CARRIAGE_MASS` + payload (the reach carriage carries the
    forks and the load); m_m = the rest of the lumped tip: Table A1's carriage
    and the mast's tip share (a third of its 765 lb): the 115 kg the seed's script
    adds go with the reach carriage. At the seed default (1500 lb): m_r = 795.4 kg.
    """
    reach = REACH_CARRIAGE_MASS + truck.payload_mass
    return truck.tip_mass - reach, reach


def reach_mast(truck: TruckParameters) -> ReachMast:
    """The reach model of ``truck``: its lumped plant with the tip split by :func:`reach_split`."""
    _, reach = reach_split(truck)
    return ReachMast.from_lumped(LumpedMast.from_truck(truck), reach)


def state_space(mast: ReachMast, drive_mode: DriveMode, locked: bool = False) -> StateSpace:
    """State-space model in relative coordinates, every input (:data:`INPUTS`) and
    output (:data:`OUTPUTS`).

    Free ram: states (x_t, v_t, y, y', s, s'). Locked ram (``locked``): the first
    four, s and s' held at 0 (their outputs 0), and ``ram_force_applied`` the force
    the locked ram carries, F_r = m_r x_m'' (the ``ram_force`` input then acts on
    nothing: a locked ram takes no command).
    """
    m_t, m_m, m_r = mast.tractor_mass, mast.mast_top_mass, mast.reach_mass
    k, c = mast.stiffness, mast.damping
    drive_mode = DriveMode(drive_mode)
    n = 4 if locked else 6
    ni = len(INPUTS)
    # tractor acceleration a_t = ax @ z + au @ u
    ax, au = np.zeros(n), np.zeros(ni)
    fx, fu = np.zeros(n), np.zeros(ni)  # the drive's force
    if drive_mode is DriveMode.FORCE:
        ax[2], ax[3] = k / m_t, c / m_t
        au[0], au[2] = 1.0 / m_t, 1.0 / m_t
        fu[0] = 1.0
    else:
        au[1], au[2] = 1.0, 1.0 / m_t
        fx[2], fx[3] = -k, -c
        fu[1] = m_t
    # the mast top's absolute acceleration x_m'' = mx @ z + mu @ u
    carried = m_m + m_r if locked else m_m  # the locked ram moves both together
    mx, mu = np.zeros(n), np.zeros(ni)
    mx[2], mx[3] = -k / carried, -c / carried
    mu[3] = 1.0 / carried
    if not locked:
        mu[4] = -1.0 / m_m
    yx, yu = mx - ax, mu - au  # y'' = x_m'' - a_t
    A, B = np.zeros((n, n)), np.zeros((n, ni))
    A[0, 1] = A[2, 3] = 1.0
    A[1], B[1] = ax, au
    A[3], B[3] = yx, yu
    e = np.eye(n)
    zero = np.zeros(n)
    if locked:  # s'' = 0; the ram carries m_r along with the mast top
        sx, su = np.zeros(n), np.zeros(ni)
        stroke, stroke_rate = zero, zero
        ram_x, ram_u = m_r * mx, m_r * mu
    else:
        # s'' = F_r / m_r - x_m''
        sx, su = -mx, -mu.copy()
        su[4] += 1.0 / m_r
        A[4, 5] = 1.0
        A[5], B[5] = sx, su
        stroke, stroke_rate = e[4], e[5]
        ram_x, ram_u = np.zeros(n), np.zeros(ni)
        ram_u[4] = 1.0
    zu = np.zeros(ni)
    rows = [
        (e[0], zu),
        (e[1], zu),
        (ax, au),
        (e[0] + e[2], zu),
        (e[1] + e[3], zu),
        (mx, mu),
        (e[2], zu),
        (e[3], zu),
        (fx, fu),
        (e[0] + e[2] + stroke, zu),
        (e[1] + e[3] + stroke_rate, zu),
        (mx + sx, mu + su),
        (stroke, zu),
        (stroke_rate, zu),
        (ram_x, ram_u),
    ]
    C = np.vstack([r[0] for r in rows])
    D = np.vstack([r[1] for r in rows])
    return StateSpace(A, B, C, D, STATES[:n], INPUTS, OUTPUTS)
