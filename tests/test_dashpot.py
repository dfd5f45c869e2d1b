"""The electronic dashpot: sign, damping, lag, limits.

References: the closed-form damping of the ideal loop,
zeta_cl = zeta + g / (2 m_t omega) (mastsway.dashpot, derived from Newton's
laws in the relative coordinate); python-control poles; the logarithmic
decrement of the co-simulated free decay (the seed's identification method).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.analysis import best_dashpot_gain, dashpot_root_locus, dashpot_sway_damping, \
    linear_variant
from cosim.variants import run_variant
from mastsway.dashpot import Dashpot, closed_loop, ideal_sway_damping
from mastsway.lumped import DriveMode, LumpedMast
from mastsway.parameters import ParameterError, TruckParameters

MAST = LumpedMast.from_truck(TruckParameters())
FREE_DECAY = {"operator.acceleration": 0.0, "operator.deceleration": 0.0,
              "plant.initial_deflection": 0.05}


def log_decrement_damping(t, y):
    """Damping ratio from successive extrema of a free decay (half-period decrement)."""
    i = np.nonzero((np.abs(y[1:-1]) >= np.abs(y[:-2])) & (np.abs(y[1:-1]) > np.abs(y[2:])))[0] + 1
    peaks = np.abs(y[i])
    if abs(y[0]) >= abs(y[1]):
        peaks = np.concatenate([[abs(y[0])], peaks])
    delta = np.log(peaks[0] / peaks[1])  # half a period: delta = pi zeta / sqrt(1 - zeta^2)
    return delta / math.sqrt(math.pi**2 + delta**2)


def sway_poles(model):
    poles = np.linalg.eigvals(model.A)
    return poles[np.abs(poles) > 1e-9]


@pytest.mark.parametrize("drive_mode", list(DriveMode))
def test_corrected_sign_is_stable_and_matches_closed_form(drive_mode):
    poles = sway_poles(closed_loop(MAST, drive_mode, Dashpot(5000.0)))
    assert np.all(poles.real < 0)
    zeta = -poles[0].real / abs(poles[0])
    assert zeta == pytest.approx(ideal_sway_damping(MAST, drive_mode, 5000.0), rel=1e-10)


@pytest.mark.parametrize("drive_mode", list(DriveMode))
def test_seeds_sign_is_unstable(drive_mode):
    # The seed: F_g = -k_v (v_m - v_t) with k_v = 5000 N s/m, i.e. g = -5000.
    poles = sway_poles(closed_loop(MAST, drive_mode, Dashpot(-5000.0)))
    assert np.max(poles.real) > 0
    assert ideal_sway_damping(MAST, drive_mode, -5000.0) < 0


@settings(max_examples=200, deadline=None)
@given(gain=st.floats(min_value=1e-3, max_value=1e7),
       drive_mode=st.sampled_from(list(DriveMode)))
def test_stable_for_every_positive_gain(gain, drive_mode):
    poles = sway_poles(closed_loop(MAST, drive_mode, Dashpot(gain)))
    assert np.all(poles.real < 0)


def test_seeds_sign_grows_in_cosimulation(build_dir):
    # Saturation at the force limit bounds the growth; before that it grows.
    run = run_variant("dashpot", 1e-3, 10.0, build_dir, {**FREE_DECAY, "controller.gain": -5000.0})
    y = run.result["plant.deflection"]
    assert np.max(np.abs(y[run.result.time > 8.0])) > 2 * 0.05


@pytest.mark.parametrize("drive_mode", list(DriveMode))
def test_damping_from_poles_equals_cosimulated_free_decay(build_dir, drive_mode):
    overrides = {**FREE_DECAY, "plant.drive_mode": int(drive_mode)}
    run = run_variant("dashpot", 1e-3, 10.0, build_dir, overrides)
    measured = log_decrement_damping(run.result.time, run.result["plant.deflection"])
    from_poles = linear_variant("dashpot", overrides).sway_damping()
    assert measured == pytest.approx(from_poles, rel=0.02)
    assert from_poles > 0.25  # far from the open loop's 0.024


def test_best_gain_with_80ms_drive_lag():
    mode = DriveMode.ACCELERATION
    gain, zeta = best_dashpot_gain(MAST, mode, 0.08)
    # A true interior maximum of the sway damping over the gain.
    for factor in (0.8, 0.95, 1.05, 1.25):
        assert dashpot_sway_damping(MAST, mode, factor * gain, 0.08) < zeta
    # The lag costs damping relative to an ideal drive at the same gain.
    assert zeta < dashpot_sway_damping(MAST, mode, gain, 0.0)
    print(f"80 ms lag: best gain {gain:.0f} N s/m, sway damping {zeta:.3f}")


def test_lag_and_limit(build_dir):
    d = Dashpot(5000.0, force_limit=100.0, lag_time_constant=0.08)
    assert d.command(0.0, 1.0) == 100.0 and d.command(0.0, -1.0) == -100.0
    # Exact first-order lag: after one time constant, 1 - 1/e of the way.
    assert d.lag_step(0.0, 100.0, 0.08) == pytest.approx(100.0 * (1 - math.exp(-1.0)))
    run = run_variant("dashpot", 1e-3, 10.0, build_dir, {"controller.force_limit": 100.0,
                                                         "controller.lag_time_constant": 0.08})
    force = run.result["controller.tractor_control_force"]
    assert np.max(np.abs(force)) <= 100.0
    assert np.max(np.abs(force)) > 99.9  # the limit was reached (the lag approaches it)


@pytest.mark.parametrize("kwargs,name", [({"gain": float("nan")}, "gain"),
                                         ({"force_limit": 0.0}, "force_limit"),
                                         ({"lag_time_constant": -0.01}, "lag_time_constant")])
def test_bad_dashpot_parameters(kwargs, name):
    with pytest.raises(ParameterError, match=rf"^{name} = "):
        Dashpot(**kwargs)


def test_root_locus_plot(tmp_path):
    for lag in (0.0, 0.08):
        path = dashpot_root_locus(MAST, DriveMode.ACCELERATION, tmp_path / f"rl{lag}.png", lag)
        assert path.stat().st_size > 20_000


@pytest.mark.parametrize("lag", [0.0, 0.08])
def test_root_locus_labels_overlap_nothing_and_name_the_gains(tmp_path, monkeypatch, lag):
    # Issue 33: the zeta = 0.1 and 0.2 labels overlapped, and "chosen" beside "best" named
    # neither gain's variant. Every text of the figure, in the layout it is saved with,
    # must be clear of every other.
    import cosim.reports.root_locus_figure as figure

    drawn = []
    real_save = figure.save

    def keep(fig, path):
        fig.canvas.draw()  # the layout it is saved with
        renderer = fig.canvas.get_renderer()
        drawn.append([(t.get_text(), t.get_window_extent(renderer))
                      for ax in fig.axes for t in ax.texts])
        return real_save(fig, path)

    monkeypatch.setattr(figure, "save", keep)
    dashpot_root_locus(MAST, DriveMode.ACCELERATION, tmp_path / "rl.png", lag)
    boxes = drawn[-1]
    names = [name for name, _ in boxes]
    assert sum(name.startswith("ζ = ") for name in names) == 4
    assert any(name.startswith("dashpot (the seed's gain)") for name in names)
    if lag:
        assert any(name.startswith("dashpot_scheduled (the best for the 80 ms lag)")
                   for name in names)
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            assert not box_a.overlaps(box_b), f"{a!r} over {b!r}"


# --- the best-gain search: computed at once, and kept per operating point ----------
def _bits(design):
    return tuple(float(v).hex() for v in (design.gain, design.damping_ratio,
                                          design.pole_frequency))


def _search_point_by_point(mast, mode, lag, refine=None):
    """best_gain's search as its docstring states it, each of the 241 scan points
    and each step of the refinement on its own (the search before it was batched);
    ``refine(f, a, b)`` -> (x, f(x)) maximises over log gain (default: the search's
    own Brent search)."""
    from mastsway.dashpot import _brent_max, oscillatory_damping
    from mastsway.lumped import sway_mode

    if refine is None:
        def refine(f, a, b):
            return _brent_max(f, a, b, 1e-6)

    omega, _ = sway_mode(mast, mode)
    scale = mast.tractor_mass * omega
    a0 = closed_loop(mast, mode, Dashpot(0.0, 1e30, lag)).A
    da = closed_loop(mast, mode, Dashpot(1.0, 1e30, lag)).A - a0

    def damping(x):
        return oscillatory_damping(np.linalg.eigvals(a0 + (x * scale) * da))[0]

    xs = np.geomspace(1e-3, 1e3, 241)
    zetas = np.array([damping(x) for x in xs])
    k = int(np.argmax(zetas))
    lo, hi = xs[max(k - 1, 0)], xs[min(k + 1, len(xs) - 1)]
    logx, found = refine(lambda logx: damping(math.exp(logx)), math.log(lo), math.log(hi))
    x = math.exp(logx) if found >= zetas[k] else xs[k]
    zeta, w = oscillatory_damping(np.linalg.eigvals(a0 + (x * scale) * da))
    return x * scale, zeta, w / (2.0 * math.pi)


def _scipy_bounded(f, a, b):
    """scipy's bounded Brent search (minimize_scalar), the independent reference."""
    from scipy.optimize import minimize_scalar

    found = minimize_scalar(lambda x: -f(x), bounds=(a, b), method="bounded",
                            options={"xatol": 1e-6})
    return found.x, -found.fun


