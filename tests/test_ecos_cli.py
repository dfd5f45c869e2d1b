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
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.engines import ecos_path, run_fmpy
from cosim.ssp import find_ssd
from cosim.tbb_runtime import tbb_environment
from cosim.variants import load_variant, variant_names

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
    # ecos names instances by their FMU's path: the trace file name says the plant's model.
    plant = load_variant(variant).plant_model()
    (trace_file,) = (tmp_path / "trace").glob(f"*{plant}*.csv")
    with trace_file.open() as f:
        reader = csv.reader(f)
        names = next(reader)
        trace = np.array([[float(x) for x in row] for row in reader])
    assert trace.shape[0] == n
    assert np.max(np.abs(trace[:, names.index("deflection")] - ours[1:])) < 1e-9
    assert np.max(np.abs(ours)) > 0.01


def test_cosim_ecos_runs_an_exported_archive_as_the_docs_write_it(build_dir, tmp_path):
    # `ecos simulate --path mine.ssp --parameterSet scenario` was documented, but `ecos`
    # is not on PATH, has no execute bit in the wheel and needs the tbb wheel's library;
    # and ecos's own CSV wrote the Operator's manoeuvre table unquoted, shifting every
    # later column. `python -m cosim ecos` runs the program as documented, records the
    # Real outputs only, and gets every step (ecos's t += h dropped the last one).
    archive = tmp_path / "mine.ssp"
    export = subprocess.run(
        [sys.executable, "-m", "cosim", "export", "--variant", "observer_lqg", "--fork-height",
         "250in", "--payload", "1000lb", "--manoeuvre", "double", "--stop", "3", "--build",
         str(build_dir), "--out", str(archive)], capture_output=True, text=True, timeout=600)
    assert export.returncode == 0, export.stderr
    done = subprocess.run([sys.executable, "-m", "cosim", "ecos", str(archive), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ran: ecos v") and "parameter set scenario" in done.stdout
    assert "ecos simulate --path" in done.stdout  # the command, to run again by hand
    with (tmp_path / "out" / "mine-ecos.csv").open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = np.array([[float(x) for x in row] for row in reader])  # every cell a number
    assert all(h.endswith("[REAL]") for h in header[2:]) and rows.shape == (3001, len(header))
    ours = run_fmpy(archive, "scenario", 1e-3, 3.0, ["plant.deflection"], algorithm="jacobi")
    ecos = rows[:, header.index("plant::deflection[REAL]")]
    assert np.max(np.abs(ecos - ours[:, 0])) <= 5.1e-7  # six decimals
    assert np.max(np.abs(ours)) > 1e-3


def test_cosim_ecos_refuses_what_it_cannot_run_in_one_line(archives, tmp_path):
    for extra, message in ((["--parameters", "nope"], "nope"),
                           (["--variables", "plant.nothing"], "'plant.nothing' is not a Real"),
                           (["--step", "1e-3", "--stop", "0.0015"], "not a whole number")):
        done = subprocess.run([sys.executable, "-m", "cosim", "ecos",
                               str(archives["dashpot"]), "--out", str(tmp_path), *extra],
                              capture_output=True, text=True, timeout=300)
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 1 and len(lines) == 1 and message in lines[0], done.stderr
