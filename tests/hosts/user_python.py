"""A user's own Python script running our FMUs with fmpy (tests/test_user_python.py).

Run by the project's venv and by an interpreter that has no ``mastsway`` (nor
pythonfmu): ``python user_python.py RESULT.json BUILD_DIR SCENARIO...``, each
scenario one of

* ``simulate:A,B,...``: ``fmpy.simulate_fmu`` of each FMU in turn, in this
  process (fmpy extracts each into a temporary folder and deletes it after);
* ``together:A,B,C``: A and B extracted, instantiated and stepped at the same
  time, A's folder deleted while both run, then B's, both stepped on, freed;
  then C instantiated and run from its own extraction;
* ``changed:A``: A with one line added to its bundled mastsway, simulated after
  the others: must be refused.

Writes {"imports": whether mastsway and pythonfmu import here, "runs": [[name,
rows], ...], "refused": [log lines], "path_before"/"path_after": sys.path}.
Only fmpy, numpy and the standard library are used.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

import fmpy
from fmpy.fmi2 import FMU2Slave
from fmpy.model_description import read_model_description

STOP, STEP = 0.3, 1e-3
#: Start values that make each FMU's outputs move (the rest start at rest).
START = {
    "LumpedPlant": {"initial_deflection": 0.05},
    "ContinuousPlant": {"initial_deflection": 0.05},
    "Dashpot": {"initial_force": 10.0},
    "ProofMassActuator": {"initial_stroke": 0.01},
    "InputShaper": {"initial_command_acceleration": 0.3},
    "SwayObserver": {"initial_bias": 0.1},
}


def simulate(build: Path, name: str, lines: list[str]) -> list:
    result = fmpy.simulate_fmu(
        str(build / f"{name}.fmu"), stop_time=STOP, step_size=STEP, output_interval=STEP,
        start_values=START.get(name, {}),
        logger=lambda *args: lines.append(str(args[-1])))
    return [list(map(float, row)) for row in result.tolist()]


def together(build: Path, names: list[str]) -> list:
    runs, slaves = [], []
    folders = [Path(tempfile.mkdtemp(prefix="user-fmu-")) for _ in names]
    try:
        for name, folder in zip(names[:2], folders):
            zipfile.ZipFile(build / f"{name}.fmu").extractall(folder)
            md = read_model_description(str(folder))
            slave = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=name)
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            for variable, value in START.get(name, {}).items():
                vr = next(v.valueReference for v in md.modelVariables if v.name == variable)
                slave.setReal([vr], [value])
            slave.exitInitializationMode()
            outputs = [v.valueReference for v in md.modelVariables
                       if v.causality == "output" and v.type == "Real"]
            slaves.append((name, slave, outputs, []))
        k = 0
        for deleted in (0, 1, None):  # A's folder deleted, then B's, while both run
            for _ in range(100):
                for _, slave, outputs, rows in slaves:
                    slave.doStep(k * STEP, STEP)
                    rows.append(list(map(float, slave.getReal(outputs))))
                k += 1
            if deleted is not None:
                shutil.rmtree(folders[deleted])
        for name, slave, _, rows in slaves:
            slave.terminate()
            slave.freeInstance()
            runs.append([name, rows])
        # a third FMU after both folders are gone: its own extraction
        runs.append([names[2], simulate(build, names[2], [])])
    finally:
        for folder in folders:
            shutil.rmtree(folder, ignore_errors=True)
    return runs


def changed(build: Path, name: str, lines: list[str]) -> None:
    folder = Path(tempfile.mkdtemp(prefix="user-fmu-changed-"))
    try:
        target = folder / f"{name}.fmu"
        with zipfile.ZipFile(build / f"{name}.fmu") as zin, \
                zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "resources/mastsway/dashpot.py":
                    data += b"\n# another build\n"
                zout.writestr(item, data)
        try:
            fmpy.simulate_fmu(str(target), stop_time=STOP, step_size=STEP,
                              logger=lambda *args: lines.append(str(args[-1])))
        except Exception:  # noqa: BLE001  fmpy: "Failed to instantiate model"
            return
        lines.append("NOT REFUSED")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    out, build, scenarios = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
    report = {"imports": {n: importlib.util.find_spec(n) is not None
                          for n in ("mastsway", "pythonfmu")},
              "path_before": list(sys.path), "runs": [], "refused": []}
    for scenario in scenarios:
        kind, _, names = scenario.partition(":")
        if kind == "simulate":
            report["runs"] += [[n, simulate(build, n, [])] for n in names.split(",")]
        elif kind == "together":
            report["runs"] += together(build, names.split(","))
        elif kind == "changed":
            changed(build, names, report["refused"])
    report["path_after"] = list(sys.path)
    out.write_text(json.dumps(report))


if __name__ == "__main__":
    main()
