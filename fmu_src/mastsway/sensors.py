r"""Sensors a truck carries: a mast-head accelerometer and the drive's wheel encoder.

Both sample at their own rate, sample n at t_n = t_0 + n / f_s, and hold the
last sample between. A sample due within a communication step (t, t + h] is
made from the inputs the step holds (their values at t), so a sensor adds at
most one step of delay to its own.

Accelerometer (defaults: a low-noise MEMS accelerometer of the ADXL355 class:
about 25 ug/sqrt(Hz), +-2 g, 20 bit, output data rate up to 4 kHz; the bias
is what is left after the installation is calibrated at rest)

.. math::

    \tau_f \dot a_f + a_f = a, \qquad \tau_f = 1 / (2 \pi B)

    m_n = Q\!\left(\operatorname{sat}_{R}\left(a_f(t_n) + b_n + \sigma w_n\right)\right),
    \qquad \sigma = n_a \sqrt{f_s / 2}

    b_n = b_{n-1} + \sigma_b \sqrt{1/f_s}\, v_n

with a the true acceleration, B the bandwidth, n_a the noise density
(one-sided, white up to the Nyquist frequency of the samples), b the bias
(a random walk of density sigma_b: the bias drift), sat_R the range and Q
rounding to the least significant bit. w_n and v_n are standard normal draws
from one seeded generator (numpy's PCG64), two per sample in that order: a
seed gives the same noise at every sample whatever the step size, the engine
or a fault, so runs compare sample for sample.

Wheel encoder (defaults: a 64-pulse motor bearing sensor read in quadrature,
256 counts per motor revolution, a 20:1 gear to a 0.17 m drive wheel: 0.21 mm
of travel per count)

.. math::

    N_n = \lfloor x(t_n) / d \rfloor, \quad d = \frac{2 \pi r_w}{c_{rev} G}

and the measured position N_n d; the velocity is the count difference over
the last ``velocity_window`` (what a drive controller reports).

Faults (one per sensor, from ``fault_time`` on): the accelerometer's output
stuck at its last value for ``fault_duration``, a bias step, or its noise
multiplied; the encoder lost (its counts stop, ``signal_valid`` drops to 0, as
a drive's broken-wire detection reports it).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .manoeuvre import time_slack
from .parameters import (
    ParameterError,
    check_finite,
    check_nonnegative,
    check_positive,
    enum_from_value,
)

#: 1 ug in m/s^2 (standard gravity).
MICRO_G = 9.80665e-6

# Accelerometer defaults (module docstring)
DEFAULT_NOISE_DENSITY = 25.0 * MICRO_G  # m/s^2/sqrt(Hz)
DEFAULT_BIAS = 2000.0 * MICRO_G  # 2 mg after calibration at rest
DEFAULT_BIAS_DRIFT = 20.0 * MICRO_G  # m/s^2/sqrt(s), random walk
DEFAULT_SAMPLE_RATE = 1000.0  # Hz
DEFAULT_BANDWIDTH = 250.0  # Hz, a quarter of the output data rate
DEFAULT_RANGE = 2.0 * 9.80665  # m/s^2, +-2 g
DEFAULT_RESOLUTION = 2.0 * DEFAULT_RANGE / 2**20  # m/s^2, 20 bit over the range
#: Most steps of the quantizer over the range: 2^53, the integers a double holds
#: exactly (a finer resolution overflows, or rounds to nothing a double can tell).
MAX_QUANTIZATION_STEPS = 2.0**53
# Encoder defaults
DEFAULT_COUNTS_PER_REVOLUTION = 256.0
DEFAULT_GEAR_RATIO = 20.0
DEFAULT_WHEEL_RADIUS = 0.17  # m
DEFAULT_ENCODER_RATE = 1000.0  # Hz
DEFAULT_VELOCITY_WINDOW = 0.01  # s
#: Smallest travel per count, m: 2^53 counts (what a double counts exactly) of it are
#: 9 km of travel; a finer one would count a truck's travel inexactly, or overflow.
MIN_DISTANCE_PER_COUNT = 1e-12


class AccelerometerFault(enum.IntEnum):
    """The accelerometer's fault (FMU parameter ``fault``)."""

    NONE = 0
    STUCK = 1
    BIAS_STEP = 2
    NOISE = 3


class EncoderFault(enum.IntEnum):
    """The encoder's fault (FMU parameter ``fault``)."""

    NONE = 0
    LOST = 1


def _sample_index(time: float, start: float, rate: float) -> int:
    """Index of the last sample due at or before ``time``, the first due at ``start``.

    A sample due within :func:`mastsway.manoeuvre.time_slack` after ``time`` counts
    as due: a host that keeps time as t += h is a few 1e-13 s short of t0 + k h after
    seconds (1e-12 s at 11.6 s at 1 ms), and must get the same samples.
    """
    return math.floor((time - start + time_slack(time)) * rate)


