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

The same holds for fmi2SetReal and fmi2GetReal during the steps: every Real
input and output has a slot in one float64 array for the instance's life
(``_value_buffer``). The inputs are properties over their slots; the outputs
are written into theirs (``_publish``) at the end of each step, of
initialization, of a state restore and of every set that goes through Python.
The runtime then sets inputs and reads outputs in that memory, and calls into
Python once per step (``_step_and_publish``). Slot 0 counts the sets of inputs
(the runtime adds one at each of its sets), so that a slave caching anything
computed from its inputs can tell when they changed (``_inputs_version``). An
output that depends directly on an input (the interface's feedthrough) is
published again before it is read after such a set. Anything else (a
parameter, a bad reference, another state) takes the Python path with its
messages.
pythonfmu's builder takes the class with the longest inheritance chain in a
slave's module: the subclass.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from pythonfmu import Fmi2Slave, Real

from mastsway.parameters import ParameterError

from . import (check_bounds, check_bundled, check_inputs_finite, check_settable,
               check_step_size, declare, fail, lock_parameters, trace,
               restore, snapshot, start_trace, state_from_bytes, state_to_bytes, stop_trace,
               store_input_rates)


class MastswaySlave(Fmi2Slave):
    """Common FMI behaviour of the mastsway FMUs (see the module docstring)."""

    INTERFACE = None
    RAMPED_INPUTS: tuple[str, ...] = ()
    author = "mastsway developers"
    license = "MIT"
    version = "0.1.0"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        interface = cls.__dict__.get("INTERFACE")
        if interface is None:
            return
        # the Real inputs as properties over their slots of the value buffer
        slots = {}
        for var in interface.variables:
            if var.causality == "input" and var.type == "Real":
                if hasattr(cls, var.name):
                    raise TypeError(f"{cls.__name__}: input {var.name} shadows an attribute")
                slot = slots[var.name] = len(slots) + 1
                setattr(cls, var.name, _slot_property(slot))
        cls._INPUT_SLOTS = slots

    def __init__(self, **kwargs):
        check_bundled(kwargs.get("resources"), type(self).__module__)
        super().__init__(**kwargs)
        self.description = self.INTERFACE.description
        self.__rates = np.zeros(len(self.RAMPED_INPUTS))
        outputs = [v.name for v in self.INTERFACE.variables
                   if v.causality == "output" and v.type == "Real"]
        # Real parameters and calculated parameters: constant during the steps except
        # where a set or a restore goes through Python, which publishes them again
        constants = [v.name for v in self.INTERFACE.variables
                     if v.causality in ("parameter", "calculatedParameter") and v.type == "Real"]
        # Integer outputs: their values as doubles (exact below 2**53), after the constants
        integers = [v.name for v in self.INTERFACE.variables
                    if v.causality == "output" and v.type == "Integer"]
        first = 1 + len(self._INPUT_SLOTS)
        self.__values = np.zeros(first + len(outputs) + len(constants) + len(integers))
        self.__integer_first = first + len(outputs) + len(constants)
        self.__integer_names = integers
        self.__view = memoryview(self.__values)  # the same memory, for item writes
        self.__outputs = (first, first + len(outputs))
        self.__constant_names = constants
        self.__output_names = outputs
        self.__publishing = False
        # the dynamic state is one of the steps (after initialization, or restored from
        # one before its end: then kept here to be put back when initialization ends)
        self._running = False
        self._restored_running = None
        self._configuration_stale = False  # a parameter set since _configure (declare)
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
        by_name = {var.name: vr for vr, var in reals.items()}
        self.__output_getters = [self._real_getters[by_name[n]] for n in outputs]
        integer_vrs = {var.name: vr for vr, var in self.vars.items() if var.name in integers}
        self.__integer_getters = [self.vars[integer_vrs[n]].getter for n in integers]
        self.__constant_getters = [self._real_getters[by_name[n]] for n in constants]
        self._configure()
        self._configuration_stale = False

    # -- FMI callbacks -------------------------------------------------------
    def exit_initialization_mode(self):
        self._reconfigure()
        self._initialized()
        if self._restored_running is None:
            self._start_run()
        # else: a state of the steps was set in initialization mode, and holds
        self._restored_running = None
        self._running = True
        lock_parameters(self)
        start_trace(self, self.INTERFACE)

    def _reconfigure(self):
        """Build the model from the parameters as they are now (:meth:`_configure`),
        refusing them with their message, and put back a state of the steps set
        before the end of initialization (its dynamic state; the parameters set
        after it act)."""
        try:
            self._configure()
        except ParameterError as error:
            fail(self, str(error))
        check_bounds(self, self.INTERFACE)
        self._configuration_stale = False
        if self._restored_running is not None:
            try:
                self._restore_dynamic(copy.deepcopy(self._restored_running))
            except (KeyError, IndexError, TypeError, ValueError) as error:
                fail(self, "the FMU state set in initialization mode does not fit the "
                           f"parameters set after it ({type(error).__name__}: {error})")

    def _fresh(self):
        """Before a read: after a parameter was set (before the end of
        initialization: later they are fixed), the calculated parameters and outputs
        are those the parameters now give, or the read is refused naming the bad one."""
        if self._configuration_stale:
            self._reconfigure()

    def terminate(self):
        stop_trace(self)

    def get_integer(self, vrs):
        self._fresh()
        return super().get_integer(vrs)

    def get_boolean(self, vrs):
        self._fresh()
        return super().get_boolean(vrs)

    def get_string(self, vrs):
        self._fresh()
        return super().get_string(vrs)

    def get_real(self, vrs):
        """fmi2GetReal: pythonfmu's get_real with the getters looked up in one table."""
        if self._configuration_stale:
            self._fresh()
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
        self._publish_everything()  # a parameter or an input changed

    def set_integer(self, vrs, values):
        check_settable(self, vrs)
        super().set_integer(vrs, values)
        self._publish_everything()

    def set_boolean(self, vrs, values):
        check_settable(self, vrs)
        super().set_boolean(vrs, values)
        self._publish_everything()

    def set_string(self, vrs, values):
        check_settable(self, vrs)
        super().set_string(vrs, values)
        self._publish_everything()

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
        self._fresh()
        return snapshot(self, self.INTERFACE)

    def _set_fmu_state(self, state):
        running = restore(self, self.INTERFACE, state)
        self._configuration_stale = False
        if getattr(self, "_parameters_locked", False):  # during the steps
            self._restored_running = None
            if not running:  # taken before initialization ended: start from it as its end
                self._start_run()
            self._running = True
        else:  # kept through the end of initialization (exit_initialization_mode)
            self._restored_running = copy.deepcopy(state["dynamic"]) if running else None
            self._running = running
        self._publish_everything()

    # -- the value buffer the C runtime reads and writes (module docstring) ------
    def _publish(self):
        """Write every Real and Integer output into its slot (once initialization has
        ended)."""
        if self.__publishing:
            first, end = self.__outputs
            vector = self._output_vector()
            if vector.__class__ is np.ndarray:
                self.__values[first:end] = vector
            else:  # a few floats: one by one through a memoryview, several times
                view = self.__view  # cheaper than numpy's slice assignment of a sequence
                for k, value in enumerate(vector, first):
                    view[k] = value
            if self.__integer_getters:
                view = self.__view
                for k, getter in enumerate(self.__integer_getters, self.__integer_first):
                    view[k] = float(int(getter()))

    def _publish_everything(self):
        """The outputs and the parameters: after initialization, a restore or a set
        through Python."""
        self._publish()
        self._publish_constants()

    def _publish_constants(self):
        """Write every Real parameter and calculated parameter into its slot (after
        initialization, a restore, or a set through Python: nothing else changes them)."""
        if self.__publishing:
            view, first = self.__view, self.__outputs[1]
            for k, getter in enumerate(self.__constant_getters, first):
                view[k] = float(getter())

    def _publish_lazy(self):
        """Publish the :meth:`_lazy_outputs` after a step the runtime took itself (the
        others are in place); by default, every output."""
        self._publish()

    def _write_slots(self, pairs) -> None:
        """Write ``(slot, value)`` pairs into the value buffer."""
        view = self.__view
        for slot, value in pairs:
            view[slot] = value

    def _output_vector(self):
        """Every Real output, in the order of :attr:`_output_names` (a slave may
        compute them at once)."""
        return [float(g()) for g in self.__output_getters]

    def _output_slots(self) -> range:
        """The value-buffer slot of each of :attr:`_output_names`."""
        return range(*self.__outputs)

    def _integer_output_slots(self) -> dict[str, int]:
        """The value-buffer slot of each Integer output, by name."""
        return {name: self.__integer_first + k for k, name in enumerate(self.__integer_names)}

    @property
    def _output_names(self) -> list[str]:
        """The Real outputs, in the interface's order: the order of their slots."""
        return self.__output_names

    def _step_and_publish(self, current_time, step_size):
        """fmi2DoStep as the runtime calls it: the step, then the outputs published."""
        done = self.do_step(current_time, step_size)
        self._publish()
        return done

    def _value_buffer(self) -> list[int]:
        """For the C runtime, once initialization has ended: [address of the buffer's
        data, n, slot of each value reference 0..n-1 (-1: not in the buffer), kind of
        each (1 input, 2 input an output depends on directly, 4 output, 8 output
        depending directly on an input: :meth:`_fed_outputs`; plus 16, published by
        Python only: :meth:`_lazy_outputs`; 32, a Real parameter or calculated
        parameter, read there and set through Python; 64, an Integer, Boolean or String
        parameter or calculated parameter: not in the buffer, but constant during the
        steps except where a set or a restore goes through Python, so the runtime keeps
        the values it last read; 128 with an output bit, an Integer output, its value
        as a double in its slot)]."""
        names = {var.name: vr for vr, var in self.vars.items()}
        n = max(self.vars) + 1 if self.vars else 0
        slot, kind = [-1] * n, [0] * n
        fed = self._fed_outputs()
        feeding = {i for deps in fed.values() for i in deps}
        for name, s in self._INPUT_SLOTS.items():
            slot[names[name]] = s
            kind[names[name]] = 2 if name in feeding else 1
        first = self.__outputs[0]
        lazy = self._lazy_outputs()
        for k, name in enumerate(self.__output_names):
            slot[names[name]] = first + k
            kind[names[name]] = (8 if fed.get(name) else 4) + (16 if name in lazy else 0)
        for k, name in enumerate(self.__constant_names, self.__outputs[1]):
            slot[names[name]] = k
            kind[names[name]] = 32  # read there; set through Python
        for name, k in self._integer_output_slots().items():
            slot[names[name]] = k
            kind[names[name]] = 128 + (8 if fed.get(name) else 4) + (16 if name in lazy else 0)
        for v in self.INTERFACE.variables:  # no slot: the runtime keeps what it read
            if v.causality in ("parameter", "calculatedParameter") and v.type != "Real":
                kind[names[v.name]] = 64
        # asked for once initialization has ended (the subclass's part included):
        # from now on the outputs are published
        self.__publishing = True
        self._publish_everything()
        return [int(self.__values.ctypes.data), n, *slot, *kind]

    def _lazy_outputs(self) -> frozenset[str]:
        """Outputs a step the runtime does itself (a linear slave's ``_linear_kernel``)
        does not write: the runtime publishes them through Python when one is read."""
        return frozenset()

    def _fed_outputs(self) -> dict[str, tuple[str, ...]]:
        """Outputs that may change when an input is set, and those inputs: the
        interface's feedthrough; a slave adds any that depend on an input only in
        some state (before its first step, with an ideal drive)."""
        return dict(self.INTERFACE.feedthrough)

    @property
    def _inputs_version(self) -> float:
        """Slot 0: changes at every set of an input (by the runtime or by Python)."""
        return self.__values[0]

    def _input_values(self, slots) -> np.ndarray:
        """The inputs at ``slots``: a new array for an index array, a view for a slice."""
        return self.__values[slots]

    def _store_inputs(self, slots, values) -> None:
        """Set the inputs at ``slots`` (an index array or a slice) at once."""
        self.__values[slots] = values
        self.__values[0] += 1.0

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    # -- hooks -----------------------------------------------------------------
    def _initialized(self):
        """Called once the parameters are accepted at the end of initialization (e.g.
        to log a warning)."""

    def _start_run(self):
        """Make the dynamic state at the start time from the parameters and the inputs
        as initialization ends (what :meth:`_configure` cannot: e.g. a count origin at
        the position then). Called when initialization ends, unless a state of the
        steps was set before, and when a state taken before that end is restored
        during the steps. Reads of outputs never change the dynamic state."""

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


class StateSlave(MastswaySlave):
    """A slave whose dynamic state is one object, ``self._state``, with ``state()`` and
    ``restore(d)`` (the sensors and the observer), stepped from its checked inputs.

    A subclass sets ``INPUTS`` (the inputs each step checks finite, in the order
    :meth:`_advance` gets their values) and implements ``_advance(time, step_size,
    values)``, which raises ``ParameterError`` for what it cannot use (the step is
    then refused with that line). ``self._start`` is the experiment's start time.
    """

    INPUTS: tuple[str, ...] = ()

    def __init__(self, **kwargs):
        self._start = 0.0
        super().__init__(**kwargs)

    def setup_experiment(self, start_time, *args, **kwargs):
        self._start = float(start_time)

    def do_step(self, current_time, step_size):
        check_step_size(self, step_size)
        values = [getattr(self, name) for name in self.INPUTS]
        check_inputs_finite(self, self.INPUTS, values)
        try:
            self._advance(current_time, step_size, values)
        except ParameterError as error:
            fail(self, str(error))
        trace(self, current_time + step_size)
        return True

    def _advance(self, time: float, step_size: float, values: list) -> None:
        raise NotImplementedError

    def _dynamic_state(self):
        return self._state.state()

    def _restore_dynamic(self, dynamic):
        self._state.restore(dynamic)


class _shared_scalar:  # noqa: N801 - a descriptor, named like property
    """A float attribute that a native step (fmu_src/fmi_runtime/README.md) writes too.

    The value lives in a one-element float64 array of the instance, made at the first
    access and never rebound, so that the runtime may hold its address
    (:meth:`address`) for the instance's life; the slave reads and sets it as a plain
    float (a set outside the runtime writes the same memory).

    Parameters
    ----------
    doc : str
        What the value is (its docstring).

    Examples
    --------
    ``_force = _shared_scalar("the drive force [N]")`` in a slave's class body; its
    kernel method passes ``_shared_scalar.address(self, "_force")`` to the runtime.
    """

    def __init__(self, doc: str = "") -> None:
        self.__doc__ = doc
        self._key = ""

    def __set_name__(self, owner, name: str) -> None:
        self._key = f"_shared_scalar_{name}"

    def _array(self, obj) -> np.ndarray:
        array = obj.__dict__.get(self._key)
        if array is None:
            array = obj.__dict__[self._key] = np.zeros(1)
        return array

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        return self._array(obj).item(0)

    def __set__(self, obj, value: float) -> None:
        self._array(obj)[0] = value

    @staticmethod
    def address(obj, name: str) -> int:
        """The address of the float64 behind ``obj``'s attribute ``name``."""
        return int(getattr(type(obj), name)._array(obj).ctypes.data)


def _slot_property(slot: int) -> property:
    """An input as a property over slot ``slot`` of the slave's value buffer."""

    def get(self):
        return self._MastswaySlave__values.item(slot)

    def set(self, value):
        values = self._MastswaySlave__values
        values[slot] = value
        values[0] += 1.0

    return property(get, set)
