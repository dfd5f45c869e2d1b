"""FMU slave ``Operator``: the driver's accelerate-coast-brake command.

The profile is :class:`mastsway.manoeuvre.Manoeuvre` (see this folder's
README.md). The outputs at a communication point t are the command at t,
held by the plant over the next step; switching times are resolved to 1 ns so
that a master's t0 + k h lands on them.
"""

from pythonfmu import Fmi2Slave

from mastsway.configure import operator_from_parameters
from mastsway.interfaces import operator_interface
from mastsway.parameters import ParameterError
from mastsway_fmi import (check_step_size, declare, fail, lock_parameters, parameter_values,
                          restore, snapshot, state_from_bytes, state_to_bytes, start_trace,
                          stop_trace, trace)

INTERFACE = operator_interface()


class Operator(Fmi2Slave):
    """The operator's drive command as a component with parameters."""

    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = INTERFACE.description
        self._time = 0.0
        getters = {
            "drive_acceleration": lambda: self._manoeuvre.acceleration_at(self._time),
            "drive_force": lambda: self._vehicle_mass * self._manoeuvre.acceleration_at(self._time),
            "reference_velocity": lambda: self._manoeuvre.velocity_at(self._time),
        }
        declare(self, INTERFACE, getters)
        self._configure()

    def setup_experiment(self, start_time, *args, **kwargs):
        self._time = float(start_time)

    def exit_initialization_mode(self):
        try:
            self._configure()
        except ParameterError as error:
            fail(self, str(error))
        lock_parameters(self)
        start_trace(self, INTERFACE)

    def terminate(self):
        stop_trace(self)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        self._time = current_time + step_size
        trace(self, current_time + step_size)
        return True

    # -- FMU state (mastsway_fmi.snapshot) -------------------------------------
    def _get_fmu_state(self):
        return snapshot(self, INTERFACE)

    def _set_fmu_state(self, state):
        restore(self, INTERFACE, state)

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    def _dynamic_state(self):
        return {"time": self._time}

    def _restore_dynamic(self, dynamic):
        self._time = float(dynamic["time"])

    def _configure(self):
        self._manoeuvre, self._vehicle_mass = operator_from_parameters(
            parameter_values(self, INTERFACE))
