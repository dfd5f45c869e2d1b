r"""The traction drive: what the wheels deliver of what the operator and controllers ask.

Every source of tractor acceleration goes through one drive model: the
operator's (or a shaper's) command a_op and the controllers' correction a_c,
each m/s^2. The drive

1. limits the correction to the corrective budget, |a_c| <= a_budget;
2. follows the sum r = a_op + a_c with its dynamics, either a first-order lag

   .. math:: \tau \dot a + a = r

   or a second-order response

   .. math:: \ddot a + 2 \zeta_d \omega_d \dot a + \omega_d^2 a = \omega_d^2 r

   (both with unit static gain), integrated exactly over each step with r held;
3. limits the rate of change to |da/dt| <= j_max (a current-rise or jerk
   limit; 0 = none), per step;
4. limits the delivered acceleration to the smaller of the truck's
   acceleration limit and the tyre friction limit mu g f_driven (f_driven the
   fraction of the truck's weight on the driven wheels), |a| <= a_max.

The same dynamics run a second time on a_op alone: what the operator's command
alone would have been given. Their difference is the acceleration the
controllers' share got, ``corrective_acceleration``: a limit that cuts the sum
is charged to the correction that made it bind.

Steps 3 and 4 are applied once per communication step (to the state, so that
the drive does not wind up); with steps much shorter than the lag, as the
variants use (1 ms against 20-200 ms), that is the drive's own behaviour.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .parameters import ParameterError, check_nonnegative, check_positive, enum_from_value

#: Standard gravity, m/s^2.
GRAVITY = 9.80665


class DriveOrder(enum.IntEnum):
    """The drive's dynamics (FMU parameter ``drive_order``)."""

    FIRST = 1
    SECOND = 2


#: Defaults: an AC traction drive of a reach truck.
#: The lag the existing variants' dashpot is designed for, s.
DEFAULT_LAG = 0.08
#: Second-order option: 4 Hz bandwidth, damping 0.7 (a speed loop of that class).
DEFAULT_BANDWIDTH = 4.0
DEFAULT_DRIVE_DAMPING = 0.7
#: The truck's acceleration and braking limit, m/s^2 (a reach truck drives up to
#: about 1.5 m/s^2; the harsh manoeuvre's 1.0 m/s^2 plus the corrective budget fit).
DEFAULT_MAX_ACCELERATION = 1.5
#: Tyre-floor friction (polyurethane on dry concrete, about 0.5-0.8) and the weight
#: fraction on the driven wheel(s) of a reach truck (about half).
DEFAULT_FRICTION = 0.6
DEFAULT_DRIVEN_FRACTION = 0.5
#: Corrective budget, m/s^2: what the drive grants the controllers (the scheduled
#: dashpot's acceleration_limit).
DEFAULT_CORRECTIVE_BUDGET = 0.5


