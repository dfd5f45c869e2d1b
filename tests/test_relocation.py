"""The FMUs run away from the machine's build: copied out of the build tree,
with the build's virtual environment gone, in other Pythons and hosts.

The FMUs (and one SSP archive, which embeds them) are copied to a new
folder, and the test session's own environment (``sys.prefix``, the build's
``.venv`` that ``resources/mastsway_python.txt`` names) is renamed for the
duration of those runs and renamed back afterwards (also on SIGTERM; if the
process is killed outright, ``make`` renames it back). The FMU runtime must
then find another Python (fmu_src/fmi_runtime/README.md):

* fmpy under CPython 3.10, 3.12 and 3.13 in environments that hold only
  numpy, scipy and fmpy (tests/host_pythons.py): all five FMUs, the host's
  own interpreter;
* the C host (tests/hosts/fmi2_c_host.c) and the ``ecos`` program, with
  ``MASTSWAY_FMU_PYTHON`` naming the 3.12 environment (the C host also the
  3.10 one), and with it unset and the 3.13 environment's ``python3`` first
  on ``PATH``;
* with no usable Python, instantiation fails with one message that lists
  every candidate and why it was refused.

Reference: the same runs with the build's environment before it is renamed
(fmpy in this process; the C host and ecos with the recorded environment).
Tolerance 1e-12 m on every output in metres (issue 13). The runtime does
no arithmetic; the environments hold other numpy and scipy releases than the
build's, whose LAPACK rounds differently: the lumped models agree to 3e-17 m,
the continuous plant (a modal basis from an eigendecomposition) to about
8e-13 m in 2 s (measured with numpy 2.5/scipy 1.18 against 2.4/1.17). Other
outputs (forces, accelerations, which amplify those last bits) within 1e-9
of their largest magnitude (measured: 2e-11).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import zipfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from cosim.engines import ecos_path
from cosim.ssp import find_ssd, write_all
from cosim.tbb_runtime import tbb_library

from host_pythons import find_interpreter, host_venv
from test_ecos_cli import copy_ecos_program
from test_foreign_host import c_host  # noqa: F401  (fixture)

HERE = Path(__file__).parent
FMPY_HOST = HERE / "hosts" / "fmpy_host.py"
VERSIONS = ("3.10", "3.12", "3.13")
STEPS, STEP_SIZE = 2000, 1e-3           # 2 s of every FMU in fmpy
C_STEPS, C_INPUT = 1000, 0.5             # LumpedPlant, drive_acceleration in m/s2
ECOS_ARCHIVE, ECOS_SET, ECOS_STOP = "dashpot", "h300in_load750lb", "3"
TOLERANCE = 1e-12                        # m
RELATIVE = 1e-9                          # of an output's largest magnitude (forces, accelerations)

# Long (three fresh environments of other Pythons) and exclusive: it hides the build's
# .venv, which every other test process of the run is using.
pytestmark = [pytest.mark.long, pytest.mark.exclusive]


def _load_fmpy_host():
    import importlib.util
    spec = importlib.util.spec_from_file_location("fmpy_host", FMPY_HOST)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@contextmanager
def hidden(folder: Path):
    """``folder`` renamed to ``<folder>.hidden-by-test`` inside the block."""
    away = folder.with_name(folder.name + ".hidden-by-test")
    assert not away.exists(), f"{away} exists: restore it to {folder} first"

    def on_term(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, on_term)
    folder.rename(away)
    try:
        yield away
    finally:
        away.rename(folder)
        signal.signal(signal.SIGTERM, previous)


@pytest.fixture(scope="module")
def host_pythons():
    pythons = {}
    for version in VERSIONS:
        base = find_interpreter(version)
        if base is None:
            pytest.skip(f"no CPython {version} on this machine (python{version} on PATH or "
                        "pyenv's versions/)")
        pythons[version] = host_venv(version, base)
    return pythons


def c_host_run(host, binary: Path, resources: Path, env: dict, out_vr: int, in_vr: int):
    guid = (resources / "mastsway_guid.txt").read_text().strip()
    return subprocess.run([str(host), str(binary), resources.as_uri(), str(C_STEPS),
                           repr(STEP_SIZE), str(in_vr), repr(C_INPUT), str(out_vr), guid,
                           "every"],
                          capture_output=True, text=True, env=env, timeout=300)


def c_host_trace(done) -> np.ndarray:
    assert done.returncode == 0, done.stdout + done.stderr
    return np.array([float(line.split()[2]) for line in done.stdout.splitlines()
                     if line.startswith("step ")])


def ecos_run(program: Path, archive: Path, folder: Path, env: dict):
    folder.mkdir()
    env = {**env, "MASTSWAY_FMU_TRACE": str(folder / "trace")}
    return subprocess.run([str(program), "simulate", "--path", str(archive), "--stopTime",
                           ECOS_STOP, "--stepSize", repr(STEP_SIZE), "--parameterSet", ECOS_SET,
                           "-l", "warn"], cwd=folder, env=env, capture_output=True, text=True,
                          timeout=600)


def ecos_deflection(done, folder: Path) -> np.ndarray:
    assert done.returncode == 0, done.stdout + done.stderr
    (trace_file,) = (folder / "trace").glob("*LumpedPlant*.csv")
    with trace_file.open() as f:
        rows = list(csv.reader(f))
    column = rows[0].index("deflection")
    return np.array([float(r[column]) for r in rows[1:]])


@pytest.fixture(scope="module")
def runs(build_dir, fmu_paths, host_pythons, c_host, tmp_path_factory):  # noqa: F811
    """Every run, the references before the environment is hidden."""
    venv = Path(sys.prefix)
    if venv == Path(sys.base_prefix):
        pytest.skip("the tests do not run in a virtual environment: no build environment to "
                    "hide (make test runs them in .venv)")
    recorded = zipfile.ZipFile(fmu_paths["LumpedPlant"]).read(
        "resources/mastsway_python.txt").decode().strip()
    assert Path(recorded).is_relative_to(venv), (recorded, venv)

    away = tmp_path_factory.mktemp("elsewhere")
    for fmu in fmu_paths.values():
        shutil.copy(fmu, away / fmu.name)
    archives = {p.stem: p for p in write_all(build_dir)}
    archive = shutil.copy(archives[ECOS_ARCHIVE], away / f"{ECOS_ARCHIVE}.ssp")
    # ecos reads only SystemStructure.ssd: the point's SSD goes there in an
    # unpacked copy of the copied archive (cosim/README_ssp.md).
    archive = ecos_path(archive, find_ssd(archive, None, ECOS_SET), away / ECOS_ARCHIVE)
    plant = away / "LumpedPlant"
    zipfile.ZipFile(away / "LumpedPlant.fmu").extractall(plant)
    binary = plant / "binaries" / "linux64" / "LumpedPlant.so"
    from cosim.fmu import FmuComponent
    with FmuComponent.load(away / "LumpedPlant.fmu", "md") as probe:
        in_vr = probe.variable("drive_acceleration").valueReference
        out_vr = probe.variable("deflection").valueReference
    # What the hidden environment held for ecos: its program and TBB.
    tools = tmp_path_factory.mktemp("tools")
    ecos = copy_ecos_program(tools)
    tbb = tbb_library()
    lib_path = {}
    if tbb is not None:
        shutil.copy(tbb, tools / tbb.name)
        lib_path = {"LD_LIBRARY_PATH": str(tools)}
    # A python3 without numpy, for the case where nothing fits.
    bare = tmp_path_factory.mktemp("bare")
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(bare / "venv")],
                   check=True)
    (bare / "bin").mkdir()
    launcher = bare / "bin" / "python3"  # a script: a symlink would leave the venv
    launcher.write_text(f'#!/bin/sh\nexec "{bare}/venv/bin/python3" "$@"\n')
    launcher.chmod(0o755)

    fmpy_host = _load_fmpy_host()
    base_env = {"PATH": "/usr/bin:/bin", **lib_path}
    result = {
        "reference_fmpy": {name: fmpy_host.run(str(away / f"{name}.fmu"), STEPS, STEP_SIZE)
                           for name in fmu_paths},
        "reference_c_host": c_host_run(c_host, binary, plant / "resources", base_env,
                                       out_vr, in_vr),
    }
    result["reference_ecos"] = ecos_run(ecos, archive, away / "ecos_reference", base_env)

    py312, py313 = host_pythons["3.12"], host_pythons["3.13"]
    with_env = {**base_env, "MASTSWAY_FMU_PYTHON": str(py312)}
    on_path = {**base_env, "PATH": f"{py313.parent}:/usr/bin:/bin"}
    nothing = {**base_env, "PATH": f"{bare / 'bin'}:/usr/bin:/bin",
               "MASTSWAY_FMU_PYTHON": str(away / "no" / "python")}
    with hidden(venv):
        assert not Path(recorded).exists()
        for version, python in host_pythons.items():
            result[f"fmpy_{version}"] = {
                name: subprocess.run([str(python), str(FMPY_HOST), str(away / f"{name}.fmu"),
                                      str(STEPS), repr(STEP_SIZE)], capture_output=True,
                                     text=True, env=base_env, timeout=600)
                for name in fmu_paths}
        result["c_host_env"] = c_host_run(c_host, binary, plant / "resources", with_env,
                                          out_vr, in_vr)
        result["c_host_env_3.10"] = c_host_run(
            c_host, binary, plant / "resources",
            {**base_env, "MASTSWAY_FMU_PYTHON": str(host_pythons["3.10"])}, out_vr, in_vr)
        result["c_host_path"] = c_host_run(c_host, binary, plant / "resources", on_path,
                                           out_vr, in_vr)
        result["c_host_nothing"] = c_host_run(c_host, binary, plant / "resources", nothing,
                                              out_vr, in_vr)
        result["ecos_env"] = ecos_run(ecos, archive, away / "ecos_env", with_env)
        result["ecos_path"] = ecos_run(ecos, archive, away / "ecos_path", on_path)
    result.update(away=away, recorded=recorded, venv=venv, py312=py312, py313=py313,
                  bare=bare)
    return result


def length_columns(reference: dict) -> list[int]:
    return [i for i, unit in enumerate(reference["units"]) if unit == "m"]


@pytest.mark.parametrize("version", VERSIONS)
def test_every_fmu_runs_in_fmpy_under_another_python(runs, version):
    for name, done in runs[f"fmpy_{version}"].items():
        assert done.returncode == 0, f"{name} under {version}:\n{done.stdout}{done.stderr}"
        got = json.loads(done.stdout)
        ref = runs["reference_fmpy"][name]
        assert got["names"] == ref["names"]
        values, expected = np.array(got["values"]), np.array(ref["values"])
        assert values.shape == expected.shape == (STEPS, len(ref["names"]))
        error = np.max(np.abs(values - expected), axis=0)
        scale = np.max(np.abs(expected), axis=0)
        lengths = length_columns(ref)
        assert np.all(error[lengths] <= TOLERANCE), name
        # Every other output as well, relative to its own range.
        assert np.all(error <= RELATIVE * scale), name


def test_the_plant_moves_in_the_reference(runs):
    # Not a trivial comparison: the driven plant deflects by millimetres.
    ref = runs["reference_fmpy"]["LumpedPlant"]
    deflection = np.array(ref["values"])[:, ref["names"].index("deflection")]
    assert np.max(np.abs(deflection)) > 1e-4


@pytest.mark.parametrize("case", ["c_host_env", "c_host_env_3.10", "c_host_path"])
def test_c_host_finds_another_python(runs, case):
    expected = c_host_trace(runs["reference_c_host"])
    got = c_host_trace(runs[case])
    assert got.shape == expected.shape == (C_STEPS,)
    assert np.max(np.abs(got - expected)) <= TOLERANCE
    assert np.max(np.abs(expected)) > 1e-3


def test_c_host_says_which_python_it_took_after_a_refusal(runs):
    # Found on PATH after the recorded environment was refused: a warning
    # (logged whatever the logging flag) names both.
    (line,) = [x for x in runs["c_host_path"].stdout.splitlines() if "started Python" in x]
    assert line.startswith("log [1] ")  # fmi2Warning
    assert f"started Python 3.13." in line
    assert f"({runs['py313'].parent}/python3, " in line
    assert "from python3 on PATH; refused before it:" in line
    assert f"'{runs['recorded']}': does not exist or is not executable" in line
    # MASTSWAY_FMU_PYTHON fits: nothing refused, nothing to warn about.
    assert "started Python" not in runs["c_host_env"].stdout
    assert "log [" not in runs["c_host_env"].stdout


@pytest.mark.parametrize("case", ["ecos_env", "ecos_path"])
def test_ecos_program_finds_another_python(runs, case):
    away = runs["away"]
    expected = ecos_deflection(runs["reference_ecos"], away / "ecos_reference")
    got = ecos_deflection(runs[case], away / case)
    assert got.shape == expected.shape == (int(float(ECOS_STOP) / STEP_SIZE),)
    assert np.max(np.abs(got - expected)) <= TOLERANCE
    assert np.max(np.abs(expected)) > 1e-3


def test_no_usable_python_lists_every_candidate(runs):
    done = runs["c_host_nothing"]
    assert done.returncode == 1
    assert "instantiate failed" in done.stdout
    (message,) = [line for line in done.stdout.splitlines() if "no usable Python" in line]
    assert message.startswith("log [3] ")  # fmi2Error
    away, bare = runs["away"], runs["bare"]
    assert f"[1] MASTSWAY_FMU_PYTHON '{away / 'no' / 'python'}': does not exist" in message
    assert (f"[2] the recorded environment (resources/mastsway_python.txt) "
            f"'{runs['recorded']}': does not exist") in message
    assert f"[3] python3 on PATH '{bare / 'bin' / 'python3'}': no numpy (" in message
    assert "no scipy (" in message
    assert "Set MASTSWAY_FMU_PYTHON" in message
