"""The input shaper: shaper theory, the grid, and the InputShaper FMU.

References: the closed forms of shaper theory (Singer and Seering's ZV and
ZVD with K = exp(-zeta pi / sqrt(1 - zeta^2)); Singhose's undamped EI,
A = ((1+V)/4, (1-V)/2, (1+V)/4) at (0, T/2, T)); the percentage residual
vibration V(w) = e^{-zeta w t_n} |sum A_i e^{(zeta w + i w_d) t_i}|;
the free vibration of the linear plant after a step (amplitude
(a/w^2) e^{-sigma t} / sqrt(1 - zeta^2) about -a/w^2).
"""

import math

import numpy as np
import pytest

from cosim.fmu import CosimError
from cosim.metrics import free_vibration_amplitude
from cosim.studies.benchmark import cases, run_cases
from cosim.variants import load_variant, run_variant
from mastsway import shaper as S
from mastsway.parameters import ParameterError

F0, Z0 = 0.5812, 0.0239  # the seed default (Table A2, 360 in / 1500 lb)


def damped_period(f, z):
    return 1.0 / (f * math.sqrt(1 - z * z))


@pytest.mark.parametrize("zeta", [0.0, 0.0239, 0.15])
def test_zv_and_zvd_are_the_textbook_shapers(zeta):
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    td = damped_period(F0, zeta)
    zv = S.zv(F0, zeta)
    assert zv.amplitudes == pytest.approx((1 / (1 + k), k / (1 + k)), rel=1e-12)
    assert zv.times == pytest.approx((0.0, td / 2), rel=1e-12)
    zvd = S.zvd(F0, zeta)
    assert zvd.amplitudes == pytest.approx(np.array([1, 2 * k, k * k]) / (1 + k) ** 2, rel=1e-12)
    assert zvd.times == pytest.approx((0.0, td / 2, td), rel=1e-12)
    assert S.residual_vibration(zv, F0, zeta) < 1e-12
    assert S.residual_vibration(zvd, F0, zeta) < 1e-12
    # ZVD: also flat at the design frequency (central difference, step 1e-4 f)
    d = 1e-4 * F0
    slope = (S.residual_vibration(zvd, F0 + d, zeta) - S.residual_vibration(zvd, F0 - d, zeta))
    assert abs(slope / (2 * d)) < 1e-6


def test_undamped_ei_is_singhoses_closed_form():
    v = 0.05
    ei = S.ei(1.0, 0.0, v)
    assert ei.amplitudes == pytest.approx(((1 + v) / 4, (1 - v) / 2, (1 + v) / 4), abs=1e-9)
    assert ei.times == pytest.approx((0.0, 0.5, 1.0), abs=1e-9)


@pytest.mark.parametrize("zeta", [0.0, 0.03, 0.0629, 0.1497])
def test_ei_has_its_hump_at_the_design_mode_between_two_zeros(zeta):
    v = 0.05
    ei = S.ei(F0, zeta, v)
    assert S.residual_vibration(ei, F0, zeta) == pytest.approx(v, abs=1e-9)
    d = 1e-4 * F0
    assert abs(S.residual_vibration(ei, F0 + d, zeta)
               - S.residual_vibration(ei, F0 - d, zeta)) / (2 * d) < 1e-5
    lo, hi = (w / (2 * math.pi) for w in ei.zeros)
    assert lo < F0 < hi
    assert S.residual_vibration(ei, lo, zeta) < 1e-9
    assert S.residual_vibration(ei, hi, zeta) < 1e-9
    assert min(ei.amplitudes) > 0 and sum(ei.amplitudes) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind", [S.ShaperType.ZV, S.ShaperType.ZVD, S.ShaperType.EI])
@pytest.mark.parametrize("step", [1e-3, 7e-3])
@pytest.mark.parametrize("mode", [(F0, Z0), (1.8701, 0.1497)])  # Table A2 extremes
def test_impulses_on_the_grid_keep_the_conditions_exactly(kind, step, mode):
    f, z = mode
    shaper = S.design(kind, f, z)
    grid = S.on_grid(kind, shaper, f, z, step)
    n = np.array(grid.times) / step
    assert np.max(np.abs(n - np.round(n))) < 1e-9  # every impulse on the grid
    assert min(grid.amplitudes) > 0 and sum(grid.amplitudes) == pytest.approx(1, abs=1e-12)
    if kind is S.ShaperType.EI:
        for w in shaper.zeros:
            assert S.residual_vibration(grid, w / (2 * math.pi), z) < 1e-10
    else:
        assert S.residual_vibration(grid, f, z) < 1e-10
    # the sensitivity curve moves by O((w h)^2) only
    for ratio in (0.75, 0.9, 1.1, 1.25):
        assert abs(S.residual_vibration(grid, ratio * f, z)
                   - S.residual_vibration(shaper, ratio * f, z)) < 30 * (2 * math.pi * f * step) ** 2


