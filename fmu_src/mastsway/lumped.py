"""The lumped two-mass model of the reach truck.

Two masses: the tractor (with the part of the mast that moves with it),
m_t, at position x_t, and the effective mast-tip mass m_tip (payload,
carriage and a fraction of the mast) at x_tip, joined by the mast spring k
and damper c. Free-body diagrams give, with the deflection
y = x_tip - x_t (positive when the tip is ahead of the tractor):

.. math::

    m_t \\ddot x_t = k y + c \\dot y + F_d + F_c

    m_{tip} \\ddot x_{tip} = -k y - c \\dot y + F_{tip}

where F_d is the traction drive force, F_c a controller force acting on the
tractor (through the drive, e.g. the electronic dashpot) and F_tip a force on
the mast tip (e.g. a proof-mass actuator's reaction).

Drive modes (physics notes, item 4)
-----------------------------------
``DriveMode.FORCE``
    The drive applies the force F_d (input ``drive_force``, N); the tractor is
    free to react to the mast. Use it for a truck whose drive is under torque
    control, and for the free-free sway mode.
``DriveMode.ACCELERATION``
    The drive prescribes the tractor acceleration a_d (input
    ``drive_acceleration``, m/s^2): a speed-controlled traction drive holds the
    tractor on its commanded motion and absorbs the mast's reaction (base
    excitation). The controller force still passes through the drive, as an
    added acceleration F_c / m_t, so a controller gain means the same in both
    modes. The force the drive delivers, m_t a_t - k y - c y' - F_c, is an
    output.

In the relative coordinates z = (x_t, v_t, y, y') the sway mode decouples:

.. math::

    \\ddot y = -\\frac{k y + c \\dot y}{m_{tip}} - \\ddot x_t + \\frac{F_{tip}}{m_{tip}}

so in force mode y has w^2 = k (1/m_t + 1/m_tip) and 2 zeta w =
c (1/m_t + 1/m_tip), and in acceleration mode w^2 = k/m_tip, 2 zeta w =
c/m_tip (the clamped-base mode that the seed's f_n describes).
"""

from __future__ import annotations

import enum
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .parameters import (
    ParameterError,
    TruckParameters,
    check_nonnegative,
    check_positive,
    enum_from_value,
)
from .stiffness import identified_damping, identified_stiffness


class DriveMode(enum.IntEnum):
    """How the traction drive acts on the tractor (FMU parameter ``drive_mode``)."""

    FORCE = 0
    ACCELERATION = 1


def drive_mode_from_value(value) -> DriveMode:
    """Convert an FMU parameter value to :class:`DriveMode`, or raise ParameterError."""
    return enum_from_value(DriveMode, "drive_mode", value)


#: Names of the inputs, in the column order of :attr:`StateSpace.B`.
INPUTS = ("drive_force", "drive_acceleration", "tractor_control_force", "tip_force")
#: Names of the states, in the order of the state vector.
STATES = ("tractor_position", "tractor_velocity", "deflection", "deflection_rate")
#: Names of the outputs, in the row order of :attr:`StateSpace.C`.
OUTPUTS = (
    "tractor_position",
    "tractor_velocity",
    "tractor_acceleration",
    "tip_position",
    "tip_velocity",
    "tip_acceleration",
    "deflection",
    "deflection_rate",
    "drive_force_applied",
    # The carriage is the lumped tip mass: same motion (the continuous plant
    # tells them apart; both plants have both).
    "carriage_position",
    "carriage_velocity",
    "carriage_acceleration",
    "carriage_deflection",
)


