"""FMU slave ``ReachLqg``: scheduled LQG through the reach ram.

Thin by design: the filter, the feedback and the step are :mod:`mastsway.reach_lqg`
(README.md here). Each step corrects the estimate with the samples read at its start
and predicts it to the step's end, where the next command is; no output depends
directly on an input. After the first step at a step size the runtime does the steps
in C (native_reach_lqg.c here, :meth:`ReachLqg._lqg_kernel`).
"""

import numpy as np

from mastsway.configure import reach_lqg_from_parameters
from mastsway.interfaces import reach_lqg_interface
from mastsway.reach_lqg import AHEAD, PUBLISHED, ReachLqgState
from mastsway_fmi import parameter_values, resolved_step
from mastsway_fmi.base import StateSlave

#: The outputs the native step writes, in its answer's order (native_reach_lqg.c).
KERNEL_OUTPUTS = ("speed_command", "deflection_estimate", "deflection_rate_estimate",
                  "stroke_estimate", "stroke_rate_estimate", "bias_estimate")


class ReachLqg(StateSlave):
    """Damps the sway through the reach ram from the truck's sensors."""

    INTERFACE = reach_lqg_interface()
    INPUTS = ("measured_acceleration", "measured_stroke", "delivered_acceleration")

    def _getters(self):
        def shown(i):  # the estimate of the step's end, x = mastsway.reach_lqg.STATES
            return lambda: float(self._state.memory[AHEAD + i])

        return {
            "speed_command": lambda: float(self._state.memory[PUBLISHED]),
            "deflection_estimate": shown(0),
            "deflection_rate_estimate": shown(1),
            "stroke_estimate": shown(2),
            "stroke_rate_estimate": shown(3),
            "bias_estimate": shown(6),
            "design_frequency": lambda: self._frequency,
            "design_damping_ratio": lambda: self._zeta,
            "speed_limit": lambda: self._state.speed_limit,
        }

    def _configure(self):
        design, bias0, delay, timing, self._frequency, self._zeta = \
            reach_lqg_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = ReachLqgState(design, bias0, delay, timing)

    def _advance(self, time, step_size, values):
        # h to 10 digits, as every model: a host keeping time as t += h steps alike
        self._state.step(resolved_step(step_size), *values)

    def _lqg_kernel(self, step_size: float) -> list:
        """For the native step (native_reach_lqg.c here, fmu_src/fmi_runtime/README.md):
        :meth:`mastsway.reach_lqg.ReachLqgState.step` without Python at ``step_size``.
        [address of P = [N_P, h, the number of gains J, speed_limit, feedforward,
        sample_delay, command_timing, gain (6), Phi (N x N, by rows), Gamma_u (N),
        Gamma_a (N), C (2 x N, by rows)], address of the gains (J x N x 2), address of
        the state's memory (:data:`mastsway.reach_lqg.MEMORY`), slots of the inputs,
        then of :data:`KERNEL_OUTPUTS`]; [] while a trace is written; N =
        len(:data:`mastsway.reach_lqg.STATES`)."""
        if getattr(self, "_trace", None) is not None:
            return []
        state = self._state
        h = resolved_step(step_size)
        phi, g_u, g_a, c, gains = state.model(h)
        head = [h, float(len(gains)), state.speed_limit, state.feedforward,
                float(state.sample_delay), float(state.command_timing), *state.gain]
        body = [v for row in phi for v in row] + g_u + g_a + [v for row in c for v in row]
        self._kernel_parameters = np.array([float(1 + len(head) + len(body)), *head, *body])
        self._kernel_gains = np.ascontiguousarray(gains, dtype=float)
        self._kernel_state = state  # its memory alive while the runtime holds it
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), int(self._kernel_gains.ctypes.data),
                int(state.memory.ctypes.data),
                *(self._INPUT_SLOTS[name] for name in self.INPUTS),
                *(slots[name] for name in KERNEL_OUTPUTS)]