@dataclass(frozen=True)
class Accelerometer:
    """Parameters of the accelerometer (module docstring), SI units."""

    noise_density: float = DEFAULT_NOISE_DENSITY
    bias: float = DEFAULT_BIAS
    bias_drift: float = DEFAULT_BIAS_DRIFT
    sample_rate: float = DEFAULT_SAMPLE_RATE
    bandwidth: float = DEFAULT_BANDWIDTH
    measurement_range: float = DEFAULT_RANGE
    resolution: float = DEFAULT_RESOLUTION
    seed: int = 1
    fault: AccelerometerFault = AccelerometerFault.NONE
    fault_time: float = 5.0
    fault_duration: float = 0.5
    fault_bias_step: float = 0.05
    fault_noise_factor: float = 2.0

    def __post_init__(self):
        object.__setattr__(self, "fault", enum_from_value(AccelerometerFault, "fault", self.fault))
        check_nonnegative("noise_density", self.noise_density, "m/s2/sqrt(Hz)")
        check_finite("bias", self.bias, "m/s2")
        check_nonnegative("bias_drift", self.bias_drift, "m/s2/sqrt(s)")
        check_positive("sample_rate", self.sample_rate, "Hz")
        check_positive("bandwidth", self.bandwidth, "Hz")
        check_positive("measurement_range", self.measurement_range, "m/s2")
        check_nonnegative("resolution", self.resolution, "m/s2")
        # the output is rounded to a whole number of steps within the range: that
        # number must be one a double holds (1e-308 overflowed mid-run)
        if self.resolution > 0.0 and not (
            self.measurement_range / self.resolution <= MAX_QUANTIZATION_STEPS
        ):
            raise ParameterError(
                f"resolution = {self.resolution!r} m/s2: more than 2^53 steps over "
                f"measurement_range = {self.measurement_range!r} m/s2, finer than a double "
                "counts (0: no quantization)"
            )
        if not 0 <= int(self.seed) < 2**31 or int(self.seed) != self.seed:
            raise ParameterError(f"seed = {self.seed!r}: an integer from 0 to 2^31 - 1")
        check_finite("fault_time", self.fault_time, "s")
        check_nonnegative("fault_duration", self.fault_duration, "s")
        check_finite("fault_bias_step", self.fault_bias_step, "m/s2")
        check_nonnegative("fault_noise_factor", self.fault_noise_factor)

    @property
    def noise_std(self) -> float:
        """sigma = n_a sqrt(f_s / 2), m/s^2: the white noise of one sample."""
        return self.noise_density * math.sqrt(self.sample_rate / 2.0)


class AccelerometerState:
    """An accelerometer while it runs: filter, bias, generator and the held sample."""

    def __init__(self, sensor: Accelerometer, start_time: float, true_acceleration: float = 0.0):
        self.sensor = sensor
        self.start = float(start_time)
        self.filtered = float(true_acceleration)
        self.bias = sensor.bias
        self.rng = np.random.Generator(np.random.PCG64(int(sensor.seed)))
        self.index = -1
        self.time = self.start
        self.value = 0.0
        #: time of the input the last sample was made from (the start of its step)
        self.sample_time = self.start
        self.stuck_value: float | None = None
        self._sample(self.start)

    def _noise_factor(self, t: float) -> float:
        s = self.sensor
        return (
            s.fault_noise_factor
            if s.fault == AccelerometerFault.NOISE and t >= s.fault_time
            else 1.0
        )

    def _sample(self, t: float) -> None:
        s = self.sensor
        w, v = self.rng.standard_normal(2)
        self.index += 1
        if self.index > 0:
            self.bias += s.bias_drift * math.sqrt(1.0 / s.sample_rate) * v
        bias = self.bias
        if s.fault == AccelerometerFault.BIAS_STEP and t >= s.fault_time:
            bias += s.fault_bias_step
        raw = self.filtered + bias + s.noise_std * self._noise_factor(t) * w
        raw = min(max(raw, -s.measurement_range), s.measurement_range)
        if s.resolution > 0.0:
            raw = round(raw / s.resolution) * s.resolution
        if (
            s.fault == AccelerometerFault.STUCK
            and s.fault_time <= t < s.fault_time + s.fault_duration
        ):
            if self.stuck_value is None:
                self.stuck_value = self.value
            raw = self.stuck_value
        self.value = raw

    def step(self, time: float, step_size: float, true_acceleration: float) -> None:
        """Advance over (time, time + h] with ``true_acceleration`` held."""
        s = self.sensor
        rate = 2.0 * math.pi * s.bandwidth
        last = _sample_index(time + step_size, self.start, s.sample_rate)
        t = time
        while self.index < last:
            t_n = self.start + (self.index + 1) / s.sample_rate
            dt = max(t_n - t, 0.0)
            self.filtered = true_acceleration + (self.filtered - true_acceleration) * math.exp(
                -rate * dt
            )
            t = t_n
            self._sample(t_n)
            self.sample_time = time  # made from the input held from the step's start
        dt = max(time + step_size - t, 0.0)
        self.filtered = true_acceleration + (self.filtered - true_acceleration) * math.exp(
            -rate * dt
        )
        self.time = time + step_size

    def state(self) -> dict:
        """Plain numbers and the generator's state, for FMU state get/set."""
        return {
            "filtered": self.filtered,
            "bias": self.bias,
            "index": self.index,
            "time": self.time,
            "value": self.value,
            "sample_time": self.sample_time,
            "stuck": self.stuck_value,
            "rng": self.rng.bit_generator.state,
        }

    def restore(self, d: dict) -> None:
        self.filtered, self.bias = float(d["filtered"]), float(d["bias"])
        self.index, self.time, self.value = int(d["index"]), float(d["time"]), float(d["value"])
        self.sample_time = float(d["sample_time"])
        self.stuck_value = None if d["stuck"] is None else float(d["stuck"])
        self.rng.bit_generator.state = d["rng"]


