"""Independent reference solutions for the tests.

These build the linear model again from Newton's laws (not from
:func:`mastsway.lumped.state_space`) and solve it with python-control, so a
test comparing an FMU with them checks the FMU's equations and its
integration at once.
"""

from __future__ import annotations

import control
import numpy as np

from mastsway.lumped import LumpedMast, mass_damping_stiffness
from mastsway.manoeuvre import Manoeuvre


def force_driven_deflection_system(mast: LumpedMast) -> control.StateSpace:
    """Input: drive force on the tractor, N; output: deflection x_tip - x_t, m.

    Absolute coordinates (x_t, x_tip, v_t, v_tip) from M q'' + C q' + K q = f.
    """
    M, C, K = mass_damping_stiffness(mast)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((2, 1)), Minv[:, :1]])
    return control.ss(A, B, [[-1.0, 1.0, 0.0, 0.0]], [[0.0]])


def base_excited_deflection_system(mast: LumpedMast) -> control.StateSpace:
    """Input: tractor acceleration, m/s^2; output: deflection, m.

    Base excitation: m_tip (a + y'') + c y' + k y = 0.
    """
    m, k, c = mast.tip_mass, mast.stiffness, mast.damping
    return control.ss([[0.0, 1.0], [-k / m, -c / m]], [[0.0], [-1.0]], [[1.0, 0.0]], [[0.0]])


def step_superposition(system: control.StateSpace, steps, times: np.ndarray) -> np.ndarray:
    """Exact response to a piecewise-constant input given as steps (t_i, du_i).

    y(t) = sum_i du_i s(t - t_i) for t >= t_i, with s python-control's step
    response (exact for a constant input, whatever its time grid).
    """
    times = np.asarray(times, dtype=float)
    y = np.zeros_like(times)
    for t_i, du in steps:
        if du == 0.0:
            continue
        # Samples at or after the switch (1 ns resolution, as the operator FMU).
        mask = times >= t_i - 1e-9
        shifted = np.maximum(times[mask] - t_i, 0.0)
        response = control.step_response(system, T=shifted).outputs
        y[mask] += du * np.asarray(response).reshape(-1)
    return y


def manoeuvre_deflection(mast: LumpedMast, drive_mode: str, times: np.ndarray,
                         manoeuvre: Manoeuvre | None = None,
                         vehicle_mass: float | None = None) -> np.ndarray:
    """Exact deflection of the lumped truck under the operator's manoeuvre."""
    manoeuvre = Manoeuvre() if manoeuvre is None else manoeuvre
    if drive_mode == "force":
        mass = mast.total_mass if vehicle_mass is None else vehicle_mass
        steps = [(t, mass * da) for t, da in manoeuvre.steps()]
        return step_superposition(force_driven_deflection_system(mast), steps, times)
    return step_superposition(base_excited_deflection_system(mast), manoeuvre.steps(), times)
