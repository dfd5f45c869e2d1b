"""FMU slave ``WheelEncoder``: the traction drive's wheel encoder.

Counting, velocity and the lost-encoder fault: :mod:`mastsway.sensors`
(README.md here). The count origin is the position at the start time.
"""

from mastsway.configure import wheel_encoder_from_parameters
from mastsway.interfaces import wheel_encoder_interface
from mastsway.sensors import EncoderState
from mastsway.parameters import ParameterError
from mastsway_fmi import check_inputs_finite, check_step_size, fail, parameter_values, trace
from mastsway_fmi.base import MastswaySlave


class WheelEncoder(MastswaySlave):
    """The drive's encoder between the plant and the observer."""

    INTERFACE = wheel_encoder_interface()

    def __init__(self, **kwargs):
        self._start = 0.0
        super().__init__(**kwargs)

    def _getters(self):
        return {"measured_position": lambda: self._state.position,
                "measured_velocity": lambda: self._state.velocity,
                "signal_valid": lambda: 1.0 if self._state.valid else 0.0,
                "sample_time": lambda: self._state.sample_time,
                "samples": lambda: float(self._state.index + 1),
                "distance_per_count": lambda: self._sensor.distance_per_count}

    def setup_experiment(self, start_time, *args, **kwargs):
        self._start = float(start_time)

    def _start_run(self):
        # the count origin: the position as initialization ends
        self._state = EncoderState(self._sensor, self._start, self.true_position)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, ("true_position",), [self.true_position])
        try:
            self._state.step(current_time, step_size, self.true_position)
        except ParameterError as error:  # a position too far to count
            fail(self, str(error))
        trace(self, current_time + step_size)
        return True

    def _dynamic_state(self):
        return self._state.state()

    def _restore_dynamic(self, dynamic):
        self._state.restore(dynamic)

    def _configure(self):
        self._sensor = wheel_encoder_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = EncoderState(self._sensor, self._start, 0.0)
