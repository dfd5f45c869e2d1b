"""FMU slave ``Accelerometer``: the mast-head accelerometer.

Sensor model, noise and faults: :mod:`mastsway.sensors` (README.md here). The
output is the last sample, held; noise comes from a seeded generator, drawn
per sample, so the same seed gives the same noise at any step size.
"""

from mastsway.configure import accelerometer_from_parameters
from mastsway.interfaces import accelerometer_interface
from mastsway.sensors import AccelerometerState
from mastsway_fmi import check_inputs_finite, check_step_size, parameter_values, trace
from mastsway_fmi.base import MastswaySlave


class Accelerometer(MastswaySlave):
    """A mast-head accelerometer between the plant and the observer."""

    INTERFACE = accelerometer_interface()

    def __init__(self, **kwargs):
        self._start = 0.0
        super().__init__(**kwargs)

    def _getters(self):
        return {"measured_acceleration": lambda: self._state.value,
                "noise_std": lambda: self._sensor.noise_std,
                "sample_time": lambda: self._state.sample_time,
                "samples": lambda: float(self._state.index + 1)}

    def setup_experiment(self, start_time, *args, **kwargs):
        self._start = float(start_time)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, ("true_acceleration",), [self.true_acceleration])
        self._state.step(current_time, step_size, self.true_acceleration)
        trace(self, current_time + step_size)
        return True

    def _dynamic_state(self):
        return self._state.state()

    def _restore_dynamic(self, dynamic):
        self._state.restore(dynamic)

    def _configure(self):
        self._sensor = accelerometer_from_parameters(parameter_values(self, self.INTERFACE))
        # the first sample is due at the start time, from the truck at rest
        self._state = AccelerometerState(self._sensor, self._start, 0.0)
