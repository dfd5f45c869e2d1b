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

    def checked_measurement(self, encoder_age: float, accelerometer_age: float):
        """:meth:`delayed_measurement_at` for these ages, checked (computed once)."""
        return _checked_measurement(self, encoder_age, accelerometer_age)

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
        """(C', o) of :meth:`delayed_measurement` for samples of these ages, s."""
        a, b, c, _ = self.continuous()
        n = a.shape[0]
        rows, offsets = [], []
        for i, d in enumerate((encoder_age, accelerometer_age, 0.0)):
            m = np.zeros((n + 1, n + 1))
            m[:n, :n], m[:n, n] = a * d, b * d
            e = scipy.linalg.expm(m)
            back = np.linalg.inv(e[:n, :n])
            rows.append(c[i] @ back)
            offsets.append(c[i] @ back @ e[:n, n])
        return np.array(rows), np.array(offsets)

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


@functools.lru_cache(maxsize=16)
def _checked_measurement(design: ObserverDesign, encoder_age: float, accelerometer_age: float):
    """The checked (C', o) for samples of these ages, read-only."""
    return _read_only(
        numerically(
            f"the observer's measurement model for samples {encoder_age!r} s and "
            f"{accelerometer_age!r} s old",
            design.delayed_measurement_at,
            encoder_age,
            accelerometer_age,
        )
    )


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
        self.z = np.zeros(6)
        self.z[5] = initial_bias
        # a truck at rest and straight: small uncertainty, except the bias
        self.p = np.diag([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, bias_variance])
        self.ref = np.zeros(5)
        self.gain = design.checked_feedback_gain()
        self._step = None
        self._model = None
        self.last_acc: float | None = None
        self.acc_time: float | None = None  # the sample times last used (learnt ages)
        self.enc_time: float | None = None
        self.counts: tuple[float, float] | None = None  # and the sensors' sample counts
        self._filter_step: float | None = None
        self._filter = 0.0
        self.unchanged_for = 0.0
        self.accelerometer_used = True
        self.outlier_threshold = check_positive("outlier_threshold", outlier_threshold)
        if int(bias_jump_samples) != bias_jump_samples or bias_jump_samples < 1:
            raise ParameterError(
                f"bias_jump_samples = {bias_jump_samples!r}: a whole number of samples >= 1"
            )
        self.bias_jump_samples = int(bias_jump_samples)
        self.outliers: list[float] = []
        self.bias_jumps = 0

    def _filter_delay(self, h: float) -> float:
        """:func:`held_filter_delay` of the accelerometer at step h (cached)."""
        if self._filter_step != h:
            self._filter_step = h
            self._filter = held_filter_delay(h, self.design.accelerometer_filter_time_constant)
        return self._filter

    def _models(self, h):
        if h != self._step:
            self._model = self.design.checked_models(h)
            self._step = h
        return self._model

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
        """
        correction = self.feedback
        request = feedforward + correction
        (phi, gamma, qd, _, r), (phi_ref, gamma_a, gamma_u), (c, offset) = self._models(step_size)
        if self.design.sample_age_source == AGES_FROM_SAMPLE_TIMES:
            counts = (accelerometer_samples, encoder_samples)
            if self.counts is not None:
                for name, now, before in zip(("accelerometer", "encoder"), counts, self.counts):
                    if now - before > 1.0:
                        raise ParameterError(
                            f"the {name} made {now - before:g} samples in one step of "
                            f"{step_size!r} s, and the observer sees only the last: a "
                            "communication step longer than the sensors' sample period "
                            "loses samples; step at most 1 / sample_rate"
                        )
            new_acc = self.counts is None or counts[0] != self.counts[0]
            new_enc = self.counts is None or counts[1] != self.counts[1]
            interval = step_size if self.acc_time is None else accelerometer_time - self.acc_time
            self.acc_time, self.enc_time, self.counts = accelerometer_time, encoder_time, counts
            c, offset = self.design.checked_measurement(
                round(time - encoder_time, 9),
                round(time - accelerometer_time + self._filter_delay(step_size), 9),
            )
        else:
            new_acc = new_enc = True
            interval = step_size
        if new_acc:
            if accelerometer == self.last_acc:
                self.unchanged_for += interval
            else:
                self.unchanged_for = 0.0
            self.last_acc = accelerometer
            self.accelerometer_used = self.unchanged_for < self.stuck_detection_time
        rows = []
        if encoder_valid and new_enc:
            rows.append(0)
        if (
            new_acc
            and self.accelerometer_used
            and self._accelerometer_plausible(c[1], r[1, 1], accelerometer + offset[1] * request)
        ):
            rows.append(1)
        if new_acc or new_enc:  # the drive's report with the samples, once per sample
            rows.append(2)
        if rows:
            cm, rm = c[rows], r[np.ix_(rows, rows)]
            # the samples are of the truck a delay ago: C z(t - d) = C' z(t) - offset r
            meas = np.array([encoder, accelerometer, delivered])[rows] + offset[rows] * request
            s = cm @ self.p @ cm.T + rm
            k = np.linalg.solve(s, cm @ self.p).T
            self.z = self.z + k @ (meas - cm @ self.z)
            ikc = np.eye(6) - k @ cm
            self.p = ikc @ self.p @ ikc.T + k @ rm @ k.T  # Joseph form: stays symmetric PSD
        self.z = phi @ self.z + gamma * request
        self.p = phi @ self.p @ phi.T + qd
        self.p = 0.5 * (self.p + self.p.T)
        # the reference: what the delivered acceleration less the correction's share does
        self.ref = phi_ref @ self.ref + gamma_a * delivered + gamma_u * correction
        if not (np.all(np.isfinite(self.z)) and np.all(np.isfinite(self.p))):
            raise ParameterError("the observer's estimate is not finite (inputs out of range)")

    def _accelerometer_plausible(self, row: np.ndarray, variance: float, sample: float) -> bool:
        """Whether to use this accelerometer sample; takes a jump of its bias when it persists.

        The tip's acceleration -(k y + c y')/m_tip cannot step: y and y' are continuous.
        A sample whose innovation exceeds ``outlier_threshold`` standard deviations is not
        used; ``bias_jump_samples`` of them in a row, of one sign, are a jump of the sensor:
        their mean innovation is added to the bias estimate (its variance grows by its
        square), and the samples are used again from the next one.
        """
        innovation = float(sample - row @ self.z)
        sigma = math.sqrt(row @ self.p @ row + variance)
        if abs(innovation) <= self.outlier_threshold * sigma:
            self.outliers = []
            return True
        if self.outliers and np.sign(self.outliers[-1]) != np.sign(innovation):
            self.outliers = []
        self.outliers.append(float(innovation))
        if len(self.outliers) >= self.bias_jump_samples:
            jump = float(np.mean(self.outliers))
            self.z[5] += jump
            self.p[5, 5] += jump * jump
            self.bias_jumps += 1
            self.outliers = []
        return False

    @property
    def error(self) -> np.ndarray:
        """(x^_t - x_ref, v^_t - v_ref, y^ - y_ref, y^' - y_ref', a_c): what was not predicted."""
        e = self.z[:5] - self.ref
        e[4] = self.ref[4]
        return e

    @property
    def feedback(self) -> float:
        """u = -K error, m/s^2; 0 while the accelerometer counts as stuck.

        The sway estimate then coasts on the model, and the model's own error
        (a few % of the deflection during braking) would be fed back as if it
        were sway; the feedforward alone drives the truck until the sensor is back.
        """
        if not self.own_feedback or self.unchanged_for >= self.stuck_detection_time:
            return 0.0
        return float(-self.gain @ self.error)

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
            "outliers": list(self.outliers),
            "jumps": self.bias_jumps,
        }

    def restore(self, d: dict) -> None:
        self.z, self.p = np.array(d["z"], float), np.array(d["p"], float)
        self.ref = np.array(d["ref"], float)
        self.last_acc = None if d["last"] is None else float(d["last"])
        self.acc_time = None if d["acc_time"] is None else float(d["acc_time"])
        self.enc_time = None if d["enc_time"] is None else float(d["enc_time"])
        counts = d["counts"]
        self.counts = None if counts is None else (float(counts[0]), float(counts[1]))
        self.unchanged_for = float(d["unchanged"])
        self.outliers = [float(v) for v in d["outliers"]]
        self.bias_jumps = int(d["jumps"])
