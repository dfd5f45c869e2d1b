"""The two-mass model's equations, checked against independent derivations.

References: Newton's second law on each mass (free-body diagrams, physics
notes item 1 and 5); scipy.signal.cont2discrete for the exact ZOH map;
python-control for eigenvalues.
"""

import math

import control
import numpy as np
import pytest
import scipy.signal

from mastsway.lumped import (DriveMode, LumpedMast, ZohPropagator, mass_damping_stiffness,
                             mechanical_energy, momentum, state_space, steady_deflection,
                             sway_mode, zoh_discretize)
from mastsway.parameters import ParameterError, TruckParameters
from mastsway.stiffness import free_free_natural_frequency

MAST = LumpedMast.from_truck(TruckParameters())


def absolute_coordinate_model(mast: LumpedMast):
    """x = (x_t, x_tip, v_t, v_tip), input F on the tractor, from M, C, K."""
    M, C, K = mass_damping_stiffness(mast)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((2, 2)), Minv])  # columns: force on tractor, force on tip
    return A, B


def test_mck_matrices_are_the_seeds_structure_with_correct_signs():
    M, C, K = mass_damping_stiffness(MAST)
    assert np.allclose(M, np.diag([MAST.tractor_mass, MAST.tip_mass]))
    assert np.allclose(K, MAST.stiffness * np.array([[1, -1], [-1, 1]]))
    assert np.allclose(C, MAST.damping * np.array([[1, -1], [-1, 1]]))


@pytest.mark.parametrize("seed", range(5))
def test_force_mode_state_space_matches_newton_in_absolute_coordinates(seed):
    # Random state and inputs: accelerations from the relative-coordinate model must equal
    # those of M q'' + C q' + K q = f in absolute coordinates.
    rng = np.random.default_rng(seed)
    x_t, v_t, y, y_rate = rng.normal(size=4)
    F_d, a_d, F_c, F_tip = rng.normal(size=4) * [1e3, 1, 1e2, 1e2]
    ss = state_space(MAST, DriveMode.FORCE)
    z, u = np.array([x_t, v_t, y, y_rate]), np.array([F_d, a_d, F_c, F_tip])
    out = dict(zip(ss.outputs, ss.C @ z + ss.D @ u))
    A, B = absolute_coordinate_model(MAST)
    q = np.array([x_t, x_t + y, v_t, v_t + y_rate])
    qdot = A @ q + B @ np.array([F_d + F_c, F_tip])
    assert out["tractor_acceleration"] == pytest.approx(qdot[2], rel=1e-12, abs=1e-12)
    assert out["tip_acceleration"] == pytest.approx(qdot[3], rel=1e-12, abs=1e-12)
    assert out["deflection"] == pytest.approx(y)
    assert out["tip_position"] == pytest.approx(x_t + y)
    assert out["drive_force_applied"] == pytest.approx(F_d)
    # State derivative agrees too.
    zdot = ss.A @ z + ss.B @ u
    assert zdot[3] == pytest.approx(qdot[3] - qdot[2], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_acceleration_mode_prescribes_the_tractor_and_reports_the_drive_force(seed):
    rng = np.random.default_rng(seed)
    z = rng.normal(size=4)
    u = rng.normal(size=4) * [1e3, 1, 1e2, 1e2]
    F_d, a_d, F_c, F_tip = u
    ss = state_space(MAST, DriveMode.ACCELERATION)
    out = dict(zip(ss.outputs, ss.C @ z + ss.D @ u))
    k, c, m_t, m_tip = MAST.stiffness, MAST.damping, MAST.tractor_mass, MAST.tip_mass
    a_t = a_d + F_c / m_t
    assert out["tractor_acceleration"] == pytest.approx(a_t)
    # Newton on the tip in absolute terms: m_tip a_tip = -k y - c y' + F_tip
    assert out["tip_acceleration"] == pytest.approx((-k * z[2] - c * z[3] + F_tip) / m_tip)
    # Newton on the tractor: m_t a_t = k y + c y' + F_drive + F_c
    assert out["drive_force_applied"] == pytest.approx(m_t * a_t - k * z[2] - c * z[3] - F_c)
    # drive_force (the input) has no effect in this mode
    assert np.all(ss.B[:, ss.input_index("drive_force")] == 0.0)


def test_free_free_sway_frequency_from_eigenvalues():
    # Physics notes, item 4: free 2-DOF sway frequency sqrt(k (1/m_t + 1/m_tip)).
    undamped = LumpedMast(MAST.tractor_mass, MAST.tip_mass, MAST.stiffness, 0.0)
    A, _ = absolute_coordinate_model(undamped)
    poles = np.linalg.eigvals(A)
    omega = np.max(np.abs(poles.imag))
    expected = 2 * math.pi * free_free_natural_frequency(MAST.stiffness, MAST.tractor_mass,
                                                         MAST.tip_mass)
    assert omega == pytest.approx(expected, rel=1e-12)
    assert omega == pytest.approx(math.sqrt(MAST.stiffness * (1 / MAST.tractor_mass
                                                              + 1 / MAST.tip_mass)), rel=1e-12)
    # With m_t = tractor alone (the seed's script) the ratio to the clamped frequency is
    # the physics notes' 1.33; with the mast remainder on the tractor it is 1.30.
    truck = TruckParameters()
    assert math.sqrt(1 + truck.tip_mass / truck.tractor_mass) == pytest.approx(1.33, abs=0.005)
    assert omega / truck.natural_angular_frequency == pytest.approx(1.30, abs=0.005)


def test_rigid_body_double_pole_is_not_instability():
    # Physics notes, item 3: two poles at the origin (the whole truck rolling), sway stable.
    ss = state_space(MAST, DriveMode.FORCE)
    poles = control.poles(control.ss(ss.A, ss.B, ss.C, ss.D))
    at_origin = poles[np.abs(poles) < 1e-9]
    sway = poles[np.abs(poles) >= 1e-9]
    assert len(at_origin) == 2
    assert np.all(sway.real < 0)
    omega, zeta = sway_mode(MAST, DriveMode.FORCE)
    assert np.abs(sway[0]) == pytest.approx(omega, rel=1e-10)
    assert -sway[0].real / np.abs(sway[0]) == pytest.approx(zeta, rel=1e-10)


def test_acceleration_mode_sway_is_the_measured_clamped_mode():
    omega, zeta = sway_mode(MAST, DriveMode.ACCELERATION)
    truck = TruckParameters()
    assert omega == pytest.approx(truck.natural_angular_frequency, rel=1e-12)
    assert zeta == pytest.approx(truck.damping_ratio, rel=1e-12)
    ss = state_space(MAST, DriveMode.ACCELERATION)
    poles = np.linalg.eigvals(ss.A)
    sway = poles[np.abs(poles) > 1e-9]
    assert np.abs(sway[0]) == pytest.approx(omega, rel=1e-10)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2, 0.25])
