"""The FMUs run in a host that is not a Python process.

A small C program (tests/hosts/fmi2_c_host.c) loads the plant's binary with
dlopen, in a clean environment (no PYTHONPATH, no PYTHONHOME, no virtual
environment activated), and drives it. The FMI runtime must start the
Python environment the FMU was built with and find numpy and scipy there.
Reference: the same steps through fmpy in this process, bit for bit.
Other Pythons, and the FMUs away from the build: tests/test_relocation.py.
"""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.fmu import FmuComponent

HOST_SOURCE = Path(__file__).parent / "hosts" / "fmi2_c_host.c"


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    compiler = shutil.which("cc") or shutil.which("gcc")
    assert compiler, "a C compiler is required (the FMU build needs one too)"
    exe = tmp_path_factory.mktemp("host") / "fmi2_c_host"
    subprocess.run([compiler, "-O1", "-o", str(exe), str(HOST_SOURCE), "-ldl"], check=True)
    return exe


def run_in_c_host(c_host, fmu: Path, tmp_path: Path, steps: int, h: float,
                  input_name: str, value: float, output_name: str, extra_env=None,
                  recorded: str | None = None):
    """Run ``fmu`` in the C host; ``recorded`` replaces the recorded Python."""
    unzip = tmp_path / fmu.stem
    zipfile.ZipFile(fmu).extractall(unzip)
    if recorded is not None:
        (unzip / "resources" / "mastsway_python.txt").write_text(recorded + "\n")
    with FmuComponent.load(fmu, "md") as probe:
        in_vr = probe.variable(input_name).valueReference
        out_vr = probe.variable(output_name).valueReference
        guid = probe.model_description.guid
    binary = unzip / "binaries" / "linux64" / f"{fmu.stem}.so"
    env = {"PATH": "/usr/bin:/bin", **(extra_env or {})}
    return subprocess.run([str(c_host), str(binary), (unzip / "resources").as_uri(), str(steps),
                           repr(h), str(in_vr), repr(value), str(out_vr), guid],
                          capture_output=True, text=True, env=env, timeout=120)


def test_plant_runs_in_a_c_host_and_matches_fmpy(c_host, fmu_paths, tmp_path):
    done = run_in_c_host(c_host, fmu_paths["LumpedPlant"], tmp_path, 1000, 1e-3,
                         "drive_acceleration", 0.5, "deflection")
    assert done.returncode == 0, done.stdout + done.stderr
    # A step and a get on the freed instance, then a second free: fmi2Error (3), no crash.
    assert "after free 3 3" in done.stdout
    value = float(done.stdout.split("output ")[1].split()[0])
    with FmuComponent.load(fmu_paths["LumpedPlant"], "p") as plant:
        plant.initialize()
        plant.set("drive_acceleration", 0.5)
        for k in range(1000):
            plant.do_step(k * 1e-3, 1e-3)
        expected = plant.get("deflection")
    assert value == expected  # same code, same arithmetic: bit-identical
    assert abs(value) > 0.01


def test_error_reaches_the_c_host_log(c_host, fmu_paths, tmp_path):
    # A NaN input is refused at the step with fmi2Error and a message, not a crash.
    done = run_in_c_host(c_host, fmu_paths["LumpedPlant"], tmp_path, 10, 1e-3,
                         "tip_force", float("nan"), "deflection")
    assert done.returncode == 1
    assert "status 3" in done.stdout
    assert "input tip_force = nan: must be finite" in done.stdout


def test_unusable_python_is_passed_over_with_a_warning(c_host, fmu_paths, tmp_path):
    missing = tmp_path / "no" / "python"
    done = run_in_c_host(c_host, fmu_paths["LumpedPlant"], tmp_path, 10, 1e-3,
                         "drive_acceleration", 0.5, "deflection",
                         extra_env={"MASTSWAY_FMU_PYTHON": str(missing)})
    assert done.returncode == 0, done.stdout
    # The recorded environment runs; the warning names the refused candidate.
    (line,) = [x for x in done.stdout.splitlines() if "started Python" in x]
    assert line.startswith("log [1] ")  # fmi2Warning
    assert f"({sys.executable}, " in line
    assert "from the recorded environment (resources/mastsway_python.txt)" in line
    assert f"[1] MASTSWAY_FMU_PYTHON '{missing}': does not exist or is not executable" in line


def test_no_usable_python_is_one_clear_error(c_host, fmu_paths, tmp_path):
    missing = tmp_path / "no" / "python"
    empty = tmp_path / "empty"
    empty.mkdir()
    done = run_in_c_host(c_host, fmu_paths["Operator"], tmp_path, 1, 1e-3,
                         "acceleration", 0.0, "drive_force",
                         extra_env={"MASTSWAY_FMU_PYTHON": str(missing), "PATH": str(empty)},
                         recorded=str(tmp_path / "gone" / "bin" / "python"))
    assert done.returncode == 1
    assert "instantiate failed" in done.stdout
    (line,) = [x for x in done.stdout.splitlines() if "no usable Python" in x]
    assert line.startswith("log [3] c_host: fmi2Instantiate: no usable Python")  # fmi2Error
    assert f"[1] MASTSWAY_FMU_PYTHON '{missing}': does not exist" in line
    assert f"'{tmp_path / 'gone' / 'bin' / 'python'}': does not exist" in line
    assert f"[3] python3 on PATH: none on PATH '{empty}'" in line
    assert line.endswith("Set MASTSWAY_FMU_PYTHON to such a python")
