"""The master's step loop in C: the same loop as :func:`cosim.master.cosimulate`'s
Python one, without the Python interpreter between the FMI calls.

Why: per step the master makes about four FMI calls per component (inputs,
input rates, step, outputs) and the arithmetic between them. In Python each
ctypes call and each input costs about a microsecond, several times what our
FMUs' runtime spends on a set or a get, so the Python loop cost more than the
FMUs' own steps (issue 24). ``step_loop.c`` does the same arithmetic in the
same order on the same doubles (no fused multiply-add), so the two loops give
the same numbers to the bit; ``tests/test_step_loop.py`` holds them to that.

The C source is compiled when the package is installed (``pip install``; in a
checkout, ``make build`` runs that install) by :mod:`cosim.step_loop_build`,
never when a run starts, and nothing is loaded from a cache or a temporary
folder. Before the library is loaded it is checked (:func:`check_library`):
it and its record ``_step_loop.json`` are regular files, not links, owned by
this user or root and writable by nobody else, in a folder of the same kind;
its SHA-256 is the one recorded when it was written and the record names the
``step_loop.c`` beside it. The bytes checked are the bytes loaded (the library
is opened once and loaded through that descriptor). A library that fails any
check is not loaded: the run takes the Python loop and says why (``loop``),
or ``loop="c"`` is refused with the reason, in one line. Which loop ran is
part of every run's timings (``loop``): ``"c"``, or ``"python"`` with the
reason (:func:`loop_unavailable`).

The loop runs in chunks of :data:`CHUNK` steps, so a Ctrl-C (or a study's
deadline) is seen within a chunk, not at the end of the run. With only our
FMUs (their runtime runs Python itself and takes the GIL) the chunk is called
holding the GIL; with any other FMU it releases the GIL as ctypes does for
the Python loop's calls.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
from ctypes import POINTER, Structure, c_double, c_int, c_longlong, c_void_p
from pathlib import Path

import numpy as np

from .errors import CosimError

SOURCE = Path(__file__).with_name("step_loop.c")
#: Steps per call into C: about 5-50 ms of a typical run, so an interrupt waits no longer.
CHUNK = 1000
#: The FMI call of each failure code of step_loop.c, and its name in messages.
_CALLS = (
    ("setReal", "fmi2SetReal"),
    ("setRealInputDerivatives", "fmi2SetRealInputDerivatives"),
    ("doStep", "fmi2DoStep"),
    ("getReal", "fmi2GetReal"),
)


class _Term(Structure):
    _fields_ = [
        ("to", c_longlong),
        ("source", c_longlong),
        ("interpolated", c_longlong),
        ("factor", c_double),
        ("offset", c_double),
    ]


class _Target(Structure):
    _fields_ = [
        ("instance", c_void_p),
        ("set_real", c_void_p),
        ("get_real", c_void_p),
        ("set_derivatives", c_void_p),
        ("do_step", c_void_p),
        ("log_count", c_void_p),
        ("n_inputs", c_longlong),
        ("n_terms", c_longlong),
        ("input_refs", c_void_p),
        ("input_values", c_void_p),
        ("terms", c_void_p),
        ("n_rates", c_longlong),
        ("rate_refs", c_void_p),
        ("rate_orders", c_void_p),
        ("rate_values", c_void_p),
        ("rate_terms", c_void_p),
        ("n_reads", c_longlong),
        ("read_refs", c_void_p),
        ("read_values", c_void_p),
    ]


class _Failure(Structure):
    _fields_ = [(name, c_longlong) for name in ("step", "target", "call", "status", "first_log")]


_LIBRARY: list = []  # [(held, released) functions] once loaded, or [reason]
#: The library the install built, and what it recorded of it (cosim.step_loop_build).
LIBRARY = Path(__file__).with_name("_step_loop.so")
RECORD = Path(__file__).with_name("_step_loop.json")
#: Largest record accepted (a few hundred bytes when written).
_MAX_RECORD = 4096
_NOT_BUILT = "reinstall mastsway (pip install), or run `make build` in a checkout"


def _trusted(fd: int, path: Path) -> str | None:
    """Why the open file ``fd`` (at ``path``) or its folder cannot be trusted, or None.

    Trusted: a regular file owned by this user or root, writable by nobody else, in
    a folder owned by this user or root that nobody else can write.
    """
    import stat

    me = os.geteuid()
    status = os.fstat(fd)
    if not stat.S_ISREG(status.st_mode):
        return f"{path} is not a regular file"
    if status.st_uid not in (me, 0):
        return f"{path} belongs to another user (uid {status.st_uid})"
    if status.st_mode & 0o022:
        return f"{path} is writable by other users (mode {stat.S_IMODE(status.st_mode):o})"
    folder = os.stat(path.parent)
    if folder.st_uid not in (me, 0) or folder.st_mode & 0o022:
        return f"its folder {path.parent} can be written by another user"
    return None


def _open_checked(path: Path) -> int:
    """``path`` opened read-only without following a link; OSError with the reason."""
    try:
        return os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        raise OSError(f"{path.name} is not built: {_NOT_BUILT}") from None
    except OSError as error:
        raise OSError(f"{path} cannot be opened ({error.strerror})") from None


def check_library(library: Path | None = None, record: Path | None = None) -> int:
    """Open the step loop's library and check it (module docstring); its descriptor.

    Raises
    ------
    OSError
        With a one-line reason when it is missing, stale, damaged or not safe to load.
    """
    import json

    library = LIBRARY if library is None else Path(library)
    record = RECORD if record is None else Path(record)
    fd = _open_checked(record)
    try:
        why = _trusted(fd, record)
        text = b"" if why else os.read(fd, _MAX_RECORD + 1)
    finally:
        os.close(fd)
    if why:
        raise OSError(why)
    try:
        recorded: dict = json.loads(text) if len(text) <= _MAX_RECORD else {}
        sha, size, source = recorded["sha256"], recorded["size"], recorded["source_sha256"]
    except (ValueError, TypeError, KeyError):
        raise OSError(f"{record} is not a record of the build: {_NOT_BUILT}") from None
    if source != hashlib.sha256(SOURCE.read_bytes()).hexdigest():
        raise OSError(
            f"{library.name} was built from another {SOURCE.name} (edited since): {_NOT_BUILT}"
        )
    fd = _open_checked(library)
    try:
        why = _trusted(fd, library)
        if why is None:
            digest, seen = hashlib.sha256(), 0
            while block := os.read(fd, 1 << 20):
                digest.update(block)
                seen += len(block)
            if seen != size or digest.hexdigest() != sha:
                why = (
                    f"{library} is damaged: {seen} bytes whose SHA-256 is not the one "
                    f"recorded when it was built ({size} bytes); {_NOT_BUILT}"
                )
        if why:
            raise OSError(why)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _load():
    if _LIBRARY:
        return _LIBRARY[0]
    try:
        fd = check_library()
    except OSError as error:
        _LIBRARY.append(" ".join(str(error).split())[:400])
        return _LIBRARY[0]
    try:
        # loaded through the descriptor that was checked: the bytes hashed are the
        # bytes mapped, whatever happens to the name meanwhile
        where = f"/proc/self/fd/{fd}" if os.path.isdir("/proc/self/fd") else str(LIBRARY)
        held = ctypes.PyDLL(where).mastsway_steps
        released = ctypes.CDLL(where).mastsway_steps
    except (OSError, AttributeError) as error:
        _LIBRARY.append(f"{LIBRARY} cannot be loaded ({' '.join(str(error).split())[:200]})")
        return _LIBRARY[0]
    finally:
        os.close(fd)
    for function in (held, released):
        function.restype = c_int
        function.argtypes = [
            POINTER(_Target),
            c_longlong,
            c_void_p,
            c_void_p,
            c_void_p,
            c_longlong,
            c_longlong,
            c_longlong,
            c_double,
            c_double,
            c_int,
            c_void_p,
            c_longlong,
            c_void_p,
            POINTER(_Failure),
        ]
    _LIBRARY.append((held, released))
    return _LIBRARY[0]


def loop_unavailable() -> str | None:
    """None when the C loop can run here, else why not (one line)."""
    loaded = _load()
    return loaded if isinstance(loaded, str) else None


def _address(array) -> int:
    return ctypes.cast(array, c_void_p).value or 0


def _function(component, name: str) -> int:
    return ctypes.cast(component.fmi_function(name), c_void_p).value or 0


def _terms(rows) -> ctypes.Array:
    """A ctypes array of terms (to, from, interpolated, factor, offset)."""
    return (_Term * max(1, len(rows)))(*[_Term(*row) for row in rows])


class CLoop:
    """The C loop over a master's plan (:class:`cosim.master._Plan`).

    Parameters
    ----------
    plan
        The resolved plan: its targets, value vectors and recorded indices.
    rows : numpy.ndarray
        The recorded rows, (n_steps + 1) x (1 + recorded), C-contiguous float64.
    jacobi : bool
        Jacobi (every input from t_k) instead of Gauss-Seidel.
    """

    def __init__(self, plan, rows: np.ndarray, jacobi: bool):
        loaded = _load()
        if isinstance(loaded, str):
            raise CosimError(f"the C step loop is not available: {loaded}")
        held, released = loaded
        ours = all(t.component.runs_python for t in plan.targets)
        self._function = held if ours else released
        self._keep: list = []  # every ctypes array the targets point into
        self._plan, self._jacobi = plan, jacobi
        self.record_into(rows)
        targets = []
        for target in plan.targets:
            component = target.component
            t = _Target()
            t.instance = component.slave.component
            t.set_real = _function(component, "fmi2SetReal")
            t.get_real = _function(component, "fmi2GetReal")
            t.set_derivatives = _function(component, "fmi2SetRealInputDerivatives")
            t.do_step = _function(component, "fmi2DoStep")
            t.log_count = component._log_count.ctypes.data
            if target.port is not None:
                terms = [(j, i, 0, f, o) for j, i, f, o in target.plain]
                terms += [(j, i, 1, f, o) for j, i, f, o in target.interpolated]
                array = _terms(terms)
                self._keep.append(array)
                t.n_inputs, t.n_terms = target.port.size, len(terms)
                t.input_refs = _address(target.port.refs)
                t.input_values = target.port.values.ctypes.data
                t.terms = _address(array)
                if target.rates is not None:
                    rates = _terms(
                        [(r, i, int(interp), f, 0.0) for r, i, f, interp in target.rate_terms]
                    )
                    self._keep.append(rates)
                    t.n_rates = target.rates.size
                    t.rate_refs = _address(target.rates.refs)
                    t.rate_orders = _address(target.rates.orders)
                    t.rate_values = target.rates.values.ctypes.data
                    t.rate_terms = _address(rates)
            if target.read is not None:
                t.n_reads = target.read.size
                t.read_refs = _address(target.read.refs)
                t.read_values = target.read.values.ctypes.data
            targets.append(t)
        self._targets = (_Target * max(1, len(targets)))(*targets)
        self._recorded = np.ascontiguousarray(plan.recorded_index, dtype=np.int64)
        for vector in (plan.latest, plan.start, plan.older):
            if not vector.flags.c_contiguous or vector.dtype != np.float64:
                raise CosimError("the C step loop needs contiguous float64 value vectors")

    @property
    def jacobi(self) -> bool:
        """Whether the loop is Jacobi's (else Gauss-Seidel's)."""
        return self._jacobi

    def record_into(self, rows: np.ndarray) -> None:
        """Record the next :meth:`run` into ``rows`` (as the constructor's ``rows``)."""
        if not (rows.dtype == np.float64 and rows.flags.c_contiguous and rows.ndim == 2):
            raise CosimError("the C step loop needs C-contiguous float64 rows")
        self._rows = rows

    def run(self, n_steps: int, start_time: float, step_size: float) -> None:
        """Steps 0 .. n_steps-1, in chunks; a failure is the Python loop's CosimError."""
        plan, failure = self._plan, _Failure()
        args = [
            self._targets,
            len(plan.targets),
            plan.latest.ctypes.data,
            plan.start.ctypes.data,
            plan.older.ctypes.data,
            plan.latest.size,
        ]
        tail = [
            float(start_time),
            float(step_size),
            int(self._jacobi),
            self._rows.ctypes.data,
            self._rows.shape[1],
            self._recorded.ctypes.data,
            ctypes.byref(failure),
        ]
        for k0 in range(0, n_steps, CHUNK):
            k1 = min(n_steps, k0 + CHUNK)
            if self._function(*args, k0, k1, *tail):
                self._raise(failure, start_time, step_size)

    def _raise(self, failure: _Failure, start_time: float, step_size: float):
        component = self._plan.targets[failure.target].component
        what, function = _CALLS[failure.call]
        if failure.call == 2:
            what = f"doStep(t={start_time + failure.step * step_size:.9g} s)"
        since = int(component._log_count[0]) - int(failure.first_log)
        component._fail(what, function, int(failure.status), max(0, len(component.log) - since))


__all__ = ["CHUNK", "CLoop", "loop_unavailable"]
