"""FMU slave ``ProofMassActuator``: proof mass, spring, damper and force
generator at the mast tip, integrated inside the FMU.

Physics: :mod:`mastsway.proof_mass` (README.md here). Each step holds the tip
acceleration and the generator force (computed from the feedback inputs and
the stroke at the start of the step) and advances the stroke exactly, with
the end stops.
"""

import math

from pythonfmu import Fmi2Slave

from mastsway.configure import proof_mass_from_parameters
from mastsway.interfaces import proof_mass_interface
from mastsway.parameters import ParameterError
from mastsway.proof_mass import StrokeIntegrator
from mastsway_fmi import (check_inputs_finite, check_step_size, declare, fail, lock_parameters,
                          parameter_values)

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
            "tip_force": lambda: self._integrator.tip_force(self._x, self.tip_acceleration,
                                                            self._generator()),
            "stroke": lambda: float(self._x[0]),
            "stroke_rate": lambda: float(self._x[1]),
            "generator_force": self._generator,
            "end_stop_impacts": lambda: self._integrator.impacts,
            "tuned_stiffness": lambda: self._pma.stiffness,
            "tuned_damping": lambda: self._pma.damping,
        }
        declare(self, INTERFACE, getters)
        self._configure()

    def exit_initialization_mode(self):
        try:
            self._configure()
        except ParameterError as error:
            fail(self, str(error))
        lock_parameters(self)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, _INPUTS, (self.tip_acceleration, self.deflection,
                                            self.deflection_rate))
        self._x = self._integrator.step(self._x, self.tip_acceleration, self._generator(),
                                        step_size)
        return True

    def _configure(self):
        self._pma, self._x = proof_mass_from_parameters(parameter_values(self, INTERFACE))
        self._integrator = StrokeIntegrator(self._pma)

    def _generator(self):
        value = self._pma.generator_force(self.deflection, self.deflection_rate,
                                          self._x[0], self._x[1])
        return value if math.isfinite(value) else 0.0
