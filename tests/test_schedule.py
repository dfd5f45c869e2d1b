"""Operating-point scheduling from Table A2 (issue 7, items 2 and 3).

References: the seed's Table A2 itself, and the convexity argument in
``mastsway/schedule.py`` (f = (a + b L)^(-1/2) / 2 pi is convex in L, so a
k / (m + L) law cannot follow rows that lie above their chord). The physical
model's residual at every row is stated; the calibrated schedule reproduces
every row; every parameter set, fixture and benchmark takes its conditions
from the schedule.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from cosim.fmu import CosimError, FmuComponent
from mastsway.configure import parameter_sets
from mastsway.parameters import SEED_DEFAULT_CONDITION, TABLE_A2, ParameterError
from mastsway.schedule import (convexity_bound, fits, measured_load_range, operating_point,
                               operating_points, residuals, table_a2_points)
from mastsway.units import in_to_m, lb_to_kg

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("calibrated", [True, False])
def test_seed_default_is_reproduced_exactly(calibrated):
    f, zeta = operating_point(SEED_DEFAULT_CONDITION.fork_height, SEED_DEFAULT_CONDITION.load,
                              calibrated)
    assert f == pytest.approx(0.5812, rel=1e-12)  # Table A2, 360 in / 1500 lb
    assert zeta == pytest.approx(0.0239, rel=1e-12)


def test_calibrated_schedule_reproduces_every_table_a2_row():
    # Tolerance 1e-12: the correction is f_table / f_model, so only rounding remains.
    for name, df, dz in residuals(calibrated=True):
        assert abs(df) < 1e-12 and abs(dz) < 1e-12, name


def test_physical_model_residual_at_every_row():
    table = residuals(calibrated=False)
    for name, df, dz in table:
        print(f"{name:<20} f_n {100 * df:+6.2f}%  zeta {100 * dz:+6.2f}%")
    assert all(abs(dz) < 1e-12 for _, _, dz in table)  # zeta interpolates the table
    worst = max(table, key=lambda r: abs(r[1]))
    # The issue asks for 2 %; the 360 in rows make that impossible for this law
    # (next test). Every other height is within 1.3 %.
    assert worst[0] in ("h360in_load0lb", "h360in_load750lb")
    assert abs(worst[1]) == pytest.approx(0.03126, abs=5e-5)
    assert all(abs(df) < 0.013 for name, df, _ in table if not name.startswith("h360"))


def test_no_convex_law_meets_2_percent_at_360_in():
    # Hand calculation from Table A2 (0.616, 0.626, 0.5812 Hz at 0, 750, 1500 lb;
    # 750 lb is the midpoint): e = (f2 - (f1 + f3)/2) / (f2 + f1/2 [+ f3/2]).
    f1, f2, f3 = 0.616, 0.626, 0.5812
    exact, h = convexity_bound(seed_default_exact=True)
    free, _ = convexity_bound(seed_default_exact=False)
    assert h == pytest.approx(in_to_m(360.0))
    assert exact == pytest.approx((f2 - (f1 + f3) / 2) / (f2 + f1 / 2), rel=1e-12)
    assert free == pytest.approx((f2 - (f1 + f3) / 2) / (f2 + (f1 + f3) / 2), rel=1e-12)
    assert exact > 0.029 and free > 0.022  # both above the 2 % target
    assert fits()[-1].max_error >= exact


def test_no_k_over_m_plus_load_law_beats_the_bound():
    # Independent of the formula: search every k / (m + L) law at 360 in
    # (both parameters free) from many starts; none is better than the bound.
    from scipy.optimize import minimize

    rows = [p for p in TABLE_A2 if p.fork_height == SEED_DEFAULT_CONDITION.fork_height]

    def worst(x):
        k, m = math.exp(x[0]), math.exp(x[1])
        return max(abs(math.sqrt(k / (m + p.load)) / (2 * math.pi) / p.natural_frequency - 1)
                   for p in rows)

    best = min(minimize(worst, [math.log(k0), math.log(m0)], method="Nelder-Mead",
                        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000}).fun
               for k0 in (1e4, 5e4, 2e5) for m0 in (10.0, 1e3, 1e4, 1e5))
    assert best >= convexity_bound(seed_default_exact=False)[0]
    assert best > 0.02


def test_the_fit_at_360_in_is_the_best_k_over_m_plus_load():
    # Independent check of the minimax fit: with the seed default exact the law
    # has one free parameter m (k = w3^2 (m + L3)); search it with scipy.
    rows = [p for p in TABLE_A2 if p.fork_height == SEED_DEFAULT_CONDITION.fork_height]
    w3 = 2 * math.pi * SEED_DEFAULT_CONDITION.natural_frequency

    def worst(m):
        k = w3**2 * (m + SEED_DEFAULT_CONDITION.load)
        return max(abs(math.sqrt(k / (m + p.load)) / (2 * math.pi) / p.natural_frequency - 1)
                   for p in rows)

    best = minimize_scalar(worst, bounds=(0.0, 50000.0), method="bounded",
                           options={"xatol": 1e-6})
    assert fits()[-1].max_error == pytest.approx(best.fun, rel=1e-6)
    assert fits()[-1].effective_mass == pytest.approx(best.x, rel=1e-3)


def test_the_exact_feasibility_step_agrees_with_an_lp_solver():
    # The fit's feasibility step is solved in closed form (no scipy.optimize in a
    # run); scipy's HiGHS LP is the independent reference: at every height and
    # at error bounds around the fitted one, both say feasible or not alike, and
    # the fitted law's worst error is within 1e-7 of the least error the LP
    # bisection finds (HiGHS's feasibility tolerance is about 1e-8).
    from scipy.optimize import linprog

    from mastsway.schedule import _feasible, _rows_by_height

    def lp_feasible(w2, loads, error, exact):
        A = np.column_stack([w2, w2 * loads])
        b_ub = np.concatenate([np.full(len(loads), (1 - error) ** -2),
                               np.full(len(loads), -((1 + error) ** -2))])
        eq = {} if exact is None else {"A_eq": A[exact:exact + 1], "b_eq": [1.0]}
        res = linprog(np.zeros(2), A_ub=np.vstack([A, -A]), b_ub=b_ub,
                      bounds=[(0, None), (1e-12, None)], method="highs", **eq)
        return res.status == 0

    for fit, (h, rows) in zip(fits(), _rows_by_height().items()):
        loads = np.array([p.load for p in rows])
        w2 = np.array([(2 * math.pi * p.natural_frequency) ** 2 for p in rows])
        for exact in ([rows.index(SEED_DEFAULT_CONDITION)]
                      if SEED_DEFAULT_CONDITION in rows else []) + [None]:
            lo, hi = 0.0, 0.5
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if lp_feasible(w2, loads, mid, exact) else (mid, hi)
            for error in (0.5 * hi, 0.99 * hi, 1.01 * hi, 2 * hi, 0.2):
                assert (_feasible(w2, loads, error, exact) is not None) == \
                    lp_feasible(w2, loads, error, exact), (h, exact, error)
            if exact is not None or SEED_DEFAULT_CONDITION not in rows:
                assert fit.max_error == pytest.approx(hi, abs=1e-7)


def test_fitted_parameters_are_physical():
    for f in fits():
        assert f.stiffness > 0 and f.effective_mass >= 0


def _largest_step(values) -> float:
    return float(np.max(np.abs(np.diff(values))))


@pytest.mark.parametrize("load_lb", [0.0, 750.0, 1500.0, 2250.0, 3000.0])
def test_the_schedule_is_continuous_in_height(load_lb):
    # Continuous (Lipschitz): halving the grid step halves the largest step
    # between neighbours; a jump would not shrink. And a longer mast sways slower.
    load = lb_to_kg(load_lb)
    for column in (0, 1):  # f_n, zeta
        coarse, fine = (_largest_step([operating_point(in_to_m(h), load)[column]
                                       for h in np.arange(180.0, 360.0 + d / 2, d)])
                        for d in (1.0, 0.5))
        assert fine < 0.6 * coarse
    f = [operating_point(in_to_m(h), load)[0] for h in np.arange(180.0, 360.5, 1.0)]
    assert np.all(np.diff(f) < 0)


@pytest.mark.parametrize("height_in", [180.0, 210.0, 240.0, 270.0, 300.0, 330.0, 360.0])
def test_the_schedule_is_continuous_in_load(height_in):
    # the same across the measured loads and beyond the last one (1500 lb at 300, 360 in)
    for column in (0, 1):
        coarse, fine = (_largest_step([operating_point(in_to_m(height_in), lb_to_kg(w))[column]
                                       for w in np.arange(0.0, 3000.0 + d / 2, d)])
                        for d in (20.0, 10.0))
        assert fine < 0.6 * coarse


def test_beyond_the_measured_loads_is_marked_as_extrapolated():
    assert measured_load_range(in_to_m(180.0)) == (0.0, pytest.approx(lb_to_kg(3000.0)))
    assert measured_load_range(in_to_m(300.0)) == (0.0, pytest.approx(lb_to_kg(1500.0)))
    # between 240 in (to 3000 lb) and 300 in (to 1500 lb): the smaller range
    assert measured_load_range(in_to_m(270.0)) == (0.0, pytest.approx(lb_to_kg(1500.0)))


def test_grid_points_are_named_and_scheduled():
    points = operating_points([in_to_m(270.0), in_to_m(300.0)], [0.0, lb_to_kg(750.0)])
    assert [p.name for p in points] == ["h270in_load0lb", "h270in_load750lb",
                                        "h300in_load0lb", "h300in_load750lb"]
    assert points[3].natural_frequency == pytest.approx(0.8582, rel=1e-12)  # Table A2 row
    assert points[3].damping_ratio == pytest.approx(0.0287, rel=1e-12)


def test_parameter_sets_follow_the_schedule_on_a_grid():
    grid = operating_points([in_to_m(270.0)], [lb_to_kg(1000.0)])
    sets = parameter_sets(table_a2_points() + grid + table_a2_points()[:1])
    assert list(sets) == ["seed_default"] + [p.name for p in TABLE_A2] + ["h270in_load1000lb"]
    plant = sets["h270in_load1000lb"]["LumpedPlant"]
    assert plant["natural_frequency"] == grid[0].natural_frequency
    assert plant["payload_mass"] == grid[0].load


def test_two_points_with_one_name_are_refused():
    a = operating_points([in_to_m(270.0)], [0.0])
    b = operating_points([in_to_m(270.2)], [0.0])
    with pytest.raises(ParameterError, match="h270in_load0lb"):
        parameter_sets(a + b)


def test_every_parameter_set_equals_table_a2():
    sets = parameter_sets()
    for p in TABLE_A2:
        plant = sets[p.name]["LumpedPlant"]
        assert plant["natural_frequency"] == pytest.approx(p.natural_frequency, rel=1e-12)
        assert plant["damping_ratio"] == pytest.approx(p.damping_ratio, rel=1e-12)


def test_consumers_take_their_conditions_from_the_schedule():
    # One source: outside the table's own module, the schedule and the
    # schedule's report (which compares against the measurements), no code in
    # the packages reads TABLE_A2 directly (tests may, as the reference).
    allowed = {"fmu_src/mastsway/parameters.py", "fmu_src/mastsway/schedule.py",
               "cosim/reports/schedule_report.py"}
    scanned, offenders = [], []
    for folder in (ROOT / "fmu_src", ROOT / "cosim"):
        for path in folder.rglob("*.py"):
            name = path.relative_to(ROOT).as_posix()
            scanned.append(name)
            if name not in allowed and re.search(r"\bTABLE_A2\b", path.read_text()):
                offenders.append(name)
    assert allowed <= set(scanned) and len(scanned) > 30
    assert offenders == []


@pytest.mark.parametrize("h,load,name", [(4.0, 0.0, "fork_height"), (9.5, 0.0, "fork_height"),
                                         (6.0, -1.0, "payload_mass"),
                                         (6.0, 2000.0, "payload_mass"),
                                         (float("nan"), 0.0, "fork_height"),
                                         ("6", 0.0, "fork_height"),
                                         (np.float64(4.0), 0.0, "fork_height = 4.0 m")])
def test_outside_the_table_is_refused(h, load, name):
    with pytest.raises(ParameterError, match=rf"^{name}"):
        operating_point(h, load)


def test_plant_fmu_follows_the_schedule(fmu_paths):
    point = TABLE_A2[4]  # 300 in, 750 lb
    between = (in_to_m(270.0), lb_to_kg(1000.0))
    for (h, load), expected in [((point.fork_height, point.load),
                                 (point.natural_frequency, point.damping_ratio)),
                                (between, operating_point(*between))]:
        with FmuComponent.load(fmu_paths["LumpedPlant"], "p") as plant:
            plant.initialize(0.0, None, {"mast_parameter_source": 2, "drive_mode": 1,
                                         "fork_height": h, "payload_mass": load})
            assert plant.get("sway_frequency") == pytest.approx(expected[0], rel=1e-12)
            assert plant.get("sway_damping_ratio") == pytest.approx(expected[1], rel=1e-12)
    with FmuComponent.load(fmu_paths["LumpedPlant"], "p") as plant, \
            pytest.raises(CosimError, match="fork_height = 3.0 m"):
        plant.initialize(0.0, None, {"mast_parameter_source": 2, "fork_height": 3.0})
