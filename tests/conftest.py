"""Shared fixtures and the two tiers of the suite.

The FMUs and the SSP archives are built fresh from the sources once per
pytest run (about 4 s), so the tests always check the current sources,
whatever is in build/. Under pytest-xdist the first worker to ask builds
them into the run's shared temporary folder and the others wait for it
(:func:`once`), so two workers never build the same thing twice.

Tiers (tests/README.md): ``make test`` runs every test not marked
``long``; ``make test-long`` runs the ``long`` ones (the full-size studies,
fuzzing and soaks), and those marked ``exclusive`` alone, after the others,
because they change what other test processes rely on.

Time limits (pytest-timeout, ``pyproject.toml``): a quick test that runs
more than 300 s fails with the traceback of where it waits; a ``long`` one
gets :data:`LONG_TIMEOUT` unless it sets its own ``@pytest.mark.timeout``.
"""

from __future__ import annotations

import fcntl
import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from fmubuild import build_all

REPO = Path(__file__).resolve().parent.parent
#: Seconds a test marked ``long`` may take (the quick tier's limit is in pyproject.toml);
#: the longest, a plain clone's ``make demo`` and the full-size studies, take minutes.
LONG_TIMEOUT = 1800


def pytest_collection_modifyitems(config, items):
    """Give each ``long`` test :data:`LONG_TIMEOUT` unless it has its own time limit."""
    for item in items:
        if item.get_closest_marker("long") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(LONG_TIMEOUT))


def shared_folder(tmp_path_factory) -> Path:
    """A folder every worker of this pytest run sees (the run's own base temp without xdist)."""
    base = tmp_path_factory.getbasetemp()
    # xdist gives each worker <run>/popen-gwN; <run> is this run's, shared by its workers
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def once(tmp_path_factory, name: str, make: Callable[[Path], Any]) -> Any:
    """``make(folder)`` run once per pytest run, whatever the number of xdist workers.

    The first caller runs it under an exclusive lock on ``<shared>/<name>.lock``
    and pickles its result; the others wait for the lock and read the result.
    ``folder`` is ``<shared>/<name>``, the same for every worker.
    """
    shared = shared_folder(tmp_path_factory)
    folder, done = shared / name, shared / f"{name}.result"
    with open(shared / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if done.exists():
            return pickle.loads(done.read_bytes())
        folder.mkdir(exist_ok=True)
        result = make(folder)
        partial = done.with_suffix(".partial")
        partial.write_bytes(pickle.dumps(result))
        partial.rename(done)  # whole or absent: a failed build is retried by the next worker
        return result


@pytest.fixture(scope="session")
def build_dir(tmp_path_factory) -> Path:
    """A folder holding every FMU, built from the current sources."""

    def build(folder: Path) -> Path:
        build_all(folder)
        return folder

    return once(tmp_path_factory, "build", build)


@pytest.fixture(scope="session")
def fmu_paths(build_dir) -> dict[str, Path]:
    """Model identifier -> built FMU path."""
    return {p.stem: p for p in sorted(build_dir.glob("*.fmu"))}


@pytest.fixture(scope="session")
def archives(build_dir, tmp_path_factory) -> dict[str, Path]:
    """Archive stem -> every SSP archive ``make build`` writes, from the FMUs of ``build_dir``."""
    from cosim.ssp import write_all

    return once(tmp_path_factory, "archives",
                lambda _: {p.stem: p for p in write_all(build_dir)})
