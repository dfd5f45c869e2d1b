"""One FMU instance in a co-simulation: a thin layer over fmpy's FMU2Slave.

Adds what a master needs and fmpy leaves to its caller: variables by name,
start values checked against the model description, the instance's log kept
so that a failed FMI call is reported as one line naming the instance and
the FMU's own message.
"""

from __future__ import annotations

import itertools
import os
import re
import threading
import time
from ctypes import POINTER, byref, c_double, c_int, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from .archive import SafeArchive, remove_folder, run_folder
from .errors import CosimError

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]

# fmpy's logger proxy (which formats the FMU's printf-style messages) keeps ONE
# Python callback for the whole process. So every instance registers the same
# callback, and messages are routed to their instance by the componentEnvironment
# pointer, which the FMU passes back unchanged: a key into this table.
_LOGS: dict[int, list] = {}
#: Messages routed to each instance so far (a one-element int64 array the C step
#: loop reads before each call: which messages a failing call logged).
_COUNTS: dict[int, Any] = {}
_KEYS = itertools.count(1)
_NAMES: dict[int, str] = {}
#: Every distinct warning an FMU of this process logged: (instance, message) -> count.
#: The command line shows them (stderr, and ``--json``'s "warnings").
WARNINGS: dict[tuple[str, str], int] = {}


def logged_warnings() -> list[str]:
    """The distinct FMU warnings so far, one line each: ``instance: message``."""
    return [
        f"{name}: {' '.join(message.split())}" + (f" ({n} times)" if n > 1 else "")
        for (name, message), n in WARNINGS.items()
    ]


def _route(environment, _instance, status, category, message):
    if status == 1:  # fmi2Warning
        key = (
            _NAMES.get(environment or 0, "FMU"),
            (message or b"").decode("utf-8", "replace")[:500],
        )
        WARNINGS[key] = WARNINGS.get(key, 0) + 1
    log = _LOGS.get(environment or 0)
    if log is not None:
        count = _COUNTS.get(environment or 0)
        if count is not None:
            count[0] += 1
        log.append(
            LogRecord(
                status,
                (category or b"").decode("utf-8", "replace"),
                (message or b"").decode("utf-8", "replace"),
            )
        )


_ROUTER = fmi2CallbackLoggerTYPE(_route)

#: FMU file -> (extracted folder, model description) to instantiate from instead
#: of extracting anew; filled by :func:`use_extracted` (a study worker's cache).
_EXTRACTED: dict[Path, tuple[Path, Any]] = {}


def use_extracted(path: str | Path, extracted: tuple[Path, Any] | None) -> None:
    """Instantiate the FMU ``path`` from a folder :func:`extract_fmu` made, from now on.

    ``extracted``: what :func:`extract_fmu` returned for ``path`` (the folder and the
    model description it checked), or None to forget ``path``. fmpy's FMU2Slave can
    be instantiated any number of times from one folder; :meth:`FmuComponent.close`
    leaves such a folder in place.
    """
    key = Path(path).resolve()
    free_kept_instances(key)  # instances of the folder it named before go with it
    if extracted is None:
        _EXTRACTED.pop(key, None)
    else:
        folder, model_description = extracted
        _EXTRACTED[key] = (Path(folder), model_description)


# --- instances kept across runs (a study's worker) -----------------------------------
#: Instances kept between runs of this process, not in use: (FMU file, the folder
#: :func:`use_extracted` named for it, instance name) -> instance, oldest first.
_KEPT: dict[tuple[Path, Path, str], FmuComponent] = {}
_KEPT_LOCK = threading.Lock()
#: Whether :meth:`FmuComponent.release` keeps instances (:func:`reuse_instances`).
_REUSING = [False]
#: Most instances kept at once in a process (beyond, the oldest is freed).
MAX_KEPT = 64


