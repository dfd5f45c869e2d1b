"""Where a run's rows go: memory for small runs, an unlinked file on disk for large ones.

The master records one row (time and every recorded output) per
communication point. Up to :data:`MEMORY_LIMIT` bytes the rows are a numpy
array in memory, as before. Above it they go to a file in a private per-run
folder (:func:`cosim.archive.run_folder`) mapped with ``numpy.memmap`` and
unlinked at once: the process's memory stays bounded (the operating system
pages the rows out), the columns are still numpy arrays for the metrics and
the CSV, and the space is given back when the result is dropped, also after
SIGKILL. The file's blocks are reserved when it is made (``posix_fallocate``),
not as rows are written: a sparse file would let two runs both count on the
same free space, and the one that ran out would die of SIGBUS with no message.
A run whose rows would not fit in the free space of that folder, or whose
blocks cannot be reserved, is refused before it starts, with one line naming
its step count.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np

from .archive import remove_folder, run_folder
from .errors import CosimError

#: Rows up to this many bytes are kept in memory (64 MiB: 10^6 rows of 8 columns).
MEMORY_LIMIT = 64 * 2**20
#: Fraction of the free disk space a run's rows may take.
DISK_FRACTION = 0.8


def allocate_rows(
    n_rows: int, n_columns: int, what: str = "the run", memory_limit: int | None = None
) -> np.ndarray:
    """A float64 array of ``n_rows`` x ``n_columns`` (module docstring)."""
    limit = MEMORY_LIMIT if memory_limit is None else memory_limit
    nbytes = n_rows * n_columns * 8
    if nbytes <= limit:
        return np.empty((n_rows, n_columns))
    folder = run_folder("rows")
    try:
        free = shutil.disk_usage(folder).free
        if nbytes > DISK_FRACTION * free:
            raise CosimError(
                f"{what}: {n_rows - 1:.6g} steps x {n_columns} columns need "
                f"{nbytes / 2**30:.3g} GiB for the recorded rows, more than the "
                f"{free / 2**30:.3g} GiB free in {tempfile.gettempdir()}: "
                "shorten the run or lengthen the step"
            )
        fd, path = tempfile.mkstemp(dir=folder, suffix=".rows")
        try:
            try:
                os.posix_fallocate(fd, 0, nbytes)  # reserved now: no SIGBUS when written
            except OSError as error:
                raise CosimError(
                    f"{what}: {n_rows - 1:.6g} steps x {n_columns} columns need "
                    f"{nbytes / 2**30:.3g} GiB for the recorded rows, which "
                    f"{tempfile.gettempdir()} cannot give ({error.strerror}): shorten the "
                    "run, lengthen the step, or free space"
                ) from None
            data = np.memmap(path, dtype=np.float64, mode="r+", shape=(n_rows, n_columns))
        finally:
            os.close(fd)
            os.unlink(path)  # the mapping keeps the file until the array is dropped
    except OSError as error:
        raise CosimError(
            f"{what}: cannot make room for the recorded rows ({error.strerror})"
        ) from None
    finally:
        remove_folder(folder)
    return data
