"""FMU slave ``SwayObserver``: Kalman observer and 2-DOF LQG feedback.

Model, filter and feedback: :mod:`mastsway.observer` (README.md here). Each
step corrects the estimate with the measurements at the step's start and
predicts it to the step's end, so no output depends directly on an input.
After the first step at a step size the runtime does the steps in C
(native_sway_observer.c here, :meth:`SwayObserver._observer_kernel`).
"""

import math
from fractions import Fraction

import numpy as np

from mastsway.configure import sway_observer_from_parameters
from mastsway.interfaces import sway_observer_interface
from mastsway.observer import AGES_FROM_SAMPLE_TIMES, ObserverState
from mastsway.parameters import ParameterError
from mastsway_fmi import parameter_values, resolved_step
from mastsway_fmi.base import StateSlave, _shared_scalar

#: The native step's parameters for a step of h (native_sway_observer.c mirrors the
#: layout): [h, ages learnt (1) or fixed (0), own feedback (1) or none (0),
#: stuck_detection_time, outlier_threshold, bias_jump_samples, the accelerometer's
#: filter delay, the number of the encoder's and of the accelerometer's measurement
#: rows], Phi (36, row-major), Gamma (6), Q_d (36), R (9), the reference's Phi (25),
#: Gamma_a (5), Gamma_u (5), the gain K (5), the drive report's row of C' and its offset
#: (7), then the encoder's and the accelerometer's rows, each [lowest and highest age
#: before it is resolved, the row of C' (6), its offset] (ObserverState._measurement).
KERNEL_HEADER = 9
KERNEL_ROW = 9


class SwayObserver(StateSlave):
    """Estimates the sway from the truck's sensors; the LQG correction on what was not predicted."""

    INTERFACE = sway_observer_interface()
    INPUTS = ("measured_acceleration", "encoder_position", "encoder_valid",
              "feedforward_acceleration", "delivered_acceleration", "accelerometer_sample_time",
              "encoder_sample_time", "accelerometer_samples", "encoder_samples")
    _time = _shared_scalar("the time its outputs are for (state_feedback_time), s")

    def __init__(self, **kwargs):
        self._time = 0.0
        super().__init__(**kwargs)

    def setup_experiment(self, start_time, *args, **kwargs):
        super().setup_experiment(start_time, *args, **kwargs)
        self._time = self._start

    def _getters(self):
        return {name: (lambda name=name: self._outputs()[name]) for name in self._OUTPUTS} | {
            "design_frequency": lambda: self._frequency,
            "design_damping_ratio": lambda: self._zeta,
        }

    _OUTPUTS = ("tractor_velocity_estimate", "tip_velocity_estimate", "deflection_estimate",
                "deflection_rate_estimate", "drive_acceleration_estimate", "bias_estimate",
                "deflection_reference", "unpredicted_tip_velocity",
                "state_feedback_acceleration", "accelerometer_used", "bias_jumps",
                "state_feedback_time")

    def _outputs(self) -> dict[str, float]:
        """Every output from the state, with the operations of the native step."""
        state = self._state
        z, ref = state.z.tolist(), state.ref.tolist()
        tip = z[1] + z[3]
        return dict(zip(self._OUTPUTS, (
            z[1], tip, z[2], z[3], z[4], z[5], ref[2], tip - ref[3], state.feedback,
            1.0 if state.accelerometer_used else 0.0, float(state.bias_jumps), self._time)))

    def _output_vector(self):
        outputs = self._outputs()
        return [outputs[name] for name in self._output_names]

    def _advance(self, time, step_size, values):
        acc, enc, valid, ff, delivered, acc_time, enc_time, acc_n, enc_n = values
        # the models of h to 10 digits (resolved_step), as the native step has them
        self._state.step(resolved_step(step_size), enc, valid >= 0.5, acc, ff, delivered,
                         time, acc_time, enc_time, acc_n, enc_n)
        self._time = time + step_size

    def _observer_kernel(self, step_size: float) -> list:
        """For the native step (native_sway_observer.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as
        :meth:`mastsway.observer.ObserverState.step`. [address of the parameters
        (:data:`KERNEL_HEADER`), address of the observer's memory
        (:attr:`mastsway.observer.ObserverState.memory`), address of the time, the two
        lengths, the slots of the :attr:`INPUTS` and of the outputs in the interface's
        order]; [] while a trace is written. With ages learnt from the sample times, C
        has each sensor's measurement row for the nominal age and for its last sample's
        (:meth:`mastsway.observer.ObserverState.nominal_ages`, ``last_ages``): a step
        that uses a sample of another age is Python's."""
        if getattr(self, "_trace", None) is not None:
            return []
        state = self._state
        h = resolved_step(step_size)
        model = state.step_model(h)
        learnt = state.design.sample_age_source == AGES_FROM_SAMPLE_TIMES
        rows: list[list[list[float]]] = [[], []]  # the encoder's, the accelerometer's
        for index in (0, 1):
            if not learnt:  # the fixed ages' row, whatever the sample time
                rows[index].append([-math.inf, math.inf, *model.c[index], model.offset[index]])
                continue
            for age in dict.fromkeys([state.nominal_ages(h)[index], state.last_ages[index]]):
                if age is None:
                    continue
                try:
                    row, offset = state.measurement_row(index, age)
                except ParameterError:  # no model for that age: such steps are Python's
                    continue
                rows[index].append([*_resolving_to(age), *row, offset])
        head = [h, 1.0 if learnt else 0.0, 1.0 if state.own_feedback else 0.0,
                state.stuck_detection_time, state.outlier_threshold,
                float(state.bias_jump_samples), state._filter_delay(h), float(len(rows[0])),
                float(len(rows[1]))]
        body = [v for block in (model.phi, [model.gamma], model.qd, model.r, model.phi_ref,
                                [model.gamma_a], [model.gamma_u], [state.gain.tolist()],
                                [model.c[2], [model.offset[2]]], *rows)
                for row in block for v in row]
        self._kernel_parameters = np.array(head + body)
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), int(state.memory.ctypes.data),
                _shared_scalar.address(self, "_time"), self._kernel_parameters.size,
                state.memory.size, *(self._INPUT_SLOTS[name] for name in self.INPUTS),
                *(slots[name] for name in self._OUTPUTS)]

    def _dynamic_state(self):
        return {**self._state.state(), "time": self._time}

    def _restore_dynamic(self, dynamic):
        self._state.restore(dynamic)
        self._time = float(dynamic["time"])

    def _configure(self):
        design, stuck, bias0, bias_std, self._frequency, self._zeta, (threshold, jump), own = \
            sway_observer_from_parameters(parameter_values(self, self.INTERFACE))
        self._state = ObserverState(design, stuck, bias0, bias_std**2, threshold, jump, own)


def _resolving_to(age: float, digits: int = 9) -> tuple[float, float]:
    """(lowest, highest) float x with ``round(x, digits) == age`` (Python's correctly
    rounded round: the values C compares an age with before it is resolved); (nan, nan)
    when none is found near the decimal's half-way points."""
    n = round(Fraction(age) * 10**digits)
    bounds = []
    for half, outward in ((2 * n - 1, -math.inf), (2 * n + 1, math.inf)):
        x = float(Fraction(half, 2 * 10**digits))
        for _ in range(64):  # within a few ulps of the half-way point
            if round(x, digits) != age:
                x = math.nextafter(x, -outward)  # inward
            elif round(math.nextafter(x, outward), digits) == age:
                x = math.nextafter(x, outward)
            else:
                break
        else:
            return math.nan, math.nan
        bounds.append(x)
    return bounds[0], bounds[1]