def test_the_gain_refinement_agrees_with_scipys_bounded_search():
    # Our Brent search replaced minimize_scalar (its import is 0.3 s of a run's
    # CPU); both stop at 1e-6 in log gain, so the damping, flat at its maximum,
    # agrees to 1e-9 and the gains to a few 1e-6 -- except where the best damping
    # is a plateau (the least-damped pole does not move with the gain over a
    # stretch of gains), where any gain on it is the best and the two searches may
    # stop at different ones with the same damping to the bit (none of these 60
    # plants; a golden-section search met 2).
    plateaus = 0
    for mast, mode, lag in _designed_masts(60, 34):
        ours = _search_point_by_point(mast, mode, lag)
        scipys = _search_point_by_point(mast, mode, lag, refine=_scipy_bounded)
        assert ours[1] == pytest.approx(scipys[1], abs=1e-9), (mast, mode, lag)
        assert ours[1] >= scipys[1] - 1e-12  # never a worse design
        if ours[0] != pytest.approx(scipys[0], rel=5e-6):
            assert ours[1] == scipys[1], (mast, mode, lag)
            plateaus += 1
    assert plateaus <= 5


def _designed_masts(n, seed):
    """n plants a scheduled dashpot designs for, over the schedule, both drive modes,
    frequency errors of +-25% and design lags of 10-300 ms."""
    from mastsway.configure import _values, designed_plant
    from mastsway.interfaces import dashpot_interface

    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = _values("Dashpot", dashpot_interface, {
            "fork_height": rng.uniform(4.572, 9.144), "payload_mass": rng.uniform(0, 1360.8),
            "frequency_error": rng.uniform(-0.25, 0.25),
            "drive_mode": int(rng.integers(0, 2))})
        yield (*designed_plant(p), float(rng.uniform(0.01, 0.3)))


