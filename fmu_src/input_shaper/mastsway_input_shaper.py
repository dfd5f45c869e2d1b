"""FMU slave ``InputShaper``: the drive command convolved with a few impulses.

Physics: :mod:`mastsway.shaper` (README.md here). The output at a
communication point t is sum A_i u(t - t_i) over the impulses moved onto
the communication grid (:func:`mastsway.shaper.on_grid`), with u looked up in
the history of the input: the value the input has at the end of each step is
the command from that point on (at the start time, the value it has when
initialization ends). The output depends on the history only, never on an
input set after a step, and reading it changes nothing, so it does not depend
on when or how often an engine reads it: a Gauss-Seidel master that steps the
shaper after the operator gets the shaped command without delay, a Jacobi
master (libcosim, ecos) gets every impulse one step late alike, which keeps
their cancellation. The command before the start is given by the parameters
``initial_command_acceleration`` and ``initial_command_force`` (0: the truck
stood). Its native step (native_input_shaper.c here) records into the same
history and sums the same impulses without Python.
"""

import math

import numpy as np
from pythonfmu.enums import Fmi2Status

from mastsway.configure import input_shaper_from_parameters, input_shaper_timing
from mastsway.interfaces import INPUT_AT_STEP_END, input_shaper_interface
from mastsway.manoeuvre import TIME_RESOLUTION
from mastsway.parameters import ParameterError
from mastsway.shaper import CommandHistory, on_grid
from mastsway_fmi import check_inputs_finite, check_step_size, fail, parameter_values, trace
from mastsway_fmi.base import MastswaySlave, _shared_scalar

_INPUTS = ("command_acceleration", "command_force")
_OUTPUTS = ("shaped_acceleration", "shaped_force")
#: Most rows of command history a native step reserves (1 ms steps need about 2.7
#: thousand per second of shaper; beyond, at steps below about 1 us, Python steps).
_MOST_ROWS = 1 << 22


class InputShaper(MastswaySlave):
    """ZV, ZVD or EI input shaper between the operator and the plant."""

    INTERFACE = input_shaper_interface()

    # the native step (native_input_shaper.c) moves it too
    _time = _shared_scalar("the communication time [s] the outputs are for")

    def __init__(self, **kwargs):
        self._time = 0.0
        super().__init__(**kwargs)

    def _getters(self):
        return {
            "shaped_acceleration": lambda: self._shaped(0),
            "shaped_force": lambda: self._shaped(1),
            "design_frequency": lambda: self._frequency,
            "design_damping_ratio": lambda: self._zeta,
            "shaper_duration": lambda: self._shaper.duration,
        }

    def setup_experiment(self, start_time, *args, **kwargs):
        self._time = float(start_time)

    def _start_run(self):
        # the command before the start: parameters, not whatever an engine set the
        # inputs to during initialization (libcosim and ecos set them from t0); from
        # the start time on, the inputs as initialization ends
        self._history = CommandHistory(self._before_start(), self._shaper.duration)
        inputs = self._inputs()
        # input_timing 1: the inputs reach the shaper a step late, so the command at
        # the start time is the one before it (README.md here, "Timing in a master")
        if self._timing == INPUT_AT_STEP_END and np.all(np.isfinite(inputs)):
            self._history.record(self._time, inputs)  # else the first step names it
        self._grid_for(self.INTERFACE.default_experiment[2])

    def _before_start(self):
        return np.array([self.initial_command_acceleration, self.initial_command_force],
                        dtype=float)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        # 1e-6: an engine's last step can be off by rounding (OMSimulator: 1.5e-9 relative)
        if not math.isclose(step_size, self._grid_step, rel_tol=1e-6, abs_tol=0.0):
            if self._stepped:
                self.log(f"communication step size changed from {self._grid_step!r} s to "
                         f"{step_size!r} s: the shaper's impulses are moved to the new grid",
                         Fmi2Status.warning)
            self._grid_for(step_size)
        values = self._inputs()
        check_inputs_finite(self, _INPUTS, values)
        self._stepped = True
        self._time = current_time + step_size
        # the inputs now are those at the end of the step (see the module docstring)
        self._history.record(self._time, values)
        trace(self, self._time)
        return True

    def _shaper_kernel(self, step_size: float) -> list:
        """For the native step (native_input_shaper.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as :meth:`do_step`,
        :meth:`_shaped` and :class:`mastsway.shaper.CommandHistory`. [address of P = [h,
        the grid's step size, time resolution, horizon, rows of the history buffer,
        channels (2), n, A_1 .. A_n, t_1 .. t_n], address of the time, address of the history's buffer,
        slots of command_acceleration, command_force, shaped_acceleration,
        shaped_force]; [] while a trace is written. The history's buffer gets room for
        every breakpoint a run at ``step_size`` can hold (one a step over the horizon
        and 1 s, :meth:`CommandHistory.record`), twice, so that the native step seldom
        moves its rows and never needs a larger one."""
        history = self._history
        if getattr(self, "_trace", None) is not None or history is None:
            return []
        held = int(history.buffer[1])
        rows = 2 * (held + math.ceil((history.horizon + 1.0) / step_size) + 8)
        if rows > _MOST_ROWS:
            return []
        history.reserve(rows)
        amplitudes, delays = zip(*self._impulses)
        self._kernel_parameters = np.array([
            step_size, self._grid_step, TIME_RESOLUTION, history.horizon, history.capacity,
            history.channels, len(self._impulses), *amplitudes, *delays], dtype=float)
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), _shared_scalar.address(self, "_time"),
                int(history.buffer.ctypes.data), *(self._INPUT_SLOTS[n] for n in _INPUTS),
                *(slots[n] for n in _OUTPUTS)]

    def _grid_for(self, step_size):
        try:
            self._grid = on_grid(self._kind, self._shaper, self._frequency, self._zeta,
                                 step_size)
        except ParameterError as error:
            fail(self, str(error))
        self._grid_step = step_size
        self._impulses = list(zip(self._grid.amplitudes, self._grid.times))

    def _inputs(self):
        return np.array([self.command_acceleration, self.command_force], dtype=float)

    def _shaped(self, channel):
        if self._history is None:  # before initialization ends: the command itself, or
            # read a step late (input_timing 1), the command before the start
            if self._timing != INPUT_AT_STEP_END:
                return float(self._before_start()[channel])
            return float(self._inputs()[channel])
        value = 0.0
        for amplitude, delay in self._impulses:
            value += amplitude * self._history.at(self._time - delay)[channel]
        return float(value) if math.isfinite(value) else 0.0

    def _dynamic_state(self):
        return {"time": self._time, "history": None if self._history is None
                else self._history.state(), "step": self._grid_step,
                "stepped": self._stepped}

    def _restore_dynamic(self, dynamic):
        self._time = float(dynamic["time"])
        if dynamic["history"] is not None:
            self._history = CommandHistory(self._before_start(), self._shaper.duration)
            self._history.restore(dynamic["history"])
        self._grid_for(float(dynamic["step"]))
        self._stepped = bool(dynamic["stepped"])

    def _configure(self):
        values = parameter_values(self, self.INTERFACE)
        self._kind, self._shaper, self._frequency, self._zeta = input_shaper_from_parameters(
            values)
        self._timing = input_shaper_timing(values)
        self._history = None
        self._stepped = False
        self._grid_step = self.INTERFACE.default_experiment[2]
        self._grid = self._shaper
        self._impulses = [(1.0, 0.0)]
