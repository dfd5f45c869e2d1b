"""Import an FMU's bundled Python packages from its own folder, whole, leaving sys.path.

Bundled into every FMU as ``resources/mastsway_bundle.py`` (:mod:`fmubuild`). The
FMI runtime (fmu_src/fmi_runtime) runs it as a private module when it
instantiates an FMU, before anything of the FMU is imported, and creates the
slave from the module :func:`load` returns. Model-agnostic: the names it loads
are those of ``resources/mastsway_bundle.txt`` (one a line, in import order),
then the slave's module (``resources/slavemodule.txt``).

For each name:

* not imported yet in this process: the package (or module) is imported from
  this FMU's folder with importlib, every submodule of it at once, so that it
  never needs the folder again (a host such as ``fmpy.simulate_fmu`` deletes the
  extracted folder when the run ends, while the modules stay imported for the
  next FMU); sys.path is not touched, so no folder of an FMU is left on it to be
  recreated by someone else and imported from later;
* imported already (by an FMU before, or by the host from its own install):
  used if it is the same code as this FMU's copy (SHA-256 over its .py files,
  :func:`digest`, the same as ``mastsway_fmi._digest``), refused otherwise, with
  a message naming both copies; a copy whose folder is gone and whose digest
  was not recorded when it was loaded cannot be compared and is refused. A name
  in :data:`HOSTS_COPY` (pythonfmu, whose slave API does not change between
  the versions that build these FMUs) uses the host's copy as it is.

Only the standard library is used: nothing of the FMU can be imported before
this has run.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import pkgutil
import sys
import threading
import types

#: Names whose copy in the host is used as it is (not compared).
HOSTS_COPY = ("pythonfmu",)
#: The attribute a module this loader imported carries: its digest, so that a later FMU
#: can compare with it after the folder it came from is gone.
DIGEST_ATTRIBUTE = "__mastsway_digest__"


def _shared() -> types.ModuleType:
    """What every FMU's loader in this process shares (each runs as a private module of
    its own): one lock, so that two threads instantiating FMUs at once never see a
    package half imported, and the digests of the folders already read."""
    holder = types.ModuleType("_mastsway_bundle_shared")
    holder.lock = threading.RLock()  # type: ignore[attr-defined]
    holder.digests = {}  # type: ignore[attr-defined]
    return sys.modules.setdefault(holder.__name__, holder)  # atomic: the first one stays


def digest(path: str) -> str:
    """SHA-256 over a module file, or over every .py file of a package folder (their
    paths relative to it and their bytes, in sorted order; ``__pycache__`` left out).
    Read once per folder and process."""
    key = os.path.realpath(path)
    known = _shared().digests
    if key not in known:
        known[key] = _digest_files(key)
    return known[key]


def _digest_files(key: str) -> str:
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
    return h.hexdigest()


def _source(resources: str, name: str) -> tuple[str, bool]:
    """(path of ``name`` in ``resources``: its package folder or module file, whether
    it is a package)."""
    folder = os.path.join(resources, name)
    if os.path.isfile(os.path.join(folder, "__init__.py")):
        return folder, True
    return folder + ".py", False


def _loaded_copy(module) -> tuple[str | None, str | None]:
    """(where an imported ``module`` came from, its digest if it can be had)."""
    where = getattr(module, "__file__", None)
    if where is not None and os.path.basename(where) == "__init__.py":
        where = os.path.dirname(where)
    recorded = getattr(module, DIGEST_ATTRIBUTE, None)
    if recorded is not None:
        return where, recorded
    if where is not None and os.path.exists(where):
        return where, digest(where)
    return where, None


def _check_same(name: str, module, path: str, ours: str) -> None:
    """Refuse an imported copy of ``name`` that is not the code this FMU bundles."""
    where, theirs = _loaded_copy(module)
    if theirs is None:
        raise RuntimeError(
            f"this Python process runs a {name} from {where}, which is gone, so it cannot be "
            "compared with the one this FMU bundles: run the FMU in its own process"
        )
    if theirs != ours:
        raise RuntimeError(
            f"this FMU bundles its own {name} ({ours[:12]}), but this Python process already "
            f"runs another one from {where} ({theirs[:12]}), which it would use instead: run "
            "the FMU in its own process, or with the mastsway it was built from"
        )


def _import_whole(name: str, path: str, package: bool, ours: str):
    """Import ``name`` from ``path`` and, for a package, every submodule of it (a
    package's ``__main__`` is never run); on any error, nothing of it stays imported."""
    location = os.path.join(path, "__init__.py") if package else path
    spec = importlib.util.spec_from_file_location(
        name, location, submodule_search_locations=[path] if package else None
    )
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {name} from {location}")
    module = importlib.util.module_from_spec(spec)
    setattr(module, DIGEST_ATTRIBUTE, ours)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
        if package:
            for info in sorted(pkgutil.walk_packages([path], name + "."), key=lambda i: i.name):
                if info.name.rsplit(".", 1)[-1] != "__main__":
                    importlib.import_module(info.name)
            # everything is imported: nothing is to be looked up later in a folder that
            # may be gone (and made again by someone else)
            module.__path__ = []
    except BaseException:
        for loaded in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
            del sys.modules[loaded]
        raise
    return module


def _ensure(resources: str, name: str):
    path, package = _source(resources, name)
    ours = digest(path)
    module = sys.modules.get(name)
    if module is None:
        return _import_whole(name, path, package, ours)
    if name not in HOSTS_COPY:
        _check_same(name, module, path, ours)
    return module


def _names(resources: str) -> list[str]:
    with open(os.path.join(resources, "mastsway_bundle.txt"), encoding="utf-8") as f:
        return [line.strip() for line in f if line.strip()]


def load(resources: str, slave_module: str):
    """Import this FMU's bundled packages and its slave's module (see the module
    docstring); returns the slave's module."""
    with _shared().lock:
        for name in _names(resources):
            _ensure(resources, name)
        return _ensure(resources, slave_module)
