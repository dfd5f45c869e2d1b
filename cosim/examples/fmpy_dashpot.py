"""The plant and the recommended controller with fmpy's own API, no project code.

    python cosim/examples/fmpy_dashpot.py [BUILD_DIR]

Runs build/LumpedPlant.fmu, Operator.fmu and Dashpot.fmu for 15 s at 1 ms in
plain Gauss-Seidel (plant, operator, controller), at 250 in / 1000 lb with a
100 ms drive, and prints the tip deflection every second. Every parameter the
scenario sets (``cosim run --variant dashpot_scheduled --fork-height 250in
--payload 1000lb --drive-lag 100ms --zero-order-hold``) is set here by hand.
"""

import sys
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

build = Path(sys.argv[1] if len(sys.argv) > 1 else "build")
h, load = 250 * 0.0254, 1000 * 0.45359  # m, kg (the seed's factor for the pound)
parameters = {
    "plant": {"mast_parameter_source": 2, "fork_height": h, "payload_mass": load},
    "operator": {"vehicle_mass": 1814.36 + load + 608.50592 + 346.99635},
    "controller": {
        "gain_source": 1,
        "force_limit_source": 1,
        "acceleration_limit": 0.5,
        "design_lag_time_constant": 0.08,
        "lag_time_constant": 0.1,
        "fork_height": h,
        "payload_mass": load,
    },
}
models = {"plant": "LumpedPlant", "operator": "Operator", "controller": "Dashpot"}
wires = [
    ("operator.drive_acceleration", "plant.drive_acceleration"),  # source -> target
    ("operator.drive_force", "plant.drive_force"),
    ("plant.tractor_velocity", "controller.tractor_velocity"),
    ("plant.tip_velocity", "controller.tip_velocity"),
    ("controller.tractor_control_force", "plant.tractor_control_force"),
]
fmus, refs = {}, {}
for name, model in models.items():
    path = str(build / f"{model}.fmu")
    md = read_model_description(path)
    refs[name] = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0, stopTime=15.0)
    fmu.enterInitializationMode()
    for key, value in parameters.get(name, {}).items():
        vr, kind = refs[name][key]
        (fmu.setInteger if kind == "Integer" else fmu.setReal)([vr], [value])
    fmu.exitInitializationMode()
    fmus[name] = fmu


def ref(end):
    instance, variable = end.split(".")
    return instance, refs[instance][variable][0]


def feed(target):  # set target's inputs from its sources' latest outputs
    for source, sink in wires:
        (src, out), (dst, inp) = ref(source), ref(sink)
        if dst == target:
            fmus[dst].setReal([inp], fmus[src].getReal([out]))


for name in models:  # consistent initial outputs, in the stepping order
    feed(name)
step, deflection = 1e-3, refs["plant"]["deflection"][0]
for k in range(15000):
    for name in models:  # Gauss-Seidel: the plant first, then the others read its new outputs
        feed(name)
        fmus[name].doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
    if (k + 1) % 1000 == 0:
        y = fmus["plant"].getReal([deflection])[0]
        print(f"t = {(k + 1) * step:5.2f} s  deflection = {y!r} m")
for fmu in fmus.values():
    fmu.terminate()
    fmu.freeInstance()
