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
serialization, and input derivatives. pythonfmu's builder takes the class
with the longest inheritance chain in a slave's module: the subclass.
"""

from __future__ import annotations

import numpy as np
from pythonfmu import Fmi2Slave

from mastsway.parameters import ParameterError

from . import (check_bounds, check_settable, declare, fail, lock_parameters, restore,
               snapshot, start_trace, state_from_bytes, state_to_bytes, stop_trace,
               store_input_rates)


class MastswaySlave(Fmi2Slave):
    """Common FMI behaviour of the mastsway FMUs (see the module docstring)."""

    INTERFACE = None
    RAMPED_INPUTS: tuple[str, ...] = ()
    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.INTERFACE.description
        self._input_rates = np.zeros(len(self.RAMPED_INPUTS))
        declare(self, self.INTERFACE, self._getters(), on_set=self._on_set)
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

    # An output or an unknown reference gets a message, not pythonfmu's TypeError.
    def set_real(self, vrs, values):
        check_settable(self, vrs)
        super().set_real(vrs, values)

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
        store_input_rates(self, self.RAMPED_INPUTS, self._input_rates, vrs, orders, values)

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

    def _take_input_rates(self) -> np.ndarray:
        """The input rates for this step; they apply to one step only."""
        rates = self._input_rates
        self._input_rates = np.zeros(len(self.RAMPED_INPUTS))
        return rates
