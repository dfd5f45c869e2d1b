"""Every variant runs in the ``ecos`` command-line program: a C++ process with
no Python in it until our FMUs' runtime starts one.

The program ships in the ecospy wheel without its execute bit; the test
copies it and sets the bit. It runs with an empty environment (only PATH,
and LD_LIBRARY_PATH to the tbb wheel's libtbb.so.12, cosim/tbb_runtime.py):
no PYTHONPATH, PYTHONHOME or LD_PRELOAD. ecos's own CSV has six decimals
(std::to_string), a resolution of 1e-6 m, so the deflection history is also
read from the FMU's trace (MASTSWAY_FMU_TRACE, README), written with full
precision by the plant as ecos drives it, and compared within 1e-9 m.
Reference: our master with ecos's algorithm (Jacobi, zero-order hold).
"""

import csv
import importlib.util
import os
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cosim.engines import ecos_path, run_fmpy
from cosim.ssp import find_ssd
from cosim.tbb_runtime import tbb_environment
from cosim.variants import variant_names

from tiers import sizes


def copy_ecos_program(folder: Path) -> Path:
    """ecospy's ``ecos`` program, copied into ``folder`` with its execute bit."""
    (package,) = importlib.util.find_spec("ecospy").submodule_search_locations
    target = folder / "ecos"
    shutil.copy(Path(package) / "binaries" / "ecos", target)
    target.chmod(target.stat().st_mode | stat.S_IXUSR)
    return target


@pytest.fixture(scope="module")
def ecos_program(tmp_path_factory):
    return copy_ecos_program(tmp_path_factory.mktemp("ecos"))


@pytest.mark.parametrize("stop", sizes(2.5, 10, "s"))  # 2.5 s: the acceleration and its end
@pytest.mark.parametrize("variant", sorted(variant_names()))
def test_variant_runs_under_the_ecos_program(ecos_program, archives, tmp_path, variant, stop):
    n = round(stop / 1e-3)
    env = tbb_environment({"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
                           "MASTSWAY_FMU_TRACE": str(tmp_path / "trace")})
    # ecos reads only SystemStructure.ssd: the operating point's SSD goes there
    # in an unpacked copy (cosim/README_ssp.md).
    point = ecos_path(archives[variant], find_ssd(archives[variant], None, "h300in_load750lb"),
                      tmp_path / variant)  # ecos names its CSV after the folder
    done = subprocess.run(
        [str(ecos_program), "simulate", "--path", str(point), "--stopTime", str(stop),
         "--stepSize", "0.001", "--parameterSet", "h300in_load750lb", "-l", "warn"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    ours = run_fmpy(archives[variant], "h300in_load750lb", 1e-3, float(stop), ["plant.deflection"],
                    algorithm="jacobi")[:, 0]
    # ecos's CSV: every step, six decimals.
    with (tmp_path / f"{variant}.csv").open() as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader)]
        numeric = [i for i, h in enumerate(header) if not h.endswith("[STR]")]
        header = [header[i] for i in numeric]  # the Operator's manoeuvre_table is text
        rows = np.array([[float(row[i]) for i in numeric] for row in reader])
    assert rows.shape[0] == ours.shape[0] == n + 1
    assert np.allclose(rows[:, header.index("time")], np.arange(n + 1) * 1e-3, atol=1e-9)
    assert np.max(np.abs(rows[:, header.index("plant::deflection[REAL]")] - ours)) <= 5.1e-7
    # The plant's full-precision trace under ecos: after each of the n steps.
    # ecos names instances by their FMU's path: the trace file name says LumpedPlant.
    (trace_file,) = (tmp_path / "trace").glob("*LumpedPlant*.csv")
    with trace_file.open() as f:
        reader = csv.reader(f)
        names = next(reader)
        trace = np.array([[float(x) for x in row] for row in reader])
    assert trace.shape[0] == n
    assert np.max(np.abs(trace[:, names.index("deflection")] - ours[1:])) < 1e-9
    assert np.max(np.abs(ours)) > 0.01
