"""FMU slave ``TractionDrive``: what the wheels deliver of the command and the correction.

Dynamics and limits: :mod:`mastsway.drive` (README.md here). With lag 0 (first
order) the delivered acceleration is the limited request at once (direct
feedthrough); otherwise it is a state, advanced exactly over each step with
the request held. Its native step (native_traction_drive.c here) does the same
without Python.
"""

import numpy as np

from mastsway.configure import traction_drive_from_parameters
from mastsway.drive import DriveOrder, DriveState, StampedRequests
from mastsway.interfaces import traction_drive_interface
from mastsway.manoeuvre import TIME_RESOLUTION
from mastsway.parameters import ParameterError
from mastsway_fmi import check_inputs_finite, check_step_size, finite_or_fail, \
    parameter_values, resolved_step, trace
from mastsway_fmi.base import MastswaySlave, _shared_scalar

INPUTS = ("command_acceleration", "corrective_request", "corrective_force",
          "corrective_request_time")


class TractionDrive(MastswaySlave):
    """Traction drive between the operator, the controllers and the plant."""

    INTERFACE = traction_drive_interface()

    # the native step (native_traction_drive.c) writes it too
    _acting = _shared_scalar("the time-stamped corrective request [m/s2] acting now")

    def __init__(self, **kwargs):
        self._start = 0.0
        super().__init__(**kwargs)

    def setup_experiment(self, start_time, *args, **kwargs):
        self._start = float(start_time)
        if self._stamped is not None:
            self._stamped = StampedRequests(self._start)

    def _getters(self):
        return {
            "tractor_acceleration": lambda: self._now()[0],
            "operator_acceleration": lambda: self._now()[1],
            "corrective_acceleration": lambda: self._now()[0] - self._now()[1],
            "requested_acceleration": lambda: self._requests()[0][0],
            "acceleration_limit": lambda: self._drive.acceleration_limit,
            "equivalent_lag": lambda: self._drive.equivalent_lag(),
        }

    def _fed_outputs(self):
        fed = super()._fed_outputs()
        if self._ideal:  # no lag: the delivered acceleration follows the requests at once
            inputs = fed["requested_acceleration"]
            fed.update({name: inputs for name in ("tractor_acceleration",
                                                  "operator_acceleration",
                                                  "corrective_acceleration")})
        return fed

    def _corrective_request(self):
        """The corrective request that acts now: the input, or with corrective_timing 1
        the stamped one of the last step's start (StampedRequests)."""
        if self._stamped is None:
            return self.corrective_request
        return self._acting

    def _requests(self):
        corrective = self._corrective_request() + self.corrective_force / self._driven_mass
        return self._state.request(self.command_acceleration, corrective), corrective

    def _now(self):
        if self._ideal:
            limit = self._drive.acceleration_limit
            (total, operator), _ = self._requests()
            return min(max(total, -limit), limit), min(max(operator, -limit), limit)
        return self._state.acceleration, self._state.operator_acceleration

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, INPUTS, [getattr(self, n) for n in INPUTS])
        if self._stamped is not None:
            self._stamped.receive(self.corrective_request_time, self.corrective_request)
            self._acting = self._stamped.at(current_time)
        _, corrective = self._requests()
        finite_or_fail(self, "the corrective request", [corrective])
        if not self._ideal:
            # to 10 digits, as the native step: a host's jittered 1 ms is 1 ms
            self._state.step(self.command_acceleration, corrective, resolved_step(step_size))
        trace(self, current_time + step_size)
        return True

    def _drive_kernel(self, step_size: float) -> list:
        """For the native step (native_traction_drive.c here, fmu_src/fmi_runtime/README.md):
        this step without Python at ``step_size``, the same arithmetic as :meth:`do_step`,
        :meth:`mastsway.drive.DriveState.step` and :class:`mastsway.drive.StampedRequests`.
        [address of P = [h, Phi_00, Phi_01, Phi_10, Phi_11, Gamma_0, Gamma_1, rate_limit,
        rate_limit h, acceleration_limit, corrective_budget, driven_mass, ideal (1/0),
        time-stamped (1/0), time resolution, pairs the stamped buffer holds], address of
        the state x (2 x 2), address of the acting request, the stamped requests' buffer
        (time-stamped only), slots of the four inputs and four outputs]; [] while a
        trace is written."""
        if getattr(self, "_trace", None) is not None:
            return []
        h = resolved_step(step_size)
        d = self._drive
        coefficients = self._state.coefficients(h)
        stamped = self._stamped
        self._kernel_parameters = np.array([
            h, *coefficients, d.rate_limit, d.rate_limit * h, d.acceleration_limit,
            d.corrective_budget, self._driven_mass, float(self._ideal),
            float(stamped is not None), TIME_RESOLUTION,
            0.0 if stamped is None else (stamped.buffer.size - 1) // 2])
        held = [] if stamped is None else [int(stamped.buffer.ctypes.data)]
        slots = dict(zip(self._output_names, self._output_slots()))
        return [int(self._kernel_parameters.ctypes.data), int(self._state.x.ctypes.data),
                _shared_scalar.address(self, "_acting"), *held,
                *(self._INPUT_SLOTS[name] for name in INPUTS),
                *(slots[name] for name in ("tractor_acceleration", "operator_acceleration",
                                           "corrective_acceleration",
                                           "requested_acceleration"))]

    def _dynamic_state(self):
        held = None if self._stamped is None else self._stamped.state()
        return {"x": self._state.x.tolist(), "held": held, "acting": self._acting}

    def _restore_dynamic(self, dynamic):
        self._state.x[...] = np.array(dynamic["x"], dtype=float)  # in place
        if self._stamped is not None and dynamic["held"] is not None:
            self._stamped.restore(dynamic["held"])
        self._acting = float(dynamic["acting"])

    def _configure(self):
        self._drive, self._driven_mass = traction_drive_from_parameters(
            parameter_values(self, self.INTERFACE))
        self._state = DriveState(self._drive)
        self._ideal = self._drive.order == DriveOrder.FIRST and \
            self._drive.lag_time_constant == 0.0
        timing = self.corrective_timing
        if timing not in (0, 1):
            raise ParameterError(f"corrective_timing = {timing!r}: 0 (as received) or 1 "
                                 "(time-stamped, corrective_request_time)")
        if timing == 1 and self._ideal:
            raise ParameterError("corrective_timing = 1 needs a drive with dynamics "
                                 "(lag_time_constant > 0 or drive_order = 2): an ideal drive "
                                 "delivers a request the moment it is received")
        self._stamped = StampedRequests(self._start) if timing == 1 else None
        self._acting = 0.0