def test_best_gain_batched_is_the_search_point_by_point_to_the_bit():
    from mastsway.dashpot import search_best_gain

    for mast, mode, lag in _designed_masts(60, 34):
        want = tuple(float(v).hex() for v in _search_point_by_point(mast, mode, lag))
        assert _bits(search_best_gain(mast, mode, lag)) == want, (mast, mode, lag)


def test_best_gain_kept_per_point_is_the_design_computed_afresh():
    from mastsway import dashpot

    dashpot._DESIGNS.clear()
    for mast, mode, lag in _designed_masts(10, 7):
        first = dashpot.best_gain(mast, mode, lag)
        assert dashpot.best_gain(mast, mode, lag) is first  # kept: not searched again
        assert _bits(first) == _bits(dashpot.search_best_gain(mast, mode, lag))
        # everything the design depends on is in its key: one ulp of any of them is
        # another design, the one computed afresh for it
        up = float(np.nextafter(lag, 1.0))
        for other in (
            (LumpedMast(mast.tractor_mass, mast.tip_mass, float(np.nextafter(
                mast.stiffness, np.inf)), mast.damping), mode, lag),
            (LumpedMast(mast.tractor_mass, mast.tip_mass, mast.stiffness,
                        mast.damping * 1.5), mode, lag),
            (LumpedMast(mast.tractor_mass * 1.1, mast.tip_mass, mast.stiffness,
                        mast.damping), mode, lag),
            (LumpedMast(mast.tractor_mass, mast.tip_mass * 0.9, mast.stiffness,
                        mast.damping), mode, lag),
            (mast, DriveMode(1 - int(mode)), lag),
            (mast, mode, up),
        ):
            key = dashpot._design_key(*other)
            assert key != dashpot._design_key(mast, mode, lag)
            assert _bits(dashpot.best_gain(*other)) == _bits(dashpot.search_best_gain(*other))
            assert dashpot._DESIGNS[key] is dashpot.best_gain(*other)
    # bounded: the oldest go first
    assert len(dashpot._DESIGNS) <= dashpot.DESIGN_CACHE_SIZE
    with pytest.raises(ParameterError, match="design_lag_time_constant"):
        dashpot.best_gain(MAST, DriveMode.ACCELERATION, 0.0)  # refused, never kept


