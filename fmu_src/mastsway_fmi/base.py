"""Base class of every mastsway slave: the FMI behaviour they share.

A subclass sets ``INTERFACE`` (its :class:`mastsway.interfaces.FmuInterface`)
and ``RAMPED_INPUTS`` (the inputs that accept first derivatives, empty if
none), and implements

* ``_getters()``: output and calculated-parameter name -> callable;
* ``_configure()``: build the physics from the parameters and reset the
  state (raises ``ParameterError`` naming a bad value);
* ``_dynamic_state()`` / ``_restore_dynamic(d)``: its state as plain numbers;
* ``do_step``.

This class does the rest: variables declared from the interface, parameter
checks and the lock when initialization ends, tracing, FMU state get/set and
serialization, and input derivatives. fmi2GetReal, fmi2SetReal and
fmi2SetRealInputDerivatives, called every step, go through tables made once
(value reference -> getter, setter or input position) instead of pythonfmu's
per-variable type checks; a bad reference still gets its one-line message.
The input rates are one float64 array for the instance's life
(``_input_rates``, read-only as an attribute): the C runtime writes valid
fmi2SetRealInputDerivatives values straight into its memory during the steps
(``_input_rate_buffer``), so that call costs no Python at all.
pythonfmu's builder takes the class with the longest inheritance chain in a
slave's module: the subclass.
"""

from __future__ import annotations

import math

import numpy as np
from pythonfmu import Fmi2Slave, Real

from mastsway.parameters import ParameterError

from . import (check_bounds, check_bundled, check_settable, declare, fail, lock_parameters,
               restore, snapshot, start_trace, state_from_bytes, state_to_bytes, stop_trace,
               store_input_rates)


class MastswaySlave(Fmi2Slave):
    """Common FMI behaviour of the mastsway FMUs (see the module docstring)."""

    INTERFACE = None
    RAMPED_INPUTS: tuple[str, ...] = ()
    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        check_bundled(kwargs.get("resources"), type(self).__module__)
        super().__init__(**kwargs)
        self.description = self.INTERFACE.description
        self.__rates = np.zeros(len(self.RAMPED_INPUTS))
        declare(self, self.INTERFACE, self._getters(), on_set=self._on_set)
        # Tables for the per-step calls, made once: value reference -> getter or
        # setter of each Real variable; the settable ones as a set, so that a
        # call is checked by one set operation (a bad one takes the slow path
        # of check_settable and pythonfmu, which names the reason).
        reals = {vr: var for vr, var in self.vars.items() if isinstance(var, Real)}
        self._real_getters = {vr: var.getter for vr, var in reals.items()}
        self._real_setters = {vr: var.setter for vr, var in reals.items()
                              if var.setter is not None}
        self._settable_reals = frozenset(self._real_setters)
        self._ramp_index = {vr: self.RAMPED_INPUTS.index(var.name)
                            for vr, var in self.vars.items() if var.name in self.RAMPED_INPUTS}
        self._configure()

    # -- FMI callbacks -------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            self._configure()
        except ParameterError as error:
            fail(self, str(error))
        check_bounds(self, self.INTERFACE)
        self._initialized()
        lock_parameters(self)
        start_trace(self, self.INTERFACE)

    def terminate(self):
        stop_trace(self)

    def get_real(self, vrs):
        """fmi2GetReal: pythonfmu's get_real with the getters looked up in one table."""
        try:
            getters = [self._real_getters[vr] for vr in vrs]
        except KeyError:  # not a Real variable: pythonfmu's error
            return super().get_real(vrs)
        return [float(getter()) for getter in getters]

    # An output or an unknown reference gets a message, not pythonfmu's TypeError.
    def set_real(self, vrs, values):
        if not self._settable_reals.issuperset(vrs):
            check_settable(self, vrs)
            super().set_real(vrs, values)
            return
        setters = self._real_setters
        for vr, value in zip(vrs, values):
            setters[vr](value)

    def set_integer(self, vrs, values):
        check_settable(self, vrs)
        super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        check_settable(self, vrs)
        super().set_boolean(vrs, values)

    def set_string(self, vrs, values):
        check_settable(self, vrs)
        super().set_string(vrs, values)

    def set_real_input_derivatives(self, vrs, orders, values):
        """fmi2SetRealInputDerivatives: first derivatives of inputs, for the next step."""
        if not self.RAMPED_INPUTS:
            fail(self, "this FMU takes no input derivatives (canInterpolateInputs = false)")
        index, rates = self._ramp_index, self._input_rates
        for vr, order, value in zip(vrs, orders, values):
            i = index.get(vr)
            if i is None or order != 1 or not math.isfinite(value):
                # refused: store_input_rates names the reason (it stores the same values
                # up to the bad one, then fails)
                store_input_rates(self, self.RAMPED_INPUTS, rates, vrs, orders, values)
                return
            rates[i] = value

    # -- FMU state (mastsway_fmi.snapshot) -------------------------------------
    def _get_fmu_state(self):
        return snapshot(self, self.INTERFACE)

    def _set_fmu_state(self, state):
        restore(self, self.INTERFACE, state)

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    # -- hooks -----------------------------------------------------------------
    def _initialized(self):
        """Called once the parameters are accepted (e.g. to log a warning)."""

    def _on_set(self, name, value):
        """Called when FMI sets a parameter or an input."""

    @property
    def _input_rates(self) -> np.ndarray:
        """First derivatives of the ``RAMPED_INPUTS`` for the next step, in their order.

        The same array for the instance's life (the runtime holds its address:
        :meth:`_input_rate_buffer`): change it in place, never rebind it.
        """
        return self.__rates

    def _input_rate_buffer(self) -> list[int]:
        """For the C runtime: [address of ``_input_rates``' data, value reference
        of each ramped input in array order]; empty without ramped inputs."""
        if not self.RAMPED_INPUTS:
            return []
        refs = sorted(self._ramp_index, key=self._ramp_index.get)
        return [int(self.__rates.ctypes.data)] + refs

    def _take_input_rates(self) -> np.ndarray:
        """The input rates for this step (a copy); they apply to one step only."""
        rates = self.__rates.copy()
        self.__rates.fill(0.0)
        return rates
