"""FMU slave ``Operator``: the driver's accelerate-coast-brake command.

The profile is :class:`mastsway.manoeuvre.Manoeuvre` (see this folder's
README.md). The outputs at a communication point t are the command at t,
held by the plant over the next step; switching times are resolved to 1 ns so
that a master's t0 + k h lands on them.
"""

import math

from mastsway.configure import operator_from_parameters
from mastsway.interfaces import operator_interface
from mastsway_fmi import check_step_size, parameter_values, trace
from mastsway_fmi.base import MastswaySlave


class Operator(MastswaySlave):
    """The operator's drive command as a component with parameters."""

    INTERFACE = operator_interface()

    def __init__(self, **kwargs):
        self._time = 0.0
        self._values = None
        super().__init__(**kwargs)

    def _getters(self):
        return {
            "drive_acceleration": lambda: self._outputs()[0],
            "drive_force": lambda: self._outputs()[1],
            "reference_velocity": lambda: self._outputs()[2],
        }

    def _outputs(self):
        # the outputs depend on the time and the manoeuvre only: computed once per step
        if self._values is None:
            acceleration = self._manoeuvre.acceleration_at(self._time)
            self._values = (acceleration, self._vehicle_mass * acceleration,
                            self._manoeuvre.velocity_at(self._time))
        return self._values

    def _output_vector(self):
        # the published outputs are the three of _outputs, in the interface's order
        return self._outputs()

    def setup_experiment(self, start_time, *args, **kwargs):
        self._time = float(start_time)
        self._values = None

    def do_step(self, current_time, step_size):
        if not 0.0 < step_size < math.inf:  # the screen; the check names what is wrong
            check_step_size(self, step_size)
        self._time = current_time + step_size
        self._values = None
        trace(self, self._time)
        return True

    def _dynamic_state(self):
        return {"time": self._time}

    def _restore_dynamic(self, dynamic):
        self._time = float(dynamic["time"])
        self._values = None

    def _configure(self):
        self._manoeuvre, self._vehicle_mass = operator_from_parameters(
            parameter_values(self, self.INTERFACE))
        self._values = None