def reuse_instances(on: bool) -> None:
    """Keep the instances of the FMUs :func:`use_extracted` named for later runs (on),
    or free every kept instance and keep none (off).

    On, a run's :meth:`FmuComponent.release` terminates its instance and keeps it,
    and the next :meth:`FmuComponent.acquire` of the same FMU file, extracted folder
    and instance name takes it back through fmi2Reset (FMI 2.0: the state after
    instantiation) instead of loading and instantiating the FMU again. A study's
    worker (:mod:`cosim.studies.sweep`) turns it on while its FMU cache is in use.
    """
    _REUSING[0] = bool(on)
    if not on:
        free_kept_instances()


def reusing_instances() -> bool:
    """Whether :meth:`FmuComponent.release` keeps instances (:func:`reuse_instances`)."""
    return _REUSING[0]


def kept_instances() -> int:
    """How many instances this process keeps for reuse now."""
    return len(_KEPT)


def free_kept_instances(path: str | Path | None = None) -> None:
    """Free the kept instances (of the FMU file ``path`` only, if given)."""
    key = None if path is None else Path(path).resolve()
    with _KEPT_LOCK:
        gone = [k for k in _KEPT if key is None or k[0] == key]
        freed = [_KEPT.pop(k) for k in gone]
    for component in freed:
        component.close()


def _kept_key(path: Path, name: str) -> tuple[Path, Path, str] | None:
    """The key of ``path``'s instance ``name`` among the kept ones, or None when
    instances of it are not kept (no reuse, or no folder :func:`use_extracted` named)."""
    if not _REUSING[0]:
        return None
    resolved = path.resolve()
    known = _EXTRACTED.get(resolved)
    return None if known is None else (resolved, known[0], name)


@dataclass
class LogRecord:
    """One message an FMU logged."""

    status: int
    category: str
    message: str

    @property
    def label(self) -> str:
        return _STATUS[self.status] if 0 <= self.status < len(_STATUS) else str(self.status)


