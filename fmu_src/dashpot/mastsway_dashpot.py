"""FMU slave ``Dashpot``: the electronic dashpot acting through the drive.

Force law, limit and lag: :class:`mastsway.dashpot.Dashpot` (README.md here).
With an ideal drive (lag 0) the output follows the inputs directly; with a
lag, the drive force is a state integrated exactly over each step, with the
command held or, with input derivatives, ramping.
"""

import math

import numpy as np
from pythonfmu.enums import Fmi2Status

from mastsway.configure import dashpot_configuration
from mastsway.interfaces import dashpot_interface
from mastsway_fmi import (advance_ramped_inputs, check_inputs_finite,
                          check_step_size, finite_or_fail, parameter_values,
                          resolved_step, trace)
from mastsway_fmi.base import MastswaySlave, _shared_scalar


class Dashpot(MastswaySlave):
    """Electronic dashpot: F = g (v_tip - v_tractor) on the tractor."""

    INTERFACE = dashpot_interface()
    RAMPED_INPUTS = ("tractor_velocity", "tip_velocity")

    # the native step (native_dashpot.c) writes it too
    _force = _shared_scalar("the drive force [N] the lag holds")

    def _getters(self):
        return {"tractor_control_force": self._output_force, "force_command": self._command,
                "applied_gain": lambda: self._law.gain,
                "applied_force_limit": lambda: self._law.force_limit,
                "design_damping_ratio": lambda: self._design.damping_ratio,
                "design_pole_frequency": lambda: self._design.pole_frequency}

    def _initialized(self):
        if self._law.gain < 0.0:
            self.log(f"gain = {self._law.gain!r} N.s/m < 0: the seed's sign, which removes "
                     "damping", Fmi2Status.warning)

    def do_step(self, current_time, step_size):
        # the checks screen with one comparison or sum; the full ones name what is wrong
        if not 0.0 < step_size < math.inf:
            check_step_size(self, step_size)
        inputs = [self.tractor_velocity, self.tip_velocity]
        if not math.isfinite(inputs[0] + inputs[1]):
            check_inputs_finite(self, self.RAMPED_INPUTS, inputs)
        start = end = self._command()
        h = resolved_step(step_size)  # to 10 digits, as the runtime's native step
        rates = self._input_rates.tolist()
        if rates[0] or rates[1]:
            advance_ramped_inputs(self, self.RAMPED_INPUTS, inputs, rates, h)
            self._input_rates.fill(0.0)  # consumed: rates apply to one step
            end = self._command()
        # With ramped inputs the command ramps from its value at the start to the end.
        force = self._law.lag_step(self._force, start, h, end)
        if not math.isfinite(force):
            finite_or_fail(self, "the drive force", [force])
        self._force = force
        trace(self, current_time + step_size)
        return True

    def _lag_kernel(self, step_size: float) -> list:
        """For the native step (native_dashpot.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as :meth:`do_step` and
        :meth:`mastsway.dashpot.Dashpot.lag_step`. [address of [gain, limit, tau, h,
        exp(-h / tau)], address of the force, address of the input rates, slots of
        tractor_velocity, tip_velocity, tractor_control_force, force_command]; []
        while a trace is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        law = self._law
        tau = law.lag_time_constant
        h = resolved_step(step_size)
        decay = math.exp(-h / tau) if tau != 0.0 else 0.0
        self._kernel_parameters = np.array([law.gain, law.force_limit, tau, h, decay])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), _shared_scalar.address(self, "_force"),
                int(self._input_rates.ctypes.data),
                self._INPUT_SLOTS["tractor_velocity"], self._INPUT_SLOTS["tip_velocity"],
                slots["tractor_control_force"], slots["force_command"]]

    def _dynamic_state(self):
        return {"force": self._force, "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._force = float(dynamic["force"])
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)

    def _configure(self):
        self._cached_command = None
        self._law, self._force, self._design = dashpot_configuration(
            parameter_values(self, self.INTERFACE))

    def _command(self):
        cached = self._cached_command
        # no set of an input since (the runtime's or Python's): the same command
        version = self._inputs_version
        if cached is not None and cached[0] == version:
            return cached[1]
        value = self._law.command(self.tractor_velocity, self.tip_velocity)
        value = value if math.isfinite(value) else 0.0
        self._cached_command = (version, value)
        return value

    def _output_vector(self):
        # the two outputs of the interface's order from one command (the getters' values)
        command = self._command()
        return [command if self._law.lag_time_constant == 0.0 else self._force, command]

    def _output_force(self):
        # Ideal drive: the force follows the measured velocities at once.
        return self._command() if self._law.lag_time_constant == 0.0 else self._force
