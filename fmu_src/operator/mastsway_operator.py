"""FMU slave ``Operator``: the driver's accelerate-coast-brake command.

The profile is :class:`mastsway.manoeuvre.Manoeuvre` (see this folder's
README.md). The outputs at a communication point t are the command at t,
held by the plant over the next step; switching times are resolved to 1 ns so
that a master's t0 + k h lands on them.
"""

import math

import numpy as np

from mastsway.configure import operator_from_parameters
from mastsway.interfaces import operator_interface
from mastsway.manoeuvre import TIME_RESOLUTION, Manoeuvre
from mastsway_fmi import check_step_size, parameter_values, trace
from mastsway_fmi.base import MastswaySlave, _shared_scalar


class Operator(MastswaySlave):
    """The operator's drive command as a component with parameters."""

    INTERFACE = operator_interface()

    # the native step (native_operator.c) moves it too
    _time = _shared_scalar("the communication time [s] the outputs are for")

    def __init__(self, **kwargs):
        self._values = None
        super().__init__(**kwargs)

    def _getters(self):
        return {
            "drive_acceleration": lambda: self._outputs()[0],
            "drive_force": lambda: self._outputs()[1],
            "reference_velocity": lambda: self._outputs()[2],
        }

    def _outputs(self):
        # the outputs depend on the time and the manoeuvre only: computed once per time
        # (the runtime's native step moves the time without Python)
        time = self._time
        cached = self._values
        if cached is None or cached[0] != time:
            acceleration = self._manoeuvre.acceleration_at(time)
            cached = self._values = (time, (acceleration, self._vehicle_mass * acceleration,
                                            self._manoeuvre.velocity_at(time)))
        return cached[1]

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

    def _clock_kernel(self, step_size: float) -> list:
        """For the native step (native_operator.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as :meth:`do_step`,
        :meth:`mastsway.manoeuvre.Manoeuvre.acceleration_at` and
        :meth:`~mastsway.manoeuvre.Manoeuvre.velocity_at`. [address of [h, resolution,
        vehicle_mass, acceleration_start, acceleration_end, acceleration, braking_start,
        braking_end, -deceleration, deceleration], address of the time, slots of
        drive_acceleration, drive_force, reference_velocity]; [] for a command table
        (its search stays Python's) and while a trace is written."""
        m = self._manoeuvre
        if getattr(self, "_trace", None) is not None or type(m) is not Manoeuvre:
            return []
        self._kernel_parameters = np.array([
            step_size, TIME_RESOLUTION, self._vehicle_mass, m.acceleration_start,
            m.acceleration_end, m.acceleration, m.braking_start, m.braking_end,
            -m.deceleration, m.deceleration])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), _shared_scalar.address(self, "_time"),
                slots["drive_acceleration"], slots["drive_force"], slots["reference_velocity"]]

    def _dynamic_state(self):
        return {"time": self._time}

    def _restore_dynamic(self, dynamic):
        self._time = float(dynamic["time"])
        self._values = None

    def _configure(self):
        self._manoeuvre, self._vehicle_mass = operator_from_parameters(
            parameter_values(self, self.INTERFACE))
        self._values = None
