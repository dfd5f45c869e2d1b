"""FMU slave ``ProofMassActuator``: proof mass, spring, damper and force
generator at the mast tip, integrated inside the FMU.

Physics: :mod:`mastsway.proof_mass` (README.md here). Each step holds the
inputs (tip acceleration, deflection and its rate), or ramps them with input
derivatives, and advances the stroke with
:class:`mastsway.proof_mass.StrokeIntegrator`: exactly while the generator
force is within its limit, with the end stops.
"""

import math

import numpy as np

from mastsway.configure import proof_mass_design, proof_mass_from_parameters
from mastsway.interfaces import proof_mass_interface
from mastsway.proof_mass import StrokeIntegrator
from mastsway_fmi import (advance_ramped_inputs, any_nonzero, check_inputs_finite,
                          check_step_size, finite_or_fail, parameter_values, trace)
from mastsway_fmi.base import MastswaySlave


class ProofMassActuator(MastswaySlave):
    """Tuned-mass damper or active proof-mass actuator at the mast tip."""

    INTERFACE = proof_mass_interface()
    RAMPED_INPUTS = ("tip_acceleration", "deflection", "deflection_rate")

    def _getters(self):
        return {
            "tip_force": lambda: self._integrator.tip_force(
                self._x, self.tip_acceleration, self.deflection, self.deflection_rate),
            "stroke": lambda: float(self._x[0]),
            "stroke_rate": lambda: float(self._x[1]),
            "generator_force": self._generator,
            "end_stop_impacts": lambda: self._integrator.impacts,
            "tuned_stiffness": lambda: self._pma.stiffness,
            "tuned_damping": lambda: self._pma.damping,
            "applied_target_frequency": lambda: self._target[0],
            "applied_target_modal_mass": lambda: self._target[1],
            **{f"applied_{name}": (lambda i=i: self._pma.state_gains[i]) for i, name in
               enumerate(("gain_deflection", "gain_deflection_rate", "gain_stroke",
                          "gain_stroke_rate"))},
        }

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        inputs = np.array([self.tip_acceleration, self.deflection, self.deflection_rate])
        check_inputs_finite(self, self.RAMPED_INPUTS, inputs)
        rates = self._take_input_rates()
        x = self._integrator.step(self._x, inputs, step_size, rates)
        finite_or_fail(self, "the proof-mass stroke", x)
        self._x = x
        if any_nonzero(rates):
            advance_ramped_inputs(self, self.RAMPED_INPUTS, inputs, rates, step_size)
        trace(self, current_time + step_size)
        return True

    def _dynamic_state(self):
        return {"x": [float(v) for v in self._x], "locked": self._integrator.locked,
                "impacts": self._integrator.impacts, "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._x = np.array(dynamic["x"], dtype=float)
        self._integrator.locked = int(dynamic["locked"])
        self._integrator.impacts = int(dynamic["impacts"])
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)

    def _configure(self):
        values = parameter_values(self, self.INTERFACE)
        self._pma, self._x = proof_mass_from_parameters(values)
        self._target = proof_mass_design(values)
        self._integrator = StrokeIntegrator(self._pma)

    def _generator(self):
        if self._integrator.locked:
            x = (self._integrator.locked * self._pma.stroke_limit, 0.0)
        else:
            x = self._x
        value = self._integrator.force(x, self.deflection, self.deflection_rate)
        return value if math.isfinite(value) else 0.0
