"""The continuous plant FMU passes the lumped plant's checks.

Reference for the exact solution: python-control on the equations of motion
M r'' + C r' + K r = f written directly from the mass, damping and stiffness
matrices of mastsway.continuous (generalized coordinates; the FMU's
state-space assembly, which eliminates the tractor in acceleration mode, is
not used). Step responses superposed at the manoeuvre's switching times, as
for the lumped plant; tolerance 1e-9 m.
"""

import control
import numpy as np
import pytest

from cosim.master import ComponentSpec, Connection, System, cosimulate
from mastsway.configure import continuous_plant_from_parameters
from mastsway.lumped import DriveMode
from mastsway.manoeuvre import Manoeuvre
from mastsway.parameters import TruckParameters
from references import step_superposition


def reference_system(mast, drive_mode):
    M, C, K = mast.matrices()
    n = M.shape[0]
    b_tip = mast._influence(np.array([mast.length]))[0][:, 0]
    out = b_tip.copy()
    out[0] -= 1.0  # deflection = u(L) - x_t
    if drive_mode is DriveMode.FORCE:
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
        B = np.concatenate([np.zeros(n), Minv[:, 0]])[:, None]
        Cy = np.concatenate([out, np.zeros(n)])[None, :]
    else:  # tractor prescribed: elastic coordinates driven by -M_e0 a
        Me, Ce, Ke = M[1:, 1:], C[1:, 1:], K[1:, 1:]
        Minv = np.linalg.inv(Me)
        ne = n - 1
        A = np.block([[np.zeros((ne, ne)), np.eye(ne)], [-Minv @ Ke, -Minv @ Ce]])
        B = np.concatenate([np.zeros(ne), -Minv @ M[1:, 0]])[:, None]
        Cy = np.concatenate([out[1:], np.zeros(ne)])[None, :]
    return control.ss(A, B, Cy, [[0.0]])


@pytest.mark.parametrize("drive_mode", list(DriveMode))
@pytest.mark.parametrize("step_size", [1e-3, 1e-2])
def test_tip_deflection_equals_exact_solution(fmu_paths, drive_mode, step_size):
    params = {"drive_mode": int(drive_mode), "n_modes": 3}
    system = System(
        components=(ComponentSpec("plant", fmu_paths["ContinuousPlant"], params),
                    ComponentSpec("operator", fmu_paths["Operator"])),
        connections=(Connection("operator.drive_force", "plant.drive_force"),
                     Connection("operator.drive_acceleration", "plant.drive_acceleration")))
    result = cosimulate(system, step_size, 20.0, record=["plant.deflection"])
    mast, mode, _ = continuous_plant_from_parameters(params)
    total = TruckParameters().total_mass
    scale = total if drive_mode is DriveMode.FORCE else 1.0
    steps = [(t, scale * da) for t, da in Manoeuvre().steps()]
    reference = step_superposition(reference_system(mast, mode), steps, result.time)
    error = np.max(np.abs(result["plant.deflection"] - reference))
    assert error < 1e-9, f"max error {error:.2e} m"
    assert np.max(np.abs(reference)) > 0.05


def test_carriage_below_the_tip_deflects_less(fmu_paths):
    from cosim.fmu import FmuComponent
    with FmuComponent.load(fmu_paths["ContinuousPlant"], "p") as p:
        p.initialize(0.0, None, {"fork_height": 6.0, "drive_mode": 1})
        p.set("drive_acceleration", 0.5)
        for k in range(500):
            p.do_step(k * 1e-3, 1e-3)
        tip, carriage = p.get("deflection"), p.get("carriage_deflection")
        assert p.get("mast_height") == pytest.approx(6.0 + 6 * 0.0254)
    assert abs(carriage) < abs(tip) and tip * carriage > 0


def test_the_continuous_plant_follows_the_schedule(fmu_paths):
    # mast_parameter_source = 2, as on the lumped plant: the root spring is
    # calibrated so that the first clamped frequency (acceleration mode) is the
    # schedule's f_n, and the damping ratio is the schedule's. References: Table A2
    # at a row (300 in, 750 lb: 0.8582 Hz, 0.0287) and the schedule between rows.
    from cosim.fmu import CosimError, FmuComponent
    from mastsway.schedule import operating_point
    from mastsway.units import in_to_m, lb_to_kg

    cases = [((in_to_m(300.0), lb_to_kg(750.0)), (0.8582, 0.0287)),
             ((in_to_m(270.0), lb_to_kg(1000.0)),
              operating_point(in_to_m(270.0), lb_to_kg(1000.0)))]
    for (h, load), (f_n, zeta) in cases:
        for n_modes in (2, 4):
            with FmuComponent.load(fmu_paths["ContinuousPlant"], "c") as plant:
                plant.initialize(0.0, None, {"mast_parameter_source": 2, "drive_mode": 1,
                                             "fork_height": h, "payload_mass": load,
                                             "n_modes": n_modes})
                # brentq on log k to 1e-12: the frequency to 1e-9
                assert plant.get("sway_frequency") == pytest.approx(f_n, rel=1e-9)
                assert plant.get("applied_damping_ratio") == pytest.approx(zeta, rel=1e-12)
                assert 1e5 < plant.get("applied_root_stiffness") < 1e8
    with FmuComponent.load(fmu_paths["ContinuousPlant"], "c") as plant, \
            pytest.raises(CosimError, match="mast_parameter_source"):
        plant.initialize(0.0, None, {"mast_parameter_source": 3})
    with FmuComponent.load(fmu_paths["ContinuousPlant"], "c") as plant, \
            pytest.raises(CosimError, match="fork_height = 3.0 m"):
        plant.initialize(0.0, None, {"mast_parameter_source": 2, "fork_height": 3.0})


@pytest.mark.parametrize("source", [0, 1])
def test_by_default_the_given_root_stiffness_is_used(fmu_paths, source):
    # 0 (default) and 1 (the lumped plant's "stiffness and damping given") alike
    from cosim.fmu import FmuComponent

    with FmuComponent.load(fmu_paths["ContinuousPlant"], "c") as plant:
        plant.initialize(0.0, None, {"root_stiffness": 2.5e6, "damping_ratio": 0.03,
                                     "mast_parameter_source": source})
        assert plant.get("applied_root_stiffness") == 2.5e6
        assert plant.get("applied_damping_ratio") == 0.03
