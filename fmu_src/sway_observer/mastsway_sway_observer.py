"""FMU slave ``SwayObserver``: Kalman observer and 2-DOF LQG feedback.

Model, filter and feedback: :mod:`mastsway.observer` (README.md here). Each
step corrects the estimate with the measurements at the step's start and
predicts it to the step's end, so no output depends directly on an input.
"""

from mastsway.configure import sway_observer_from_parameters
from mastsway.interfaces import sway_observer_interface
from mastsway.observer import ObserverState
from mastsway_fmi import parameter_values
from mastsway_fmi.base import StateSlave


class SwayObserver(StateSlave):
    """Estimates the sway from the truck's sensors; the LQG correction on what was not predicted."""

    INTERFACE = sway_observer_interface()
    INPUTS = ("measured_acceleration", "encoder_position", "encoder_valid",
              "feedforward_acceleration", "delivered_acceleration", "accelerometer_sample_time",
              "encoder_sample_time", "accelerometer_samples", "encoder_samples")

    def __init__(self, **kwargs):
        self._time = 0.0  # the time its outputs are for (state_feedback_time)
        super().__init__(**kwargs)

    def setup_experiment(self, start_time, *args, **kwargs):
        super().setup_experiment(start_time, *args, **kwargs)
        self._time = self._start

    def _getters(self):
        z = lambda i: lambda: float(self._state.z[i])  # noqa: E731
        return {
            "tractor_velocity_estimate": z(1),
            "tip_velocity_estimate": lambda: float(self._state.z[1] + self._state.z[3]),
            "deflection_estimate": z(2),
            "deflection_rate_estimate": z(3),
            "drive_acceleration_estimate": z(4),
            "bias_estimate": z(5),
            "deflection_reference": lambda: float(self._state.ref[2]),
            "unpredicted_tip_velocity": lambda: float(
                self._state.z[1] + self._state.z[3] - self._state.ref[3]),
            "state_feedback_acceleration": lambda: self._state.feedback,
            "accelerometer_used": lambda: 1.0 if self._state.accelerometer_used else 0.0,
            "bias_jumps": lambda: float(self._state.bias_jumps),
            "design_frequency": lambda: self._frequency,
            "design_damping_ratio": lambda: self._zeta,
            "state_feedback_time": lambda: self._time,
        }

    def _advance(self, time, step_size, values):
        acc, enc, valid, ff, delivered, acc_time, enc_time, acc_n, enc_n = values
        self._state.step(step_size, enc, valid >= 0.5, acc, ff, delivered,
                         time, acc_time, enc_time, acc_n, enc_n)
        self._time = time + step_size

    def _dynamic_state(self):
        return {**self._state.state(), "time": self._time}

    def _restore_dynamic(self, dynamic):
        self._state.restore(dynamic)
        self._time = float(dynamic["time"])

    def _configure(self):
        design, stuck, bias0, bias_std, self._frequency, self._zeta, (threshold, jump), own = \
            sway_observer_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = ObserverState(design, stuck, bias0, bias_std**2, threshold, jump, own)
