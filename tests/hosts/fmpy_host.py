"""Run one FMU with fmpy alone, for tests of the FMUs in other Pythons.

Needs only fmpy (and so numpy); nothing from this repository::

    python fmpy_host.py FMU STEPS STEP_SIZE > result.json

Every Real input k (in model-description order) is driven with
``A(unit) * sin(2*pi*0.5*(k + 1)*t)`` at the start of each step, A from
:data:`AMPLITUDE`; every Real output is read after each step. Prints JSON:
``{"names": [...], "units": [...], "values": [[...] per step]}``, floats
written with full precision (``repr``).
"""

from __future__ import annotations

import json
import math
import shutil
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

#: Input amplitude by unit: a moderate manoeuvre for the mast models.
AMPLITUDE = {"m": 0.01, "m/s": 0.2, "m/s2": 0.5, "N": 500.0}


def input_value(index: int, unit: str | None, t: float) -> float:
    return AMPLITUDE.get(unit or "", 0.1) * math.sin(2.0 * math.pi * 0.5 * (index + 1) * t)


def run(fmu: str, steps: int, step_size: float) -> dict:
    """Simulate ``fmu`` for ``steps`` steps; the outputs after each step."""
    md = read_model_description(fmu)
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    unzip = extract(fmu)
    try:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, instanceName="fmpy_host",
                          modelIdentifier=md.coSimulation.modelIdentifier)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        in_refs = [v.valueReference for v in inputs]
        out_refs = [v.valueReference for v in outputs]
        rows = []
        for k in range(steps):
            t = k * step_size  # start time plus step count times step size
            if in_refs:
                slave.setReal(in_refs, [input_value(i, v.unit, t) for i, v in enumerate(inputs)])
            slave.doStep(t, step_size)
            rows.append(list(slave.getReal(out_refs)))
        slave.terminate()
        slave.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return {"names": [v.name for v in outputs], "units": [v.unit for v in outputs],
            "values": rows}


if __name__ == "__main__":
    fmu_path, n_steps, h = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    json.dump(run(fmu_path, n_steps, h), sys.stdout)