# --- the impulse return (mastsway.dashpot.ImpulseReturn) ------------------------------
# References: scipy's solve_ivp of z' = A z + b d(t) with d ramping over the step
# (an integration independent of the matrix exponential, rtol 1e-12: the step's
# exactness to 1e-9); the binomial (s + w)^4 = s^4 + 4 w s^3 + 6 w^2 s^2 + 4 w^3 s
# + w^4 the unclipped loop must have (its characteristic polynomial to 1e-12 of
# each coefficient: numpy's poly of a 4x4 companion matrix).


@pytest.mark.parametrize("h", [1e-3, 5e-3, 0.037])
def test_the_return_step_is_exact_for_a_ramped_excess(h):
    from scipy.integrate import solve_ivp

    from mastsway.dashpot import ImpulseReturn, return_step

    ret = ImpulseReturn(0.5)
    A, b = ret.system()
    z0, d0, d1 = np.array([0.3, -2.0, 40.0, -150.0]), 700.0, -250.0
    ref = solve_ivp(lambda t, z: A @ z + b * (d0 + (d1 - d0) * t / h), (0.0, h), z0,
                    rtol=1e-12, atol=1e-12, method="DOP853").y[:, -1]
    phi, g0, g1 = ret.matrices(h)
    np.testing.assert_allclose(return_step(z0.tolist(), d0, d1, phi.tolist(), g0, g1), ref,
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("frequency", [0.1, 0.5, 2.0])
def test_unclipped_the_return_has_four_poles_at_minus_omega(frequency):
    from mastsway.dashpot import ImpulseReturn

    A, b = ImpulseReturn(frequency).system()
    closed = A + np.outer(b, [0.0, 0.0, 1.0, 0.0])  # unclipped the excess d is r
    w = 2.0 * math.pi * frequency
    np.testing.assert_allclose(np.poly(closed), [1.0, 4 * w, 6 * w**2, 4 * w**3, w**4],
                               rtol=1e-12)


def test_the_return_adds_nothing_while_the_limit_never_acts(build_dir):
    # the seed's manoeuvre at the default point stays inside the scheduled limit:
    # the return's outputs are exactly 0 and the run's numbers those without it
    runs = [run_variant("dashpot_scheduled", 1e-3, 12.0, build_dir,
                        {"controller.return_frequency": f}) for f in (0.5, 0.0)]
    on, off = (r.result for r in runs)
    assert np.all(on["controller.return_force"] == 0.0)
    assert np.all(on["controller.excess_impulse"] == 0.0)
    assert np.array_equal(on["plant.deflection"], off["plant.deflection"])


@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf])
def test_a_bad_return_frequency_is_refused_naming_it(value):
    from mastsway.configure import dashpot_return

    with pytest.raises(ParameterError, match="return_frequency"):
        dashpot_return({"return_frequency": value})
    assert dashpot_return({"return_frequency": 0.0}) is None