@dataclass(frozen=True)
class LumpedMast:
    """Parameters of the two-mass model, SI units.

    Parameters
    ----------
    tractor_mass : float
        m_t, kg: tractor plus the mast mass not lumped at the tip.
    tip_mass : float
        m_tip, kg.
    stiffness : float
        k, N/m.
    damping : float
        c, N s/m.
    """

    tractor_mass: float
    tip_mass: float
    stiffness: float
    damping: float

    def __post_init__(self):
        check_positive("tractor_mass", self.tractor_mass, "kg")
        check_positive("tip_mass", self.tip_mass, "kg")
        check_positive("stiffness", self.stiffness, "N/m")
        check_nonnegative("damping", self.damping, "N s/m")

    @classmethod
    def from_truck(cls, truck: TruckParameters) -> LumpedMast:
        """Lump a truck; k and c identified from its measured f_n and zeta.

        k = m_tip w_n^2 and c = 2 m_tip zeta w_n, with w_n the clamped-base
        (braked truck) frequency, as the seed does.
        """
        return cls(
            tractor_mass=truck.lumped_tractor_mass,
            tip_mass=truck.tip_mass,
            stiffness=identified_stiffness(truck.tip_mass, truck.natural_frequency),
            damping=identified_damping(
                truck.tip_mass, truck.natural_frequency, truck.damping_ratio
            ),
        )

    @property
    def total_mass(self) -> float:
        """m_t + m_tip, kg."""
        return self.tractor_mass + self.tip_mass


def mass_damping_stiffness(mast: LumpedMast) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the force-driven model in absolute coordinates (x_t, x_tip).

    .. math::

        M = \\begin{bmatrix} m_t & 0 \\\\ 0 & m_{tip} \\end{bmatrix}, \\quad
        C = c \\begin{bmatrix} 1 & -1 \\\\ -1 & 1 \\end{bmatrix}, \\quad
        K = k \\begin{bmatrix} 1 & -1 \\\\ -1 & 1 \\end{bmatrix}

    with M q'' + C q' + K q = (F_d + F_c, F_tip).
    """
    coupling = np.array([[1.0, -1.0], [-1.0, 1.0]])
    mass = np.diag([mast.tractor_mass, mast.tip_mass])
    return mass, mast.damping * coupling, mast.stiffness * coupling


@dataclass(frozen=True)
class StateSpace:
    """A linear model x' = A x + B u, y = C x + D u with named signals."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def output_index(self, name: str) -> int:
        """Row of output ``name`` in C and D."""
        return self.outputs.index(name)

    def input_index(self, name: str) -> int:
        """Column of input ``name`` in B and D."""
        return self.inputs.index(name)


def state_space(mast: LumpedMast, drive_mode: DriveMode) -> StateSpace:
    """State-space model in relative coordinates, all inputs and outputs.

    States (:data:`STATES`): x_t, v_t, y, y'. Inputs (:data:`INPUTS`): F_d,
    a_d, F_c, F_tip; in force mode the a_d column is zero, in acceleration
    mode the F_d column. Outputs (:data:`OUTPUTS`): tractor and tip position,
    velocity and acceleration, y, y', and the force the drive applies.
    """
    m_t, m_tip, k, c = mast.tractor_mass, mast.tip_mass, mast.stiffness, mast.damping
    drive_mode = DriveMode(drive_mode)
    # Tractor acceleration as a row over (states | inputs): a_t = ax @ z + au @ u.
    if drive_mode is DriveMode.FORCE:
        ax = np.array([0.0, 0.0, k / m_t, c / m_t])
        au = np.array([1.0 / m_t, 0.0, 1.0 / m_t, 0.0])
        # The drive applies exactly its input force.
        fx = np.zeros(4)
        fu = np.array([1.0, 0.0, 0.0, 0.0])
    else:
        ax = np.zeros(4)
        au = np.array([0.0, 1.0, 1.0 / m_t, 0.0])
        # Force the drive must deliver: m_t a_t - k y - c y' - F_c = m_t a_d - k y - c y'.
        fx = np.array([0.0, 0.0, -k, -c])
        fu = np.array([0.0, m_t, 0.0, 0.0])
    # y'' = -(k y + c y')/m_tip - a_t + F_tip/m_tip
    yx = np.array([0.0, 0.0, -k / m_tip, -c / m_tip]) - ax
    yu = np.array([0.0, 0.0, 0.0, 1.0 / m_tip]) - au

    A = np.zeros((4, 4))
    B = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1], B[1] = ax, au
    A[2, 3] = 1.0
    A[3], B[3] = yx, yu

    e = np.eye(4)
    C = np.vstack(
        [
            e[0],
            e[1],
            ax,
            e[0] + e[2],
            e[1] + e[3],
            ax + yx,
            e[2],
            e[3],
            fx,
            e[0] + e[2],
            e[1] + e[3],
            ax + yx,
            e[2],
        ]
    )
    z = np.zeros(4)
    D = np.vstack([z, z, au, z, z, au + yu, z, z, fu, z, z, au + yu, z])
    return StateSpace(A, B, C, D, STATES, INPUTS, OUTPUTS)


