"""The FMU binary runs on any x86-64 Linux of the manylinux2014 baseline.

Read with binutils' ``readelf`` from every built FMU's
``binaries/linux64/<modelIdentifier>.so``:

* no ``NEEDED`` libpython (it is loaded at instantiation, whichever Python
  is found: fmu_src/fmi_runtime/README.md) and nothing but glibc's own
  libraries;
* no ``RUNPATH`` or ``RPATH`` (no path of the build machine);
* no symbol version above ``GLIBC_2.17`` (manylinux2014's glibc).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile

import pytest

from fmubuild import FMU_SOURCES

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