def _driven_dashpot(fmu_paths, reference: int, stop: float = 15.0, h: float = 1e-3):
    """A Dashpot FMU (ideal drive, no limit in reach) fed velocities whose difference
    integrates to 1 mm while its deflection input goes to 0.3 mm: estimates that do
    not integrate to the estimated deflection. Returns (int F dt, int int F dt, J at
    the end, gain)."""
    from cosim.fmu import FmuComponent

    c = FmuComponent.load(fmu_paths["Dashpot"], f"driven dashpot {reference}")
    try:
        c.initialize(0.0, stop, {"lag_time_constant": 0.0, "force_limit": 1e5,
                                 "return_frequency": 0.5,
                                 "impulse_reference_source": reference})
        refs = {v.name: v.valueReference for v in c.model_description.modelVariables}
        inputs = [refs["tip_velocity"], refs["deflection"]]
        outputs = [refs["tractor_control_force"], refs["excess_impulse"]]
        impulse = position = 0.0
        for k in range(round(stop / h)):
            t = k * h
            bump = 1.0 - math.cos(2.0 * math.pi * t) if t < 1.0 else 0.0  # integral 1 s
            c.set_reals(inputs, [1e-3 * bump, 0.3e-3 * min(t, 1.0)])
            force, _ = c.get_reals(outputs)
            c.do_step(t, h)
            impulse += force * h  # the force is held over the step (no lag)
            position += impulse * h
        excess = c.get_reals(outputs)[1]
        gain = c.get_reals([refs["applied_gain"]])[0]
    finally:
        c.close()
    return impulse, position, excess, gain


def test_on_its_deflection_input_the_return_brings_the_impulse_to_g_times_its_change(
        fmu_paths):
    # impulse_reference_source = 1 (observer_dashpot): whatever the velocities
    # integrate to, the return drives the commanded impulse to g (y_end - y_0), here
    # g 0.3 mm, and its own J to 0; with source 0 the law keeps g times the velocities'
    # integral (1 mm) and the return never acts. Tolerance: the return's four poles at
    # -pi rad/s leave e^(-pi 14 s) (1 + ...) of it after 14 s, and the counts lag the
    # force by a step (1e-3 of the 0.7 mm difference); 1% of g 0.3 mm holds both.
    impulse, _, excess, gain = _driven_dashpot(fmu_paths, 1)
    assert impulse == pytest.approx(gain * 0.3e-3, rel=1e-2)
    assert abs(excess) < 1e-2 * gain * 0.3e-3
    impulse, _, excess, gain = _driven_dashpot(fmu_paths, 0)
    assert impulse == pytest.approx(gain * 1e-3, rel=1e-3)
    assert excess == 0.0


def test_a_deflection_reference_without_a_return_is_refused_in_one_line():
    from mastsway.configure import dashpot_return

    with pytest.raises(ParameterError, match="impulse_reference_source = 1 with "
                                             "return_frequency = 0"):
        dashpot_return({"return_frequency": 0.0, "impulse_reference_source": 1})
    assert dashpot_return({"return_frequency": 0.5,
                           "impulse_reference_source": 1}).deflection_reference