def test_zoh_discretization_matches_scipy(h):
    ss = state_space(MAST, DriveMode.FORCE)
    phi, gamma = zoh_discretize(ss.A, ss.B, h)
    ad, bd, *_ = scipy.signal.cont2discrete((ss.A, ss.B, ss.C, ss.D), h, method="zoh")
    assert np.allclose(phi, ad, rtol=1e-12, atol=1e-14)
    assert np.allclose(gamma, bd, rtol=1e-12, atol=1e-14)


def test_propagator_caches_per_step_size_and_handles_variable_steps():
    ss = state_space(MAST, DriveMode.FORCE)
    prop = ZohPropagator(ss.A, ss.B, cache_size=2)
    first = prop.matrices(1e-3)
    assert prop.matrices(1e-3) is first  # cached, not recomputed
    z0, u = np.array([0.0, 0.0, 0.01, 0.0]), np.array([100.0, 0.0, 0.0, 0.0])
    # 0.3 + 0.7 = 1.0: two unequal steps equal one step of the sum (semigroup property).
    two = prop.step(prop.step(z0, u, 0.3), u, 0.7)
    one = prop.step(z0, u, 1.0)
    assert np.allclose(two, one, rtol=1e-12, atol=1e-15)
    assert len(prop._cache) == 2  # bounded


def test_zoh_rejects_bad_step():
    ss = state_space(MAST, DriveMode.FORCE)
    for h in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="step_size"):
            zoh_discretize(ss.A, ss.B, h)


def test_energy_and_momentum_formulas():
    z = np.array([3.0, 1.5, -0.02, 0.1])
    m_t, m_tip, k = MAST.tractor_mass, MAST.tip_mass, MAST.stiffness
    assert mechanical_energy(MAST, z) == pytest.approx(
        0.5 * m_t * 1.5**2 + 0.5 * m_tip * 1.6**2 + 0.5 * k * 0.02**2)
    assert momentum(MAST, z) == pytest.approx(m_t * 1.5 + m_tip * 1.6)


def test_steady_deflection_formula():
    # Sustained acceleration a: the spring carries m_tip a, so y = -m_tip a / k.
    assert steady_deflection(MAST, 0.5) == pytest.approx(-MAST.tip_mass * 0.5 / MAST.stiffness)


@pytest.mark.parametrize("field,value", [
    ("tractor_mass", 0.0), ("tip_mass", -1.0), ("stiffness", float("nan")),
    ("damping", -0.1), ("stiffness", float("inf")),
])
def test_lumped_mast_rejects_bad_values(field, value):
    kwargs = dict(tractor_mass=1.0, tip_mass=1.0, stiffness=1.0, damping=0.0)
    kwargs[field] = value
    with pytest.raises(ParameterError, match=rf"^{field} = {value!r}"):
        LumpedMast(**kwargs)
