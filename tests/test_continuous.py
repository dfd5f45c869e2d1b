"""The continuous (assumed-modes) mast model: work in progress for issue 6.

References: the exact frequencies of a uniform cantilever, beta_n L from
cosh x cos x + 1 = 0, and of a cantilever with a tip mass ratio mu, from
1 + cos x cosh x + mu x (cos x sinh x - sin x cosh x) = 0; both equations are
solved here with scipy, not taken from a table. Tolerance 0.1% (the issue's).
"""

import math

import numpy as np
import pytest
import scipy.optimize

from mastsway.continuous import (ContinuousMast, BeamSection, cantilever_modes, cantilever_root,
                                 calibrate_root_stiffness, reach_truck_mast, uniform_cantilever)
from mastsway.parameters import SEED_DEFAULT_CONDITION, TABLE_A2, ParameterError

EI, RHO_A, L = 2.0e6, 30.0, 8.0  # a steel mast-like beam, SI


def omega_scale():
    return math.sqrt(EI / (RHO_A * L**4))


def test_cantilever_roots_are_the_textbook_values():
    # physics notes, item 7: 1.8751, 4.6941, 7.8548, 10.9955
    assert [round(cantilever_root(n), 4) for n in range(1, 5)] == [1.8751, 4.6941, 7.8548,
                                                                   10.9955]
    for n in range(1, 33):
        x = cantilever_root(n)
        assert abs(math.cosh(x) * math.cos(x) + 1.0) < 1e-9 * math.cosh(x)


def test_mode_shapes_are_normalized_and_satisfy_the_boundary_conditions():
    xi = np.linspace(0.0, 1.0, 40001)
    phi, d1, d2 = cantilever_modes(8, xi)
    assert np.trapezoid(phi**2, xi) == pytest.approx(np.ones(8), rel=1e-6)
    assert np.allclose(phi[:, 0], 0.0, atol=1e-12) and np.allclose(d1[:, 0], 0.0, atol=1e-9)
    # free end: no moment (phi'' = 0) and no shear (phi''' = 0, checked via d2's slope)
    assert np.allclose(d2[:, -1], 0.0, atol=1e-6 * np.max(np.abs(d2)))
    assert np.allclose(np.abs(phi[:, -1]), 2.0, atol=1e-9)


def test_uniform_cantilever_first_four_frequencies():
    # With the cantilever modes as the Ritz basis, N = 4 reproduces the first four
    # exactly (the basis holds the exact modes).
    f = uniform_cantilever(L, EI, RHO_A, n_modes=4).clamped_frequencies()
    exact = [cantilever_root(n) ** 2 * omega_scale() / (2 * math.pi) for n in range(1, 5)]
    assert f == pytest.approx(exact, rel=1e-3)
    assert f == pytest.approx(exact, rel=1e-9)  # in fact to rounding


@pytest.mark.parametrize("n_modes", [8, 16, 32])
def test_up_to_32_modes_stay_exact_and_orthonormal(n_modes):
    # The same exactness with the largest bases the FMU takes: every frequency of
    # the uniform cantilever to 1e-10 (measured 1.5e-13 at 16, 4.5e-13 at 32), the
    # modes orthonormal under the mass matrix and decoupled in the stiffness matrix
    # to 1e-12 (measured 1e-14), with the default quadrature (4 N points per section).
    mast = uniform_cantilever(L, EI, RHO_A, n_modes=n_modes)
    M, _, K = mast.matrices()
    exact = [cantilever_root(n) ** 2 * omega_scale() / (2 * math.pi)
             for n in range(1, n_modes + 1)]
    assert mast.clamped_frequencies() == pytest.approx(exact, rel=1e-10)
    assert np.abs(M[1:, 1:] / (RHO_A * L) - np.eye(n_modes)).max() < 1e-12
    beta4 = np.array([cantilever_root(n) ** 4 for n in range(1, n_modes + 1)])
    stiffness = K[1:, 1:] * L**3 / EI
    assert np.abs(stiffness - np.diag(beta4)).max() < 1e-12 * beta4[-1]


def exact_tip_mass_root(mu):
    """First root of the frequency equation of a cantilever with a tip mass."""
    g = lambda x: (1 + math.cos(x) * math.cosh(x)
                   + mu * x * (math.cos(x) * math.sinh(x) - math.sin(x) * math.cosh(x)))
    xs = np.linspace(1e-3, cantilever_root(1), 4000)
    k = next(i for i in range(len(xs) - 1) if g(xs[i]) * g(xs[i + 1]) < 0)
    return scipy.optimize.brentq(g, xs[k], xs[k + 1], xtol=1e-14)