@dataclass
class FmuComponent:
    """An instantiated FMU.

    Create with :meth:`load`; call :meth:`initialize` once the parameters are
    set, then :meth:`do_step`; always :meth:`close` (or use as a context
    manager).
    """

    name: str
    path: Path
    model_description: Any  # fmpy.model_description.ModelDescription
    slave: FMU2Slave
    unzip_dir: Path
    variables: dict = field(default_factory=dict)
    log: list[LogRecord] = field(default_factory=list)
    _callbacks: object = None
    _log_key: int = 0
    _closed: bool = False
    _initialized: bool = False
    _failed: bool = False
    _owns_unzip_dir: bool = True
    # the C functions fmpy loaded, for the hot path (bound in _instantiate)
    _get_real: Any = None
    _set_real: Any = None
    _set_derivatives: Any = None
    _do_step: Any = None
    _handle: Any = None
    _log_count: Any = None  # see _COUNTS
    #: Came through fmi2Reset from an earlier run (:meth:`acquire`), not instantiated now.
    reused: bool = False
    #: CPU seconds of this run's set-up by :meth:`load` or :meth:`acquire`: "load"
    #: (extraction or the cached folder's checks, the shared library), "instantiate"
    #: (fmi2Instantiate, or fmi2Reset for an instance taken back).
    setup_cpu: dict = field(default_factory=dict)
    _kept_key: Any = None  # where release() keeps it (see _KEPT), or None
    _parameter_groups: Any = None  # parameter_values' references by type, made once

    @classmethod
    def load(cls, path: str | Path, name: str, limit: int | None = None) -> FmuComponent:
        """Extract (:func:`extract_fmu`) and instantiate the FMU at ``path`` as ``name``.

        ``limit``: bytes the FMU may extract (default :func:`cosim.archive.extraction_limit`).
        The extracted folder is removed on every error, and by :meth:`close`. An FMU
        that :func:`use_extracted` named is instantiated from its folder instead,
        after the same checks of its model description and library.
        """
        path = Path(path)
        began = time.process_time()
        if not path.is_file():
            raise CosimError(f"{name}: FMU file {path} does not exist (run `make build`)")
        known = _EXTRACTED.get(path.resolve())  # see use_extracted
        if known is not None:
            unzip_dir, model_description = known
            owns = False
            what = f"{name}: {path.name}"
            check_model_description(model_description, what)
            _check_library(unzip_dir, model_description.coSimulation.modelIdentifier, what)
        else:
            unzip_dir, model_description = extract_fmu(path, name, limit)
            owns = True
        try:
            slave = _open_library(unzip_dir, model_description, name, path)
            component = cls(
                name=name,
                path=path,
                model_description=model_description,
                slave=slave,
                unzip_dir=unzip_dir,
                _owns_unzip_dir=owns,
                variables={v.name: v for v in model_description.modelVariables},
            )
            loaded = time.process_time()
            try:
                component._instantiate()
                component.setup_cpu = {
                    "load": loaded - began,
                    "instantiate": time.process_time() - loaded,
                }
            except BaseException:
                component._closed = True
                _LOGS.pop(component._log_key, None)
                _COUNTS.pop(component._log_key, None)
                raise
        except BaseException:
            if owns:
                remove_folder(unzip_dir)
            raise
        return component

    @classmethod
    def acquire(cls, path: str | Path, name: str) -> FmuComponent:
        """An instance of the FMU at ``path`` named ``name``, as after instantiation.

        While instances are kept (:func:`reuse_instances`) and the FMU is one
        :func:`use_extracted` named, a kept instance of the same file, folder and
        name is taken back through fmi2Reset (:attr:`reused`); if there is none, or
        its fmi2Reset fails, the instance is freed and a new one loaded
        (:meth:`load`), whose failure is the one-line error of a load. Give it back
        with :meth:`release`.
        """
        path = Path(path)
        key = _kept_key(path, name)
        if key is not None:
            with _KEPT_LOCK:
                kept = _KEPT.pop(key, None)
            if kept is not None:
                began = time.process_time()
                try:
                    kept.reset()
                except Exception:  # noqa: BLE001  refused or broken: never used again
                    kept._failed = True
                    kept.close()
                else:
                    kept.reused = True
                    kept.setup_cpu = {"load": 0.0, "instantiate": time.process_time() - began}
                    return kept
        component = cls.load(path, name)
        component._kept_key = None if component._owns_unzip_dir else key
        return component

    def release(self) -> None:
        """The end of a run: terminate the instance and keep it for the next
        :meth:`acquire` of its FMU and name while instances are kept and its folder is
        still the one :func:`use_extracted` names; otherwise :meth:`close` it. An
        instance whose run failed is kept as it is (its next use begins with
        fmi2Reset, which FMI allows after an error); one whose fmi2Terminate fails is
        closed."""
        key = self._kept_key
        known = None if key is None else _EXTRACTED.get(key[0])
        if not _REUSING[0] or self._closed or known is None or known[0] != key[1]:
            self.close()
            return
        if self._initialized and not self._failed:
            try:
                self.slave.terminate()
            except Exception:  # noqa: BLE001  not in a state to keep: freed instead
                self._failed = True
                self.close()
                return
            self._initialized = False
        with _KEPT_LOCK:
            replaced = _KEPT.pop(key, None)
            _KEPT[key] = self
            evicted = [_KEPT.pop(k) for k in list(_KEPT)[: max(0, len(_KEPT) - MAX_KEPT)]]
        for other in ([replaced] if replaced is not None else []) + evicted:
            other.close()

    # -- lifecycle ----------------------------------------------------------
    def _instantiate(self) -> None:
        self._log_key = next(_KEYS)
        _LOGS[self._log_key] = self.log
        _NAMES[self._log_key] = self.name
        self._log_count = np.zeros(1, dtype=np.int64)
        _COUNTS[self._log_key] = self._log_count
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _ROUTER
        callbacks.componentEnvironment = c_void_p(self._log_key)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(callbacks))
        except Exception:  # noqa: BLE001, S110  the proxy only formats varargs; messages still arrive
            pass
        self._callbacks = callbacks  # keep the ctypes callbacks alive
        try:
            self._call(
                "instantiate", lambda: self.slave.instantiate(callbacks=callbacks, loggingOn=True)
            )
        except CosimError:
            raise
        except Exception as error:  # noqa: BLE001  fmpy: "Failed to instantiate model"; log says why
            raise CosimError(self._error_line("instantiate", error, self.log)) from None
        hot = [
            self.fmi_function(f)
            for f in ("fmi2GetReal", "fmi2SetReal", "fmi2SetRealInputDerivatives", "fmi2DoStep")
        ]
        if self.runs_python:
            # our runtime takes the GIL for every call: keep it instead of releasing it
            # in ctypes and taking it back at once (two thread switches per call)
            hot = [_holding_the_gil(f) for f in hot]
        self._get_real, self._set_real, self._set_derivatives, self._do_step = hot
        self._handle = self.slave.component

    def fmi_function(self, name: str):
        """The FMU's C function ``name`` (e.g. ``"fmi2DoStep"``) as fmpy typed it.

        fmpy keeps these in its slave's ``_functions`` (not public API); this is the
        one place the project reads them. Without that table (another fmpy), the
        library's own symbol, untyped.

        Raises
        ------
        CosimError
            When the FMU's library does not export ``name``.
        """
        table = getattr(self.slave, "_functions", None)
        if isinstance(table, dict) and name in table:
            return table[name]
        try:
            return getattr(self.slave.dll, name)
        except AttributeError:
            raise CosimError(f"{self.name}: its library exports no {name}") from None

    @property
    def runs_python(self) -> bool:
        """Built by this project: its runtime runs Python itself and takes the GIL."""
        return (self.unzip_dir / "resources" / "mastsway_guid.txt").is_file()

    def initialize(
        self,
        start_time: float = 0.0,
        stop_time: float | None = None,
        parameters: dict | None = None,
    ) -> None:
        """Set up the experiment, apply ``parameters`` (name -> value), initialize."""
        self.begin_initialization(start_time, stop_time, parameters)
        self.end_initialization()

    def begin_initialization(
        self,
        start_time: float = 0.0,
        stop_time: float | None = None,
        parameters: dict | None = None,
    ) -> None:
        """Set up the experiment, enter initialization mode and apply ``parameters``:
        the inputs at the start time can then be set (:meth:`end_initialization`)."""
        self._call(
            "setupExperiment",
            lambda: self.slave.setupExperiment(startTime=start_time, stopTime=stop_time),
        )
        self._call("enterInitializationMode", self.slave.enterInitializationMode)
        for name, value in (parameters or {}).items():
            self.set(name, value)

    def end_initialization(self) -> None:
        """Exit initialization mode: the parameters are checked, the steps may begin."""
        self._call("exitInitializationMode", self.slave.exitInitializationMode)
        self._initialized = True

    def parameter_values(self) -> dict[str, float | int | str]:
        """Every parameter and calculated parameter, read from the FMU now.

        After initialization this is what the FMU runs with, whatever was
        asked for: the outputs of a run say what actually ran from these.
        """
        if self._parameter_groups is None:  # the model description's: made once
            wanted = [
                v
                for v in self.model_description.modelVariables
                if v.causality in ("parameter", "calculatedParameter")
            ]
            groups = []
            for kind, getter in (
                ("Real", "getReal"),
                ("Integer", "getInteger"),
                ("Enumeration", "getInteger"),
                ("Boolean", "getBoolean"),
                ("String", "getString"),
            ):
                chosen = [v for v in wanted if v.type == kind]
                if chosen:
                    names = [v.name for v in chosen]
                    groups.append((kind, getter, names, [v.valueReference for v in chosen]))
            self._parameter_groups = groups
        values: dict[str, float | int | str] = {}
        for kind, getter, names, refs in self._parameter_groups:
            call = getattr(self.slave, getter)
            read = self._call(f"get{kind}(parameters)", lambda g=call, r=refs: g(r))
            for name, value in zip(names, read):
                values[name] = value.decode() if isinstance(value, bytes) else value
        return values

    def reset(self) -> None:
        """fmi2Reset: back to the state after instantiation (also from an error)."""
        self._call("reset", self.slave.reset)
        self._initialized = False
        self._failed = False
        self.log.clear()

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted files."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._initialized and not self._failed:
                try:
                    self.slave.terminate()
                except FMICallException:
                    pass  # freeing still works
            self.slave.freeInstance()
        finally:
            _LOGS.pop(self._log_key, None)
            _COUNTS.pop(self._log_key, None)
            if self._owns_unzip_dir:
                remove_folder(self.unzip_dir)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- variables ----------------------------------------------------------
    def variable(self, name: str):
        """The model-description variable ``name``, or a CosimError."""
        try:
            return self.variables[name]
        except KeyError:
            raise CosimError(f"{self.name}: {self.path.name} has no variable {name!r}") from None

    def value_references(self, names) -> list[int]:
        """Value references of ``names`` (all must be Real)."""
        refs = []
        for name in names:
            var = self.variable(name)
            if var.type != "Real":
                raise CosimError(f"{self.name}.{name} is {var.type}, expected Real")
            refs.append(var.valueReference)
        return refs

    def set(self, name: str, value) -> None:
        """Set one variable by name, converting to its FMI type."""
        var = self.variable(name)
        if var.causality in ("output", "calculatedParameter", "independent", "local"):
            raise CosimError(f"{self.name}.{name} is an {var.causality}: it cannot be set")
        vr = [var.valueReference]
        if var.type == "Real":
            self._call(f"setReal({name})", lambda: self.slave.setReal(vr, [float(value)]))
        elif var.type in ("Integer", "Enumeration"):
            if float(value) != int(value):
                raise CosimError(f"{self.name}.{name} = {value!r}: must be an integer")
            self._call(f"setInteger({name})", lambda: self.slave.setInteger(vr, [int(value)]))
        elif var.type == "Boolean":
            self._call(f"setBoolean({name})", lambda: self.slave.setBoolean(vr, [bool(value)]))
        else:
            self._call(f"setString({name})", lambda: self.slave.setString(vr, [str(value)]))

    def get(self, name: str):
        """Read one variable by name."""
        var = self.variable(name)
        vr = [var.valueReference]
        getter = {
            "Real": self.slave.getReal,
            "Integer": self.slave.getInteger,
            "Enumeration": self.slave.getInteger,
            "Boolean": self.slave.getBoolean,
            "String": self.slave.getString,
        }[var.type]
        return self._call(f"get({name})", lambda: getter(vr))[0]

    def get_reals(self, refs: list[int]) -> list[float]:
        """Read Real variables by value reference."""
        return self._call("getReal", lambda: self.slave.getReal(refs))

    def set_reals(self, refs: list[int], values: list[float]) -> None:
        """Write Real variables by value reference."""
        self._call("setReal", lambda: self.slave.setReal(refs, values))

    def set_input_derivatives(self, refs: list[int], rates: list[float]) -> None:
        """First derivatives of Real inputs for the next step (canInterpolateInputs)."""
        self._call(
            "setRealInputDerivatives",
            lambda: self.slave.setRealInputDerivatives(refs, [1] * len(refs), rates),
        )

    # -- the master's hot path ------------------------------------------------
    # fmpy's getReal/setReal build ctypes arrays from lists on every call and
    # its call wrapper adds per-call bookkeeping; a master stepping thousands of
    # times calls the C functions fmpy loaded with arrays built once (RealPort).
    # The status is checked as fmpy checks it (above fmi2Warning: failed), and
    # a failure gives the same one-line message as _call.
    def real_port(self, refs: list[int], values=None) -> RealPort:
        """A :class:`RealPort` over ``refs`` (values in ``values``, a float64 numpy array)."""
        return RealPort(self, refs, values)

    def get_port(self, port: RealPort) -> None:
        """fmi2GetReal of ``port``'s references into its values."""
        self._checked("getReal", "fmi2GetReal", self._get_real, port.args)

    def set_port(self, port: RealPort) -> None:
        """fmi2SetReal of ``port``'s values to its references."""
        self._checked("setReal", "fmi2SetReal", self._set_real, port.args)

    def set_port_derivatives(self, port: RealPort) -> None:
        """fmi2SetRealInputDerivatives (order 1) of ``port``'s values to its references."""
        self._checked(
            "setRealInputDerivatives",
            "fmi2SetRealInputDerivatives",
            self._set_derivatives,
            port.derivative_args,
        )

    def step(self, time: float, step_size: float) -> None:
        """:meth:`do_step` on the hot path (the message is formatted only on failure)."""
        if self._closed:
            self.do_step(time, step_size)
        first = len(self.log)
        status = self._do_step(self._handle, time, step_size, 1)
        if status > 1:
            self._fail(f"doStep(t={time:.9g} s)", "fmi2DoStep", status, first)

    def _checked(self, what: str, function: str, call, args) -> None:
        """``call(*args)``, an FMI function of this instance, its status checked."""
        if self._closed:
            self._call(what, None)
        first = len(self.log)
        status = call(*args)
        if status > 1:
            self._fail(what, function, status, first)

    def _fail(self, what: str, function: str, status: int, first: int):
        self._failed = True
        raise CosimError(
            self._error_line(what, FMICallException(function, status), self.log[first:])
        ) from None

    @property
    def can_interpolate_inputs(self) -> bool:
        return bool(self.model_description.coSimulation.canInterpolateInputs)

    def do_step(self, time: float, step_size: float) -> None:
        """Advance from ``time`` by ``step_size``."""
        self._call(f"doStep(t={time:.9g} s)", lambda: self.slave.doStep(time, step_size))

    # -- errors -------------------------------------------------------------
    def _call(self, what: str, function):
        if self._closed:
            # fmpy has freed the instance and unloaded the library: calling it would crash.
            raise CosimError(f"{self.name}: {what} after close(): the instance is freed")
        first = len(self.log)
        try:
            return function()
        except FMICallException as error:
            self._failed = True
            raise CosimError(self._error_line(what, error, self.log[first:])) from None

    def _error_line(self, what: str, error: Exception, records: list[LogRecord]) -> str:
        errors = [r for r in records if r.status >= 3]
        # The first error-level message is the one that says why.
        reason = errors[0].message if errors else str(error)
        reason = " ".join(reason.split())
        return f"{self.name}: {what} failed: {reason}"