def test_bad_shaper_parameters():
    with pytest.raises(ParameterError, match="damping_ratio = 1.2"):
        S.zv(1.0, 1.2)
    with pytest.raises(ParameterError, match="vibration_tolerance = 1.5"):
        S.ei(1.0, 0.02, 1.5)
    with pytest.raises(ParameterError, match="communication step size = 0.5 s is too coarse"):
        S.on_grid(S.ShaperType.ZV, S.zv(1.0, 0.02), 1.0, 0.02, 0.5)


# --- the FMU in co-simulation -----------------------------------------------------------
def _residual_of_run(run, reference, time):
    t = run.result.time
    k = int(np.argmin(np.abs(t - time)))
    y, v = run.result["plant.deflection"][k], run.result["plant.deflection_rate"][k]
    a = run.result["shaper.shaped_acceleration"][k] if "shaper.shaped_acceleration" in \
        run.result.columns else run.result["operator.drive_acceleration"][k]
    static = -a / reference.sway_frequency**2
    return free_vibration_amplitude(y - static, v, reference.sway_frequency,
                                    reference.sway_damping_ratio)


@pytest.mark.parametrize("variant", ["shaper_zv", "shaper_zvd"])
@pytest.mark.parametrize("step,algorithm", [(1e-3, "gauss-seidel"), (7e-3, "gauss-seidel"),
                                            (1e-3, "jacobi")])
def test_shaped_manoeuvre_leaves_no_sway_off_the_grid_and_in_jacobi(build_dir, variant, step,
                                                                    algorithm):
    # The seed manoeuvre's switches (2.0, 5.49, 7.49 s) are off the 7 ms grid and the
    # shaper's impulse times off both grids; residual zero to rounding (1e-9 of a/w^2)
    # at the FMU's DefaultExperiment step (1 ms). At another step the output at t = 0,
    # read before the first step tells the FMU the step, uses the 1 ms grid's first
    # amplitude (0.51876714 instead of 0.51876250 at 7 ms, an O((w h)^2) change): the
    # switch at t = 0 then leaves 4e-8 of a/w^2; 1e-7 bounds it.
    stop = 14.0
    run = run_variant(variant, step, stop, build_dir, algorithm=algorithm)
    ref = load_variant(variant).reference()
    late = _residual_of_run(run, ref, 12.0)
    assert late < (1e-9 if step == 1e-3 else 1e-7) * ref.braking_deflection
    # The FMU's output is the grid shaper applied to the command it read.
    kind = {"shaper_zv": S.ShaperType.ZV, "shaper_zvd": S.ShaperType.ZVD}[variant]
    grid = S.on_grid(kind, S.design(kind, F0, Z0), F0, Z0, step)
    t = run.result.time
    command = run.result["operator.drive_acceleration"]
    # Jacobi: the shaper reads the operator one step late, except at t = 0 where the
    # master's initial pass gave it the command (so every impulse of a switch is
    # equally late, which keeps the cancellation).
    delay = step if algorithm == "jacobi" else 0.0

    def held(time):  # the command as the shaper saw it; 0 before the start
        if time < t[0] - 1e-9:
            return 0.0
        i = np.searchsorted(t, max(time - delay, t[0]) + 1e-9, side="right") - 1
        return command[i]

    expected = np.array([sum(a * held(x - ti) for a, ti in zip(grid.amplitudes, grid.times))
                         for x in t])
    shaped = run.result["shaper.shaped_acceleration"]
    first = 1 if (step != 1e-3 and algorithm == "gauss-seidel") else 0  # see above
    assert np.max(np.abs(shaped[first:] - expected[first:])) < 1e-12


@pytest.mark.parametrize("timing", [0, 1])
def test_a_shaper_read_a_step_late_holds_no_command_longer(build_dir, timing):
    # Jacobi: the shaper reads the operator a step late. With input_timing 0 its output
    # at t = 0 is the command initialization ended with, and the next one the same
    # command again (read late): the first command held one step longer, a h of
    # velocity the driver never asked for (0.5 m/s^2 x 1 ms after the seed manoeuvre).
    # With input_timing 1 the output at t = 0 is the command before it (0), every
    # impulse one step late: the shaped command's sum is the driver's, to rounding.
    h = 1e-3
    run = run_variant("shaper_zv", h, 14.0, build_dir, {"shaper.input_timing": timing},
                      algorithm="jacobi")
    command = run.result["operator.drive_acceleration"]
    shaped = run.result["shaper.shaped_acceleration"]
    extra = (np.sum(shaped) - np.sum(command)) * h  # the velocity the truck is left with
    if timing == 1:
        assert abs(extra) < 1e-12
        grid = S.on_grid(S.ShaperType.ZV, S.design(S.ShaperType.ZV, F0, Z0), F0, Z0, h)
        t = run.result.time

        def late(time):  # the command a step before, 0 before the start
            i = int(round((time - h) / h))
            return command[i] if i >= 0 else 0.0

        expected = np.array([sum(a * late(x - ti) for a, ti in zip(grid.amplitudes,
                                                                    grid.times)) for x in t])
        assert np.max(np.abs(shaped - expected)) < 1e-12
        assert abs(run.metrics.rest_speed) < 1e-9
    else:
        assert extra == pytest.approx(command[0] * h, rel=1e-9)


