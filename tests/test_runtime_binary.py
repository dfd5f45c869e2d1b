"""The FMU binary runs on any x86-64 Linux of the manylinux2014 baseline.

Read with binutils' ``readelf`` from every built FMU's
``binaries/linux64/<modelIdentifier>.so``:

* no ``NEEDED`` libpython (it is loaded at instantiation, whichever Python
  is found: fmu_src/fmi_runtime/README.md) and nothing but glibc's own
  libraries;
* no ``RUNPATH`` or ``RPATH`` (no path of the build machine);
* no symbol version above ``GLIBC_2.17`` (manylinux2014's glibc);
* only the fmi2 functions exported, and only the FMU's own native step inside
  (``FmuSource.native``: the Accelerometer's binary holds no dashpot code).

And the runtime knows no model (issue 34): the sources of fmu_src/fmi_runtime/
name no model identifier, model folder or kernel method of a slave; a model's
native step lives beside its slave (fmu_src/fmi_runtime/native_model.h).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmubuild import FMU_SOURCES, RUNTIME_DIR, SRC

GLIBC_BASELINE = (2, 17)
GLIBC_LIBRARIES = {"libc.so.6", "libdl.so.2", "libpthread.so.0", "libm.so.6"}


def readelf(*args: str) -> str:
    tool = shutil.which("readelf")
    assert tool, "readelf (binutils, installed with the C compiler) is required"
    return subprocess.run([tool, "--wide", *args], capture_output=True, text=True,
                          check=True).stdout


@pytest.fixture(scope="module")
def binaries(fmu_paths, tmp_path_factory):
    folder = tmp_path_factory.mktemp("binaries")
    paths = {}
    for name, fmu in fmu_paths.items():
        target = folder / f"{name}.so"
        target.write_bytes(zipfile.ZipFile(fmu).read(f"binaries/linux64/{name}.so"))
        paths[name] = target
    assert len(paths) == len(FMU_SOURCES)
    return paths


def test_needs_no_libpython_and_no_search_path(binaries):
    for name, binary in binaries.items():
        dynamic = readelf("--dynamic", str(binary))
        needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", dynamic))
        assert needed, f"{name}: no dynamic section read"
        assert not any("python" in lib for lib in needed), (name, needed)
        assert needed <= GLIBC_LIBRARIES, (name, needed)
        assert "(RUNPATH)" not in dynamic and "(RPATH)" not in dynamic, name


def test_no_symbol_version_above_glibc_2_17(binaries):
    for name, binary in binaries.items():
        versions = readelf("--version-info", str(binary))
        required = {tuple(int(x) for x in v.split("."))
                    for v in re.findall(r"Name: GLIBC_([0-9.]+)", versions)}
        assert required, f"{name}: no GLIBC version requirement read"
        assert max(required) <= GLIBC_BASELINE, (name, sorted(required))
        # The same from the symbols themselves.
        symbols = readelf("--dyn-syms", str(binary))
        for version in re.findall(r"@GLIBC_([0-9.]+)", symbols):
            assert tuple(int(x) for x in version.split(".")) <= GLIBC_BASELINE, (name, version)


def test_exports_the_fmi_functions_and_no_python_symbol(binaries):
    symbols = readelf("--dyn-syms", str(binaries["LumpedPlant"]))
    defined = set(re.findall(r"\sFUNC\s+GLOBAL\s+DEFAULT\s+\d+\s+(\w+)", symbols))
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2GetReal", "fmi2FreeInstance"} <= defined
    undefined = set(re.findall(r"\sUND\s+(\w+)", symbols))
    assert not [s for s in undefined if s.startswith(("Py", "_Py"))], undefined


def kernel_methods(source) -> set[str]:
    """The slave methods a native step's C asks for (its table's ``.method``)."""
    return {m for path in source.native
            for m in re.findall(r'\.method\s*=\s*"(\w+)"', path.read_text())}


def test_exports_only_the_fmi_functions_and_holds_only_its_own_native_step(binaries):
    every = set().union(*(kernel_methods(s) for s in FMU_SOURCES))
    assert every >= {"_linear_kernel", "_lag_kernel", "_clock_kernel"}, every
    for source in FMU_SOURCES:
        name = source.model_identifier
        symbols = readelf("--dyn-syms", str(binaries[name]))
        # defined (a section number, not UND), global or weak
        exported = set(re.findall(r"\s(?:GLOBAL|WEAK)\s+\w+\s+\d+\s+(\w+)", symbols))
        # nothing of a model (its table, its functions) nor the runtime's helpers
        assert exported and all(s.startswith("fmi2") for s in exported), (name, exported)
        # the kernel methods it asks for: its own model's, no other's
        data = binaries[name].read_bytes()
        inside = {m for m in every if m.encode() + b"\0" in data}
        assert inside == kernel_methods(source), (name, inside)


def _model_words() -> set[str]:
    """What would name a model: identifiers, their words, folders, kernel methods."""
    words = set()
    for source in FMU_SOURCES:
        identifier = source.model_identifier
        words |= {identifier, source.script.parent.name, source.script.stem,
                  re.sub(r"(?<!^)(?=[A-Z])", " ", identifier)}
        words |= kernel_methods(source)
    # and any kernel method a slave or the shared glue defines
    for script in [*SRC.glob("*/mastsway_*.py"), *SRC.glob("mastsway_fmi/*.py")]:
        words |= set(re.findall(r"def (_\w*kernel)\(", script.read_text()))
    return {w.lower() for w in words}


def test_the_runtime_knows_no_model():
    words = _model_words()
    assert {"dashpot", "_lag_kernel", "proof mass actuator", "sway_observer"} <= words, words
    sources = sorted([*RUNTIME_DIR.glob("*.c"), *RUNTIME_DIR.glob("*.h")])
    assert {p.name for p in sources} >= {"mastsway_fmi2.c", "native_model.h"}
    named = [(p.name, w) for p in sources for w in words if w in p.read_text().lower()]
    assert not named, named
    # and every model's native C is beside its slave (or the glue it mirrors), not here
    for source in FMU_SOURCES:
        for path in source.native:
            assert path.parent in (source.script.parent, SRC / "mastsway_fmi"), path
            assert Path(path).is_file() and "mastsway_native_step" in path.read_text(), path
