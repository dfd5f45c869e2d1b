"""Intel TBB for the ecos engine, from the ``tbb`` wheel.

ecospy's library (``libecosc.so``) and its command-line program ``ecos`` link
``libtbb.so.12`` but ship no copy of it. The ``tbb`` wheel from PyPI (a
dependency of this project) installs one into the environment's ``lib``
folder, where the dynamic loader does not look. Two ways make it visible:

* in this process, :func:`load_tbb` loads it before ecospy is imported; the
  loader then satisfies ``libecosc.so``'s ``NEEDED libtbb.so.12`` with the
  library already loaded (same soname);
* for the ``ecos`` program, :func:`tbb_environment` puts its folder first on
  ``LD_LIBRARY_PATH``.

Without the wheel both do nothing and the system's ``libtbb.so.12`` (Debian's
``libtbb12``), if any, is used.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import os
from pathlib import Path

SONAME = "libtbb.so.12"


def tbb_library() -> Path | None:
    """Path of the ``tbb`` wheel's ``libtbb.so.12``, or None without the wheel."""
    try:
        files = importlib.metadata.files("tbb") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for file in files:
        if file.name == SONAME:
            path = Path(file.locate()).resolve()
            if path.is_file():
                return path
    return None


_loaded: ctypes.CDLL | None = None


def load_tbb() -> Path | None:
    """Load the wheel's TBB into this process (once); return its path or None."""
    global _loaded  # noqa: PLW0603  the library is loaded once per process
    path = tbb_library()
    if path is not None and _loaded is None:
        _loaded = ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return path


def tbb_environment(env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: a copy of this process's) with the wheel's TBB folder
    first on ``LD_LIBRARY_PATH``, for a child process such as ``ecos``."""
    env = dict(os.environ if env is None else env)
    path = tbb_library()
    if path is not None:
        rest = env.get("LD_LIBRARY_PATH")
        env["LD_LIBRARY_PATH"] = str(path.parent) + (os.pathsep + rest if rest else "")
    return env