def extract_fmu(path: str | Path, name: str, limit: int | None = None):
    """The FMU at ``path`` extracted and checked: (folder, model description).

    The one way the masters, the studies' FMU cache, the API and the benchmarks
    open an FMU file (it is untrusted input): every member through
    :class:`cosim.archive.SafeArchive` (names inside the folder, at most ``limit``
    bytes, the run's budget inside :func:`cosim.archive.extraction_budget`) into a
    new private folder with a random name (:func:`cosim.archive.run_folder`), a
    model description of at most :data:`MAX_DESCRIPTION` bytes that
    :func:`check_model_description` accepts (its modelIdentifier a C identifier),
    and a shared library that is a regular file inside the folder. Nothing of the
    FMU's code is loaded here. ``name`` labels messages. The folder is removed on
    any error; else it is the caller's (:func:`cosim.archive.remove_folder`).
    """
    path = Path(path)
    what = f"{name}: {path.name}"
    unzip_dir = run_folder(f"fmu-{name}")
    try:
        with SafeArchive(path, f"{name}: {path}", limit, kind="FMU") as archive:
            if not archive.has("modelDescription.xml"):
                raise CosimError(f"{what} is not a valid FMU (no modelDescription.xml)")
            if archive.members["modelDescription.xml"].file_size > MAX_DESCRIPTION:
                raise CosimError(
                    f"{what}: modelDescription.xml is "
                    f"{archive.members['modelDescription.xml'].file_size / 2**20:.1f} MiB, "
                    f"more than {MAX_DESCRIPTION / 2**20:g} MiB"
                )
            archive.extract_all(unzip_dir)
        if (unzip_dir / "modelDescription.xml").stat().st_size > MAX_DESCRIPTION:
            raise CosimError(f"{what}: modelDescription.xml is too large")
        try:
            model_description = read_model_description(str(unzip_dir))
        except Exception as error:  # noqa: BLE001  fmpy raises plain exceptions for bad XML
            text = " ".join(str(error).split())[:300]
            raise CosimError(f"{what} is not a valid FMU ({text})") from None
        check_model_description(model_description, what)
        if model_description.coSimulation is None:
            raise CosimError(f"{what} has no co-simulation interface")
        _check_library(unzip_dir, model_description.coSimulation.modelIdentifier, what)
    except BaseException:
        remove_folder(unzip_dir)
        raise
    return unzip_dir, model_description