@pytest.mark.parametrize("mu", [0.5, 1.0, 2.0, 5.0, 10.0])
@pytest.mark.parametrize("n_modes", [3, 4, 8])
def test_tip_mass_first_frequency(mu, n_modes):
    x = exact_tip_mass_root(mu)
    exact = x**2 * omega_scale() / (2 * math.pi)
    mast = uniform_cantilever(L, EI, RHO_A, tip_mass=mu * RHO_A * L, n_modes=n_modes)
    f1 = mast.clamped_frequencies()[0]
    assert f1 == pytest.approx(exact, rel=1e-3)
    assert f1 >= exact * (1 - 1e-12)  # Rayleigh-Ritz converges from above


def test_rigid_body_and_mass_bookkeeping():
    mast = reach_truck_mast(SEED_DEFAULT_CONDITION.fork_height, SEED_DEFAULT_CONDITION.load,
                            root_stiffness=5e6)
    M, C, K = mast.matrices()
    total = (mast.tractor_mass + mast.carriage_mass
             + sum(s.mass_per_length * (s.end - s.start) for s in mast.sections))
    assert M[0, 0] == pytest.approx(total, rel=1e-12)  # the truck moves as a whole
    assert np.allclose(K[0], 0.0) and np.allclose(C, 0.0)
    assert np.allclose(M, M.T) and np.allclose(K, K.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)


@pytest.mark.parametrize("point", TABLE_A2, ids=lambda p: p.name)
def test_a_controller_force_gives_the_tractor_the_same_acceleration_on_both_plants(point):
    # Issue 11: in acceleration drive mode the controller force F_c reaches the
    # tractor through the drive as F_c / m_t, with m_t the lumped plant's tractor
    # mass (tractor + (1 - f) mast; lumped.py's module docstring), on the
    # continuous plant too. Otherwise one gain damps differently on the two
    # plants and the corrective acceleration F_c / m_t is not what the tractor
    # gets. Compared: the feedthrough d(tractor_acceleration)/d(F_c), to rounding.
    from mastsway.lumped import DriveMode, LumpedMast, state_space as lumped_ss
    from mastsway.continuous import state_space as continuous_ss
    from mastsway.parameters import TruckParameters

    truck = TruckParameters(payload_mass=point.load)
    mast = reach_truck_mast(point.fork_height, point.load, truck,
                            root_stiffness=calibrate_root_stiffness(point, truck))
    assert mast.control_mass == pytest.approx(truck.lumped_tractor_mass, rel=1e-15)
    lumped = lumped_ss(LumpedMast.from_truck(truck), DriveMode.ACCELERATION)
    for ss in (lumped, continuous_ss(mast, DriveMode.ACCELERATION)):
        gain = ss.D[ss.output_index("tractor_acceleration"),
                    ss.input_index("tractor_control_force")]
        assert gain == pytest.approx(1.0 / truck.lumped_tractor_mass, rel=1e-12)


def test_a_bare_continuous_mast_accelerates_the_whole_truck_with_the_controller_force():
    # ContinuousMast without control_mass: the rigid-body mass M_00 (documented default).
    from mastsway.lumped import DriveMode
    from mastsway.continuous import state_space as continuous_ss

    mast = uniform_cantilever(L, EI, RHO_A, n_modes=2)
    mast = ContinuousMast(mast.sections, tractor_mass=1000.0, carriage_mass=100.0,
                          fork_height=L, damping_ratio=0.02, n_modes=2)
    ss = continuous_ss(mast, DriveMode.ACCELERATION)
    gain = ss.D[ss.output_index("tractor_acceleration"), ss.input_index("tractor_control_force")]
    assert gain == pytest.approx(1.0 / mast.matrices()[0][0, 0], rel=1e-12)
    with pytest.raises(ParameterError, match="control_mass = 0.0"):
        ContinuousMast(mast.sections, 1000.0, 100.0, fork_height=L, control_mass=0.0)


def test_root_spring_softens_and_calibration_hits_the_measured_frequency():
    point = SEED_DEFAULT_CONDITION
    clamped = reach_truck_mast(point.fork_height, point.load).clamped_frequencies()[0]
    soft = reach_truck_mast(point.fork_height, point.load, root_stiffness=1e6)
    assert soft.clamped_frequencies()[0] < clamped
    k = calibrate_root_stiffness(point)
    f1 = reach_truck_mast(point.fork_height, point.load, root_stiffness=k).clamped_frequencies()[0]
    assert f1 == pytest.approx(point.natural_frequency, rel=1e-9)


def test_every_table_a2_row_calibrates():
    values = [calibrate_root_stiffness(p) for p in TABLE_A2]
    assert all(1e5 < k < 1e8 for k in values)


def test_bad_beams_are_refused():
    with pytest.raises(ParameterError, match="n_modes = 33"):
        uniform_cantilever(L, EI, RHO_A, n_modes=33)
    with pytest.raises(ParameterError, match="fork_height"):
        ContinuousMast((BeamSection(0.0, L, EI, RHO_A),), 1000.0, 100.0, fork_height=L + 1.0)
    with pytest.raises(ParameterError, match="bending_stiffness"):
        BeamSection(0.0, L, -EI, RHO_A)
