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

class LinearPlantSlave(MastswaySlave):
    """Common FMI behaviour of the plant FMUs (see the module docstring)."""

    RAMPED_INPUTS = INPUTS

    def __init__(self, **kwargs):
        self._extra = {}
        self._outputs = None
        # the plant inputs' slots in the value buffer, in the order of INPUTS
        self._input_slots = np.array([self._INPUT_SLOTS[name] for name in INPUTS])
        super().__init__(**kwargs)

    @property
    def _inputs(self) -> np.ndarray:
        """u, in the order of INPUTS (a new array)."""
        return self._input_values(self._input_slots)

    def _getters(self):
        return {v.name: self._getter(v.name) for v in self.INTERFACE.variables
                if v.causality in ("output", "calculatedParameter")}

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        u = self._inputs
        check_inputs_finite(self, INPUTS, u)
        rates = self._input_rates
        ramped = any_nonzero(rates)
        new_state = self._propagator.step(self._state, u, step_size,
                                          rates if ramped else None)
        finite_or_fail(self, "the plant state", new_state)
        self._state = new_state
        if ramped:
            # the inputs at the step's end, u + r h (element by element, as on floats)
            inputs = u + rates * step_size
            rates.fill(0.0)  # consumed: rates apply to one step (zero already if not ramped)
            self._store_inputs(self._input_slots, inputs)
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
        outputs = self._current_outputs()
        return [outputs[item] if item.__class__ is int else float(item()) for item in items]

    def _current_outputs(self) -> list[float]:
        """y = C x + D u as floats, computed once per change of the state or an input."""
        version = self._inputs_version
        if self._outputs is None or self._outputs_version != version:
            self._outputs = (self._model.C @ self._state + self._model.D @ self._inputs).tolist()
            self._outputs_version = version
        return self._outputs

    def _output_vector(self):
        """Every output at once: the rows of C x + D u, then the extra ones."""
        vector = np.empty(len(self._output_names))
        vector[self._publish_positions] = (self._publish_c @ self._state
                                           + self._publish_d @ self._inputs)
        for k, getter in self._publish_others:
            vector[k] = getter()
        return vector

    def _dynamic_state(self):
        return {"state": self._state.tolist(), "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        self._state = np.array(dynamic["state"], dtype=float)
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)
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
        # the published outputs (base class): rows of C x + D u at their positions,
        # the extra ones and any other through their getters
        names = self._output_names
        rows = [(k, self._rows[n]) for k, n in enumerate(names) if n in self._rows
                and n not in extra]
        self._publish_positions = np.array([k for k, _ in rows], dtype=int)
        self._publish_c = model.C[[r for _, r in rows]]
        self._publish_d = model.D[[r for _, r in rows]]
        getters = {v.name: self._real_getters[vr] for vr, v in self.vars.items()
                   if vr in self._real_getters}
        self._publish_others = [(k, getters[n]) for k, n in enumerate(names)
                                if n not in self._rows or n in extra]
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
        self._outputs = None  # a parameter may change the outputs (inputs: _inputs_version)

    def _getter(self, name):
        def getter():
            extra = self._extra.get(name)
            if extra is not None:
                return float(extra(self._state))
            return self._current_outputs()[self._rows[name]]
        return getter
