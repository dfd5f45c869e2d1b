"""Glue between :mod:`mastsway.interfaces` and pythonfmu slaves.

Bundled into every FMU next to :mod:`mastsway`. The slave classes stay thin:
they declare their variables from the interface data with :func:`declare`,
keep the physics in :mod:`mastsway`, and report bad input with :func:`fail`.

The FMI runtime (fmu_src/fmi_runtime) turns a Python exception into
fmi2Error; :func:`fail` logs the readable reason first, with status
fmi2Error, so the importing tool's log names the bad variable and value, and
the runtime does not add a second message.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from mastsway.interfaces import FmuInterface

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "calculatedParameter": Fmi2Causality.calculatedParameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}
_VARIABILITY = {
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
    "discrete": Fmi2Variability.discrete,
    "continuous": Fmi2Variability.continuous,
}


class FmuInputError(RuntimeError):
    """Raised by a slave after logging why its input cannot be used."""


_DIGESTS: dict[str, str] = {}


def _digest(path: str) -> str:
    """SHA-256 over a module file, or over every .py file of a package folder (the
    bundle loader's ``digest``, resources/mastsway_bundle.py, computes the same)."""
    import hashlib

    key = os.path.realpath(path)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        if os.path.isdir(key):
            files = sorted(
                os.path.relpath(os.path.join(root, f), key)
                for root, dirs, names in os.walk(key)
                for f in names
                if f.endswith(".py") and "__pycache__" not in root
            )
        else:
            files = [""]
        for rel in files:
            full = os.path.join(key, rel) if rel else key
            h.update(rel.encode() + b"\0")
            with open(full, "rb") as f:
                h.update(f.read())
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


#: What :func:`check_bundled` has accepted in this process: (resources folder, slave
#: module, each module it compared and its file). The modules are held here, so no
#: other module can take the identity of one of them.
_ACCEPTED: set = set()


def check_bundled(resources: str | None, slave_module: str) -> None:
    """Refuse to run another copy of the physics than the one this FMU bundles.

    A Python host that has already imported ``mastsway`` (a master, an fmpy
    script, another FMU of another build) gives every later FMU its copy: the
    FMU's own bundled package is never executed. The FMU then runs only if
    that copy is the same code as its own (the same .py files, byte for
    byte); otherwise instantiation fails, naming both copies, so that an FMU
    built by another version can never run this host's physics silently.

    A new instance of an FMU whose check passed, beside the same modules (the
    same module objects from the same files; fmi2Reset makes such an instance),
    passes without comparing the files again: their digests are computed once
    per process anyway (``_digest``).
    """
    import sys

    if not resources:
        return
    names = ("mastsway", "mastsway_fmi", slave_module)
    modules = tuple(sys.modules.get(name) for name in names)
    key = (resources, slave_module, *((m, getattr(m, "__file__", None)) for m in modules))
    if key in _ACCEPTED:
        return
    _check_bundled(resources, names)
    _ACCEPTED.add(key)


def _check_bundled(resources: str, names: tuple[str, ...]) -> None:
    """:func:`check_bundled`'s comparison of each module of ``names`` with the bundle's."""
    import sys

    for name in names:
        module = sys.modules.get(name)
        loaded = getattr(module, "__file__", None)
        if loaded is None:
            continue
        package = os.path.basename(loaded) == "__init__.py"
        ours = os.path.join(resources, name if package else name + ".py")
        loaded = os.path.dirname(loaded) if package else loaded
        if not os.path.exists(ours):
            continue
        if os.path.realpath(ours) == os.path.realpath(loaded):
            _digest(ours)  # kept: a later FMU compares with it after this folder is gone
            continue
        # imported by an FMU's bundle loader, which recorded its digest (its folder may
        # be gone since: fmpy.simulate_fmu deletes it)
        recorded = getattr(module, "__mastsway_digest__", None)
        if recorded is not None:
            _DIGESTS.setdefault(os.path.realpath(loaded), recorded)
        if os.path.realpath(loaded) not in _DIGESTS and not os.path.exists(loaded):
            raise RuntimeError(
                f"this Python process runs a {name} from {loaded}, which is gone, so it "
                "cannot be compared with the one this FMU bundles: run the FMU in its own "
                "process"
            )
        if _digest(ours) != _digest(loaded):
            raise RuntimeError(
                f"this FMU bundles its own {name} ({_digest(ours)[:12]}), but this Python "
                f"process already runs another one from {loaded} ({_digest(loaded)[:12]}), "
                "which it would use instead: run the FMU in its own process, or with the "
                "mastsway it was built from"
            )


def declare(slave, interface: FmuInterface,
            getters: dict[str, Callable[[], float]],
            on_set: Callable[[str, float], None] | None = None) -> None:
    """Register every variable of ``interface`` on ``slave``, in order.

    Parameters and inputs become attributes of ``slave`` holding their start
    values; setting one through FMI also calls ``on_set(name, value)``, and
    setting a parameter marks the slave's configuration stale
    (``slave._configuration_stale``: the slave builds its model again before it
    is next read). Fixed parameters are refused once :func:`lock_parameters`
    has been called (at the end of initialization), as FMI 2.0 requires.
    Outputs and calculated parameters are read through ``getters[name]``.
    Value references are the positions in ``interface.variables``.
    """
    for var in interface.variables:
        kind = {"Real": Real, "Integer": Integer, "String": String}[var.type]
        kwargs = dict(causality=_CAUSALITY[var.causality],
                      variability=_VARIABILITY[var.effective_variability],
                      description=var.description)
        if var.causality in {"parameter", "input"}:
            setattr(slave, var.name, var.start)
            fixed = var.effective_variability == "fixed"
            kwargs["getter"] = _attribute_getter(slave, var.name)
            kwargs["setter"] = _attribute_setter(slave, var.name, on_set, fixed,
                                                 var.causality == "parameter")
            scalar = kind(var.name, start=var.start, **kwargs)
        else:
            scalar = kind(var.name, getter=getters[var.name], **kwargs)
        slave.register_variable(scalar, nested=False)


def _attribute_getter(slave, name):
    return lambda: getattr(slave, name)


def _attribute_setter(slave, name, on_set, fixed, parameter):
    def setter(value):
        if fixed and getattr(slave, "_parameters_locked", False):
            fail(slave, f"parameter {name} is fixed: it cannot change after initialization")
        setattr(slave, name, value)
        if parameter:  # what the slave built from the parameters no longer holds
            slave._configuration_stale = True
        if on_set is not None:
            on_set(name, value)
    return setter


def parameter_values(slave, interface: FmuInterface) -> dict:
    """The slave's current parameter values, by name."""
    return {name: getattr(slave, name) for name in interface.names("parameter")}


def lock_parameters(slave) -> None:
    """Refuse later changes of fixed parameters (call when initialization ends)."""
    slave._parameters_locked = True


def fail(slave, message: str) -> None:
    """Log ``message`` as an fmi2Error and abort the current FMI call."""
    slave.log(message, Fmi2Status.error)
    raise FmuInputError(message)


def check_bounds(slave, interface: FmuInterface) -> None:
    """Refuse a parameter outside its declared ``min``/``max`` (the model description's).

    The ranges are stated in :mod:`mastsway.interfaces`; a value beyond them
    (``initial_deflection = 1e300``) would make the results overflow.
    """
    for var in interface.variables:
        if var.causality != "parameter" or (var.min is None and var.max is None):
            continue
        value = getattr(slave, var.name)
        low = -math.inf if var.min is None else var.min
        high = math.inf if var.max is None else var.max
        if not low <= value <= high:
            fail(slave, f"parameter {var.name} = {value!r} {var.unit}: outside its range "
                        f"[{low!r}, {high!r}] (the model description's min and max)")


def check_settable(slave, vrs) -> None:
    """Refuse setting an unknown value reference or a variable that is not settable."""
    for vr in vrs:
        var = slave.vars.get(vr)
        if var is None:
            fail(slave, f"valueReference {vr} is not a variable of this FMU")
        if var.setter is None:
            kind = getattr(var.causality, "name", "output")
            fail(slave, f"{var.name} is an {kind}: only parameters and inputs "
                        "can be set")


def check_step_size(slave, step_size: float) -> None:
    """Refuse a communication step that is not finite and positive."""
    if not (math.isfinite(step_size) and step_size > 0.0):
        fail(slave, f"communication step size = {step_size!r} s: must be finite and > 0")


#: Significant digits the step size of a plant's and the dashpot's exact step is
#: resolved to: hosts that compute h from their time points pass 1 ms as
#: 0.0010000000000000009, 0.0009999999999994458, ... (libcosim: 13 values in 10 s),
#: which would each need their own matrix exponential and native kernel. Two step
#: sizes that agree to 10 digits use the same map; the length of a step so
#: changes by at most 5e-11 of it.
STEP_DIGITS = 10
_RESOLVED: dict[float, float] = {}


def resolved_step(step_size: float) -> float:
    """``step_size`` rounded to :data:`STEP_DIGITS` significant digits (correctly
    rounded, as C's ``printf("%.10g")`` and ``strtod`` give it: the runtime's native
    step resolves it the same way). 1 ms stays 1 ms to the bit."""
    resolved = _RESOLVED.get(step_size)
    if resolved is None:
        if len(_RESOLVED) > 256:  # a host changing its step size at every step
            _RESOLVED.clear()
        resolved = _RESOLVED[step_size] = float(f"{step_size:.{STEP_DIGITS}g}")
    return resolved


def _floats(values):
    """``values`` as Python floats when a numpy array (faster to loop over)."""
    return values.tolist() if hasattr(values, "tolist") else values


def any_nonzero(values) -> bool:
    """``values.any()`` of a small float array, without numpy's per-call overhead."""
    return any(values.tolist())


def check_inputs_finite(slave, names: tuple[str, ...], values) -> None:
    """Refuse inputs that are NaN or infinite, naming the first bad one."""
    for name, value in zip(names, _floats(values)):
        if not math.isfinite(value):
            fail(slave, f"input {name} = {float(value)!r}: must be finite")


def store_input_rates(slave, input_names: tuple[str, ...], rates, vrs, orders, values) -> None:
    """Validate fmi2SetRealInputDerivatives arguments into ``rates`` (by input order)."""
    for vr, order, value in zip(vrs, orders, values):
        name = slave.vars[vr].name
        if name not in input_names:
            fail(slave, f"{name} is not an input: it has no input derivative")
        if order != 1:
            fail(slave, f"input derivative of order {order} for {name}: only order 1 is "
                        "supported")
        if not math.isfinite(value):
            fail(slave, f"input derivative of {name} = {value!r}: must be finite")
        rates[input_names.index(name)] = value


def advance_ramped_inputs(slave, input_names: tuple[str, ...], values, rates,
                          step_size: float) -> None:
    """After a step with ramped inputs, their values are those at the step's end.

    FMI input derivatives apply to one step; the caller then zeroes ``rates``.
    """
    for name, value, rate in zip(input_names, _floats(values), _floats(rates)):
        setattr(slave, name, float(value + rate * step_size))


# --- FMU state ---------------------------------------------------------------------
# A slave's whole state is: its parameter and input values, whether its dynamic
# state is one of the steps (taken after the end of initialization, or restored
# from such a state before it), and its dynamic state (integrator state, lag
# states, input rates, end-stop contact, ...), which the slave gives as plain
# numbers with _dynamic_state() and takes back with _restore_dynamic().
# Everything derived from parameters (state-space matrices, cached matrix
# exponentials) is rebuilt from them by the slave's _configure(),
# deterministically, so a restored FMU continues bit for bit. Whether the fixed
# parameters are locked is not part of it: that is where the FMU is in FMI's
# calling sequence (after fmi2ExitInitializationMode), which a restore does not
# change. The communication time is the runtime's (fmu_src/fmi_runtime: it
# keeps it with the state and puts it in front of the serialized bytes).

def snapshot(slave, interface: FmuInterface) -> dict:
    """The slave's complete state as JSON-compatible data."""
    values = {v.name: getattr(slave, v.name) for v in interface.variables
              if v.causality in ("parameter", "input")}
    return {"values": values, "running": bool(getattr(slave, "_running", False)),
            "dynamic": slave._dynamic_state()}


def restore(slave, interface: FmuInterface, state: dict) -> bool:
    """Restore a :func:`snapshot` (bypassing the parameter lock, which it leaves as it
    is). Returns whether its dynamic state is one of the steps ("running")."""
    try:
        values, running, dynamic = state["values"], state["running"], state["dynamic"]
    except (KeyError, TypeError):
        fail(slave, "FMU state is not one this FMU produced")
    known = {v.name for v in interface.variables if v.causality in ("parameter", "input")}
    if not isinstance(values, dict) or set(values) != known:
        fail(slave, "FMU state belongs to a different FMU or version")
    for name, value in values.items():
        setattr(slave, name, value)
    slave._configure()
    slave._restore_dynamic(dynamic)
    return bool(running)


def state_to_bytes(state: dict) -> bytes:
    """Serialize a snapshot (JSON: floats round-trip exactly)."""
    return json.dumps(state, allow_nan=False).encode("utf-8")


def state_from_bytes(data: bytes) -> dict:
    """Deserialize a snapshot."""
    return json.loads(data.decode("utf-8"))


def finite_or_fail(slave, what: str, values) -> None:
    """Refuse a result that is not finite (the state is then not updated)."""
    for value in _floats(values):
        if not math.isfinite(value):
            fail(slave, f"{what} became non-finite; the step was not taken")


# --- tracing -----------------------------------------------------------------------
#: Environment variable naming a folder: each FMU instance then writes its Real
#: outputs after every step to <folder>/<instance name>.csv (characters other
#: than letters, digits, '_', '.', '-' replaced by '_'), with full precision
#: (hosts such as the ecos command line log CSV with six decimals only).
TRACE_VARIABLE = "MASTSWAY_FMU_TRACE"


def start_trace(slave, interface: FmuInterface) -> None:
    """Open the trace file if tracing is asked for (call when initialization ends)."""
    folder = os.environ.get(TRACE_VARIABLE)
    slave._trace = None
    if not folder:
        return
    names = [v.name for v in interface.variables if v.causality == "output" and v.type == "Real"]
    refs = [i for i, v in enumerate(interface.variables) if v.name in names]
    try:
        os.makedirs(folder, exist_ok=True)
        # Instance names may be paths (ecos passes the FMU's): flatten to a file name.
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", slave.instance_name).strip("_") or "instance"
        # never through a link planted at that name (the folder may be shared)
        fd = os.open(os.path.join(folder, f"{stem}.csv"),
                     os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
        handle = os.fdopen(fd, "w")
    except OSError as error:
        fail(slave, f"cannot write the trace asked for by {TRACE_VARIABLE}: {error}")
    handle.write(",".join(["time"] + names) + "\n")
    slave._trace = (handle, refs)


def trace(slave, time: float) -> None:
    """Append the outputs at ``time`` to the trace, if one is open."""
    if getattr(slave, "_trace", None) is None:
        return
    handle, refs = slave._trace
    values = slave.get_real(refs)
    handle.write(",".join(repr(float(x)) for x in [time] + values) + "\n")


def stop_trace(slave) -> None:
    """Close the trace (terminate)."""
    if getattr(slave, "_trace", None) is not None:
        slave._trace[0].close()
        slave._trace = None
