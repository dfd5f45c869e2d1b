"""FMU slave ``ProofMassActuator``: proof mass, spring, damper and force
generator at the mast tip, integrated inside the FMU.

Physics: :mod:`mastsway.proof_mass` (README.md here). Each step holds the
inputs (tip acceleration, deflection and its rate) and advances the stroke
with :class:`mastsway.proof_mass.StrokeIntegrator`: exactly while the
generator force is within its limit, with the end stops.
"""

import math

import numpy as np
from pythonfmu import Fmi2Slave

from mastsway.configure import proof_mass_from_parameters
from mastsway.interfaces import proof_mass_interface
from mastsway.parameters import ParameterError
from mastsway.proof_mass import StrokeIntegrator
from mastsway_fmi import (advance_ramped_inputs, check_inputs_finite, check_step_size, declare,
                          fail, finite_or_fail, lock_parameters, parameter_values, restore,
                          snapshot, state_from_bytes, state_to_bytes, store_input_rates, start_trace,
                          stop_trace, trace)

INTERFACE = proof_mass_interface()
_INPUTS = ("tip_acceleration", "deflection", "deflection_rate")


class ProofMassActuator(Fmi2Slave):
    """Tuned-mass damper or active proof-mass actuator at the mast tip."""

    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = INTERFACE.description
        getters = {
            "tip_force": lambda: self._integrator.tip_force(
                self._x, self.tip_acceleration, self.deflection, self.deflection_rate),
            "stroke": lambda: float(self._x[0]),
            "stroke_rate": lambda: float(self._x[1]),
            "generator_force": self._generator,
            "end_stop_impacts": lambda: self._integrator.impacts,
            "tuned_stiffness": lambda: self._pma.stiffness,
            "tuned_damping": lambda: self._pma.damping,
        }
        declare(self, INTERFACE, getters)
        self._input_rates = np.zeros(len(_INPUTS))
        self._configure()

    def exit_initialization_mode(self):
        try:
            self._configure()
        except ParameterError as error:
            fail(self, str(error))
        lock_parameters(self)
        start_trace(self, INTERFACE)

    def terminate(self):
        stop_trace(self)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, _INPUTS, (self.tip_acceleration, self.deflection,
                                            self.deflection_rate))
        inputs = np.array([self.tip_acceleration, self.deflection, self.deflection_rate])
        rates = self._input_rates
        x = self._integrator.step(self._x, inputs, step_size, rates)
        finite_or_fail(self, "the proof-mass stroke", x)
        self._x = x
        if rates.any():
            advance_ramped_inputs(self, _INPUTS, inputs, rates, step_size)
            self._input_rates = np.zeros(len(_INPUTS))
        trace(self, current_time + step_size)
        return True

    def set_real_input_derivatives(self, vrs, orders, values):
        """fmi2SetRealInputDerivatives: first derivatives of inputs, for the next step."""
        store_input_rates(self, _INPUTS, self._input_rates, vrs, orders, values)

    # -- FMU state (mastsway_fmi.snapshot) -------------------------------------
    def _get_fmu_state(self):
        return snapshot(self, INTERFACE)

    def _set_fmu_state(self, state):
        restore(self, INTERFACE, state)

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    def _dynamic_state(self):
        return {"x": [float(v) for v in self._x], "locked": self._integrator.locked,
                "impacts": self._integrator.impacts, "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._x = np.array(dynamic["x"], dtype=float)
        self._integrator.locked = int(dynamic["locked"])
        self._integrator.impacts = int(dynamic["impacts"])
        self._input_rates = np.array(dynamic["rates"], dtype=float)

    def _configure(self):
        self._pma, self._x = proof_mass_from_parameters(parameter_values(self, INTERFACE))
        self._integrator = StrokeIntegrator(self._pma)

    def _generator(self):
        if self._integrator.locked:
            x = (self._integrator.locked * self._pma.stroke_limit, 0.0)
        else:
            x = self._x
        value = self._integrator.force(x, self.deflection, self.deflection_rate)
        return value if math.isfinite(value) else 0.0
