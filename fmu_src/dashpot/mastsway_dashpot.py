"""FMU slave ``Dashpot``: the electronic dashpot acting through the drive.

Force law, limit and lag: :class:`mastsway.dashpot.Dashpot`; the impulse return:
:class:`mastsway.dashpot.ImpulseReturn` (README.md here). With an ideal drive (lag 0)
the output follows the inputs directly; with a lag, the drive force is a state
integrated exactly over each step, with the command held or, with input derivatives,
ramping. The return's state (S, J, r, r') advances once per step, r held over it;
with ``impulse_reference_source`` = 1 it counts the law's impulse from the deflection
input's change over the step before (kept with the state: y_{k-1} and whether it is
known yet).
"""

import math

import numpy as np
from pythonfmu.enums import Fmi2Status

from mastsway.configure import dashpot_configuration, dashpot_return
from mastsway.dashpot import return_step
from mastsway.interfaces import dashpot_interface
from mastsway_fmi import (advance_ramped_inputs, check_inputs_finite,
                          check_step_size, finite_or_fail, parameter_values,
                          resolved_step, trace)
from mastsway_fmi.base import MastswaySlave, _shared_scalar


class Dashpot(MastswaySlave):
    """Electronic dashpot: F = g (v_tip - v_tractor) on the tractor."""

    INTERFACE = dashpot_interface()
    # the deflection ramps as FMI asks of an input; the return counts from its values
    # at the steps' starts
    RAMPED_INPUTS = ("tractor_velocity", "tip_velocity", "deflection")

    # the native step (native_dashpot.c) writes it too
    _force = _shared_scalar("the drive force [N] the lag holds")

    def _getters(self):
        return {"tractor_control_force": self._output_force, "force_command": self._command,
                "applied_gain": lambda: self._law.gain,
                "applied_force_limit": lambda: self._law.force_limit,
                "design_damping_ratio": lambda: self._design.damping_ratio,
                "design_pole_frequency": lambda: self._design.pole_frequency,
                "return_force": lambda: self._return_state.item(2),
                "excess_impulse": lambda: self._return_state.item(1)}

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
        start = end = self._command()
        h = resolved_step(step_size)  # to 10 digits, as the runtime's native step
        rates = self._input_rates.tolist()
        ramped = bool(rates[0] or rates[1] or rates[2])
        if ramped:
            advance_ramped_inputs(self, self.RAMPED_INPUTS, inputs, rates, h)
            self._input_rates.fill(0.0)  # consumed: rates apply to one step
            end = self._command()
        # With ramped inputs the command ramps from its value at the start to the end.
        force = self._law.lag_step(self._force, start, h, end)
        if not math.isfinite(force):
            finite_or_fail(self, "the drive force", [force])
        state = None
        if self._return is not None:
            # the excess over the linear law at the step's start and end (the
            # ImpulseReturn's d), from the inputs at each
            gain = self._law.gain
            kept = self._return_state.tolist()
            if self._return.deflection_reference:
                y = inputs[2]
                # the law's share: the deflection's change over the step before
                law0 = law1 = gain * (y - kept[4] if kept[5] else 0.0) / h
            else:
                law0 = gain * (inputs[1] - inputs[0])
                law1 = gain * (self.tip_velocity - self.tractor_velocity)
            d0 = start - law0
            d1 = end - law1
            phi, g0, g1 = self._return_matrices(h)
            state = return_step(kept, d0, d1, phi, g0, g1)
            if not math.isfinite(sum(state)):
                finite_or_fail(self, "the impulse return's state (S, J, r, r')", state)
            if self._return.deflection_reference:
                state += [y, 1.0]
        self._force = force
        if state is not None:
            self._return_state[: len(state)] = state
        trace(self, current_time + step_size)
        return True

    def _return_matrices(self, h: float):
        """(Phi rows, G0, G1) of the impulse return for step h, as plain floats, kept
        for the last h."""
        cached = self._return_cache
        if cached is None or cached[0] != h:
            phi, g0, g1 = self._return.matrices(h)
            cached = (h, phi.tolist(), g0.tolist(), g1.tolist())
            self._return_cache = cached
        return cached[1:]

    def _lag_kernel(self, step_size: float) -> list:
        """For the native step (native_dashpot.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as :meth:`do_step`,
        :meth:`mastsway.dashpot.Dashpot.lag_step` and :func:`mastsway.dashpot.return_step`.
        [address of P = [gain, limit, tau, h, exp(-h / tau), return on (1) or off (0),
        Phi (16, by rows), G0 (4), G1 (4), deflection reference on (1) or off (0)],
        address of the force, address of the input rates, address of the return's state
        (S, J, r, r', y_{k-1}, y_{k-1} known (1) or not (0)), slots of tractor_velocity,
        tip_velocity, tractor_control_force, force_command, return_force,
        excess_impulse, deflection]; [] while a trace is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        law = self._law
        tau = law.lag_time_constant
        h = resolved_step(step_size)
        decay = math.exp(-h / tau) if tau != 0.0 else 0.0
        if self._return is not None:
            phi, g0, g1 = self._return_matrices(h)
            matrices = [x for row in phi for x in row] + list(g0) + list(g1)
        else:
            matrices = [0.0] * 24
        reference = self._return is not None and self._return.deflection_reference
        self._kernel_parameters = np.array(
            [law.gain, law.force_limit, tau, h, decay, float(self._return is not None),
             *matrices, float(reference)])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), _shared_scalar.address(self, "_force"),
                int(self._input_rates.ctypes.data), int(self._return_state.ctypes.data),
                self._INPUT_SLOTS["tractor_velocity"], self._INPUT_SLOTS["tip_velocity"],
                slots["tractor_control_force"], slots["force_command"],
                slots["return_force"], slots["excess_impulse"],
                self._INPUT_SLOTS["deflection"]]

    def _dynamic_state(self):
        return {"force": self._force, "rates": self._input_rates.tolist(),
                "return": self._return_state.tolist()}

    def _restore_dynamic(self, dynamic):
        self._force = float(dynamic["force"])
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)
        self._return_state[:] = np.array(dynamic["return"], dtype=float)
        self._cached_command = None

    def _configure(self):
        self._cached_command = None
        values = parameter_values(self, self.INTERFACE)
        self._law, self._force, self._design = dashpot_configuration(values)
        self._return = dashpot_return(values)
        self._return_cache = None
        # one array for the instance's life: the native step holds its address
        if getattr(self, "_return_state", None) is None:
            self._return_state = np.zeros(6)  # S, J, r, r', y_{k-1}, known
        self._return_state.fill(0.0)

    def _command(self):
        cached = self._cached_command
        # no set of an input and the same return term since: the same command
        version = self._inputs_version
        offset = self._return_state.item(2)
        if cached is not None and cached[0] == version and cached[1] == offset:
            return cached[2]
        value = self._law.command(self.tractor_velocity, self.tip_velocity, offset)
        value = value if math.isfinite(value) else 0.0
        self._cached_command = (version, offset, value)
        return value

    def _output_vector(self):
        # the outputs of the interface's order from one command (the getters' values)
        command = self._command()
        z = self._return_state
        return [command if self._law.lag_time_constant == 0.0 else self._force, command,
                z.item(2), z.item(1)]

    def _output_force(self):
        # Ideal drive: the force follows the measured velocities at once.
        return self._command() if self._law.lag_time_constant == 0.0 else self._force