@dataclass(frozen=True)
class WheelEncoder:
    """Parameters of the wheel encoder (module docstring), SI units."""

    counts_per_revolution: float = DEFAULT_COUNTS_PER_REVOLUTION
    gear_ratio: float = DEFAULT_GEAR_RATIO
    wheel_radius: float = DEFAULT_WHEEL_RADIUS
    sample_rate: float = DEFAULT_ENCODER_RATE
    velocity_window: float = DEFAULT_VELOCITY_WINDOW
    fault: EncoderFault = EncoderFault.NONE
    fault_time: float = 5.0

    def __post_init__(self):
        object.__setattr__(self, "fault", enum_from_value(EncoderFault, "fault", self.fault))
        check_positive("counts_per_revolution", self.counts_per_revolution)
        check_positive("gear_ratio", self.gear_ratio)
        check_positive("wheel_radius", self.wheel_radius, "m")
        check_positive("sample_rate", self.sample_rate, "Hz")
        check_positive("velocity_window", self.velocity_window, "s")
        check_finite("fault_time", self.fault_time, "s")
        if self.velocity_window * self.sample_rate > 1e5:
            raise ParameterError(
                f"velocity_window = {self.velocity_window!r} s: more than 100 000 samples"
            )
        try:
            d = self.distance_per_count
        except ZeroDivisionError:  # counts_per_revolution gear_ratio underflows to 0
            d = math.inf
        if not (MIN_DISTANCE_PER_COUNT <= d < math.inf):  # 0 or inf: a division mid-run
            raise ParameterError(
                f"wheel_radius = {self.wheel_radius!r} m, counts_per_revolution = "
                f"{self.counts_per_revolution!r}, gear_ratio = {self.gear_ratio!r}: a travel "
                f"of {d!r} m per count, which must be finite and at least "
                f"{MIN_DISTANCE_PER_COUNT!r} m (2^53 counts of it: 9 km)"
            )

    @property
    def distance_per_count(self) -> float:
        """d = 2 pi r_w / (c_rev G), m."""
        return 2.0 * math.pi * self.wheel_radius / (self.counts_per_revolution * self.gear_ratio)

    @property
    def window_samples(self) -> int:
        """Samples the velocity is differenced over (at least 1)."""
        return max(1, round(self.velocity_window * self.sample_rate))


class EncoderState:
    """An encoder while it runs: counts of the last samples."""

    def __init__(self, sensor: WheelEncoder, start_time: float, position: float = 0.0):
        self.sensor = sensor
        self.start = float(start_time)
        self.origin = float(position)
        self.index = 0
        self.counts = [0] * (sensor.window_samples + 1)
        self.valid = True
        #: time of the input the last sample was made from (the start of its step)
        self.sample_time = self.start

    def _count(self, position: float) -> int:
        counts = (position - self.origin) / self.sensor.distance_per_count + 1e-9
        if not abs(counts) <= MAX_QUANTIZATION_STEPS:  # inf would overflow mid-run
            raise ParameterError(
                f"input true_position = {position!r} m: more than 2^53 counts of "
                f"{self.sensor.distance_per_count!r} m from the origin {self.origin!r} m"
            )
        return math.floor(counts)

    def step(self, time: float, step_size: float, position: float) -> None:
        s = self.sensor
        last = _sample_index(time + step_size, self.start, s.sample_rate)
        while self.index < last:
            self.index += 1
            t_n = self.start + self.index / s.sample_rate
            if s.fault == EncoderFault.LOST and t_n >= s.fault_time:
                self.valid = False
            count = self.counts[-1] if not self.valid else self._count(position)
            self.counts = self.counts[1:] + [count]
            self.sample_time = time

    @property
    def position(self) -> float:
        return self.counts[-1] * self.sensor.distance_per_count

    @property
    def velocity(self) -> float:
        n = len(self.counts) - 1
        return (
            (self.counts[-1] - self.counts[0])
            * self.sensor.distance_per_count
            * self.sensor.sample_rate
            / n
        )

    def state(self) -> dict:
        return {
            "index": self.index,
            "counts": list(self.counts),
            "valid": self.valid,
            "origin": self.origin,
            "sample_time": self.sample_time,
        }

    def restore(self, d: dict) -> None:
        self.index, self.counts = int(d["index"]), [int(c) for c in d["counts"]]
        self.valid, self.origin = bool(d["valid"]), float(d["origin"])
        self.sample_time = float(d["sample_time"])
