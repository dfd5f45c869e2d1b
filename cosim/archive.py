"""Opening SSP and FMU archives as untrusted input.

An archive is a file exchanged with suppliers and colleagues; this module is
the only place where the masters open one. It guarantees:

* every member is read through :class:`SafeArchive`: a member name that is
  absolute, holds ``..``, a backslash or a NUL, or appears twice is refused;
  an encrypted member, one with a compression method this Python cannot
  read, or a corrupt one (bad CRC, truncated data) is refused with one line;
* a reference between members (an SSD's ``source`` of an FMU or an .ssv) is
  resolved *inside* the archive (:meth:`SafeArchive.resolve`), or refused
  naming the offending path;
* only the members that are used are extracted, into a private per-run
  folder (:func:`run_folder`), and never more than a total number of bytes
  (:data:`DEFAULT_LIMIT`, raised with ``MASTSWAY_MAX_EXTRACT_MB`` or the
  ``limit`` argument): the bytes are counted as they are written, so a member
  that lies about its size is stopped too, and inside
  :func:`extraction_budget` (a whole run: the SSP and every component's FMU,
  however many components use one FMU) every archive opened without its own
  ``limit`` counts against one budget;
* the per-run folders are removed on every exit path: normal return,
  exceptions, SIGINT and SIGTERM (:func:`install_signal_handlers` turns both
  into exceptions so that ``finally`` blocks run), and at interpreter exit.
  After SIGKILL nothing can run, so each folder's name carries the owning
  process id (``mastsway-run-<pid>-<random>``) and the next run removes every
  such folder whose process is gone (:func:`remove_stale_folders`).

Every problem is a :class:`cosim.fmu.CosimError` with one line.
"""

from __future__ import annotations

import atexit
import os
import re
import shutil
import signal
import tempfile
import zipfile
import zlib
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path, PurePosixPath

from .errors import CosimError

#: Total bytes one archive may extract (all members together), default 512 MiB.
DEFAULT_LIMIT = 512 * 2**20
#: Environment variable that raises (or lowers) the limit, in MiB.
LIMIT_VARIABLE = "MASTSWAY_MAX_EXTRACT_MB"
#: Longest member name accepted (bytes of UTF-8); longer is refused, not truncated.
MAX_NAME = 1024
#: Prefix of the per-run folders in the temporary directory.
FOLDER_PREFIX = "mastsway-run-"
_FOLDER_RE = re.compile(re.escape(FOLDER_PREFIX) + r"(\d+)-")
_SUPPORTED = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA}
_READ_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    NotImplementedError,
    RuntimeError,
    ValueError,
    OSError,
    LookupError,
)


class _Budget:
    """Bytes extracted so far against a limit (shared by the archives of one run)."""

    def __init__(self, limit: int):
        self.limit = limit
        self.used = 0


_RUN_BUDGET: ContextVar[_Budget | None] = ContextVar("mastsway_extraction_budget", default=None)


@contextmanager
def extraction_budget(limit: int | None = None):
    """One byte budget for every archive opened inside the block without its own ``limit``.

    Nested blocks share the outermost budget, so that a run that reads an SSP
    archive and then instantiates its FMUs counts every byte once against
    :func:`extraction_limit`.
    """
    if _RUN_BUDGET.get() is not None:
        yield _RUN_BUDGET.get()
        return
    token = _RUN_BUDGET.set(_Budget(extraction_limit(limit)))
    try:
        yield _RUN_BUDGET.get()
    finally:
        _RUN_BUDGET.reset(token)


def extraction_limit(limit: int | None = None) -> int:
    """The byte limit: ``limit`` if given, else ``$MASTSWAY_MAX_EXTRACT_MB``, else the default."""
    if limit is not None:
        return int(limit)
    text = os.environ.get(LIMIT_VARIABLE)
    if text is None:
        return DEFAULT_LIMIT
    try:
        mb = float(text)
    except ValueError:
        mb = -1.0
    if not mb > 0 or mb != mb or mb == float("inf"):
        raise CosimError(f"{LIMIT_VARIABLE}={text!r}: expected a positive number of MiB")
    return int(mb * 2**20)


def _short(text: str, n: int = 120) -> str:
    """``text`` for a one-line message: plain if printable, else repr; cut at ``n``."""
    cut = text if len(text) <= n else text[:n] + "..."
    return cut if cut.isprintable() and cut.strip() == cut and cut else repr(cut)


def check_member_name(name: str) -> str:
    """The normalised member name, or CosimError if it could leave its folder."""
    if len(name.encode("utf-8", "surrogateescape")) > MAX_NAME:
        raise CosimError(
            f"member name of {len(name)} characters is too long (limit {MAX_NAME}): {_short(name)}"
        )
    if "\x00" in name or "\\" in name:
        raise CosimError(f"member name {_short(name)} holds a NUL or a backslash")
    path = PurePosixPath(name)
    if path.is_absolute() or re.match(r"^[A-Za-z]:", name):
        raise CosimError(f"member name {_short(name)} is an absolute path")
    if ".." in path.parts:
        raise CosimError(f"member name {_short(name)} leaves the archive (..)")
    return str(path)


