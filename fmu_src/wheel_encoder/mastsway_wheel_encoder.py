"""FMU slave ``WheelEncoder``: the traction drive's wheel encoder.

Counting, velocity and the lost-encoder fault: :mod:`mastsway.sensors`
(README.md here). The count origin is the position at the start time. After
the first step the runtime steps it in C (native_wheel_encoder.c here).
"""

import numpy as np

from mastsway.configure import wheel_encoder_from_parameters
from mastsway.interfaces import wheel_encoder_interface
from mastsway.manoeuvre import TIME_RESOLUTION
from mastsway.sensors import (COUNT_OFFSET, MAX_QUANTIZATION_STEPS, MAX_SAMPLES_PER_STEP,
                              EncoderState)
from mastsway_fmi import parameter_values
from mastsway_fmi.base import StateSlave


class WheelEncoder(StateSlave):
    """The drive's encoder between the plant and the observer."""

    INTERFACE = wheel_encoder_interface()
    INPUTS = ("true_position",)

    def _getters(self):
        return {"measured_position": lambda: self._state.position,
                "measured_velocity": lambda: self._state.velocity,
                "signal_valid": lambda: 1.0 if self._state.valid else 0.0,
                "sample_time": lambda: self._state.sample_time,
                "samples": lambda: float(self._state.index + 1),
                "distance_per_count": lambda: self._sensor.distance_per_count}

    def _start_run(self):
        # the count origin: the position as initialization ends
        self._state = EncoderState(self._sensor, self._start, self.true_position)

    def _advance(self, time, step_size, values):
        self._state.step(time, step_size, values[0])  # a position too far to count: refused

    def _encoder_kernel(self, step_size: float) -> list:
        """For the native step (native_wheel_encoder.c here, fmu_src/fmi_runtime/README.md):
        :meth:`mastsway.sensors.EncoderState.step` and the outputs without Python, at
        any step size. [address of P = [11, start, sample_rate, distance_per_count,
        window W, fault, fault_time, TIME_RESOLUTION, MAX_SAMPLES_PER_STEP,
        MAX_QUANTIZATION_STEPS, COUNT_OFFSET], address of the state's memory (4 + W + 1
        float64), slots of true_position, measured_position, measured_velocity,
        signal_valid, sample_time, samples]; [] while a trace is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        s, state = self._sensor, self._state
        self._kernel_state = state  # its memory alive while the runtime holds it
        self._kernel_parameters = np.array([
            11.0, state.start, s.sample_rate, s.distance_per_count, float(state.ring - 1),
            float(s.fault), s.fault_time, TIME_RESOLUTION, float(MAX_SAMPLES_PER_STEP),
            MAX_QUANTIZATION_STEPS, COUNT_OFFSET])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), int(state.memory.ctypes.data),
                self._INPUT_SLOTS["true_position"],
                *(slots[name] for name in ("measured_position", "measured_velocity",
                                           "signal_valid", "sample_time", "samples"))]

    def _configure(self):
        self._sensor = wheel_encoder_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = EncoderState(self._sensor, self._start, 0.0)
