"""FMU slave ``Dashpot``: the electronic dashpot acting through the drive.

Force law, limit and lag: :class:`mastsway.dashpot.Dashpot` (README.md here).
With an ideal drive (lag 0) the output follows the inputs directly; with a
lag, the drive force is a state integrated exactly over each step with the
command held.
"""

import math

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from mastsway.configure import dashpot_from_parameters
from mastsway.interfaces import dashpot_interface
from mastsway.parameters import ParameterError
from mastsway_fmi import (advance_ramped_inputs, check_inputs_finite, check_step_size, declare,
                          fail, finite_or_fail, lock_parameters, parameter_values, restore,
                          snapshot, state_from_bytes, state_to_bytes, store_input_rates, start_trace,
                          stop_trace, trace)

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
        self._input_rates = np.zeros(len(_INPUTS))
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
        start_trace(self, INTERFACE)

    def terminate(self):
        stop_trace(self)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        inputs = np.array([self.tractor_velocity, self.tip_velocity])
        check_inputs_finite(self, _INPUTS, inputs)
        rates = self._input_rates
        start = self._command()
        if rates.any():
            advance_ramped_inputs(self, _INPUTS, inputs, rates, step_size)
            self._input_rates = np.zeros(len(_INPUTS))
        # With ramped inputs the command ramps from its value at the start to the end.
        force = self._law.lag_step(self._force, start, step_size, self._command())
        finite_or_fail(self, "the drive force", [force])
        self._force = force
        trace(self, current_time + step_size)
        return True

    def set_real_input_derivatives(self, vrs, orders, values):
        """fmi2SetRealInputDerivatives: first derivatives of inputs, for the next step."""
        store_input_rates(self, _INPUTS, self._input_rates, vrs, orders, values)

    # -- FMU state (mastsway_fmi.snapshot) -------------------------------------
    def _get_fmu_state(self):
        return snapshot(self, INTERFACE)

    def _set_fmu_state(self, state):
        restore(self, INTERFACE, state)

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    def _dynamic_state(self):
        return {"force": self._force, "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._force = float(dynamic["force"])
        self._input_rates = np.array(dynamic["rates"], dtype=float)

    def _configure(self):
        self._law, self._force = dashpot_from_parameters(parameter_values(self, INTERFACE))

    def _command(self):
        value = self._law.command(self.tractor_velocity, self.tip_velocity)
        return value if math.isfinite(value) else 0.0

    def _output_force(self):
        # Ideal drive: the force follows the measured velocities at once.
        return self._command() if self._law.lag_time_constant == 0.0 else self._force
