"""FMU slave ``Accelerometer``: the mast-head accelerometer.

Sensor model, noise and faults: :mod:`mastsway.sensors` (README.md here). The
output is the last sample, held; noise comes from a seeded generator, drawn
per sample, so the same seed gives the same noise at any step size.
"""

from mastsway.configure import accelerometer_from_parameters
from mastsway.interfaces import accelerometer_interface
from mastsway.sensors import AccelerometerState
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

    def _configure(self):
        self._sensor = accelerometer_from_parameters(parameter_values(self, self.INTERFACE))
        # the first sample is due at the start time, from the truck at rest
        self._state = AccelerometerState(self._sensor, self._start, 0.0)
