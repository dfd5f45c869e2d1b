"""FMU slave ``TractionDrive``: what the wheels deliver of the command and the correction.

Dynamics and limits: :mod:`mastsway.drive` (README.md here). With lag 0 (first
order) the delivered acceleration is the limited request at once (direct
feedthrough); otherwise it is a state, advanced exactly over each step with
the request held.
"""

from mastsway.configure import traction_drive_from_parameters
from mastsway.drive import DriveOrder, DriveState
from mastsway.interfaces import traction_drive_interface
from mastsway_fmi import check_inputs_finite, check_step_size, finite_or_fail, \
    parameter_values, trace
from mastsway_fmi.base import MastswaySlave

INPUTS = ("command_acceleration", "corrective_request", "corrective_force")


class TractionDrive(MastswaySlave):
    """Traction drive between the operator, the controllers and the plant."""

    INTERFACE = traction_drive_interface()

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

    def _requests(self):
        corrective = self.corrective_request + self.corrective_force / self._driven_mass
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
        _, corrective = self._requests()
        finite_or_fail(self, "the corrective request", [corrective])
        if not self._ideal:
            self._state.step(self.command_acceleration, corrective, step_size)
        trace(self, current_time + step_size)
        return True

    def _dynamic_state(self):
        return {"x": self._state.x.tolist()}

    def _restore_dynamic(self, dynamic):
        import numpy as np

        self._state.x = np.array(dynamic["x"], dtype=float)

    def _configure(self):
        self._drive, self._driven_mass = traction_drive_from_parameters(
            parameter_values(self, self.INTERFACE))
        self._state = DriveState(self._drive)
        self._ideal = self._drive.order == DriveOrder.FIRST and \
            self._drive.lag_time_constant == 0.0
