"""Writing results safely: names, the output folder, atomic files, one run at a time.

* :func:`safe_name`: an output file name made from user data (an SSD's
  system name, a variant file's stem) keeps only letters, digits, ``_``,
  ``-`` and ``.``, never starts with a dot and is at most
  :data:`MAX_NAME` characters, so it cannot leave the output folder;
* :func:`check_out_dir`: ``--out`` is checked (not a file, writable, or
  creatable) *before* anything is simulated;
* :func:`output_lock`: an exclusive ``fcntl.flock`` on ``<out>/.cosim.lock``
  while a run writes; a second run into the same folder waits for it, so
  the two never interleave (and each file is written whole anyway); the
  lock is opened with ``O_NOFOLLOW`` (:func:`open_lock`), so a symbolic link
  planted at its name is refused in one line and what it points to is never
  opened;
* :func:`atomic_paths` (and :func:`atomic_file`, :func:`write_atomic` on top
  of it), the one way the masters, the studies and the reports write a file:
  files are written under temporary names in the target folder
  (``.<name>.<pid>.<random>.part<suffix>``, made with ``O_CREAT | O_EXCL``:
  a name that exists, a symbolic link planted there included, is never
  opened), written through the descriptor that made them (:class:`Part`),
  checked to still be that file under its name, and renamed into place
  (``os.replace``, atomic on one file system) only when all of them are
  complete; on an exception, SIGINT or SIGTERM the temporary files are
  removed, and after a SIGKILL the next run into that folder removes those
  of dead processes. An interrupted run therefore leaves the previous result
  intact and never a partial file under a final name.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
from pathlib import Path

from .archive import pid_alive
from .errors import CosimError

#: Longest output name (before the suffix).
MAX_NAME = 100
LOCK_NAME = ".cosim.lock"
_PART_RE = re.compile(r"^\..+\.(\d+)\.(?:[A-Za-z0-9_]+\.)?part(\.[A-Za-z0-9]+)?$")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def safe_name(name: str | None, fallback: str = "run") -> str:
    """``name`` made safe as a file name in the output folder (module docstring)."""
    text = re.sub(r"[^A-Za-z0-9_.-]", "_", str(name or ""))
    text = text.lstrip(".")[:MAX_NAME].rstrip(".")
    return text or fallback


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def check_out_dir(out: str | Path) -> Path:
    """Refuse ``out`` (one line) if it is a file or cannot be written; nothing is created.

    For a folder that does not exist yet, its nearest existing parent must be
    a writable folder.
    """
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise CosimError(f"--out {out}: exists and is not a folder")
        import tempfile

        try:
            # a file without a name (O_TMPFILE, else a fresh exclusive name unlinked at
            # once): nothing planted in the folder is ever opened or truncated
            with tempfile.TemporaryFile(dir=out) as probe:
                probe.write(b"\0")
        except OSError as error:
            raise CosimError(f"--out {out}: not writable ({_reason(error)})") from None
        return out
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise CosimError(f"--out {out}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CosimError(f"--out {out}: cannot create it in {parent} (not writable)")
    return out


def remove_stale_parts(folder: Path) -> None:
    """Remove temporary files left in ``folder`` by a killed run (its process gone)."""
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return
    for entry in entries:
        match = _PART_RE.match(entry.name)
        if match and entry.is_file() and not pid_alive(int(match.group(1))):
            with contextlib.suppress(OSError):
                entry.unlink()


@contextlib.contextmanager
def output_lock(out: str | Path):
    """Create ``out`` if needed and hold its lock while a run writes its files.

    A second run that finishes meanwhile waits for the lock, then writes its
    own complete files: both succeed, and every file is one run's, whole.
    """
    import fcntl

    out = check_out_dir(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = open_lock(out / LOCK_NAME)
    except OSError as error:
        reason = (
            f"{LOCK_NAME} is a symbolic link; remove it"
            if error.errno == errno.ELOOP and (out / LOCK_NAME).is_symlink()
            else _reason(error)
        )
        raise CosimError(
            f"--out {out}: cannot create the folder or its lock file ({reason})"
        ) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError as error:
            raise CosimError(f"--out {out}: cannot lock ({_reason(error)})") from None
        remove_stale_parts(out)
        yield out
    finally:
        os.close(fd)  # releases the lock


def open_lock(path: str | Path) -> int:
    """A lock file opened for ``fcntl.flock`` (made if missing, mode 0600), never
    through a link: a symbolic link at ``path`` is OSError ``ELOOP``."""
    return os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)


class Part:
    """The temporary file of one final file, made by :func:`atomic_paths`.

    It holds the descriptor of the file it created exclusively; :meth:`open` writes
    through that descriptor, never through the name, and before the rename the name
    must still be that file (:meth:`check`). ``path`` is the temporary name (for
    messages and tests), ``final`` the file it becomes.
    """

    def __init__(self, path: Path, final: Path, fd: int):
        self.path, self.final, self._fd = path, final, fd

    @property
    def suffix(self) -> str:
        """The final file's suffix (the format a writer such as matplotlib picks)."""
        return self.final.suffix

    def open(self, mode: str = "w", **kwargs):
        """The temporary file, emptied and opened for writing (``mode`` "w" or "wb")."""
        if mode not in ("w", "wb"):
            raise ValueError(f"Part.open: mode {mode!r}; use 'w' or 'wb'")
        fd = os.dup(self._fd)
        try:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
        except OSError:
            os.close(fd)
            raise
        return os.fdopen(fd, mode, **kwargs)

    def check(self) -> None:
        """Flush the file to disk and make sure its name is still this file (OSError if
        someone who can write the folder swapped another file or a link in)."""
        os.fsync(self._fd)
        mine = os.fstat(self._fd)
        try:
            there = os.lstat(self.path)
        except FileNotFoundError:
            there = None
        if there is None or (there.st_dev, there.st_ino) != (mine.st_dev, mine.st_ino):
            raise OSError(errno.EEXIST, f"{self.path} was replaced while it was written")

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@contextlib.contextmanager
def atomic_paths(*finals: str | Path):
    """:class:`Part` temporaries for ``finals``; renamed into place together on success.

    Each temporary is in its final folder and keeps the final suffix. On any
    exception (also KeyboardInterrupt, SystemExit) the temporary files are
    removed and the final files are left as they were. A write error (disk
    full) becomes a one-line CosimError.
    """
    import tempfile

    paths = [Path(f) for f in finals]
    temps: list[Part] = []
    pending: list[Part] = []  # created and not yet renamed into place
    try:
        for f in paths:
            f.parent.mkdir(parents=True, exist_ok=True)
            # a fresh name, created exclusively: a planted file or link is never followed
            fd, name = tempfile.mkstemp(
                prefix=f".{f.name}.{os.getpid()}.", suffix=f".part{f.suffix}", dir=f.parent
            )
            temps.append(Part(Path(name), f, fd))
            pending.append(temps[-1])
            os.fchmod(fd, 0o666 & ~_umask())  # as open() would have made it, not 0600
        yield temps
        from .archive import raise_if_signalled

        raise_if_signalled()  # a signal whose exception a library swallowed
        for t in temps:
            t.check()
        while pending:
            os.replace(pending[0].path, pending[0].final)
            pending.pop(0)  # its name is the final file's now: nothing left to remove
    except OSError as error:
        raise CosimError(
            f"writing {finals[0] if finals else ''}: {_reason(error)} (the previous files are kept)"
        ) from None
    finally:
        for t in temps:
            t.close()
        for t in pending:
            with contextlib.suppress(OSError):
                t.path.unlink()


@contextlib.contextmanager
def atomic_file(final: str | Path, mode: str = "w", **kwargs):
    """An open file (``mode`` "w" or "wb") that becomes ``final`` whole, or not at all."""
    with atomic_paths(final) as (part,), part.open(mode, **kwargs) as handle:
        yield handle


def write_atomic(final: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``final`` through :func:`atomic_file`; the final path."""
    with atomic_file(final, "wb" if isinstance(data, bytes) else "w") as handle:
        handle.write(data)
    return Path(final)
