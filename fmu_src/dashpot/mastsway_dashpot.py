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
from mastsway.parameters import ParameterError
from mastsway_fmi import (advance_ramped_inputs, check_inputs_finite,
                          check_step_size, finite_or_fail, parameter_values,
                          resolved_step, trace)
from mastsway_fmi.base import MastswaySlave, _shared_scalar


class Dashpot(MastswaySlave):
    """Electronic dashpot: F = g (v_tip - v_tractor) on the tractor."""

    INTERFACE = dashpot_interface()
    RAMPED_INPUTS = ("tractor_velocity", "tip_velocity", "deflection")

    # the native step (native_dashpot.c) writes them too
    _force = _shared_scalar("the drive force [N] the lag holds")
    _owed = _shared_scalar("D [N s]: the impulse the limit withheld, still to give back")
    _owed_integral = _shared_scalar("P [N s2]: the integral of D")
    _delivered = _shared_scalar("J [N s]: the commanded impulse (impulse_reference = 1)")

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
        inputs = [self.tractor_velocity, self.tip_velocity, self.deflection]
        if not math.isfinite(inputs[0] + inputs[1] + inputs[2]):
            check_inputs_finite(self, self.RAMPED_INPUTS, inputs)
        owed_start = self._owed_now()
        raw_start, start = raw_end, end = self._demand_and_command()
        h = resolved_step(step_size)  # to 10 digits, as the runtime's native step
        rates = self._input_rates.tolist()
        if rates[0] or rates[1] or rates[2]:
            advance_ramped_inputs(self, self.RAMPED_INPUTS, inputs, rates, h)
            self._input_rates.fill(0.0)  # consumed: rates apply to one step
            raw_end, end = self._demand_and_command()
        # With ramped inputs the command ramps from its value at the start to the end.
        force = self._law.lag_step(self._force, start, h, end)
        law = self._law
        if self._by_deflection:  # D = g y - J, J the impulse commanded (mastsway.dashpot)
            delivered = self._delivered + h * (0.5 * (start + end))
            owed_end = law.gain * self.deflection - delivered
            integral = self._owed_integral + h * (0.5 * (owed_start[0] + owed_end))
            owed = (owed_end, integral)
        else:  # what the limit withheld over the step, to give back (mastsway.dashpot)
            delivered = 0.0
            excess = 0.5 * ((raw_start - start) + (raw_end - end))
            owed = law.owed_step(self._owed, self._owed_integral, excess, self._returns(h))
        if not math.isfinite(force + owed[0] + owed[1] + delivered):
            finite_or_fail(self, "the drive force and the withheld impulse",
                           [force, *owed, delivered])
        self._force = force
        self._owed, self._owed_integral = owed
        self._delivered = delivered
        trace(self, current_time + step_size)
        return True

    def _returns(self, h: float) -> tuple:
        # Phi and Gamma of the withheld impulse's loop for this step size, made once per h
        cached = self._cached_returns
        if cached is None or cached[0] != h:
            cached = self._cached_returns = (h, self._law.return_matrices(h))
        return cached[1]

    def _lag_kernel(self, step_size: float) -> list:
        """For the native step (native_dashpot.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as :meth:`do_step` and
        :meth:`mastsway.dashpot.Dashpot.lag_step`. [address of [gain, limit, tau, h,
        exp(-h / tau), T, the six of return_matrices(h), impulse_reference], address of
        the force, address of the input rates, slots of tractor_velocity, tip_velocity,
        tractor_control_force, force_command, addresses of the owed impulse D, its
        integral P and the commanded impulse J, slot of deflection]; [] while a trace
        is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        law = self._law
        tau = law.lag_time_constant
        h = resolved_step(step_size)
        decay = math.exp(-h / tau) if tau != 0.0 else 0.0
        self._kernel_parameters = np.array(
            [law.gain, law.force_limit, tau, h, decay, law.impulse_return_time,
             *self._returns(h), float(self._by_deflection)])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), _shared_scalar.address(self, "_force"),
                int(self._input_rates.ctypes.data),
                self._INPUT_SLOTS["tractor_velocity"], self._INPUT_SLOTS["tip_velocity"],
                slots["tractor_control_force"], slots["force_command"],
                _shared_scalar.address(self, "_owed"),
                _shared_scalar.address(self, "_owed_integral"),
                _shared_scalar.address(self, "_delivered"), self._INPUT_SLOTS["deflection"]]

    def _dynamic_state(self):
        return {"force": self._force, "rates": self._input_rates.tolist(),
                "owed": [self._owed, self._owed_integral, self._delivered]}

    def _restore_dynamic(self, dynamic):
        self._force = float(dynamic["force"])
        owed = [float(x) for x in dynamic.get("owed", (0.0, 0.0, 0.0))]
        self._owed, self._owed_integral, self._delivered = (owed + [0.0, 0.0, 0.0])[:3]
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)

    def _configure(self):
        self._cached_command = None
        self._cached_returns = None
        values = parameter_values(self, self.INTERFACE)
        self._law, self._force, self._design = dashpot_configuration(values)
        reference = values["impulse_reference"]
        if reference not in (0, 1):
            raise ParameterError(f"impulse_reference = {reference!r}: must be 0 (the "
                                 "velocities) or 1 (the deflection input)")
        self._by_deflection = reference == 1
        self._owed = self._owed_integral = self._delivered = 0.0

    def _owed_now(self):
        # (D, P): with the deflection as reference D follows the input, g y - J
        if self._by_deflection:
            return self._law.gain * self.deflection - self._delivered, self._owed_integral
        return self._owed, self._owed_integral

    def _command(self):
        return self._demand_and_command()[1]

    def _demand_and_command(self):
        """(the demand before the limit, the command: 0 where not finite), N."""
        cached = self._cached_command
        # no set of an input and no step since (the runtime's or Python's): the same
        owed, integral = self._owed_now()
        key = (self._inputs_version, owed, integral)
        if cached is not None and cached[0] == key:
            return cached[1]
        raw = self._law.demand(self.tractor_velocity, self.tip_velocity, owed, integral)
        value = min(max(raw, -self._law.force_limit), self._law.force_limit)
        value = value if math.isfinite(value) else 0.0
        self._cached_command = (key, (raw, value))
        return raw, value

    def _output_vector(self):
        # the two outputs of the interface's order from one command (the getters' values)
        command = self._command()
        return [command if self._law.lag_time_constant == 0.0 else self._force, command]

    def _output_force(self):
        # Ideal drive: the force follows the measured velocities at once.
        return self._command() if self._law.lag_time_constant == 0.0 else self._force
