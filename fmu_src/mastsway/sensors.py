r"""Sensors a truck carries: a mast-head accelerometer and the drive's wheel encoder.

Both sample at their own rate, sample n at t_n = t_0 + n / f_s, and hold the
last sample between. A sample due within a communication step (t, t + h] is
made from the inputs the step holds (their values at t), so a sensor adds at
most one step of delay to its own. A step holds at most
:data:`MAX_SAMPLES_PER_STEP` samples; a longer one is refused, naming its size
and the limit (a step of 1e300 s once looped for ever).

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
rounding to the least significant bit (to the nearest, ties to even). The
filter is solved exactly between samples with the input held:
a_f <- a + (a_f - a) exp(-2 pi B dt).

The noise (:func:`normal_pair`): w_n and v_n, one pair per sample in that
order, from PCG64 (numpy's bit generator, seeded by the FMU's ``seed``
through numpy's ``SeedSequence``) by Marsaglia's polar method on its raw
64-bit outputs r:

.. math::

    x = \lfloor r_1 / 2^{11} \rfloor\, 2^{-52} - 1, \quad
    y = \lfloor r_2 / 2^{11} \rfloor\, 2^{-52} - 1, \quad s = x^2 + y^2

    (w, v) = \left(x \sqrt{-2 \ln s / s},\; y \sqrt{-2 \ln s / s}\right)
    \quad \text{if } 0 < s < 1, \text{ else the next two outputs}

every operation an IEEE double one (``math.log``, ``math.sqrt``: the C
library's, which the Accelerometer's native step calls too), so every engine
and both paths of the FMU give the same noise to the bit. A seed gives the
same noise at every sample whatever the step size, the engine or a fault, so
runs compare sample for sample. (Until this stream the draws were numpy's
``Generator.standard_normal``, whose ziggurat C cannot reproduce without
numpy's tables: the same statistics, other numbers.)

Wheel encoder (defaults: a 64-pulse motor bearing sensor read in quadrature,
256 counts per motor revolution, a 20:1 gear to a 0.17 m drive wheel: 0.21 mm
of travel per count)

.. math::

    N_n = \lfloor (x(t_n) - x_0) / d + 10^{-9} \rfloor, \quad d = \frac{2 \pi r_w}{c_{rev} G}

and the measured position N_n d; the velocity is the count difference over
the last ``velocity_window`` (what a drive controller reports),
(N_n - N_{n-W}) d f_s / W.

Faults (one per sensor, from ``fault_time`` on): the accelerometer's output
stuck at its last value for ``fault_duration``, a bias step, or its noise
multiplied; the encoder lost (its counts stop, ``signal_valid`` drops to 0, as
a drive's broken-wire detection reports it).

The running states (:class:`AccelerometerState`, :class:`EncoderState`) keep
their numbers in float64 arrays (the generator's words in a uint64 one) that
they never rebind, so that a native step in C (``fmu_src/accelerometer``,
``fmu_src/wheel_encoder``) can advance the same memory with the same
operations.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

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
#: Added to the counts before they are floored, so that a position a rounding short
#: of a count's edge counts it.
COUNT_OFFSET = 1e-9
#: Most samples one communication step may hold: 1000 s at the default 1 kHz, 10 s at
#: the largest sample rate (1e5 Hz). Each sample is made in turn (a noise draw each),
#: so a longer step would take minutes; a step of 1e300 s once looped for ever.
MAX_SAMPLES_PER_STEP = 1_000_000
#: 2^-52: the spacing of the uniform deviates on [-1, 1) of :func:`normal_pair`.
_UNIFORM_SCALE = 2.0**-52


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


def samples_due(time: float, step_size: float, start: float, rate: float, index: int) -> int:
    """How many samples fall due in the step (time, time + h]: the index of the last
    one due, floor((t + h - t_0 + slack) f_s), less ``index``, the last one made.

    A sample due within :func:`mastsway.manoeuvre.time_slack` after t + h counts as
    due: a host that keeps time as t += h is a few 1e-13 s short of t0 + k h after
    seconds (1e-12 s at 11.6 s at 1 ms), and must get the same samples.

    Raises
    ------
    ParameterError
        If the step holds more than :data:`MAX_SAMPLES_PER_STEP` samples (or so many
        that their index is no longer finite), naming the step size and the limit.
    """
    end = time + step_size
    last = (end - start + time_slack(end)) * rate
    due = math.floor(last) - index if math.isfinite(last) else math.inf
    if due > MAX_SAMPLES_PER_STEP:
        raise ParameterError(
            f"communication step size = {step_size!r} s: {float(due):.3g} samples at "
            f"sample_rate = {rate!r} Hz in one step, more than the {MAX_SAMPLES_PER_STEP} "
            f"a step may hold ({MAX_SAMPLES_PER_STEP / rate:.6g} s at this rate)"
        )
    return int(due)


def uniform_deviate(raw: int) -> float:
    """x = floor(r / 2^11) 2^-52 - 1: a 64-bit output r to [-1, 1), exactly (53 bits)."""
    return (raw >> 11) * _UNIFORM_SCALE - 1.0


def normal_pair(next_raw: Callable[[], int]) -> tuple[float, float]:
    """Two independent standard normal deviates from 64-bit outputs (module docstring).

    Marsaglia's polar method: x, y uniform on [-1, 1) (:func:`uniform_deviate`),
    s = x^2 + y^2; taken if 0 < s < 1 (else two more outputs), and then
    (x f, y f) with f = sqrt(-2 ln s / s). The operations, in this order, are those
    of the Accelerometer's native step (native_accelerometer.c).

    Parameters
    ----------
    next_raw : callable
        The next 64-bit output of the generator (PCG64's ``random_raw``).
    """
    while True:  # taken with probability pi / 4 at each try
        x = uniform_deviate(next_raw())
        y = uniform_deviate(next_raw())
        s = x * x + y * y
        if 0.0 < s < 1.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            return x * f, y * f


def _no_draws() -> int:  # a step without samples draws nothing
    raise AssertionError("no sample is due")


class NoiseGenerator:
    """PCG64 seeded by ``seed`` (numpy's ``PCG64(seed)``), its state held in
    ``words``: uint64 [state high, state low, increment high, increment low].

    ``words`` is the state (one array for the generator's life, never rebound: a
    native step advances it); numpy's bit generator draws from it (:meth:`draws`)
    and gives it back (:meth:`keep`).
    """

    def __init__(self, seed: int):
        self._bits = np.random.PCG64(int(seed))
        self.words = np.zeros(4, dtype=np.uint64)
        self._keep(self._bits.state["state"])

    def _keep(self, pcg: Mapping[str, Any]) -> None:
        mask = (1 << 64) - 1
        state, inc = int(pcg["state"]), int(pcg["inc"])
        self.words[:] = [state >> 64, state & mask, inc >> 64, inc & mask]

    def state(self) -> dict[str, Any]:
        """numpy's state of the generator (JSON numbers)."""
        high, low, inc_high, inc_low = (int(x) for x in self.words.tolist())
        return {
            "bit_generator": "PCG64",
            "state": {"state": high << 64 | low, "inc": inc_high << 64 | inc_low},
            "has_uint32": 0,
            "uinteger": 0,
        }

    def restore(self, state: Any) -> None:
        self._bits.state = state  # numpy checks it
        self._keep(self._bits.state["state"])

    def draws(self) -> Callable[[], int]:
        """numpy's ``random_raw`` from the state in ``words``; :meth:`keep` after the
        draws makes their end the state (until then ``words`` is unchanged)."""
        state: Any = self.state()
        self._bits.state = state
        return self._bits.random_raw

    def keep(self) -> None:
        """The state after the draws since :meth:`draws` into ``words``."""
        self._keep(self._bits.state["state"])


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

    @property
    def drift_per_sample(self) -> float:
        """sigma_b sqrt(1 / f_s), m/s^2: the bias's random-walk step per sample."""
        return self.bias_drift * math.sqrt(1.0 / self.sample_rate)

    @property
    def filter_rate(self) -> float:
        """1 / tau_f = 2 pi B, 1/s."""
        return 2.0 * math.pi * self.bandwidth

    @property
    def fault_end(self) -> float:
        """When the stuck output moves again, s: fault_time + fault_duration."""
        return self.fault_time + self.fault_duration


def accelerometer_sample(
    sensor: Accelerometer,
    t: float,
    filtered: float,
    bias: float,
    w: float,
    previous: float,
    held: float | None,
) -> tuple[float, float | None]:
    """One sample m_n at sample time t_n (module docstring), and the stuck value.

    Parameters
    ----------
    sensor : Accelerometer
    t : float
        The sample's time t_n, s: the faults are judged by it.
    filtered : float
        a_f(t_n), m/s^2.
    bias : float
        b_n, m/s^2 (the random walk; a bias-step fault adds its step here).
    w : float
        The sample's standard normal noise draw.
    previous : float
        The last sample, m/s^2: what a stuck output holds from its first stuck sample.
    held : float or None
        The value held since the output stuck (None: not stuck yet).

    Returns
    -------
    (value, held) : the sample m_n and the held value after it.
    """
    s = sensor
    if s.fault == AccelerometerFault.BIAS_STEP and t >= s.fault_time:
        bias += s.fault_bias_step
    factor = (
        s.fault_noise_factor if s.fault == AccelerometerFault.NOISE and t >= s.fault_time else 1.0
    )
    raw = filtered + bias + s.noise_std * factor * w
    raw = min(max(raw, -s.measurement_range), s.measurement_range)
    if s.resolution > 0.0:
        raw = round(raw / s.resolution) * s.resolution  # to the nearest, ties to even
    if s.fault == AccelerometerFault.STUCK and s.fault_time <= t < s.fault_end:
        if held is None:
            held = previous
        raw = held
    return raw, held


class AccelerometerState:
    """An accelerometer while it runs: filter, bias, generator and the held sample.

    The numbers are in ``memory`` (float64: a_f, b, the last sample's index, the time,
    the last sample, its sample_time, whether the output is stuck, the value it holds)
    and the generator's state in ``noise.words``; both arrays live as long as the
    state and are never rebound (the native step writes them).
    """

    def __init__(self, sensor: Accelerometer, start_time: float, true_acceleration: float = 0.0):
        self.sensor = sensor
        self.start = float(start_time)
        self.memory = np.zeros(8)
        self.noise = NoiseGenerator(sensor.seed)
        # the sample at the start time: index 0, from the filter at the input, no drift
        w, _ = normal_pair(self.noise.draws())
        self.noise.keep()
        value, held = accelerometer_sample(
            sensor, self.start, float(true_acceleration), sensor.bias, w, 0.0, None
        )
        self._store(float(true_acceleration), sensor.bias, 0, self.start, value, self.start, held)

    def _store(self, filtered, bias, index, time, value, sample_time, held) -> None:
        self.memory[:] = [
            filtered,
            bias,
            float(index),
            time,
            value,
            sample_time,
            0.0 if held is None else 1.0,
            0.0 if held is None else held,
        ]

    # the numbers, by name
    filtered = property(lambda self: self.memory.item(0))
    bias = property(lambda self: self.memory.item(1))
    index = property(lambda self: int(self.memory.item(2)))
    time = property(lambda self: self.memory.item(3))
    value = property(lambda self: self.memory.item(4))
    sample_time = property(lambda self: self.memory.item(5))
    stuck_value = property(lambda self: self.memory.item(7) if self.memory.item(6) else None)

    def step(self, time: float, step_size: float, true_acceleration: float) -> None:
        """Advance over (time, time + h] with ``true_acceleration`` held.

        Raises ``ParameterError`` (nothing changed) for a step holding more than
        :data:`MAX_SAMPLES_PER_STEP` samples, or an input whose filter overflows.
        """
        s = self.sensor
        a = true_acceleration
        filtered, bias, index, _, value, sample_time, _, _ = self.memory.tolist()
        index = int(index)
        held = self.stuck_value
        due = samples_due(time, step_size, self.start, s.sample_rate, index)
        rate, drift = s.filter_rate, s.drift_per_sample
        raw = self.noise.draws() if due > 0 else _no_draws
        t = time
        for _ in range(due):
            t_n = self.start + (index + 1) / s.sample_rate
            filtered = a + (filtered - a) * math.exp(-rate * max(t_n - t, 0.0))
            if not math.isfinite(filtered):
                self._overflow(a, filtered)
            t = t_n
            w, v = normal_pair(raw)
            index += 1
            bias += drift * v
            value, held = accelerometer_sample(s, t_n, filtered, bias, w, value, held)
            sample_time = time  # made from the input held from the step's start
        end = time + step_size
        filtered = a + (filtered - a) * math.exp(-rate * max(end - t, 0.0))
        if not math.isfinite(filtered):
            self._overflow(a, filtered)
        if due > 0:
            self.noise.keep()
        self._store(filtered, bias, index, end, value, sample_time, held)

    @staticmethod
    def _overflow(a: float, filtered: float) -> None:
        raise ParameterError(
            f"input true_acceleration = {a!r} m/s2: the sensing element's filter state "
            f"became {filtered!r} (|a| above about 9e307 overflows it)"
        )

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
            "rng": self.noise.state(),
        }

    def restore(self, d: dict) -> None:
        stuck = None if d["stuck"] is None else float(d["stuck"])
        self.noise.restore(d["rng"])
        self._store(
            float(d["filtered"]),
            float(d["bias"]),
            int(d["index"]),
            float(d["time"]),
            float(d["value"]),
            float(d["sample_time"]),
            stuck,
        )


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
    """An encoder while it runs: counts of the last samples.

    The numbers are in ``memory`` (float64: the last sample's index, whether the
    encoder counts, the count origin, the last sample's sample_time, then the counts
    of the last W + 1 samples as a ring, sample n's at 4 + n mod (W + 1)), one array
    for the state's life, never rebound (the native step writes it).
    """

    def __init__(self, sensor: WheelEncoder, start_time: float, position: float = 0.0):
        self.sensor = sensor
        self.start = float(start_time)
        self.ring = sensor.window_samples + 1
        # sample 0 at the start time counts 0 from the origin (every count before it too)
        self.memory = np.zeros(4 + self.ring)
        self.memory[:4] = [0.0, 1.0, float(position), self.start]

    index = property(lambda self: int(self.memory.item(0)))
    valid = property(lambda self: bool(self.memory.item(1)))
    origin = property(lambda self: self.memory.item(2))
    sample_time = property(lambda self: self.memory.item(3))

    def _count(self, position: float) -> float:
        counts = (position - self.origin) / self.sensor.distance_per_count + COUNT_OFFSET
        if not abs(counts) <= MAX_QUANTIZATION_STEPS:  # inf would overflow mid-run
            raise ParameterError(
                f"input true_position = {position!r} m: more than 2^53 counts of "
                f"{self.sensor.distance_per_count!r} m from the origin {self.origin!r} m"
            )
        return float(math.floor(counts))

    def step(self, time: float, step_size: float, position: float) -> None:
        """Advance over (time, time + h] with ``position`` held.

        Raises ``ParameterError`` (nothing changed) for a step holding more than
        :data:`MAX_SAMPLES_PER_STEP` samples, or a position too far to count.
        """
        s = self.sensor
        m, ring = self.memory, self.ring
        index, valid = self.index, self.valid
        due = samples_due(time, step_size, self.start, s.sample_rate, index)
        count = None  # the position's count, the same for every sample of the step
        for _ in range(due):
            index += 1
            t_n = self.start + index / s.sample_rate
            if s.fault == EncoderFault.LOST and t_n >= s.fault_time:
                valid = False
            if not valid:
                value = m.item(4 + (index - 1) % ring)  # the counts stop
            else:
                if count is None:  # at the first sample: a refusal changes nothing
                    count = self._count(position)
                value = count
            m[4 + index % ring] = value
        if due > 0:
            m[:4] = [float(index), 1.0 if valid else 0.0, self.origin, time]

    def counts(self) -> list[int]:
        """The counts of the last W + 1 samples, oldest first."""
        index, ring = self.index, self.ring
        return [int(self.memory.item(4 + (index + 1 + j) % ring)) for j in range(ring)]

    @property
    def position(self) -> float:
        return self.memory.item(4 + self.index % self.ring) * self.sensor.distance_per_count

    @property
    def velocity(self) -> float:
        index, ring, s = self.index, self.ring, self.sensor
        newest = self.memory.item(4 + index % ring)
        oldest = self.memory.item(4 + (index + 1) % ring)
        return (newest - oldest) * s.distance_per_count * s.sample_rate / (ring - 1)

    def state(self) -> dict:
        return {
            "index": self.index,
            "counts": self.counts(),
            "valid": self.valid,
            "origin": self.origin,
            "sample_time": self.sample_time,
        }

    def restore(self, d: dict) -> None:
        index, counts = int(d["index"]), [int(c) for c in d["counts"]]
        if len(counts) != self.ring:
            raise ValueError(
                f"the state holds {len(counts)} counts, the velocity window {self.ring}"
            )
        for j, c in enumerate(counts):
            self.memory[4 + (index + 1 + j) % self.ring] = float(c)
        self.memory[:4] = [
            float(index),
            1.0 if d["valid"] else 0.0,
            float(d["origin"]),
            float(d["sample_time"]),
        ]