def zoh_discretize(A: np.ndarray, B: np.ndarray, step_size: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization for inputs held constant over a step.

    .. math::

        \\Phi = e^{A h}, \\qquad \\Gamma = \\int_0^h e^{A s} ds\\, B,

    both read from one matrix exponential of the block matrix
    [[A, B], [0, 0]] h (Van Loan). Then x(t + h) = Phi x(t) + Gamma u.
    """
    h = float(step_size)
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"step_size = {step_size!r}: must be a finite number > 0")
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * h
    block[:n, n:] = B * h
    exp_block = _expm(block, h)
    return exp_block[:n, :n], exp_block[:n, n:]


def foh_discretize(
    A: np.ndarray, B: np.ndarray, step_size: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Exact discretization for inputs that vary linearly over a step.

    With u(t + s) = u0 + u1 s for 0 <= s <= h,

    .. math:: x(t + h) = \Phi x(t) + \Gamma_0 u_0 + \Gamma_1 u_1,

    all three read from the exponential of [[A, B, 0], [0, 0, I], [0, 0, 0]] h
    (the input and its rate appended as states). Gamma_0 is the ZOH matrix.
    """
    h = float(step_size)
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"step_size = {step_size!r}: must be a finite number > 0")
    n, m = B.shape
    block = np.zeros((n + 2 * m, n + 2 * m))
    block[:n, :n] = A * h
    block[:n, n : n + m] = B * h
    block[n : n + m, n + m :] = np.eye(m) * h
    e = _expm(block, h)
    return e[:n, :n], e[:n, n : n + m], e[:n, n + m :]


def _expm(block: np.ndarray, h: float) -> np.ndarray:
    """expm(block), or ParameterError if it overflows (parameters far outside physics)."""
    if not np.all(np.isfinite(block)):
        raise ParameterError(
            f"step_size = {h!r} s: the model's matrices are not finite "
            "(a parameter far outside the physical range)"
        )
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        e = scipy.linalg.expm(block)
    if not np.all(np.isfinite(e)):
        raise ParameterError(
            f"step_size = {h!r} s: the exact discrete map overflows "
            f"(largest entry of the step's matrix: "
            f"{float(np.max(np.abs(block))):.3g}); "
            "a parameter is far outside the physical range"
        )
    return e


class ZohPropagator:
    """Per-step-size cache of the exact discrete maps of one linear model.

    A co-simulation master calls :meth:`step` every communication step; the
    matrix exponential is computed once per distinct step size and kept (a
    small least-recently-used cache, so variable step sizes work without
    unbounded memory). Inputs are held over the step, or, when input rates
    are given (FMI's fmi2SetRealInputDerivatives), vary linearly over it.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, cache_size: int = 8):
        self._A = np.array(A, dtype=float)
        self._B = np.array(B, dtype=float)
        self._cache: OrderedDict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()
        self._cache_size = cache_size

    def matrices(self, step_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Gamma_0, Gamma_1) for ``step_size``, from the cache when possible."""
        key = float(step_size)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        matrices = foh_discretize(self._A, self._B, key)
        self._cache[key] = matrices
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return matrices

    def step(
        self,
        state: np.ndarray,
        inputs: np.ndarray,
        step_size: float,
        input_rates: np.ndarray | None = None,
    ) -> np.ndarray:
        """State after ``step_size``: ``inputs`` held, or ramping at ``input_rates``."""
        phi, gamma0, gamma1 = self.matrices(step_size)
        x = phi @ state + gamma0 @ inputs
        return x if input_rates is None else x + gamma1 @ input_rates


