"""Base of the plant slaves: a linear model integrated exactly per step.

A subclass names its interface (``INTERFACE``), and implements
``_build(parameters)`` returning the state-space model (its outputs named as
the interface's outputs, its inputs the plant inputs), the initial state and
a dict of extra getters (energy, momentum, calculated parameters). The base
holds the inputs and their ramps, steps with the exact zero-order-hold or
first-order-hold map (matrix exponentials cached per step size), computes the
outputs on demand (y = C x + D u once per change of the state or an input, so
that each output read is an index), checks everything FMI requires, and saves
and restores its state.

The subclass must not import this class under the name of its own class:
pythonfmu's builder takes the class with the longest inheritance chain in the
slave's module, which is the subclass.
"""

from __future__ import annotations

import numpy as np

from mastsway.lumped import INPUTS, ZohPropagator
from mastsway.parameters import ParameterError

from . import (any_nonzero, check_inputs_finite, check_step_size, finite_or_fail,
               parameter_values, trace)
from .base import MastswaySlave

_INPUT_INDEX = {name: i for i, name in enumerate(INPUTS)}


class LinearPlantSlave(MastswaySlave):
    """Common FMI behaviour of the plant FMUs (see the module docstring)."""

    RAMPED_INPUTS = INPUTS

    def __init__(self, **kwargs):
        self._inputs = np.zeros(len(INPUTS))
        self._extra = {}
        super().__init__(**kwargs)

    def _getters(self):
        return {v.name: self._getter(v.name) for v in self.INTERFACE.variables
                if v.causality in ("output", "calculatedParameter")}

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        check_inputs_finite(self, INPUTS, self._inputs)
        rates = self._input_rates
        ramped = any_nonzero(rates)
        new_state = self._propagator.step(self._state, self._inputs, step_size,
                                          rates if ramped else None)
        finite_or_fail(self, "the plant state", new_state)
        self._state = new_state
        if ramped:
            # the inputs at the step's end, u + r h (element by element, as on floats)
            inputs = self._inputs + rates * step_size
            rates.fill(0.0)  # consumed: rates apply to one step (zero already if not ramped)
            self._inputs = inputs
            for name, value in zip(INPUTS, inputs.tolist()):
                setattr(self, name, value)
        self._outputs = None
        trace(self, current_time + step_size)
        return True

    def get_real(self, vrs):
        """fmi2GetReal: rows of the output vector (computed once) or the getters."""
        table = self._read_table
        try:
            items = [table[vr] for vr in vrs]
        except KeyError:  # not a Real variable: pythonfmu's error
            return super().get_real(vrs)
        outputs = self._outputs
        if outputs is None:
            outputs = self._outputs = self._output_values()
        return [outputs[item] if item.__class__ is int else float(item()) for item in items]

    def _output_values(self) -> list[float]:
        """y = C x + D u as floats (one index per output read)."""
        return (self._model.C @ self._state + self._model.D @ self._inputs).tolist()

    def _dynamic_state(self):
        return {"state": self._state.tolist(), "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._state = np.array(dynamic["state"], dtype=float)
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)
        self._inputs = np.array([float(getattr(self, name)) for name in INPUTS])
        self._outputs = None

    # -- internals -----------------------------------------------------------
    def _build(self, parameters):  # pragma: no cover - the subclasses define it
        raise NotImplementedError

    def _configure(self):
        """Build the model from the parameters; reset the state to its start."""
        parameters = parameter_values(self, self.INTERFACE)
        model, initial, extra = self._build(parameters)
        for name, matrix in (("A", model.A), ("B", model.B), ("C", model.C), ("D", model.D)):
            if not np.all(np.isfinite(matrix)):
                # e.g. a tip mass of 1e-200 kg: valid numbers, but no usable model
                raise ParameterError(f"the parameters give a model matrix {name} that is not "
                                     f"finite (masses, stiffness: {self._extremes(parameters)})")
        self._model = model
        self._rows = {name: i for i, name in enumerate(model.outputs)}
        self._extra = extra
        # fmi2GetReal's table: value reference -> row of y = C x + D u (an int), or
        # the getter of an extra output or of any other Real variable
        self._read_table = dict(self._real_getters)
        for vr, var in self.vars.items():
            if var.name in extra:
                self._read_table[vr] = self._getter(var.name)
            elif var.name in self._rows and vr in self._read_table:
                self._read_table[vr] = self._rows[var.name]
        self._propagator = ZohPropagator(model.A, model.B)
        self._state = np.array(initial, dtype=float)
        self._outputs = None

    @staticmethod
    def _extremes(parameters) -> str:
        """The smallest and largest mass-like parameter, to name in a message."""
        masses = {k: v for k, v in parameters.items() if k.endswith("mass") or
                  k in ("stiffness", "root_stiffness")}
        small = min(masses, key=lambda k: abs(masses[k]))
        large = max(masses, key=lambda k: abs(masses[k]))
        return f"smallest {small} = {masses[small]!r}, largest {large} = {masses[large]!r}"

    def _on_set(self, name, value):
        index = _INPUT_INDEX.get(name)
        if index is not None:
            self._inputs[index] = value
            self._outputs = None

    def _getter(self, name):
        def getter():
            extra = self._extra.get(name)
            if extra is not None:
                return float(extra(self._state))
            outputs = self._outputs
            if outputs is None:  # once per change of the state or an input
                outputs = self._outputs = self._output_values()
            return outputs[self._rows[name]]
        return getter