@dataclass(frozen=True)
class TractionDrive:
    """Parameters of the traction drive (module docstring).

    Parameters
    ----------
    order : DriveOrder
        First-order lag or second-order response.
    lag_time_constant : float
        tau >= 0, s (first order; 0 = the request is delivered at once).
    bandwidth : float
        f_d > 0, Hz: omega_d = 2 pi f_d (second order).
    damping_ratio : float
        zeta_d > 0 (second order).
    rate_limit : float
        j_max >= 0, m/s^3; 0 = none.
    max_acceleration : float
        The truck's acceleration and braking limit, m/s^2, > 0.
    friction_coefficient, driven_fraction : float
        mu > 0 and f_driven in (0, 1]: the friction limit mu g f_driven.
    corrective_budget : float
        a_budget >= 0, m/s^2: the most the controllers may ask.
    """

    order: DriveOrder = DriveOrder.FIRST
    lag_time_constant: float = DEFAULT_LAG
    bandwidth: float = DEFAULT_BANDWIDTH
    damping_ratio: float = DEFAULT_DRIVE_DAMPING
    rate_limit: float = 0.0
    max_acceleration: float = DEFAULT_MAX_ACCELERATION
    friction_coefficient: float = DEFAULT_FRICTION
    driven_fraction: float = DEFAULT_DRIVEN_FRACTION
    corrective_budget: float = DEFAULT_CORRECTIVE_BUDGET

    def __post_init__(self):
        object.__setattr__(self, "order", enum_from_value(DriveOrder, "drive_order", self.order))
        check_nonnegative("lag_time_constant", self.lag_time_constant, "s")
        check_positive("bandwidth", self.bandwidth, "Hz")
        check_positive("damping_ratio", self.damping_ratio)
        check_nonnegative("rate_limit", self.rate_limit, "m/s3")
        check_positive("max_acceleration", self.max_acceleration, "m/s2")
        check_positive("friction_coefficient", self.friction_coefficient)
        check_positive("driven_fraction", self.driven_fraction)
        if self.driven_fraction > 1.0:
            raise ParameterError(
                f"driven_fraction = {self.driven_fraction!r}: a fraction of the weight, at most 1"
            )
        check_nonnegative("corrective_budget", self.corrective_budget, "m/s2")

    @property
    def acceleration_limit(self) -> float:
        """a_max = min(max_acceleration, mu g f_driven), m/s^2."""
        friction = self.friction_coefficient * GRAVITY * self.driven_fraction
        return min(self.max_acceleration, friction)

    def discrete(self, step_size: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Gamma) of the drive's linear dynamics over ``step_size``, r held.

        State (a, da/dt); exact: Phi = e^{A h}, Gamma = A^{-1} (Phi - I) B,
        from the matrix exponential of the augmented system.
        """
        import scipy.linalg

        h = check_positive("step_size", step_size, "s")
        if self.order == DriveOrder.FIRST:
            if self.lag_time_constant == 0.0:
                return np.zeros((2, 2)), np.array([1.0, 0.0])
            tau = self.lag_time_constant
            a = np.array([[-1.0 / tau, 0.0], [0.0, 0.0]])
            b = np.array([1.0 / tau, 0.0])
        else:
            w = 2.0 * math.pi * self.bandwidth
            a = np.array([[0.0, 1.0], [-w * w, -2.0 * self.damping_ratio * w]])
            b = np.array([0.0, w * w])
        m = np.zeros((3, 3))
        m[:2, :2] = a * h
        m[:2, 2] = b * h
        e = scipy.linalg.expm(m)
        return e[:2, :2], e[:2, 2]

    def equivalent_lag(self) -> float:
        """The first-order lag with the same low-frequency delay, s.

        tau for the first order; 2 zeta_d / omega_d for the second (the first
        moment of its step response). What an observer's drive model takes.
        """
        if self.order == DriveOrder.FIRST:
            return self.lag_time_constant
        return 2.0 * self.damping_ratio / (2.0 * math.pi * self.bandwidth)


class DriveState:
    """The drive's state while it runs: the delivered and the operator-only response.

    The state is one float64 array ``x`` for the object's life, changed in place
    (rows: delivered, operator alone; columns: a, da/dt), so that the FMU's native
    step (fmu_src/traction_drive/native_traction_drive.c) may advance the same
    memory.

    Parameters
    ----------
    drive : TractionDrive
    initial_acceleration : float
        Delivered acceleration at the start, m/s^2 (clipped to a_max).
    """

    def __init__(self, drive: TractionDrive, initial_acceleration: float = 0.0):
        self.drive = drive
        a0 = min(
            max(float(initial_acceleration), -drive.acceleration_limit), drive.acceleration_limit
        )
        # rows: delivered (total), operator alone; columns: a, da/dt
        self.x = np.array([[a0, 0.0], [a0, 0.0]])
        self._step: float | None = None
        self.coefficients(1e-3)

    def coefficients(self, step_size: float) -> tuple[float, ...]:
        """(Phi_00, Phi_01, Phi_10, Phi_11, Gamma_0, Gamma_1) over ``step_size``
        (:meth:`TractionDrive.discrete`), kept until another step size is asked for."""
        if step_size != self._step:
            self._phi, self._gamma = self.drive.discrete(step_size)
            self._step = step_size
            self._coefficients = (*self._phi.ravel().tolist(), *self._gamma.tolist())
        return self._coefficients

    def request(self, operator: float, corrective: float) -> tuple[float, float]:
        """(r_total, r_operator): the requests after the corrective budget, m/s^2."""
        budget = self.drive.corrective_budget
        c = min(max(corrective, -budget), budget)
        return operator + c, operator

    def step(self, operator: float, corrective: float, step_size: float) -> None:
        """Advance both responses by ``step_size`` with the requests held.

        Each row (a, a') becomes Phi (a, a') + Gamma r, each sum taken in the
        order written (a Phi_00 + a' Phi_01 + r Gamma_0); then the rate limit
        a' in [a - j h, a + j h] (a rate-limited drive moves at the limit: its
        rate is +-j) and the acceleration limit |a'| <= a_max (its rate 0). The
        native step does the same operations in C.
        """
        p00, p01, p10, p11, g0, g1 = self.coefficients(step_size)
        r_total, r_op = self.request(operator, corrective)
        d = self.drive
        rate_limit = d.rate_limit
        jump = rate_limit * step_size
        limit = d.acceleration_limit
        x = self.x
        rows = x.tolist()
        for i, r in ((0, r_total), (1, r_op)):
            a, rate = rows[i]
            new_a = a * p00 + rate * p01 + r * g0
            new_rate = a * p10 + rate * p11 + r * g1
            if rate_limit > 0.0:
                low, high = a - jump, a + jump
                clipped = low if low > new_a else new_a
                clipped = high if high < clipped else clipped
                if clipped != new_a:
                    new_rate = rate_limit if clipped > a else -rate_limit if clipped < a else 0.0
                    new_a = clipped
            if abs(new_a) > limit:
                new_a = limit if new_a > 0.0 else -limit
                new_rate = 0.0
            x[i, 0] = new_a
            x[i, 1] = new_rate

    @property
    def acceleration(self) -> float:
        """Delivered tractor acceleration, m/s^2."""
        return float(self.x[0, 0])

    @property
    def operator_acceleration(self) -> float:
        """What the operator's command alone would have delivered, m/s^2."""
        return float(self.x[1, 0])

    @property
    def corrective_acceleration(self) -> float:
        """The controllers' share of the delivered acceleration, m/s^2."""
        return float(self.x[0, 0] - self.x[1, 0])