def read_description(path: str | Path, what: str | None = None):
    """The model description of the FMU file ``path``, read without extracting it.

    Read through :class:`cosim.archive.SafeArchive` (at most
    :data:`MAX_DESCRIPTION` bytes, whatever its header says) and checked by
    :func:`check_model_description`; a file that is not such an FMU is one
    CosimError naming it (``what``, default its path).
    """
    import io
    import zipfile

    path = Path(path)
    what = what or str(path)
    with SafeArchive(path, what, MAX_DESCRIPTION, kind="FMU") as archive:
        if not archive.has("modelDescription.xml"):
            raise CosimError(f"{what} is not a valid FMU (no modelDescription.xml)")
        data = archive.read("modelDescription.xml", MAX_DESCRIPTION)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as only:  # fmpy reads a description from a zip
        only.writestr("modelDescription.xml", data)
    buffer.seek(0)
    try:
        description = read_model_description(buffer)
    except Exception as error:  # noqa: BLE001  fmpy raises plain exceptions for bad XML
        text = " ".join(str(error).split())[:300]
        raise CosimError(f"{what} is not a valid FMU ({text})") from None
    check_model_description(description, what)
    return description


def _open_library(unzip_dir: Path, model_description, name: str, path: Path) -> FMU2Slave:
    """fmpy's FMU2Slave over the checked folder: loads the FMU's shared library."""
    identifier = model_description.coSimulation.modelIdentifier
    cwd = os.getcwd()
    try:
        return FMU2Slave(
            guid=model_description.guid,
            unzipDirectory=str(unzip_dir),
            modelIdentifier=identifier,
            instanceName=name,
        )
    except Exception as error:  # noqa: BLE001  fmpy: Exception; ctypes: OSError, AttributeError
        text = " ".join(str(error).replace(str(unzip_dir), "<fmu>").split())[:300]
        raise CosimError(
            f"{name}: {path.name}: cannot load its shared library for {identifier!r} ({text})"
        ) from None
    finally:
        os.chdir(cwd)  # fmpy changes into binaries/ and stays there when loading fails


