"""Base of the plant slaves: a linear model integrated exactly per step.

A subclass names its interface (``INTERFACE``), and implements
``_build(parameters)`` returning the state-space model (its outputs named as
the interface's outputs, its inputs the plant inputs), the initial state and
a dict of extra getters (energy, momentum, calculated parameters). The base
holds the inputs and their ramps, steps with the exact zero-order-hold or
first-order-hold map (matrix exponentials cached per step size) and the
outputs at the step's end in one mat-vec, computes them again on demand
after a set (y = C x + D u once per change of the state or an input, so that
each output read is an index), checks everything FMI requires, and saves
and restores its state.

The subclass must not import this class under the name of its own class:
pythonfmu's builder takes the class with the longest inheritance chain in the
slave's module, which is the subclass.
"""

from __future__ import annotations

import math

import numpy as np

from mastsway.lumped import INPUTS, StateForm, ZohPropagator
from mastsway.parameters import ParameterError

from . import (any_nonzero, check_inputs_finite, check_step_size, finite_or_fail,
               parameter_values, resolved_step, trace)
from .base import MastswaySlave

class LinearPlantSlave(MastswaySlave):
    """Common FMI behaviour of the plant FMUs (see the module docstring)."""

    #: the plant's inputs, in the column order of its model's B (every one ramped); a
    #: plant with other inputs (the reach plant's ram force) names its own
    RAMPED_INPUTS = INPUTS
    #: extra outputs (not rows, not forms) a subclass's native step computes itself
    NATIVE_EXTRAS: frozenset[str] = frozenset()

    def __init__(self, **kwargs):
        self._extra = {}
        self._outputs = None
        # the plant inputs' slots in the value buffer, in the order of INPUTS: a slice
        # when they are contiguous (the interface declares them in that order), so
        # that reading u is a view, not a gather
        slots = [self._INPUT_SLOTS[name] for name in self.RAMPED_INPUTS]
        first = slots[0]
        self._input_slots = (slice(first, first + len(slots))
                             if slots == list(range(first, first + len(slots)))
                             else np.array(slots))
        super().__init__(**kwargs)

    @property
    def _inputs(self) -> np.ndarray:
        """u, in the order of INPUTS: a view of the value buffer (slots contiguous) or a
        new array; use it before the inputs are set again."""
        return self._input_values(self._input_slots)

    def _getters(self):
        return {v.name: self._getter(v.name) for v in self.INTERFACE.variables
                if v.causality in ("output", "calculatedParameter")}

    def do_step(self, current_time, step_size):
        # the checks screen with one sum (finite values cannot sum to NaN; a sum that
        # overflows takes the full check, which names what is not finite, if anything)
        if not 0.0 < step_size < math.inf:
            check_step_size(self, step_size)
        n, m = self._n_states, len(self.RAMPED_INPUTS)
        u = self._inputs
        if not math.isfinite(sum(u.tolist())):
            check_inputs_finite(self, self.RAMPED_INPUTS, u)
        rates = self._input_rates
        h = resolved_step(step_size)  # the map of h to 10 digits (resolved_step)
        self._step_matrix(h)
        # one mat-vec: the state, the inputs and the outputs at the step's end, summed
        # in the order the runtime's native step sums them (the same numbers to the bit)
        out = np.array(sequential_matvec(self._step_lists[h],
                                         self._state.tolist() + u.tolist() + rates.tolist()))
        if not math.isfinite(sum(out.tolist())):
            finite_or_fail(self, "the plant state", out[:n])
        self._state[:] = out[:n]
        inputs = out[n:n + m]
        if any_nonzero(rates):
            rates.fill(0.0)  # consumed: rates apply to one step
            self._store_inputs(self._input_slots, inputs)  # u + r h
        # what the native step writes too (_linear_kernel)
        self._step_inputs[:] = inputs
        self._step_rows[:] = out[n + m:]
        meta = self._step_meta
        meta[0], meta[1], meta[2] = 1.0, self._inputs_version, meta[2] + 1.0
        trace(self, current_time + step_size)
        return True

    def _linear_kernel(self, step_size: float) -> list[int]:
        """For the native step (native_linear_plant.c beside this module; the
        fmi_runtime README): this step as its own mat-vec, at ``step_size``.
        [address of M, rows, n, m, addresses of the state, the input rates, the
        step's output rows, the step's inputs and the meta array (rows valid, inputs
        version, steps), the slot of each input, the slot of each output row (-1:
        none), address of the forms, their length, address of D (output rows x m, by
        rows: the outputs after an input set)]; [] while a trace is written (the trace
        is Python's)."""
        if getattr(self, "_trace", None) is not None:
            return []
        matrix = self._step_matrix(step_size)
        self._kernel_matrix = matrix  # alive while the runtime holds its address
        slots = self._input_slots
        inputs = (list(range(slots.start, slots.stop)) if isinstance(slots, slice)
                  else [int(s) for s in slots])
        published = dict(zip(self._output_names, self._output_slots()))
        lazy = self._lazy_outputs()
        rows = [published[name] if name in published and name not in lazy
                and name not in self._forms else -1 for name in self._model.outputs]
        n, m = self._n_states, len(self.RAMPED_INPUTS)
        # the published forms of the state: [slot, 1 linear / 2 quadratic, scale, terms,
        # then per term its weight and its n coefficients], one after the other
        forms = []
        for name, form in self._forms.items():
            if name in published:
                forms += [published[name], 2.0 if form.quadratic else 1.0, form.scale,
                          len(form.terms)]
                for weight, row in form.terms:
                    forms += [weight, *row]
        self._kernel_forms = np.array(forms + [0.0])  # never empty: its address is read
        return [int(matrix.ctypes.data), matrix.shape[0], n, m,
                *(int(a.ctypes.data) for a in (self._state, self._input_rates,
                                               self._step_rows, self._step_inputs,
                                               self._step_meta)),
                *inputs, *rows, int(self._kernel_forms.ctypes.data), len(forms),
                int(self._kernel_feed.ctypes.data)]

    def _lazy_outputs(self) -> frozenset[str]:
        """The outputs neither the mat-vec nor a form of the state gives."""
        return frozenset(name for name, _, _ in self._lazy_slots)

    def _publish_lazy(self):
        """After a native step: only the outputs the mat-vec does not give."""
        self._write_slots([(slot, getter()) for _, slot, getter in self._lazy_slots])

    def _step_matrix(self, step_size: float) -> np.ndarray:
        """M with [x'; u'; y'] = M [x; u; r] over ``step_size`` (cached per step size).

        x' = Phi x + Gamma_0 u + Gamma_1 r (:class:`mastsway.lumped.ZohPropagator`),
        the inputs at the step's end u' = u + h r, and the outputs y' = C x' + D u':
        [C Phi, C Gamma_0 + D, C Gamma_1 + h D].
        """
        step_size = resolved_step(step_size)  # to 10 digits, as the runtime resolves it
        cached = self._step_matrices.get(step_size)
        if cached is None:
            phi, gamma0, gamma1 = self._propagator.matrices(step_size)
            c, d = self._model.C, self._model.D
            m = d.shape[1]
            cached = np.vstack([
                np.hstack([phi, gamma0, gamma1]),
                np.hstack([np.zeros((m, phi.shape[0])), np.eye(m), step_size * np.eye(m)]),
                np.hstack([c @ phi, c @ gamma0 + d, c @ gamma1 + step_size * d]),
            ])
            if len(self._step_matrices) >= 8:  # a master changing its step size often
                self._step_matrices.clear()
                self._step_lists.clear()
            self._step_matrices[step_size] = cached
            self._step_lists[step_size] = cached.tolist()
        return cached

    def get_real(self, vrs):
        """fmi2GetReal: rows of the output vector (computed once) or the getters."""
        if self._configuration_stale:  # a parameter set in initialization mode
            self._fresh()
        table = self._read_table
        try:
            items = [table[vr] for vr in vrs]
        except KeyError:  # not a Real variable: pythonfmu's error
            return super().get_real(vrs)
        outputs = self._current_outputs()
        return [outputs[item] if item.__class__ is int else float(item()) for item in items]

    def _output_rows(self) -> np.ndarray:
        """y = C x + D u: the last step's own rows when the state did not change since
        (so every path reads the same numbers), else computed."""
        valid, version, _ = self._step_meta.tolist()
        if not valid:
            return self._model.C @ self._state + self._model.D @ self._inputs
        if version == self._inputs_version:
            return self._step_rows.copy()
        # an input set since the step: y + D (u - u_step), so that an output no input
        # feeds keeps its value to the bit (its row of D is zero); each row of D summed
        # in order from the first input, as the native step's publish sums it
        change = (self._inputs - self._step_inputs).tolist()
        out = []
        for y, row in zip(self._step_rows.tolist(), self._feed_rows):
            acc = 0.0
            for d, du in zip(row, change):
                acc += d * du
            out.append(y + acc)
        return np.array(out)

    def _current_outputs(self) -> list[float]:
        """y = C x + D u as floats, computed once per change of the state or an input."""
        key = (self._inputs_version, self._step_meta.item(2), self._step_meta.item(0))
        if self._outputs is None or self._outputs_version != key:
            self._outputs = self._output_rows().tolist()
            self._outputs_version = key
        return self._outputs

    def _output_vector(self):
        """Every output at once: the rows of C x + D u (from the step's mat-vec when
        neither the state nor an input changed since), then the extra ones."""
        vector = np.empty(len(self._output_names))
        vector[self._publish_positions] = self._output_rows()[self._publish_rows]
        for k, getter in self._publish_others:
            vector[k] = getter()
        return vector

    def _dynamic_state(self):
        return {"state": self._state.tolist(), "rates": self._input_rates.tolist()}

    def _restore_dynamic(self, dynamic):
        # in place: the runtime holds the arrays' addresses (_linear_kernel)
        self._state[:] = np.array(dynamic["state"], dtype=float)
        self._input_rates[:] = np.array(dynamic["rates"], dtype=float)
        self._step_meta[0] = 0.0  # the rows of the last step no longer apply
        self._step_meta[2] += 1.0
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
        # D by rows: the outputs after an input set (_output_rows), and for the C
        self._feed_rows = model.D.tolist()
        self._kernel_feed = np.ascontiguousarray(model.D, dtype=float)
        self._rows = {name: i for i, name in enumerate(model.outputs)}
        self._extra = extra
        # extra outputs that are forms of the state (StateForm): the runtime's native
        # step computes them too, with the same operations
        self._forms = {name: f for name, f in extra.items() if isinstance(f, StateForm)}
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
        self._publish_rows = np.array([r for _, r in rows], dtype=int)
        getters = {v.name: self._real_getters[vr] for vr, v in self.vars.items()
                   if vr in self._real_getters}
        self._publish_others = [(k, getters[n]) for k, n in enumerate(names)
                                if n not in self._rows or n in extra]
        slots = self._output_slots()
        # (name, slot, getter) of the outputs only Python computes (_lazy_outputs)
        self._lazy_slots = [(names[k], slots[k], getter) for k, getter in self._publish_others
                            if names[k] not in self._forms and names[k] not in self.NATIVE_EXTRAS]
        self._propagator = ZohPropagator(model.A, model.B)
        # The state, the last step's rows and inputs and the meta array (rows valid,
        # the inputs' version they are for, steps taken) are written in place, never
        # rebound: the runtime's native step writes them too (_linear_kernel).
        self._state = np.array(initial, dtype=float)
        self._n_states = self._state.size
        self._step_matrices: dict[float, np.ndarray] = {}
        self._step_lists: dict[float, list[list[float]]] = {}
        self._step_rows = np.zeros(len(model.outputs))
        self._step_inputs = np.zeros(len(self.RAMPED_INPUTS))
        self._step_meta = np.zeros(3)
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
            if extra.__class__ is StateForm:
                return extra.value(self._state.tolist())
            if extra is not None:
                return float(extra(self._state))
            return self._current_outputs()[self._rows[name]]
        return getter


def sequential_matvec(rows: list[list[float]], z: list[float]) -> list[float]:
    """y_r = sum_k M_rk z_k, each sum taken from k = 0 up in double precision.

    The order the plants' native step uses (linear_plant_step.h beside this
    module), so that a step taken in Python and one taken there give the same
    numbers to the bit; numpy's product (BLAS) sums in an order of its own.
    Python's ``sum`` is not used: since 3.12 it compensates the rounding of floats.
    """
    out = []
    for row in rows:
        acc = 0.0
        for a, b in zip(row, z):
            acc += a * b
        out.append(acc)
    return out
