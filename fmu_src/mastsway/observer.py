r"""Sway observer: a Kalman filter on the truck's sensors, and the 2-DOF feedback it serves.

Model (acceleration-mode plant of :mod:`mastsway.lumped`, the drive of
:mod:`mastsway.drive` as a first-order lag tau), states

.. math:: z = (x_t, v_t, y, \dot y, a_d, b)

.. math::

    \dot x_t = v_t, \quad \dot v_t = a_d, \quad
    \ddot y = -\omega^2 y - 2\zeta\omega \dot y - a_d, \quad
    \tau \dot a_d = r - a_d, \quad \dot b = w_b

with r the drive's request (the feedforward plus this observer's own
correction), and the measurements

.. math::

    m_{enc} = x_t + v_{enc}, \qquad
    m_{acc} = a_t + \ddot y + b + v_{acc} = -\omega^2 y - 2\zeta\omega\dot y + b + v_{acc},
    \qquad m_{drv} = a_d + v_{drv}

(the mast-head accelerometer feels the tip's absolute acceleration; its bias b
is a random walk; the drive reports the acceleration it delivers). Each sample
is taken to be ``encoder_delay`` / ``accelerometer_delay`` old
(:meth:`ObserverDesign.delayed_measurement`). omega, zeta come from the
operating-point schedule at the fork height and load the observer is told,
times 1 + ``frequency_error``. Process noise: white accelerations on the drive
state (what the lag model misses) and on the sway (forces and modes the lumped
model misses), and the bias drift; measurement noise: the accelerometer's
sample noise, the encoder's quantization (``encoder_noise_factor`` d / sqrt(12))
and the drive report's. The filter is the time-varying discrete Kalman filter
on this model discretised exactly over the step (Van Loan), so a missing
measurement is simply not used: the encoder when it reports itself invalid,
the accelerometer when its value has not changed for ``stuck_detection_time``
(the correction is then 0: :attr:`ObserverState.feedback`) or a sample is an
outlier (:meth:`ObserverState._accelerometer_plausible`, which also takes a
persistent jump as a jump of the bias).

Two degrees of freedom
----------------------
A reference model (:meth:`ObserverDesign.reference_discrete`) predicts the
motion the delivered acceleration less the correction's share (the correction
through the design lag) gives: the operator's part, whatever the drive's true
lag. The feedback acts on the difference between the estimate and that
prediction, what the model did not predict:

.. math:: u = -K\,(\hat x_t - x_{ref},\; \hat v_t - v_{ref},\; \hat y - y_{ref},\;
          \hat{\dot y} - \dot y_{ref},\; a_c)

K the LQR gain for the cost int (q_x e_x^2 + q_v e_v^2 + q_y omega^2 e_y^2 +
e_y'^2 + rho u^2) dt (``position_weight``, ``velocity_weight``,
``deflection_weight``, ``effort_weight``). A perfect model and feedforward leave
u at the noise level, whatever the driver's command.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .parameters import (
    NumericalError,
    ParameterError,
    check_nonnegative,
    check_positive,
    numerically,
)

#: Default process noise: drive-model mismatch as an acceleration-rate density,
#: m/s^2/sqrt(s), and unmodelled sway acceleration, m/s^2/sqrt(Hz). The sway's, with
#: the effort weight, is a point of the Pareto front of noise floor against a 25%
#: frequency error (python -m cosim.studies.observer_tuning): the one that meets the
#: frequency-error target (1.48% at harsh) with the lowest noise floor.
DEFAULT_DRIVE_NOISE = 0.05
DEFAULT_SWAY_NOISE = 0.04
#: Default LQR weight on the corrective acceleration, s^2 (module docstring).
DEFAULT_EFFORT_WEIGHT = 0.02
#: Default LQR weights on the tractor's position (1/s^2) and velocity (1) deviation
#: from the reference: they keep the correction from moving the truck on average.
DEFAULT_POSITION_WEIGHT = 0.01
DEFAULT_VELOCITY_WEIGHT = 0.01
#: Default time the accelerometer's value may stay the same before it counts as stuck, s.
DEFAULT_STUCK_DETECTION = 0.02
#: The encoder's quantization noise is taken as this many times d / sqrt(12): its
#: errors are correlated while the truck creeps or stands, not white.
DEFAULT_ENCODER_NOISE_FACTOR = 30.0
#: Default age of a sample, s, as the shipped variants run (Gauss-Seidel master stepping
#: the plant before the sensors, 1 ms steps): the sensors sample the plant's outputs at
#: the end of the step the observer then corrects from its start, -1 ms; the
#: accelerometer's low-pass adds 1 / (2 pi 250 Hz). Measured on the noise-free variant:
#: the correction the mismatch leaves drops from 0.7 to 0.3 mm/s2 (0 and 0.64 ms: 1.2).
DEFAULT_ENCODER_DELAY = -1e-3
#: Default noise of the drive's own report of the acceleration it delivers (from the
#: motor current through the torque constant), m/s^2: about 1% of a 1 m/s^2 command.
DEFAULT_DELIVERED_NOISE = 0.01
#: An accelerometer sample this many standard deviations off the prediction is not used
#: (a false alarm every 1.7e6 samples of white noise, half an hour at 1 kHz), and this
#: many in a row of one sign are a jump of its bias (by noise alone: (3e-7)^5).
DEFAULT_OUTLIER_THRESHOLD = 5.0
DEFAULT_BIAS_JUMP_SAMPLES = 5
DEFAULT_ACCELEROMETER_DELAY = -1e-3 + 1.0 / (2.0 * math.pi * 250.0)
#: Default time constant of the accelerometer's low-pass, 1 / (2 pi 250 Hz), s: with the
#: ages learnt from the sensors' sample times, what its filter adds to a sample's age
#: (:func:`held_filter_delay`).
DEFAULT_ACCELEROMETER_TIME_CONSTANT = 1.0 / (2.0 * math.pi * 250.0)
#: Where the samples' ages come from (the FMU parameter ``sample_age_source``).
AGES_FIXED, AGES_FROM_SAMPLE_TIMES = 0, 1
#: Ages are resolved to this, s: a host keeping time as t += h and one computing t0 + k h
#: give the same ages, hence the same models (a few 1e-13 s apart before).
AGE_RESOLUTION = 1e-9

STATES = (
    "tractor_position",
    "tractor_velocity",
    "deflection",
    "deflection_rate",
    "drive_acceleration",
    "accelerometer_bias",
)


@dataclass(frozen=True)
class ObserverDesign:
    """The observer's model and noise (module docstring), SI units.

    Parameters
    ----------
    omega, zeta : float
        Sway frequency (rad/s, clamped base) and damping ratio designed for.
    lag : float
        Drive lag tau the model assumes, s (> 0).
    accelerometer_noise : float
        Standard deviation of one accelerometer sample, m/s^2.
    encoder_resolution : float
        Travel per encoder count, m.
    bias_drift : float
        Random-walk density of the accelerometer bias, m/s^2/sqrt(s).
    drive_noise, sway_noise : float
        Process-noise densities (module defaults).
    effort_weight : float
        rho, s^2.
    """

    omega: float
    zeta: float
    lag: float
    accelerometer_noise: float
    encoder_resolution: float
    bias_drift: float
    drive_noise: float = DEFAULT_DRIVE_NOISE
    sway_noise: float = DEFAULT_SWAY_NOISE
    effort_weight: float = DEFAULT_EFFORT_WEIGHT
    position_weight: float = DEFAULT_POSITION_WEIGHT
    velocity_weight: float = DEFAULT_VELOCITY_WEIGHT
    encoder_noise_factor: float = DEFAULT_ENCODER_NOISE_FACTOR
    accelerometer_delay: float = DEFAULT_ACCELEROMETER_DELAY
    encoder_delay: float = DEFAULT_ENCODER_DELAY
    delivered_noise: float = DEFAULT_DELIVERED_NOISE
    deflection_weight: float = 1.0
    sample_age_source: int = AGES_FIXED
    accelerometer_filter_time_constant: float = DEFAULT_ACCELEROMETER_TIME_CONSTANT

    def __post_init__(self):
        check_positive("omega", self.omega, "rad/s")
        check_nonnegative("zeta", self.zeta)
        check_positive("design_lag_time_constant", self.lag, "s")
        check_positive("accelerometer_noise", self.accelerometer_noise, "m/s2")
        check_positive("encoder_resolution", self.encoder_resolution, "m")
        check_nonnegative("bias_drift", self.bias_drift, "m/s2/sqrt(s)")
        check_positive("drive_noise", self.drive_noise)
        check_positive("sway_noise", self.sway_noise)
        check_positive("effort_weight", self.effort_weight, "s2")

    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, G): dz/dt = A z + B r + G w, measurements C z (encoder, accelerometer)."""
        w, zeta, tau = self.omega, self.zeta, self.lag
        a = np.zeros((6, 6))
        a[0, 1] = 1.0
        a[1, 4] = 1.0
        a[2, 3] = 1.0
        a[3, 2], a[3, 3], a[3, 4] = -w * w, -2.0 * zeta * w, -1.0
        a[4, 4] = -1.0 / tau
        b = np.zeros(6)
        b[4] = 1.0 / tau
        c = np.zeros((3, 6))
        c[0, 0] = 1.0
        c[1, 2], c[1, 3], c[1, 5] = -w * w, -2.0 * zeta * w, 1.0
        c[2, 4] = 1.0
        g = np.zeros((6, 3))
        g[4, 0] = self.drive_noise
        g[3, 1] = self.sway_noise
        g[5, 2] = self.bias_drift
        return a, b, c, g

    def discrete(self, step_size: float):
        """(Phi, Gamma, Qd, C, R) over ``step_size``, exact (Van Loan for Qd)."""
        h = check_positive("step_size", step_size, "s")
        a, b, c, g = self.continuous()
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n] = a * h, b * h
        e = scipy.linalg.expm(m)
        phi, gamma = e[:n, :n], e[:n, n]
        van = np.zeros((2 * n, 2 * n))
        van[:n, :n] = -a * h
        van[:n, n:] = g @ g.T * h
        van[n:, n:] = a.T * h
        ev = scipy.linalg.expm(van)
        qd = ev[n:, n:].T @ ev[:n, n:]
        qd = 0.5 * (qd + qd.T)
        r = np.diag(
            [
                (self.encoder_noise_factor * self.encoder_resolution) ** 2 / 12.0,
                self.accelerometer_noise**2,
                self.delivered_noise**2,
            ]
        )
        return phi, gamma, qd, c, r

    def _feedback_model(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of the error the feedback acts on, (e_x, e_v, e_y, e_y', e_a)."""
        w, zeta, tau = self.omega, self.zeta, self.lag
        a = np.zeros((5, 5))
        a[0, 1] = a[1, 4] = a[2, 3] = 1.0
        a[3, 2], a[3, 3], a[3, 4] = -w * w, -2.0 * zeta * w, -1.0
        a[4, 4] = -1.0 / tau
        b = np.zeros((5, 1))
        b[4, 0] = 1.0 / tau
        return a, b

    def feedback_gain(self) -> np.ndarray:
        """LQR gain K on (e_x, e_v, e_y, e_y', e_a) for the corrective request (module doc)."""
        a, b = self._feedback_model()
        q = np.diag(
            [
                self.position_weight,
                self.velocity_weight,
                self.deflection_weight * self.omega * self.omega,
                1.0,
                0.0,
            ]
        )
        p = scipy.linalg.solve_continuous_are(a, b, q, np.array([[self.effort_weight]]))
        return (b.T @ p).ravel() / self.effort_weight

    def checked_feedback_gain(self) -> np.ndarray:
        """:func:`_checked_feedback_gain` of this design (computed once per design)."""
        return _checked_feedback_gain(self)

    def checked_models(self, step_size: float):
        """:func:`_checked_models` of this design over ``step_size`` (computed once)."""
        return _checked_models(self, step_size)

    def checked_row(self, index: int, age: float) -> tuple[np.ndarray, float]:
        """:meth:`delayed_row` ``index`` for samples of this age, checked (computed once)."""
        return _checked_row(self, index, age)

    def _checked_feedback_gain(self) -> np.ndarray:
        """:meth:`feedback_gain`, refused when its numbers fail: the Riccati equation
        in floating point (an effort weight of 1e-15 s^2 gives a gain that makes the
        loop unstable), or a closed loop A - B K that is not stable to rounding (the
        uncosted integrators of the position stay at 0).

        Raises
        ------
        NumericalError
            Saying what failed (the caller names the parameters).
        """
        k = numerically("the LQR design", self.feedback_gain)
        a, b = self._feedback_model()
        poles = numerically("the LQR design", np.linalg.eigvals, a - b @ k[None, :])
        if poles.real.max() > 1e-9 * max(1.0, float(np.abs(poles).max())):
            raise NumericalError(
                "the LQR design fails (a closed loop that is not stable: a pole at "
                f"{complex(poles[np.argmax(poles.real)])!r} rad/s)"
            )
        return k

    def _checked_models(self, step_size: float):
        """The filter's models over ``step_size`` (:meth:`discrete`,
        :meth:`reference_discrete`, :meth:`delayed_measurement`), refused when their
        numbers fail in floating point (the Van Loan exponential overflows for a lag
        much shorter than the step, e.g. 1 us at 1 ms).

        Raises
        ------
        NumericalError
            Saying what failed and the step (the caller names the parameters).
        """

        def models():
            return (
                self.discrete(step_size),
                self.reference_discrete(step_size),
                self.delayed_measurement(step_size),
            )

        return numerically(
            f"the observer's model over a communication step of {step_size!r} s", models
        )

    def nominal_ages(self, step_size: float) -> tuple[float, float]:
        """(encoder, accelerometer) age of a sample, s, as the design assumes it at a step.

        Fixed ages: ``encoder_delay`` and ``accelerometer_delay``. Ages learnt from
        the sample times (``sample_age_source`` 1): what the shipped variants give
        them, whatever the master's algorithm: a sensor stepped before the plant, or
        by a Jacobi master, samples the plant's outputs of the step's start, and the
        observer corrects from its own step's start one step later: h, plus the
        accelerometer's filter (:func:`held_filter_delay`).
        """
        if self.sample_age_source == AGES_FROM_SAMPLE_TIMES:
            return step_size, step_size + held_filter_delay(
                step_size, self.accelerometer_filter_time_constant
            )
        return self.encoder_delay, self.accelerometer_delay

    def delayed_measurement(self, step_size: float) -> tuple[np.ndarray, np.ndarray]:
        """(C', o): each measurement row of the state a delay d ago, from the state now.

        z(t - d) = Phi(-d) z(t) - Phi(-d) Gamma(d) r for the request r held over d, so a
        sample of C z(t - d) reads C' z(t) - o r with C' = C Phi(-d), o = C Phi(-d)
        Gamma(d): d the :meth:`nominal_ages` at ``step_size`` (the accelerometer's
        includes its low-pass). A sensor's sample due at a communication point is made
        from the inputs its step held: the plant's outputs at the step's start under a
        Jacobi master, at its end under a Gauss-Seidel master that steps the plant
        first, so what it adds depends on the master, not on the FMUs: the fixed
        defaults are a Gauss-Seidel master's that steps the plant first, at 1 ms; the
        shipped variants learn the ages instead (:meth:`delayed_measurement_at`). The
        drive's report is of the step's start (its output).
        """
        check_positive("step_size", step_size, "s")
        return self.delayed_measurement_at(*self.nominal_ages(step_size))

    def delayed_measurement_at(
        self, encoder_age: float, accelerometer_age: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(C', o) of :meth:`delayed_measurement` for samples of these ages, s: the rows
        of :meth:`delayed_row` (the encoder's, the accelerometer's, the drive's report's
        of age 0)."""
        rows = [self.delayed_row(i, d) for i, d in enumerate((encoder_age, accelerometer_age, 0.0))]
        return np.array([row for row, _ in rows]), np.array([offset for _, offset in rows])

    def delayed_row(self, index: int, age: float) -> tuple[np.ndarray, float]:
        """(row ``index`` of C', its offset o) of :meth:`delayed_measurement` for a sample
        ``age`` s old: C_i Phi(-d) and C_i Phi(-d) Gamma(d). A row depends on its own
        sample's age alone."""
        a, b, c, _ = self.continuous()
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n] = a * age, b * age
        e = scipy.linalg.expm(m)
        back = np.linalg.inv(e[:n, :n])
        return c[index] @ back, float(c[index] @ back @ e[:n, n])

    def reference_discrete(self, step_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Gamma_a, Gamma_u) of the reference model, step ``step_size``.

        States (x_ref, v_ref, y_ref, y_ref', a_c): the truck driven by the acceleration
        the drive reports, less a_c, the model's share of it that the correction got
        (the correction request u through the design lag). The acceleration is held
        over the step, as the plant holds it: Gamma_a multiplies the reported
        acceleration, Gamma_u the correction request.
        """
        h = check_positive("step_size", step_size, "s")
        w, zeta, tau = self.omega, self.zeta, self.lag
        a = np.zeros((5, 5))
        a[0, 1] = a[2, 3] = 1.0
        a[3, 2], a[3, 3] = -w * w, -2.0 * zeta * w
        a[1, 4], a[3, 4] = -1.0, 1.0  # the input is a_reported - a_c
        a[4, 4] = -1.0 / tau
        b = np.zeros((5, 2))
        b[1, 0], b[3, 0] = 1.0, -1.0
        b[4, 1] = 1.0 / tau
        m = np.zeros((7, 7))
        m[:5, :5], m[:5, 5:] = a * h, b * h
        e = scipy.linalg.expm(m)
        return e[:5, :5], e[:5, 5], e[:5, 6]


@functools.lru_cache(maxsize=16)
def _checked_feedback_gain(design: ObserverDesign) -> np.ndarray:
    """The checked LQR gain (:meth:`ObserverDesign._checked_feedback_gain`), read-only:
    the end of initialization checks it and the observer then uses it."""
    return _read_only(design._checked_feedback_gain())


@functools.lru_cache(maxsize=16)
def _checked_models(design: ObserverDesign, step_size: float):
    """The checked models over ``step_size`` (:meth:`ObserverDesign._checked_models`),
    read-only."""
    return _read_only(design._checked_models(step_size))


#: The measurement rows by index, for messages.
_ROW_NAMES = ("encoder", "accelerometer", "drive report")


@functools.lru_cache(maxsize=64)
def _checked_row(design: ObserverDesign, index: int, age: float):
    """The checked (row of C', offset) for a sample of this age, the row read-only."""
    row, offset = numerically(
        f"the observer's measurement model for {_ROW_NAMES[index]} samples {age!r} s old",
        design.delayed_row,
        index,
        age,
    )
    return _read_only(row), offset


def _read_only(value):
    """``value`` (an array, or tuples of them) with every array made read-only: cached
    results are shared."""
    if isinstance(value, tuple):
        return tuple(_read_only(part) for part in value)
    value.flags.writeable = False
    return value


def held_filter_delay(step_size: float, time_constant: float) -> float:
    r"""How much older than its input a first-order low-pass's sample is, s, when the
    input is held over steps of h and the sample taken at a step's end.

    A ramp a(t) = t through the hold and the filter tau a_f' + a_f = a settles to
    a_f(t_k) = t_k - d with d = h / (1 - q), q = e^{-h / tau}: the hold's h plus

    .. math:: \frac{h q}{1 - q} = \frac{h}{e^{h/\tau} - 1}

    which this returns (tau as h goes to 0, the continuous filter's delay; 0 for no
    filter). At 1 ms and 250 Hz: 0.26 ms, where tau is 0.64 ms.

    >>> round(held_filter_delay(1e-3, 1.0 / (2.0 * math.pi * 250.0)) * 1e3, 3)
    0.262
    """
    if time_constant <= 0.0:
        return 0.0
    return step_size / math.expm1(step_size / time_constant)


#: The running state of :class:`ObserverState` in one float64 array (its ``memory``),
#: never rebound, so that the SwayObserver's native step
#: (fmu_src/sway_observer/native_sway_observer.c) advances it in place: z (6), P (36,
#: row-major), the reference (5), the scalars at these indices (a flag 1.0 where the
#: value may be none), then room for ``bias_jump_samples`` outliers.
M_Z, M_P, M_REF = 0, 6, 42
M_LAST, M_HAS_LAST = 47, 48  # the last accelerometer value
M_ACC_TIME, M_HAS_ACC_TIME, M_ENC_TIME, M_HAS_ENC_TIME = 49, 50, 51, 52  # sample times used
M_ACC_COUNT, M_ENC_COUNT, M_HAS_COUNTS = 53, 54, 55  # the sensors' sample counts
M_UNCHANGED, M_JUMPS, M_OUTLIER_COUNT, M_OUTLIERS = 56, 57, 58, 59


def in_order_dot(a, b) -> float:
    """sum_k a_k b_k, summed from the first term on (a_0 b_0 + a_1 b_1 + ...) in double
    precision; ``a`` and ``b`` of one length, at least 1.

    Every sum of the filter's step is taken so, as its native step sums it
    (native_sway_observer.c), so that both give the same numbers to the bit: numpy's
    products (BLAS) sum in an order of their own, and Python's ``sum`` compensates the
    rounding of floats since 3.12.
    """
    acc = a[0] * b[0]
    for k in range(1, len(a)):
        acc += a[k] * b[k]
    return acc


def _dot6(a, b) -> float:
    """:func:`in_order_dot` of two sequences of 6, written out (the step's most common)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


#: :func:`in_order_dot` written out for 1, 2 and 3 terms (the correction's m measurements).
_DOTS = {
    1: lambda a, b: a[0] * b[0],
    2: lambda a, b: a[0] * b[0] + a[1] * b[1],
    3: lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
}


def solve_in_order(s: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    """X with S X = B for a symmetric positive definite S (m x m, m small), B m x n.

    Gaussian elimination without pivoting (S's pivots are positive), then back
    substitution, in this order: for each column c, each row r below it
    S_rj -= (S_rc / S_cc) S_cj (j > c) and B_r -= (S_rc / S_cc) B_c; then from the last
    row up X_r = (B_r - sum_{c > r} S_rc X_c) / S_rr, the sum from c = r + 1 up.
    Lists of rows; S and B are not changed.
    """
    m = len(s)
    a = [row[:] for row in s]
    x = [row[:] for row in b]
    for col in range(m):
        pivot, acol, xcol = a[col][col], a[col], x[col]
        for row in range(col + 1, m):
            arow, xrow = a[row], x[row]
            f = arow[col] / pivot
            for j in range(col + 1, m):
                arow[j] = arow[j] - f * acol[j]
            for j in range(len(xrow)):
                xrow[j] = xrow[j] - f * xcol[j]
    for row in range(m - 1, -1, -1):
        arow, xrow = a[row], x[row]
        for j in range(len(xrow)):
            value = xrow[j]
            for col in range(row + 1, m):
                value = value - arow[col] * x[col][j]
            xrow[j] = value / arow[row]
    return x


def kalman_correction(z, p, cm, rm, measured):
    r"""The filter's correction with m measurements (rows ``cm`` of C, noise ``rm``).

    .. math::

        S = (C P) C^T + R, \qquad K^T = S^{-1} (C P), \qquad
        z^+ = z + K (m - C z), \qquad
        P^+ = (I - K C) P (I - K C)^T + (K R) K^T

    (the Joseph form: P stays symmetric positive semi-definite), every product's sums
    in order (:func:`in_order_dot`), S^{-1} by :func:`solve_in_order`. ``z``: 6 floats,
    ``p``: 36 (row-major); ``cm``: m rows of 6; ``rm``: m rows of m; ``measured``: m.

    Returns
    -------
    (z+, P+) as new lists (6 and 36 floats).
    """
    m = len(cm)
    dot = _DOTS.get(m, in_order_dot)
    cols = [p[j::6] for j in range(6)]  # the columns of P
    cp = [[_dot6(row, col) for col in cols] for row in cm]
    s = [[_dot6(cp[a], cm[b]) + rm[a][b] for b in range(m)] for a in range(m)]
    kt = solve_in_order(s, cp)  # K^T, m x 6
    innovation = [measured[a] - _dot6(cm[a], z) for a in range(m)]
    k = [[kt[a][i] for a in range(m)] for i in range(6)]  # the rows of K
    z_new = [z[i] + dot(k[i], innovation) for i in range(6)]
    cm_cols = [[cm[a][j] for a in range(m)] for j in range(6)]
    ikc = [[(1.0 if i == j else 0.0) - dot(k[i], cm_cols[j]) for j in range(6)] for i in range(6)]
    t = [[_dot6(row, col) for col in cols] for row in ikc]  # (I - K C) P
    rm_cols = [[rm[a][b] for a in range(m)] for b in range(m)]
    kr = [[dot(k[i], rm_cols[b]) for b in range(m)] for i in range(6)]  # K R
    p_new = [_dot6(t[i], ikc[j]) + dot(kr[i], k[j]) for i in range(6) for j in range(6)]
    return z_new, p_new


def kalman_prediction(z, p, phi, gamma, qd, request):
    r"""The filter's prediction over a step: z' = Phi z + Gamma r,
    P' = (Phi P) Phi^T + Q_d, then P' = (P' + P'^T) / 2 (symmetric to the bit), every
    sum in order (:func:`in_order_dot`). ``phi``, ``qd``: lists of 6 rows; ``z``: 6
    floats, ``p``: 36 (row-major). Returns (z', P') as new lists."""
    cols = [p[j::6] for j in range(6)]
    z_new = [_dot6(phi[i], z) + gamma[i] * request for i in range(6)]
    t = [[_dot6(row, col) for col in cols] for row in phi]  # Phi P
    pn = [[_dot6(t[i], phi[j]) + qd[i][j] for j in range(6)] for i in range(6)]
    return z_new, [0.5 * (pn[i][j] + pn[j][i]) for i in range(6) for j in range(6)]


def _sign(x: float) -> int:
    """-1, 0 or 1 (0 for NaN), as the native step compares signs."""
    return (x > 0.0) - (x < 0.0)


class _StepModel:
    """The filter's models over one step as lists (the step reads them at every step):
    rows of Phi, Gamma, rows of Q_d and R, the reference's rows of Phi and its Gamma_a,
    Gamma_u, and the measurement rows C' and offsets o of the design's ages."""

    __slots__ = ("c", "gamma", "gamma_a", "gamma_u", "offset", "phi", "phi_ref", "qd", "r")

    def __init__(self, models):
        (phi, gamma, qd, _, r), (phi_ref, gamma_a, gamma_u), (c, offset) = models
        self.phi, self.gamma, self.qd, self.r = (m.tolist() for m in (phi, gamma, qd, r))
        self.phi_ref, self.gamma_a, self.gamma_u = (m.tolist() for m in (phi_ref, gamma_a, gamma_u))
        self.c, self.offset = c.tolist(), offset.tolist()


class ObserverState:
    """The observer while it runs: estimate, covariance, reference and the stuck check.

    Parameters
    ----------
    design : ObserverDesign
    stuck_detection_time : float
        s, > 0.
    own_feedback : bool
        False: estimate only (:attr:`feedback` 0), for a controller acting on the
        estimates through the drive, whose whole request is then the feedforward input.
    initial_bias : float
        Bias the estimate starts from, m/s^2 (with its variance ``bias_variance``).

    Every number of the running state is in :attr:`memory` (its layout: ``M_*`` here);
    ``z``, ``p`` and ``ref`` are views of it, and setting them writes into it.
    """

    def __init__(
        self,
        design: ObserverDesign,
        stuck_detection_time: float = DEFAULT_STUCK_DETECTION,
        initial_bias: float = 0.0,
        bias_variance: float = 0.05**2,
        outlier_threshold: float = DEFAULT_OUTLIER_THRESHOLD,
        bias_jump_samples: int = DEFAULT_BIAS_JUMP_SAMPLES,
        own_feedback: bool = True,
    ):
        self.design = design
        #: False: an estimator only; the correction is 0 and the drive is taken to be
        #: asked the feedforward alone (another controller's share included in it).
        self.own_feedback = bool(own_feedback)
        self.stuck_detection_time = check_positive(
            "stuck_detection_time", stuck_detection_time, "s"
        )
        self.outlier_threshold = check_positive("outlier_threshold", outlier_threshold)
        if int(bias_jump_samples) != bias_jump_samples or bias_jump_samples < 1:
            raise ParameterError(
                f"bias_jump_samples = {bias_jump_samples!r}: a whole number of samples >= 1"
            )
        self.bias_jump_samples = int(bias_jump_samples)
        #: The running state (module constants ``M_*``): one array for the state's life.
        self.memory = np.zeros(M_OUTLIERS + self.bias_jump_samples)
        self.z[5] = initial_bias
        # a truck at rest and straight: small uncertainty, except the bias
        self.p = np.diag([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, bias_variance])
        self.gain = design.checked_feedback_gain()
        self._gain = self.gain.tolist()
        self._model: tuple[float, _StepModel] | None = None  # (h, its models)
        self._rows: dict[tuple[int, float], tuple[list[float], float]] = {}
        self._filter_step: float | None = None
        self._filter = 0.0
        #: The ages of the last samples used, resolved, s (learnt from the sample times):
        #: [the encoder's, the accelerometer's], None before the first.
        self.last_ages: list[float | None] = [None, None]

    # -- the state, in memory ------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """The estimate (:data:`STATES`), a view of :attr:`memory`."""
        return self.memory[M_Z:M_P]

    @z.setter
    def z(self, value) -> None:
        self.memory[M_Z:M_P] = np.asarray(value, dtype=float).ravel()

    @property
    def p(self) -> np.ndarray:
        """Its covariance (6 x 6), a view of :attr:`memory`."""
        return self.memory[M_P:M_REF].reshape(6, 6)

    @p.setter
    def p(self, value) -> None:
        self.memory[M_P:M_REF] = np.asarray(value, dtype=float).ravel()

    @property
    def ref(self) -> np.ndarray:
        """The reference model's state (x_ref, v_ref, y_ref, y_ref', a_c), a view."""
        return self.memory[M_REF:M_LAST]

    @ref.setter
    def ref(self, value) -> None:
        self.memory[M_REF:M_LAST] = np.asarray(value, dtype=float).ravel()

    def _optional(self, index: int, flag: int) -> float | None:
        return self.memory.item(index) if self.memory.item(flag) else None

    def _set_optional(self, index: int, flag: int, value: float | None) -> None:
        self.memory[index] = 0.0 if value is None else float(value)
        self.memory[flag] = 0.0 if value is None else 1.0

    last_acc = property(
        lambda self: self._optional(M_LAST, M_HAS_LAST),
        lambda self, v: self._set_optional(M_LAST, M_HAS_LAST, v),
        doc="The last accelerometer value used, or None.",
    )
    acc_time = property(
        lambda self: self._optional(M_ACC_TIME, M_HAS_ACC_TIME),
        lambda self, v: self._set_optional(M_ACC_TIME, M_HAS_ACC_TIME, v),
        doc="The accelerometer's sample time last used (learnt ages), or None.",
    )
    enc_time = property(
        lambda self: self._optional(M_ENC_TIME, M_HAS_ENC_TIME),
        lambda self, v: self._set_optional(M_ENC_TIME, M_HAS_ENC_TIME, v),
        doc="The encoder's sample time last used (learnt ages), or None.",
    )

    @property
    def counts(self) -> tuple[float, float] | None:
        """The sensors' sample counts last seen (accelerometer, encoder), or None."""
        m = self.memory
        return (m.item(M_ACC_COUNT), m.item(M_ENC_COUNT)) if m.item(M_HAS_COUNTS) else None

    @counts.setter
    def counts(self, value) -> None:
        m = self.memory
        m[M_ACC_COUNT], m[M_ENC_COUNT] = (0.0, 0.0) if value is None else value
        m[M_HAS_COUNTS] = 0.0 if value is None else 1.0

    @property
    def unchanged_for(self) -> float:
        """How long the accelerometer's value has not changed, s."""
        return self.memory.item(M_UNCHANGED)

    @unchanged_for.setter
    def unchanged_for(self, value: float) -> None:
        self.memory[M_UNCHANGED] = value

    @property
    def accelerometer_used(self) -> bool:
        """Whether the accelerometer counts as live: its value changed within
        ``stuck_detection_time``."""
        return self.memory.item(M_UNCHANGED) < self.stuck_detection_time

    @property
    def bias_jumps(self) -> int:
        """How many jumps of the accelerometer's bias were taken."""
        return int(self.memory.item(M_JUMPS))

    @bias_jumps.setter
    def bias_jumps(self, value: int) -> None:
        self.memory[M_JUMPS] = int(value)

    @property
    def outliers(self) -> list[float]:
        """The innovations of the outliers in a row so far (one sign), m/s^2."""
        n = int(self.memory.item(M_OUTLIER_COUNT))
        return self.memory[M_OUTLIERS : M_OUTLIERS + n].tolist()

    @outliers.setter
    def outliers(self, values) -> None:
        values = [float(v) for v in values]
        if len(values) >= self.bias_jump_samples:
            raise ValueError(
                f"{len(values)} outliers in a row, but a bias jump is taken at "
                f"bias_jump_samples = {self.bias_jump_samples}"
            )
        self.memory[M_OUTLIER_COUNT] = len(values)
        self.memory[M_OUTLIERS : M_OUTLIERS + len(values)] = values

    # -- the models -----------------------------------------------------------------
    def _filter_delay(self, h: float) -> float:
        """:func:`held_filter_delay` of the accelerometer at step h (cached)."""
        if self._filter_step != h:
            self._filter_step = h
            self._filter = held_filter_delay(h, self.design.accelerometer_filter_time_constant)
        return self._filter

    def step_model(self, h: float) -> _StepModel:
        """The checked models over a step of h (:meth:`ObserverDesign.checked_models`), as
        lists (cached for the last h)."""
        if self._model is None or self._model[0] != h:
            self._model = (h, _StepModel(self.design.checked_models(h)))
        return self._model[1]

    def measurement_row(self, index: int, age: float) -> tuple[list[float], float]:
        """(row ``index`` of C', its offset) for a sample ``age`` s old
        (:meth:`ObserverDesign.checked_row`), the row as a list (a few cached)."""
        key = (index, age)
        found = self._rows.get(key)
        if found is None:
            row, offset = self.design.checked_row(index, age)
            if len(self._rows) >= 16:
                self._rows.clear()
            found = self._rows[key] = (row.tolist(), offset)
        return found

    def sample_age(self, index: int, time: float, sample_time: float, step_size: float) -> float:
        """How old a sample of measurement ``index`` (0 the encoder's, 1 the
        accelerometer's) made at ``sample_time`` is at a step of ``step_size`` from
        ``time`` (:meth:`step`): time - sample_time, the accelerometer's plus its
        low-pass's delay, resolved to :data:`AGE_RESOLUTION`."""
        if index == 0:
            return round(time - sample_time, 9)
        return round(time - sample_time + self._filter_delay(step_size), 9)

    def nominal_ages(self, step_size: float) -> tuple[float, float]:
        """:meth:`ObserverDesign.nominal_ages`, resolved as :meth:`sample_age` resolves
        them when they are learnt."""
        if self.design.sample_age_source == AGES_FROM_SAMPLE_TIMES:
            return round(step_size, 9), round(step_size + self._filter_delay(step_size), 9)
        return self.design.nominal_ages(step_size)

    # -- the step -------------------------------------------------------------------
    def step(
        self,
        step_size: float,
        encoder: float,
        encoder_valid: bool,
        accelerometer: float,
        feedforward: float,
        delivered: float,
        time: float = 0.0,
        accelerometer_time: float = 0.0,
        encoder_time: float = 0.0,
        accelerometer_samples: float = 0.0,
        encoder_samples: float = 0.0,
    ) -> None:
        """Correct with the measurements at t, predict to t + h (module docstring).

        The drive's request over the step is the feedforward plus this observer's own
        correction output at t (the drive's report corrects what its limits cut).

        With ages learnt from the sample times (``sample_age_source`` 1), ``time`` is
        the step's start t and ``accelerometer_time``, ``encoder_time`` the sensors'
        ``sample_time``: a sample is t - sample_time old (the accelerometer's plus its
        low-pass delay), resolved to :data:`AGE_RESOLUTION`, and is used once: a step
        whose sensors made no new sample (``accelerometer_samples``, ``encoder_samples``:
        their counts; a step shorter than the sample period) only predicts, and one in
        which a sensor made more than one (a step longer than its period: the others
        are lost) is refused (ParameterError). Else every step corrects with the fixed
        ages.

        The used measurements (the encoder's, the accelerometer's, the drive's report)
        correct the estimate (:func:`kalman_correction`), which is then predicted
        (:func:`kalman_prediction`), the reference with it; every sum in order, as the
        native step takes it. The state changes only when the step succeeds.
        """
        correction = self.feedback
        request = feedforward + correction
        model = self.step_model(step_size)
        s = self.memory[:M_OUTLIERS].tolist()  # the state's numbers, written back at the end
        outliers = self.outliers
        learnt = self.design.sample_age_source == AGES_FROM_SAMPLE_TIMES
        if learnt:
            counts = (accelerometer_samples, encoder_samples)
            if s[M_HAS_COUNTS]:
                before = (s[M_ACC_COUNT], s[M_ENC_COUNT])
                for name, now, last in zip(("accelerometer", "encoder"), counts, before):
                    if now - last > 1.0:
                        raise ParameterError(
                            f"the {name} made {now - last:g} samples in one step of "
                            f"{step_size!r} s, and the observer sees only the last: a "
                            "communication step longer than the sensors' sample period "
                            "loses samples; step at most 1 / sample_rate"
                        )
            new_acc = not s[M_HAS_COUNTS] or counts[0] != s[M_ACC_COUNT]
            new_enc = not s[M_HAS_COUNTS] or counts[1] != s[M_ENC_COUNT]
            interval = accelerometer_time - s[M_ACC_TIME] if s[M_HAS_ACC_TIME] else step_size
            s[M_ACC_TIME], s[M_HAS_ACC_TIME] = accelerometer_time, 1.0
            s[M_ENC_TIME], s[M_HAS_ENC_TIME] = encoder_time, 1.0
            s[M_ACC_COUNT], s[M_ENC_COUNT], s[M_HAS_COUNTS] = counts[0], counts[1], 1.0
        else:
            new_acc = new_enc = True
            interval = step_size
        if new_acc:
            if s[M_HAS_LAST] and accelerometer == s[M_LAST]:
                s[M_UNCHANGED] += interval
            else:
                s[M_UNCHANGED] = 0.0
            s[M_LAST], s[M_HAS_LAST] = accelerometer, 1.0
        used = s[M_UNCHANGED] < self.stuck_detection_time
        z, p = s[M_Z:M_P], s[M_P:M_REF]
        # the samples used, each with its row of C' and offset: the samples are of the
        # truck a delay ago, C z(t - d) = C' z(t) - offset r
        rows, measurements = [], []
        if encoder_valid and new_enc:
            rows.append(0)
            measurements.append(self._measurement(0, model, time, encoder_time, step_size))
        if new_acc and used:
            row, offset = self._measurement(1, model, time, accelerometer_time, step_size)
            plausible, jumped = self._accelerometer_plausible(
                z, p, outliers, row, model.r[1][1], accelerometer + offset * request
            )
            s[M_JUMPS] += 1.0 if jumped else 0.0
            if plausible:
                rows.append(1)
                measurements.append((row, offset))
        if new_acc or new_enc:  # the drive's report with the samples, once per sample
            rows.append(2)
            measurements.append((model.c[2], model.offset[2]))  # of the step's start
        if rows:
            samples = (encoder, accelerometer, delivered)
            measured = [samples[i] + o * request for i, (_, o) in zip(rows, measurements)]
            z, p = kalman_correction(
                z,
                p,
                [row for row, _ in measurements],
                [[model.r[i][j] for j in rows] for i in rows],
                measured,
            )
        z, p = kalman_prediction(z, p, model.phi, model.gamma, model.qd, request)
        # the reference: what the delivered acceleration less the correction's share does
        ref = s[M_REF:M_LAST]
        ref = [
            in_order_dot(model.phi_ref[i], ref)
            + model.gamma_a[i] * delivered
            + model.gamma_u[i] * correction
            for i in range(5)
        ]
        if not all(map(math.isfinite, z + p + ref)):
            raise ParameterError("the observer's estimate is not finite (inputs out of range)")
        s[M_Z:M_LAST] = z + p + ref
        s[M_OUTLIER_COUNT] = float(len(outliers))
        self.memory[:M_OUTLIERS] = s
        self.memory[M_OUTLIERS : M_OUTLIERS + len(outliers)] = outliers

    def _measurement(self, index, model, time, sample_time, step_size):
        """(row ``index`` of C', its offset) for this step's sample: the fixed ages'
        (the step's model), or for the sample's age learnt from its sample time (a row
        depends on its own sample's age alone)."""
        if self.design.sample_age_source != AGES_FROM_SAMPLE_TIMES:
            return model.c[index], model.offset[index]
        age = self.sample_age(index, time, sample_time, step_size)
        self.last_ages[index] = age
        return self.measurement_row(index, age)

    def _accelerometer_plausible(self, z, p, outliers, row, variance, sample):
        """(whether to use this accelerometer sample, whether a jump of its bias was
        taken): z, p (lists, 6 and 36) and ``outliers`` changed in place.

        The tip's acceleration -(k y + c y')/m_tip cannot step: y and y' are continuous.
        A sample whose innovation exceeds ``outlier_threshold`` standard deviations
        (sqrt((c P) c^T + variance), sums in order) is not used; ``bias_jump_samples``
        of them in a row, of one sign, are a jump of the sensor: their mean innovation
        (summed in order) is added to the bias estimate (its variance grows by its
        square), and the samples are used again from the next one.
        """
        innovation = sample - _dot6(row, z)
        rp = [_dot6(row, p[j::6]) for j in range(6)]
        sigma = math.sqrt(_dot6(rp, row) + variance)
        if abs(innovation) <= self.outlier_threshold * sigma:
            outliers.clear()
            return True, False
        if outliers and _sign(outliers[-1]) != _sign(innovation):
            outliers.clear()
        outliers.append(innovation)
        if len(outliers) < self.bias_jump_samples:
            return False, False
        total = 0.0
        for value in outliers:
            total += value
        jump = total / len(outliers)
        z[5] += jump
        p[35] += jump * jump
        outliers.clear()
        return False, True

    @property
    def error(self) -> np.ndarray:
        """(x^_t - x_ref, v^_t - v_ref, y^ - y_ref, y^' - y_ref', a_c): what was not predicted."""
        e = self.z[:5] - self.ref
        e[4] = self.ref[4]
        return e

    @property
    def feedback(self) -> float:
        """u = -K error, m/s^2 (the sum in order); 0 while the accelerometer counts as
        stuck.

        The sway estimate then coasts on the model, and the model's own error
        (a few % of the deflection during braking) would be fed back as if it
        were sway; the feedforward alone drives the truck until the sensor is back.
        """
        m = self.memory
        if not self.own_feedback or m.item(M_UNCHANGED) >= self.stuck_detection_time:
            return 0.0
        zr = m[M_Z:M_LAST].tolist()
        error = [zr[i] - zr[M_REF + i] for i in range(4)] + [zr[M_REF + 4]]
        return -in_order_dot(self._gain, error)

    def state(self) -> dict:
        return {
            "z": self.z.tolist(),
            "p": self.p.tolist(),
            "ref": self.ref.tolist(),
            "last": self.last_acc,
            "acc_time": self.acc_time,
            "enc_time": self.enc_time,
            "counts": None if self.counts is None else list(self.counts),
            "unchanged": self.unchanged_for,
            "outliers": self.outliers,
            "jumps": self.bias_jumps,
        }

    def restore(self, d: dict) -> None:
        """Put back a :meth:`state` (into :attr:`memory`, in place)."""
        z, p, ref = (np.array(d[k], float) for k in ("z", "p", "ref"))
        if z.shape != (6,) or p.shape != (6, 6) or ref.shape != (5,):
            raise ValueError(f"an observer state of shapes {z.shape}, {p.shape}, {ref.shape}")
        self.z, self.p, self.ref = z, p, ref
        self.last_acc = None if d["last"] is None else float(d["last"])
        self.acc_time = None if d["acc_time"] is None else float(d["acc_time"])
        self.enc_time = None if d["enc_time"] is None else float(d["enc_time"])
        counts = d["counts"]
        self.counts = None if counts is None else (float(counts[0]), float(counts[1]))
        self.unchanged_for = float(d["unchanged"])
        self.outliers = [float(v) for v in d["outliers"]]
        self.bias_jumps = int(d["jumps"])
