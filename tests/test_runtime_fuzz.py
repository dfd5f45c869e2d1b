"""The FMI runtime under random call sequences, built with AddressSanitizer and UBSan.

tests/hosts/fmi2_fuzz.c is compiled together with the runtime's sources
(fmu_src/fmi_runtime) with ``-fsanitize=address,undefined
-fno-sanitize-recover=all``: any out-of-bounds access, use after free, double
free or undefined behaviour in the runtime aborts the program with a report.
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

from tiers import sizes

REPO = Path(__file__).resolve().parent.parent
RUNTIME = REPO / "fmu_src" / "fmi_runtime"
HARNESS = Path(__file__).parent / "hosts" / "fmi2_fuzz.c"


@pytest.fixture(scope="module")
def fuzzer(tmp_path_factory) -> Path:
    compiler = shutil.which("gcc") or shutil.which("cc")
    assert compiler, "a C compiler is required (the FMU build needs one too)"
    exe = tmp_path_factory.mktemp("fuzz") / "fmi2_fuzz"
    subprocess.run([compiler, "-std=c11", "-D_GNU_SOURCE", "-O1", "-g", "-fno-omit-frame-pointer",
                    "-fsanitize=address,undefined", "-fno-sanitize-recover=all", f"-I{RUNTIME}",
                    str(HARNESS), str(RUNTIME / "mastsway_fmi2.c"),
                    str(RUNTIME / "python_loader.c"), "-o", str(exe), "-ldl", "-lpthread", "-lm"],
                   check=True)
    return exe


@pytest.mark.parametrize("sequences", sizes(300, 10_000))
@pytest.mark.parametrize("model", ["LumpedPlant", "Dashpot", "Operator"])
def test_random_call_sequences_give_no_sanitizer_report(fuzzer, fmu_paths, tmp_path, model,
                                                        sequences):
    unzip = tmp_path / model
    zipfile.ZipFile(fmu_paths[model]).extractall(unzip)
    md = read_model_description(str(fmu_paths[model]))
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
           "MASTSWAY_FMU_PYTHON": sys.executable,
           # Python's interpreter keeps its objects at exit by design: not a leak of ours
           "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:exitcode=23",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1:exitcode=24"}
    done = subprocess.run([str(fuzzer), (unzip / "resources").as_uri(), md.guid,
                           str(sequences), "2026", str(len(md.modelVariables))],
                          capture_output=True, text=True, env=env, timeout=3600)
    report = done.stderr[-3000:]
    assert done.returncode == 0, report
    assert "runtime error" not in done.stderr and "AddressSanitizer" not in done.stderr, report
    words = done.stdout.split()
    assert words[:2] == ["sequences", str(sequences)]
    ok, error = int(words[5]), int(words[8])
    assert ok > 0 and error > 0  # the sequences reached valid calls and refused ones