class SafeArchive:
    """A zip archive opened for reading, its members checked (module docstring).

    ``what`` names the archive in messages (default: its file name);
    ``limit`` is the byte limit of everything read or extracted from it.
    Use as a context manager.
    """

    def __init__(
        self,
        path: str | Path,
        what: str | None = None,
        limit: int | None = None,
        kind: str = "zip archive",
    ):
        self.path = Path(path)
        self.what = what or self.path.name
        shared = _RUN_BUDGET.get() if limit is None else None
        self._budget = shared if shared is not None else _Budget(extraction_limit(limit))
        if not self.path.is_file():
            raise CosimError(
                f"{self.path}: no such file"
                if not self.path.exists()
                else f"{self.path}: not a file"
            )
        try:
            self._zip = zipfile.ZipFile(self.path)
            infos = self._zip.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as error:
            raise CosimError(f"{self.what}: not a valid {kind} ({error})") from None
        self.members: dict[str, zipfile.ZipInfo] = {}
        self.folders: set[str] = set()
        for info in infos:
            try:
                name = check_member_name(info.filename)
            except CosimError as error:
                self._zip.close()
                raise CosimError(f"{self.what}: {error}") from None
            if info.is_dir():
                self.folders.add(name)
                continue
            if name in self.members:
                self._zip.close()
                raise CosimError(f"{self.what}: member {_short(name)} appears twice")
            self.members[name] = info

    @property
    def limit(self) -> int:
        """Bytes this archive may extract (the run's budget inside extraction_budget)."""
        return self._budget.limit

    @property
    def used(self) -> int:
        """Bytes extracted so far (from every archive of the run, inside a budget)."""
        return self._budget.used

    # -- context ---------------------------------------------------------------
    def close(self) -> None:
        self._zip.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- names -----------------------------------------------------------------
    def names(self) -> list[str]:
        return list(self.members)

    def has(self, name: str) -> bool:
        return name in self.members

    def resolve(self, source: str, base: str = "", what: str = "source") -> str:
        """The member that ``source`` (relative to member folder ``base``) names.

        Refused (CosimError naming ``source``) when it is absolute, a URI
        other than a plain relative path, leaves the archive, or is missing.
        """
        if source is None or source == "":
            raise CosimError(f"{self.what}: empty {what}")
        if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", source):
            raise CosimError(
                f"{self.what}: {what} {_short(source)} is a URI or an absolute "
                "path; only paths inside the archive are accepted"
            )
        if source.startswith("/") or "\\" in source or "\x00" in source:
            raise CosimError(f"{self.what}: {what} {_short(source)} is outside the archive")
        parts: list[str] = [p for p in PurePosixPath(base).parts if p not in ("", ".")]
        for part in PurePosixPath(source).parts:
            if part in ("", "."):
                continue
            if part == "..":
                if not parts:
                    raise CosimError(f"{self.what}: {what} {_short(source)} is outside the archive")
                parts.pop()
            else:
                parts.append(part)
        name = "/".join(parts)
        if name not in self.members:
            raise CosimError(f"{what} {_short(source)} is missing from {self.what}")
        return name

    # -- reading ---------------------------------------------------------------
    def _check_readable(self, name: str) -> zipfile.ZipInfo:
        info = self.members.get(name)
        if info is None:
            raise CosimError(f"{self.what}: no member {_short(name)}")
        if info.flag_bits & 0x1:
            raise CosimError(f"{self.what}: member {_short(name)} is encrypted")
        if info.compress_type not in _SUPPORTED:
            raise CosimError(
                f"{self.what}: member {_short(name)} uses compression method "
                f"{info.compress_type}, which cannot be read"
            )
        if self.used + info.file_size > self.limit:
            self._too_big(name, self.used + info.file_size)
        return info

    def _too_big(self, name: str, total: int) -> None:
        scope = "of this run" if self._budget is _RUN_BUDGET.get() else ""
        raise CosimError(
            f"{self.what}: extracting {_short(name)} would bring the total {scope}"
            f"{' ' if scope else ''}to {total / 2**20:.1f} MiB, over the limit of "
            f"{self.limit / 2**20:g} MiB (raise it with {LIMIT_VARIABLE})"
        )

    def _copy(self, name: str, write) -> None:
        info = self._check_readable(name)
        try:
            with self._zip.open(info) as source:
                while True:
                    chunk = source.read(2**20)
                    if not chunk:
                        break
                    self._budget.used += len(chunk)
                    if self.used > self.limit:
                        self._too_big(name, self.used)
                    write(chunk)
        except CosimError:
            raise
        except _READ_ERRORS as error:
            raise CosimError(
                f"{self.what}: member {_short(name)} cannot be read "
                f"({type(error).__name__}: {error})"
            ) from None

    def read(self, name: str, max_bytes: int | None = None) -> bytes:
        """The bytes of one member (counted against the limit).

        ``max_bytes``: refuse a member larger than this before reading it, and
        stop reading one that lies about its size (an SSD or SSV of hundreds of
        MiB is an attack on the XML parser, not a system).
        """
        if max_bytes is not None:
            info = self._check_readable(name)
            if info.file_size > max_bytes:
                raise CosimError(
                    f"{self.what}: member {_short(name)} is {info.file_size / 2**20:.1f} MiB, "
                    f"more than the {max_bytes / 2**20:g} MiB an XML document of an "
                    "archive may have"
                )
        parts: list[bytes] = []
        size = 0

        def keep(chunk: bytes) -> None:
            nonlocal size
            size += len(chunk)
            if max_bytes is not None and size > max_bytes:
                raise CosimError(
                    f"{self.what}: member {_short(name)} holds more than the "
                    f"{max_bytes / 2**20:g} MiB its header says it has"
                )
            parts.append(chunk)

        self._copy(name, keep)
        return b"".join(parts)

    def extract(self, name: str, folder: Path) -> Path:
        """Write one member below ``folder`` (its own path kept); the file written."""
        folder = Path(folder).resolve()
        target = (folder / name).resolve()
        if folder not in target.parents:
            raise CosimError(
                f"{self.what}: member {_short(name)} would be written outside the extraction folder"
            )
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            with open(target, "xb") as out:
                self._copy(name, out.write)
        except FileExistsError:
            raise CosimError(f"{self.what}: member {_short(name)} extracted twice") from None
        except OSError as error:
            raise CosimError(
                f"{self.what}: cannot extract {_short(name)} ({error.strerror})"
            ) from None
        return target

    def extract_all(self, folder: Path) -> Path:
        """Every member below ``folder`` (an FMU needs all of its files)."""
        for name in self.members:
            self.extract(name, folder)
        return Path(folder)


