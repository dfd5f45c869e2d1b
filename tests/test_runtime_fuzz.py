"""The FMI runtime under random call sequences, built with AddressSanitizer and UBSan.

tests/hosts/fmi2_fuzz.c is compiled together with the runtime's sources
(fmu_src/fmi_runtime) and the FMU's own native step (``FmuSource.native``, as
fmubuild links each FMU's binary) with ``-fsanitize=address,undefined
-fno-sanitize-recover=all``: any out-of-bounds access, use after free, double
free or undefined behaviour in the runtime or the native step aborts the
program with a report.
Each sequence instantiates an FMU (sometimes wrongly) and makes random calls
with random arguments: bad value references, NaN and infinities, steps that
jump backwards or forwards, states that are bogus, freed twice or
deserialized from garbage, calls on a freed or a bogus instance (issue 23,
item 10); and the sequences that found issue 31's: a string set from the
pointer a get of it returned (the Operator's ``manoeuvre_table``: the set freed
the kept copy, then read it), a state taken and set in initialization mode,
and a deserialized state set, then a step that jumps from where it put the
FMU (which must be refused: the harness exits 4 otherwise). Reference: none
needed; the claim is zero sanitizer reports, every status one of FMI's, and
the program ending normally.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmpy import read_model_description

from fmubuild import FMU_SOURCES, RUNTIME_DIR, RUNTIME_SOURCES

HARNESS = Path(__file__).parent / "hosts" / "fmi2_fuzz.c"
#: Fuzzed in make test: every FMU with a native step (the sensors' too: a step of 1e300 s,
#: which the harness makes, is refused, no longer looped on for ever), and the first one
#: without, if any is left (the runtime alone); in make test-long those with the most C of
#: their own (the plant's, the dashpot's, the operator's native step) at full size.
QUICK = ([s.model_identifier for s in FMU_SOURCES if s.native] +
         [s.model_identifier for s in FMU_SOURCES if not s.native][:1])
LONG = ["LumpedPlant", "Dashpot", "Operator"]
CASES = ([pytest.param(m, 300, id=f"{m}-quick-300") for m in QUICK] +
         [pytest.param(m, 10_000, id=f"{m}-long-10000", marks=pytest.mark.long) for m in LONG])


@pytest.fixture(scope="module")
def fuzzers(tmp_path_factory) -> dict[str, Path]:
    """A fuzzer for every FMU (the layout builds for each): the harness with the runtime
    and the FMU's own native step (``fmubuild.FmuSource.native``), linked as fmubuild
    links that FMU's binary; every source compiled once."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    assert compiler, "a C compiler is required (the FMU build needs one too)"
    folder = tmp_path_factory.mktemp("fuzz")
    flags = [compiler, "-std=c11", "-D_GNU_SOURCE", "-O1", "-g", "-fno-omit-frame-pointer",
             "-fsanitize=address,undefined", "-fno-sanitize-recover=all", f"-I{RUNTIME_DIR}"]
    objects: dict[Path, Path] = {}

    def object_of(source: Path) -> Path:
        if source not in objects:
            objects[source] = folder / f"{len(objects)}_{source.stem}.o"
            subprocess.run([*flags, "-c", str(source), "-o", str(objects[source])], check=True)
        return objects[source]

    common = [object_of(HARNESS), *map(object_of, RUNTIME_SOURCES)]
    exes = {}
    for source in FMU_SOURCES:
        exe = exes[source.model_identifier] = folder / f"fmi2_fuzz_{source.model_identifier}"
        subprocess.run([*flags, *map(str, common), *(str(object_of(p)) for p in source.native),
                        "-o", str(exe), "-ldl", "-lpthread", "-lm"], check=True)
    return exes


@pytest.mark.parametrize(("model", "sequences"), CASES)
def test_random_call_sequences_give_no_sanitizer_report(fuzzers, fmu_paths, tmp_path, model,
                                                        sequences):
    unzip = tmp_path / model
    zipfile.ZipFile(fmu_paths[model]).extractall(unzip)
    md = read_model_description(str(fmu_paths[model]))
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
           "MASTSWAY_FMU_PYTHON": sys.executable,
           # Python's interpreter keeps its objects at exit by design: not a leak of ours
           "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:exitcode=23",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1:exitcode=24"}
    done = subprocess.run([str(fuzzers[model]), (unzip / "resources").as_uri(), md.guid,
                           str(sequences), "2026", str(len(md.modelVariables))],
                          capture_output=True, text=True, env=env, timeout=3600)
    report = done.stderr[-3000:]
    assert done.returncode == 0, report
    assert "runtime error" not in done.stderr and "AddressSanitizer" not in done.stderr, report
    words = done.stdout.split()
    assert words[:2] == ["sequences", str(sequences)]
    ok, error = int(words[5]), int(words[8])
    assert ok > 0 and error > 0  # the sequences reached valid calls and refused ones