class StampedRequests:
    """Corrective requests with the times they are for (``corrective_timing = 1``).

    A controller stepped before the drive by a Gauss-Seidel master hands it, in the
    step from t, the request it computed for t + h; a Jacobi master (libcosim, ecos)
    hands it the one for t. With each request's time stamp the drive acts, over the
    step from t, on the last request stamped at or before t (to
    :func:`mastsway.manoeuvre.time_slack`): the same request at the same time under
    either master, so the loop does not depend on the master's algorithm.

    The requests held live in one float64 array, ``buffer``: the number n held,
    then n pairs (time, value), oldest first (the FMU's native step,
    fmu_src/traction_drive/native_traction_drive.c, changes the same memory). It is
    replaced by a larger one only when full (the native step, which cannot grow it,
    hands such a step back to Python for good).

    Parameters
    ----------
    start_time : float
        s; the request before any is received is ``initial`` from then on.
    initial : float
        m/s^2.
    """

    #: Pairs the buffer holds at first (a Gauss-Seidel master keeps 3, a Jacobi one 2;
    #: a controller stamping 50 ms ahead about 10).
    CAPACITY = 32

    def __init__(self, start_time: float, initial: float = 0.0):
        self.buffer = np.zeros(1 + 2 * self.CAPACITY)
        self.restore([(start_time, initial)])

    @property
    def held(self) -> list[tuple[float, float]]:
        """The requests held, (time, value), oldest first."""
        b = self.buffer.tolist()
        return [(b[1 + 2 * i], b[2 + 2 * i]) for i in range(int(b[0]))]

    def receive(self, stamp: float, value: float) -> None:
        """Note the request ``value`` for time ``stamp`` (one already held for a time
        within the slack is replaced; an older one than the newest is ignored)."""
        from .manoeuvre import time_slack

        b = self.buffer
        n = int(b[0])
        last = b.item(2 * n - 1)  # the newest time
        if abs(stamp - last) <= time_slack(last):
            b[2 * n] = float(value)
        elif stamp > last:
            if 2 * n + 1 == b.size:  # full: a larger buffer
                b = self.buffer = np.concatenate((b, np.zeros(b.size - 1)))
            b[2 * n + 1] = float(stamp)
            b[2 * n + 2] = float(value)
            b[0] = n + 1

    def at(self, time: float) -> float:
        """The request that acts from ``time`` on: the last stamped at or before it.

        Requests older than it are dropped (the next step starts later)."""
        from .manoeuvre import time_slack

        reach = time + time_slack(time)
        b = self.buffer
        n = int(b[0])
        i = 0
        while i + 1 < n and b.item(1 + 2 * (i + 1)) <= reach:
            i += 1
        if i:
            b[1 : 1 + 2 * (n - i)] = b[1 + 2 * i : 1 + 2 * n].copy()
            b[0] = n - i
        return b.item(2)

    def state(self) -> list[list[float]]:
        return [list(pair) for pair in self.held]

    def restore(self, held) -> None:
        pairs = [(float(t), float(v)) for t, v in held]
        if not pairs:
            raise ValueError("no request held")
        if 1 + 2 * len(pairs) > self.buffer.size:
            self.buffer = np.zeros(1 + 4 * len(pairs))
        self.buffer[0] = len(pairs)
        for i, (t, v) in enumerate(pairs):
            self.buffer[1 + 2 * i] = t
            self.buffer[2 + 2 * i] = v