class RealPort:
    """Value references and values of one FMU's Real variables, as C arrays made once.

    ``values`` is a float64 numpy array (given, e.g. a slice of a larger one,
    or made here) that fmi2GetReal writes into and fmi2SetReal reads from;
    ``refs`` and ``orders`` (all 1, for input derivatives) are ctypes arrays.
    Use with :meth:`FmuComponent.get_port`, :meth:`~FmuComponent.set_port`
    and :meth:`~FmuComponent.set_port_derivatives`.
    """

    def __init__(self, component: FmuComponent, refs: list[int], values=None):
        import numpy as np

        self.size = len(refs)
        self.refs = (c_uint * self.size)(*refs)
        self.orders = (c_int * self.size)(*([1] * self.size))
        if values is None:
            values = np.zeros(self.size)
        if (
            values.dtype != np.float64
            or values.shape != (self.size,)
            or not values.flags.c_contiguous
        ):
            raise ValueError(
                "RealPort values: a contiguous float64 array of one value per reference"
            )
        self.values = values  # keeps the memory the pointer points to alive
        self.pointer = values.ctypes.data_as(POINTER(c_double))
        # the arguments of fmi2GetReal / fmi2SetReal and fmi2SetRealInputDerivatives
        self.args = (component.slave.component, self.refs, self.size, self.pointer)
        self.derivative_args = (
            component.slave.component,
            self.refs,
            self.size,
            self.orders,
            self.pointer,
        )


