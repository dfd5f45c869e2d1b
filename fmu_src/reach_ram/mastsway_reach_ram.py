"""FMU slave ``ReachRam``: the reach ram, a valve-controlled hydraulic cylinder.

Thin by design: valve, flow and pressure limits, oil column, end stops and the
stroke sensor are :mod:`mastsway.reach_ram` (README.md here). The force output
follows the stroke and its rate as they are set (direct feedthrough: the friction
and the end stops); the oil column's force k_h (X - s) too; the valve, the flow integral X and
the sensor advance once a step with the inputs held. Every step is Python's (no native step yet).
"""

from mastsway.configure import reach_ram_from_parameters
from mastsway.interfaces import reach_ram_interface
from mastsway.reach_ram import RamState
from mastsway_fmi import parameter_values, resolved_step
from mastsway_fmi.base import StateSlave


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