def mechanical_energy(mast: LumpedMast, state: np.ndarray) -> float:
    """Kinetic plus strain energy of the two masses, J.

    .. math:: E = \\tfrac12 m_t v_t^2 + \\tfrac12 m_{tip} (v_t + \\dot y)^2 + \\tfrac12 k y^2
    """
    _, v_t, y, y_rate = state
    return 0.5 * (
        mast.tractor_mass * v_t**2 + mast.tip_mass * (v_t + y_rate) ** 2 + mast.stiffness * y**2
    )


def momentum(mast: LumpedMast, state: np.ndarray) -> float:
    """Linear momentum of the truck, kg m/s: m_t v_t + m_tip (v_t + y')."""
    _, v_t, _, y_rate = state
    return mast.tractor_mass * v_t + mast.tip_mass * (v_t + y_rate)


@dataclass(frozen=True)
class StateForm:
    """A linear or quadratic form of the state, as sums taken in a fixed order.

    ``value(x) = scale * sum_i w_i * f(a_i . x)``, f(s) = s (``quadratic`` False)
    or s s (True); each a_i . x is summed from the first state up, starting at 0,
    and the terms from the first. Written so that the plants' native step can
    compute it in C with the same operations
    (fmu_src/mastsway_fmi/linear_plant_step.h).
    """

    terms: tuple[tuple[float, tuple[float, ...]], ...]
    quadratic: bool
    scale: float = 1.0

    def value(self, state) -> float:
        """The form at ``state`` (a sequence of floats), on Python floats."""
        total = 0.0
        for i, (weight, row) in enumerate(self.terms):
            s = 0.0
            for a, x in zip(row, state):
                s += a * x
            term = weight * (s * s if self.quadratic else s)
            total = term if i == 0 else total + term
        return self.scale * total


def energy_form(mast: LumpedMast) -> StateForm:
    """:func:`mechanical_energy` as a :class:`StateForm` of (x_t, v_t, y, y'):
    0.5 (m_t v_t^2 + m_tip (v_t + y')^2 + k y^2)."""
    return StateForm(
        (
            (mast.tractor_mass, (0.0, 1.0, 0.0, 0.0)),
            (mast.tip_mass, (0.0, 1.0, 0.0, 1.0)),
            (mast.stiffness, (0.0, 0.0, 1.0, 0.0)),
        ),
        quadratic=True,
        scale=0.5,
    )


def momentum_form(mast: LumpedMast) -> StateForm:
    """:func:`momentum` as a :class:`StateForm`: m_t v_t + m_tip (v_t + y')."""
    return StateForm(
        ((mast.tractor_mass, (0.0, 1.0, 0.0, 0.0)), (mast.tip_mass, (0.0, 1.0, 0.0, 1.0))),
        quadratic=False,
    )


def sway_mode(mast: LumpedMast, drive_mode: DriveMode) -> tuple[float, float]:
    """Undamped natural frequency (rad/s) and damping ratio of the sway mode.

    Force mode: w^2 = k (1/m_t + 1/m_tip), 2 zeta w = c (1/m_t + 1/m_tip).
    Acceleration mode (clamped base): w^2 = k/m_tip, 2 zeta w = c/m_tip.
    """
    if DriveMode(drive_mode) is DriveMode.FORCE:
        inv_mass = 1.0 / mast.tractor_mass + 1.0 / mast.tip_mass
    else:
        inv_mass = 1.0 / mast.tip_mass
    omega = math.sqrt(mast.stiffness * inv_mass)
    return omega, mast.damping * inv_mass / (2.0 * omega)


def steady_deflection(mast: LumpedMast, acceleration: float) -> float:
    """Deflection under a sustained common acceleration a, m: y = -m_tip a / k.

    The tip lags behind the tractor when the truck accelerates forward.
    """
    return -mast.tip_mass * acceleration / mast.stiffness