#: Largest modelDescription.xml parsed, bytes (ours are about 30 kB).
MAX_DESCRIPTION = 32 * 2**20
#: FMI 2.0 (section 2.2.1): a modelIdentifier is a C function-name prefix and the
#: shared library's file name. fmpy joins it to the binaries folder as it is, so an
#: absolute path or ``..`` in it would load a library from outside the FMU.
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,199}$")


def _holding_the_gil(function):
    """The C function ``function`` (ctypes, argtypes and restype set) called with the
    GIL held (ctypes.PYFUNCTYPE), for FMUs whose runtime runs Python itself."""
    from ctypes import PYFUNCTYPE, c_void_p, cast

    prototype = PYFUNCTYPE(function.restype, *function.argtypes)
    held = prototype(cast(function, c_void_p).value)
    held.__keep = function  # the library handle's function object stays alive
    return held


def _check_library(unzip_dir: Path, identifier: str, what: str) -> None:
    """The shared library fmpy will load is a regular file inside the extracted FMU."""
    library = Path(unzip_dir) / "binaries" / "linux64" / f"{identifier}.so"
    try:
        inside = library.resolve(strict=True).is_relative_to(Path(unzip_dir).resolve())
    except OSError:
        inside = None
    if inside is None or not library.is_file():
        raise CosimError(
            f"{what}: cannot load its shared library for {identifier!r} "
            f"(binaries/linux64/{identifier}.so is not in the FMU)"
        )
    if library.is_symlink() or not inside:
        raise CosimError(f"{what}: binaries/linux64/{identifier}.so leads outside the FMU: refused")


