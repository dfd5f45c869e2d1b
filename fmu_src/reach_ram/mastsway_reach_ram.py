"""FMU slave ``ReachRam``: the reach ram, a valve-controlled hydraulic cylinder.

Thin by design: valve, flow and pressure limits, oil column, end stops and the
stroke sensor are :mod:`mastsway.reach_ram` (README.md here). The force output
follows the stroke and its rate as they are set (direct feedthrough: the friction
and the end stops); the oil column's force k_h (X - s) too; the valve, the flow
integral X and the sensor advance once a step with the inputs held. After the first
step at a step size the runtime steps it in C (native_reach_ram.c here).
"""

import numpy as np

from mastsway.configure import reach_ram_from_parameters
from mastsway.interfaces import reach_ram_interface
from mastsway.reach_ram import RamState
from mastsway_fmi import parameter_values, resolved_step
from mastsway_fmi.base import StateSlave

#: The outputs the native step writes, in its answer's order (native_reach_ram.c).
KERNEL_OUTPUTS = ("ram_force", "hydraulic_force", "flow_speed", "measured_stroke",
                  "flow_limited", "pressure_limited", "end_stop_contact")


class ReachRam(StateSlave):
    """The reach ram between the mast top and the reach carriage."""

    INTERFACE = reach_ram_interface()
    INPUTS = ("speed_command", "stroke", "stroke_rate")

    def _getters(self):
        return {
            "ram_force": lambda: self._state.output_force(self.stroke, self.stroke_rate),
            "hydraulic_force": lambda: self._state.hydraulic_force(self.stroke),
            "flow_speed": lambda: self._state.mean_flow,
            "measured_stroke": lambda: self._state.measured,
            "flow_limited": lambda: float(self._state.flow_limited),
            "pressure_limited": lambda: float(self._state.pressure_limited(self.stroke)),
            "end_stop_contact": lambda: float(abs(self.stroke) > self._ram.stroke_limit),
            "force_limit": lambda: self._ram.force_limit,
            "speed_limit": lambda: self._ram.speed_limit,
        }

    def _configure(self):
        self._ram = reach_ram_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = RamState(self._ram, 0.0)

    def _start_run(self):
        # the sensor's first sample: the stroke as initialization ends
        self._state = RamState(self._ram, self.stroke)

    def _advance(self, time, step_size, values):
        # h to 10 digits, as every model: a host keeping time as t += h steps alike
        self._state.step(resolved_step(step_size), *values)

    def _ram_kernel(self, step_size: float) -> list:
        """For the native step (native_reach_ram.c here, fmu_src/fmi_runtime/README.md):
        :meth:`mastsway.reach_ram.RamState.step` and the outputs without Python at
        ``step_size``. [address of P = [24, h, valve_order, Phi (3 x 3 by rows, padded
        with 0), Gamma (3), speed_limit, force_limit, oil_stiffness, ram_damping,
        stroke_limit, end_stop_stiffness, end_stop_damping, position_noise,
        position_resolution], address of the state's memory
        (:data:`mastsway.reach_ram.MEMORY`), address of its sensor's generator words
        (4 uint64), slots of speed_command, stroke, stroke_rate, then of
        :data:`KERNEL_OUTPUTS`]; [] while a trace is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        ram, state = self._ram, self._state
        h = resolved_step(step_size)
        phi, gamma = state.valve_matrices(h)
        rows = np.zeros((3, 3))
        rows[: len(phi), : len(phi)] = phi
        column = np.zeros(3)
        column[: len(gamma)] = gamma
        self._kernel_state = state  # its arrays alive while the runtime holds them
        self._kernel_parameters = np.array([
            24.0, h, float(ram.valve_order), *rows.ravel().tolist(), *column.tolist(),
            ram.speed_limit, ram.force_limit, ram.oil_stiffness, ram.ram_damping,
            ram.stroke_limit, ram.end_stop_stiffness, ram.end_stop_damping,
            ram.position_noise, ram.position_resolution])
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), int(state.memory.ctypes.data),
                int(state.noise.words.ctypes.data),
                *(self._INPUT_SLOTS[name] for name in self.INPUTS),
                *(slots[name] for name in KERNEL_OUTPUTS)]