# --------------------------------------------------------------------------- run folders
_LIVE: set[Path] = set()


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (ours, or someone else's we may not signal)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def remove_stale_folders(parent: str | Path | None = None) -> list[Path]:
    """Remove per-run folders whose owning process is gone (after a SIGKILL)."""
    parent = Path(parent or tempfile.gettempdir())
    removed: list = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _FOLDER_RE.match(entry.name)
        if match is None or not entry.is_dir() or entry.is_symlink():
            continue
        if not pid_alive(int(match.group(1))):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def run_folder(label: str = "") -> Path:
    """A new private folder for this process's extracted files.

    Removed by :func:`remove_folder`, at interpreter exit, or by a later
    run's :func:`remove_stale_folders` once this process is gone.
    """
    remove_stale_folders()
    label = re.sub(r"[^A-Za-z0-9_.-]", "_", label)[:40]
    folder = Path(
        tempfile.mkdtemp(
            prefix=f"{FOLDER_PREFIX}{os.getpid()}-", suffix=f"-{label}" if label else ""
        )
    )
    _LIVE.add(folder)
    return folder


def remove_folder(folder: str | Path | None) -> None:
    """Remove a folder made by :func:`run_folder` (no error if already gone)."""
    if folder is None:
        return
    folder = Path(folder)
    shutil.rmtree(folder, ignore_errors=True)
    _LIVE.discard(folder)


@atexit.register
def _remove_live_folders() -> None:
    for folder in list(_LIVE):
        remove_folder(folder)


class Terminated(SystemExit):
    """Raised in the main thread on SIGTERM, so that cleanup code runs."""


#: Signals received since :func:`install_signal_handlers`: a library that catches
#: every exception (a bare ``except``) can swallow the one a handler raises, and the
#: run must still not put its files in place (:func:`raise_if_signalled`).
_SIGNALLED: list[int] = []


def _on_sigterm(signum, frame):
    _SIGNALLED.append(signum)
    raise Terminated(128 + signum)


def _on_sigint(signum, frame):
    _SIGNALLED.append(signum)
    raise KeyboardInterrupt


def raise_if_signalled() -> None:
    """Raise again the exception of a SIGINT or SIGTERM received, if one was.

    Called before results are put in place, so that a signal whose exception some
    library swallowed still stops the run with its files left as they were.
    """
    if _SIGNALLED:
        if _SIGNALLED[-1] == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(128 + _SIGNALLED[-1])


def install_signal_handlers() -> None:
    """SIGTERM raises :class:`Terminated`, SIGINT KeyboardInterrupt; both are remembered.

    Call from the command line's main, in the main thread; both exceptions
    unwind through ``finally`` blocks, which remove folders and partial files.
    """
    _SIGNALLED.clear()
    try:
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None, _on_sigterm):
            signal.signal(signal.SIGTERM, _on_sigterm)
        if signal.getsignal(signal.SIGINT) in (signal.default_int_handler, _on_sigint):
            signal.signal(signal.SIGINT, _on_sigint)  # KeyboardInterrupt, remembered
    except (ValueError, OSError):  # not the main thread, or no signals here
        pass
