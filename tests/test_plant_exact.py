"""The plant FMU, driven by the operator FMU through the fmpy master, equals
the exact solution of the same linear model.

Reference: python-control step responses superposed at the manoeuvre's
switching times (tests/references.py), built from M, C, K in absolute
coordinates (force mode) or the base-excitation equation (acceleration mode)
rather than from the FMU's relative-coordinate matrices.

Tolerance 1e-9 m (the issue's figure): the ZOH integration is exact for the
piecewise-constant command switching on the grid, so what remains is
rounding, about 1e-15 m per step over 2e4 steps, against a deflection of
about 0.09 m.
"""

import numpy as np
import pytest

import control

from cosim.fmu import FmuComponent
from cosim.scenarios import run_open_loop
from mastsway.lumped import DriveMode, LumpedMast
from mastsway.parameters import TruckParameters
from references import base_excited_deflection_system, manoeuvre_deflection

MAST = LumpedMast.from_truck(TruckParameters())


@pytest.mark.parametrize("step_size", [1e-3, 1e-2])
@pytest.mark.parametrize("drive_mode", [DriveMode.FORCE, DriveMode.ACCELERATION])
def test_deflection_equals_exact_solution(build_dir, step_size, drive_mode):
    run = run_open_loop(step_size=step_size, stop_time=20.0, drive_mode=drive_mode,
                        build_dir=build_dir)
    t = run.result.time
    assert t[-1] == pytest.approx(20.0, abs=1e-12)
    assert len(t) == round(20.0 / step_size) + 1
    reference = manoeuvre_deflection(MAST, drive_mode.name.lower(), t)
    error = np.max(np.abs(run.result["plant.deflection"] - reference))
    print(f"{drive_mode.name} h={step_size:g}: max |error| {error:.2e} m")
    assert error < 1e-9, f"max deflection error {error:.3e} m"
    # The comparison is not vacuous: the deflection is tens of millimetres.
    assert np.max(np.abs(reference)) > 0.05


def test_variable_step_sizes_are_exact(build_dir):
    """The plant called directly with unequal steps still lands on the exact solution."""
    times = np.concatenate([[0.0], np.cumsum(np.tile([1e-3, 4e-3, 2.5e-2], 100))])
    # Constant acceleration 0.5 m/s^2 from t = 0: the response is 0.5 s(t).
    with FmuComponent.load(build_dir / "LumpedPlant.fmu", "plant") as plant:
        plant.initialize(0.0, None, {"drive_mode": int(DriveMode.ACCELERATION)})
        plant.set("drive_acceleration", 0.5)
        y = [plant.get("deflection")]
        for t0, t1 in zip(times[:-1], times[1:]):
            plant.do_step(t0, t1 - t0)
            y.append(plant.get("deflection"))
    system = base_excited_deflection_system(MAST)
    # A two-point grid [0, t] is evenly spaced, so python-control gives s(t) exactly.
    reference = [0.5 * float(np.asarray(control.step_response(system, T=[0.0, t]).outputs
                                        ).reshape(-1)[-1]) if t > 0 else 0.0 for t in times]
    error = np.max(np.abs(np.array(y) - reference))
    assert error < 1e-9, f"max deflection error {error:.3e} m"