@pytest.mark.parametrize("variant,kind", [("shaper_zv", S.ShaperType.ZV),
                                          ("shaper_zvd", S.ShaperType.ZVD),
                                          ("shaper_ei", S.ShaperType.EI)])
def test_percentage_vibration_follows_shaper_theory(build_dir, variant, kind):
    # One step of 0.5 m/s^2 at t = 0 into the plant at the seed default; the shaper
    # designed for (1 + e) f_n. Reference: V(w) of the continuous shaper (closed form)
    # times the unshaped step's amplitude applied at t_n. Tolerance: 1 percentage point
    # (the grid moves V by < 0.01 points at 2 ms, the rest is rounding).
    step, stop, t_eval = 2e-3, 8.0, 7.0
    single_step = {"operator.acceleration_duration": 100.0, "operator.braking_start": 100.0,
                   "operator.braking_duration": 0.0}
    w, z = 2 * math.pi * F0, Z0
    sigma = z * w
    for error in (-0.25, -0.1, 0.0, 0.1, 0.25):
        run = run_variant(variant, step, stop, build_dir,
                          {**single_step, "shaper.frequency_error": error})
        ref = load_variant(variant).reference(single_step)
        measured = _residual_of_run(run, ref, t_eval)
        shaper = S.design(kind, F0 * (1 + error), Z0)
        unshaped = (0.5 / w**2) * math.exp(-sigma * (t_eval - shaper.duration)) \
            / math.sqrt(1 - z * z)
        percent = 100 * measured / unshaped
        theory = 100 * S.residual_vibration(shaper, F0, Z0)
        assert percent == pytest.approx(theory, abs=1.0), (error, percent, theory)


# The quick tier takes the four corners of Table A2 (highest and lowest fork,
# lightest and heaviest load there); the long tier all 12 points.
CORNERS = ["h360in_load0lb", "h360in_load1500lb", "h180in_load0lb", "h180in_load3000lb"]


@pytest.mark.parametrize("points", [
    pytest.param(CORNERS, id="quick-4-corners"),
    pytest.param(None, id="long-all-12", marks=pytest.mark.long),
])
def test_shaper_alone_meets_its_target_at_every_table_a2_point(build_dir, points):
    # Issue 11: tuned exactly, residual <= 0.5% of a/w^2 (ZV and ZVD) at all 12 points.
    # 12 s: the residual is taken 2 s after the shaped command's end (9.2 s at most, ZVD)
    chosen = cases(["shaper_zv", "shaper_zvd"], conditions=points, studies=["nominal"])
    rows = run_cases(chosen, 1e-3, 12.0, build_dir)
    assert len(rows) == 2 * (12 if points is None else len(points))
    for row in rows:
        assert row["residual_percent_of_braking"] <= 0.5, row["condition"]
        # the shaped command ends one damped half period (ZV) or period (ZVD) later
        f, z = row["natural_frequency"], row["damping_ratio"]
        periods = 0.5 if row["variant"] == "shaper_zv" else 1.0
        assert row["command_end_delay"] == pytest.approx(periods * damped_period(f, z), abs=2e-3)


@pytest.mark.parametrize("override,message", [
    ({"shaper.shaper_type": 5}, "shaper_type = 5"),
    ({"shaper.tuning_source": 0, "shaper.damping_ratio": 1.0}, "damping_ratio = 1.0"),
    ({"shaper.shaper_type": 3, "shaper.tuning_source": 2}, "no EI shaper"),
    ({"shaper.frequency_error": -0.9}, "frequency_error = -0.9"),
    ({"shaper.input_timing": 2}, "input_timing = 2"),
])
def test_bad_parameters_are_one_line_errors(build_dir, override, message):
    with pytest.raises(CosimError, match=message):
        run_variant("shaper_zv", 1e-2, 1.0, build_dir, override)


def test_a_step_too_coarse_for_the_shaper_is_refused(build_dir):
    with pytest.raises(CosimError, match="communication step size = 0.5 s is too coarse"):
        run_variant("shaper_zv", 0.5, 5.0, build_dir)
