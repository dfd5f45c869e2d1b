"""Virtual environments of other Python versions that hold only numpy, scipy
and fmpy (and what those install), for the tests of relocated FMUs.

They are made once from the machine's interpreters (``python3.X`` on PATH or
pyenv's ``versions/3.X.*``) with pip from PyPI, and kept in
``$MASTSWAY_HOST_VENVS`` (default ``~/.cache/mastsway/host-venvs``).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
from pathlib import Path

PACKAGES = ("numpy", "scipy", "fmpy")
READY = ".mastsway-ready"


def cache_dir() -> Path:
    default = Path.home() / ".cache" / "mastsway" / "host-venvs"
    return Path(os.environ.get("MASTSWAY_HOST_VENVS", default))


def _reports_version(exe: Path | str, version: str) -> bool:
    try:
        done = subprocess.run([str(exe), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                              capture_output=True, text=True, timeout=60)
    except OSError:
        return False
    return done.returncode == 0 and done.stdout.strip() == version


def find_interpreter(version: str) -> Path | None:
    """A CPython ``version`` ("3.12") on this machine, or None."""
    candidates: list[Path | str] = []
    on_path = shutil.which(f"python{version}")
    if on_path:
        candidates.append(on_path)
    root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv"))
    candidates += sorted((root / "versions").glob(f"{version}.*/bin/python{version}"),
                         reverse=True)
    for exe in candidates:
        if _reports_version(exe, version):
            return Path(exe)
    return None


def host_venv(version: str, base: Path) -> Path:
    """The environment for ``version`` (made from ``base`` if missing); its python."""
    folder = cache_dir() / f"py{version}"
    python = folder / "bin" / "python"
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f".py{version}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another test session may be making it
        if (folder / READY).is_file() and python.exists():
            return python
        shutil.rmtree(folder, ignore_errors=True)
        steps = [[str(base), "-m", "venv", str(folder)],
                 [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                  *PACKAGES]]
        for step in steps:
            done = subprocess.run(step, capture_output=True, text=True, timeout=1800)
            if done.returncode != 0:
                raise RuntimeError(f"{' '.join(step)} failed:\n{done.stderr[-3000:]}")
        (folder / READY).write_text(" ".join(PACKAGES) + "\n")
    return python