def check_model_description(md, what: str) -> None:
    """Refuse what fmpy accepts but a master cannot use safely.

    A co-simulation ``modelIdentifier`` that is not a C identifier (fmpy
    builds the library path from it: ``/abs/evil`` or ``../..`` would load a
    library from outside the FMU and run its constructors), two variables of
    one type sharing a value reference (an alias would silently make one
    signal read another's value) and an empty GUID.
    """
    cs = getattr(md, "coSimulation", None)
    identifier = getattr(cs, "modelIdentifier", None)
    if cs is not None and not (isinstance(identifier, str) and _IDENTIFIER.match(identifier)):
        shown = repr(identifier)
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        raise CosimError(
            f"{what}: modelIdentifier {shown} is not a C identifier (FMI 2.0: letters, "
            "digits and '_'); the FMU is refused before any of its code is loaded"
        )
    seen: dict[tuple[str, int], str] = {}
    for v in md.modelVariables:
        kind = "Integer" if v.type == "Enumeration" else v.type
        key = (kind, v.valueReference)
        if key in seen:
            raise CosimError(
                f"{what}: variables {seen[key]!r} and {v.name!r} share "
                f"{kind} valueReference {v.valueReference}"
            )
        seen[key] = v.name
    if not (md.guid or "").strip():
        raise CosimError(f"{what}: the model description has no guid")
