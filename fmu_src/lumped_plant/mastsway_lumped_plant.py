"""FMU slave ``LumpedPlant``: the lumped two-mass reach truck.

Thin by design: the equations live in :mod:`mastsway.lumped` (see this
folder's README.md); this class maps FMI variables to them and integrates
with the exact zero-order-hold propagator, whose matrix exponential is
computed once per step size and parameter set.
"""

import numpy as np
from pythonfmu import Fmi2Slave

from mastsway.configure import plant_from_parameters
from mastsway.interfaces import lumped_plant_interface
from mastsway.lumped import (INPUTS, OUTPUTS, ZohPropagator, mechanical_energy, momentum,
                             state_space, sway_mode)
from mastsway.parameters import ParameterError
from mastsway_fmi import (advance_ramped_inputs, check_inputs_finite, check_step_size, declare,
                          fail, finite_or_fail, lock_parameters, parameter_values, restore,
                          snapshot, state_from_bytes, state_to_bytes, store_input_rates, start_trace,
                          stop_trace, trace)

INTERFACE = lumped_plant_interface()
_INPUT_INDEX = {name: i for i, name in enumerate(INPUTS)}


class LumpedPlant(Fmi2Slave):
    """Reach-truck mast sway, lumped two-mass model."""

    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = INTERFACE.description
        self._inputs = np.zeros(len(INPUTS))
        self._input_rates = np.zeros(len(INPUTS))
        getters = {name: self._output_getter(i) for i, name in enumerate(OUTPUTS)}
        getters["mechanical_energy"] = lambda: mechanical_energy(self._mast, self._state)
        getters["momentum"] = lambda: momentum(self._mast, self._state)
        getters["lumped_tractor_mass"] = lambda: self._mast.tractor_mass
        getters["tip_mass"] = lambda: self._mast.tip_mass
        getters["mast_stiffness"] = lambda: self._mast.stiffness
        getters["mast_damping"] = lambda: self._mast.damping
        getters["sway_frequency"] = lambda: self._sway[0] / (2.0 * np.pi)
        getters["sway_damping_ratio"] = lambda: self._sway[1]
        declare(self, INTERFACE, getters, on_set=self._on_set)
        self._configure()

    # -- FMI callbacks -------------------------------------------------------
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
        check_inputs_finite(self, INPUTS, self._inputs)
        rates = self._input_rates
        new_state = self._propagator.step(self._state, self._inputs, step_size,
                                          rates if rates.any() else None)
        finite_or_fail(self, "the plant state", new_state)
        self._state = new_state
        if rates.any():
            advance_ramped_inputs(self, INPUTS, self._inputs, rates, step_size)
            self._inputs = self._inputs + rates * step_size
            self._input_rates = np.zeros(len(INPUTS))
        self._outputs = None
        trace(self, current_time + step_size)
        return True

    def set_real_input_derivatives(self, vrs, orders, values):
        """fmi2SetRealInputDerivatives: first derivatives of inputs, for the next step."""
        store_input_rates(self, INPUTS, self._input_rates, vrs, orders, values)

    # -- FMU state (mastsway_fmi.snapshot) -------------------------------------
    def _get_fmu_state(self):
        return snapshot(self, INTERFACE)

    def _set_fmu_state(self, state):
        restore(self, INTERFACE, state)

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    def _dynamic_state(self):
        return {"state": self._state.tolist(), "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._state = np.array(dynamic["state"], dtype=float)
        self._input_rates = np.array(dynamic["rates"], dtype=float)
        self._inputs = np.array([float(getattr(self, name)) for name in INPUTS])
        self._outputs = None

    # -- internals -----------------------------------------------------------
    def _configure(self):
        """Build the model from the parameters; reset the state to its start."""
        mast, drive_mode, initial = plant_from_parameters(parameter_values(self, INTERFACE))
        model = state_space(mast, drive_mode)
        self._mast = mast
        self._sway = sway_mode(mast, drive_mode)
        self._model = model
        self._propagator = ZohPropagator(model.A, model.B)
        self._state = initial
        self._outputs = None

    def _on_set(self, name, value):
        index = _INPUT_INDEX.get(name)
        if index is not None:
            self._inputs[index] = value
            self._outputs = None

    def _output_getter(self, index):
        def getter():
            if self._outputs is None:
                self._outputs = self._model.C @ self._state + self._model.D @ self._inputs
            return float(self._outputs[index])
        return getter
