"""FMU slave ``Dashpot``: the electronic dashpot acting through the drive.

Force law, limit and lag: :class:`mastsway.dashpot.Dashpot` (README.md here).
With an ideal drive (lag 0) the output follows the inputs directly; with a
lag, the drive force is a state integrated exactly over each step with the
command held.
"""

import math

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from mastsway.configure import dashpot_from_parameters
from mastsway.interfaces import dashpot_interface
from mastsway.parameters import ParameterError
from mastsway_fmi import (check_inputs_finite, check_step_size, declare, fail, lock_parameters,
                          parameter_values)

INTERFACE = dashpot_interface()
_INPUTS = ("tractor_velocity", "tip_velocity")


class Dashpot(Fmi2Slave):
    """Electronic dashpot: F = g (v_tip - v_tractor) on the tractor."""

    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = INTERFACE.description
        getters = {"tractor_control_force": self._output_force,
                   "force_command": self._command}
        declare(self, INTERFACE, getters)
        self._configure()

    def exit_initialization_mode(self):
        try:
            self._configure()
        except ParameterError as error:
            fail(self, str(error))
        if self.gain < 0.0:
            self.log(f"gain = {self.gain!r} N.s/m < 0: the seed's sign, which removes damping",
                     Fmi2Status.warning)
        lock_parameters(self)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, _INPUTS, (self.tractor_velocity, self.tip_velocity))
        self._force = self._law.lag_step(self._force, self._command(), step_size)
        return True

    def _configure(self):
        self._law, self._force = dashpot_from_parameters(parameter_values(self, INTERFACE))

    def _command(self):
        value = self._law.command(self.tractor_velocity, self.tip_velocity)
        return value if math.isfinite(value) else 0.0

    def _output_force(self):
        # Ideal drive: the force follows the measured velocities at once.
        return self._command() if self._law.lag_time_constant == 0.0 else self._force
