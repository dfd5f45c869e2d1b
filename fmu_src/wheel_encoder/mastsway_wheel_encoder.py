"""FMU slave ``WheelEncoder``: the traction drive's wheel encoder.

Counting, velocity and the lost-encoder fault: :mod:`mastsway.sensors`
(README.md here). The count origin is the position at the start time.
"""

from mastsway.configure import wheel_encoder_from_parameters
from mastsway.interfaces import wheel_encoder_interface
from mastsway.sensors import EncoderState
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

    def _configure(self):
        self._sensor = wheel_encoder_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = EncoderState(self._sensor, self._start, 0.0)
