"""FMU slave ``Accelerometer``: the mast-head accelerometer.

Sensor model, noise and faults: :mod:`mastsway.sensors` (README.md here). The
output is the last sample, held; noise comes from a seeded generator, drawn
per sample, so the same seed gives the same noise at any step size. After the
first step the runtime steps it in C (native_accelerometer.c here).
"""

import numpy as np

from mastsway.configure import accelerometer_from_parameters
from mastsway.interfaces import accelerometer_interface
from mastsway.manoeuvre import TIME_RESOLUTION
from mastsway.sensors import MAX_SAMPLES_PER_STEP, AccelerometerState
from mastsway_fmi import parameter_values
from mastsway_fmi.base import StateSlave


class Accelerometer(StateSlave):
    """A mast-head accelerometer between the plant and the observer."""

    INTERFACE = accelerometer_interface()
    INPUTS = ("true_acceleration",)

    def _getters(self):
        return {"measured_acceleration": lambda: self._state.value,
                "noise_std": lambda: self._sensor.noise_std,
                "sample_time": lambda: self._state.sample_time,
                "samples": lambda: float(self._state.index + 1)}

    def _advance(self, time, step_size, values):
        self._state.step(time, step_size, values[0])

    def _accelerometer_kernel(self, step_size: float) -> list:
        """For the native step (native_accelerometer.c here, fmu_src/fmi_runtime/README.md):
        :meth:`mastsway.sensors.AccelerometerState.step` without Python, at any step
        size. [address of P = [15, start, sample_rate, filter_rate, noise_std,
        drift_per_sample, fault, fault_time, fault_end, fault_bias_step,
        fault_noise_factor, measurement_range, resolution, TIME_RESOLUTION,
        MAX_SAMPLES_PER_STEP], address of the state's memory (8 float64), address of
        its generator's words (4 uint64), slots of true_acceleration,
        measured_acceleration, sample_time, samples]; [] while a trace is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        s, state = self._sensor, self._state
        self._kernel_state = state  # its arrays alive while the runtime holds them
        self._kernel_parameters = np.array([
            15.0, state.start, s.sample_rate, s.filter_rate, s.noise_std, s.drift_per_sample,
            float(s.fault), s.fault_time, s.fault_end, s.fault_bias_step, s.fault_noise_factor,
            s.measurement_range, s.resolution, TIME_RESOLUTION, float(MAX_SAMPLES_PER_STEP)])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), int(state.memory.ctypes.data),
                int(state.noise.words.ctypes.data), self._INPUT_SLOTS["true_acceleration"],
                slots["measured_acceleration"], slots["sample_time"], slots["samples"]]

    def _configure(self):
        self._sensor = accelerometer_from_parameters(parameter_values(self, self.INTERFACE))
        # the first sample is due at the start time, from the truck at rest
        self._state = AccelerometerState(self._sensor, self._start, 0.0)
