"""The benchmark of every variant at every operating point (`python -m cosim benchmark`).

References: a benchmark row must be the same co-simulation as running the
variant at that parameter set by hand (cosim.variants.run_variant); for the
open loop the linear sway damping must be the point's own damping ratio (the
lumped plant in acceleration mode is the clamped mast: poles
-zeta w_n +- j w_n sqrt(1 - zeta^2)); spreading the cases over processes
must not change a bit. The sway target is issue 11's (cosim.studies.benchmark
.TARGETS), measured on the recommended variant in every study.
"""

import csv

import numpy as np
import pytest

from cosim.__main__ import main
from cosim.analysis import linear_variant
from cosim.fmu import CosimError
from cosim.reports.benchmark_report import summary_table, worst_cases
from cosim.studies.benchmark import (COLUMNS, DRIVE_LAGS, FREQUENCY_ERRORS, STUDIES, TARGETS,
                                     Case, applicable, cases, run_case, run_cases, summary,
                                     verdict, write_csv)
from cosim.variants import load_variant, run_variant, variant_names

STEP = 1e-2  # short runs where the claim does not depend on the step
RECOMMENDED = "dashpot_scheduled"  # README names it


def test_the_studies_are_built_from_the_variants():
    all_cases = cases()
    nominal = [c for c in all_cases if c.study == "nominal"]
    assert len(nominal) == 12 * len(variant_names())
    assert all_cases[0] == Case("open_loop", "h360in_load0lb")
    scheduled = {c.variant for c in all_cases if c.study == "frequency_error"}
    assert scheduled == {"dashpot_scheduled", "pma_passive_scheduled", "pma_active_scheduled",
                         "shaper_zv", "shaper_zvd", "shaper_ei", "shaper_dashpot",
                         "observer_lqg", "observer_dashpot", "reach_lqg", "reach_absorber"}
    lagged = {c.variant for c in all_cases if c.study == "drive_lag"}
    assert lagged == {"dashpot", "dashpot_scheduled", "shaper_dashpot", "observer_lqg",
                      "observer_dashpot", "reach_lqg", "reach_absorber"}
    # the reach plant has no continuous mast beneath it (yet): not in that study
    continuous = {c.variant for c in all_cases if c.study == "continuous"}
    assert continuous == set(variant_names()) - {"reach_lqg", "reach_absorber"}
    mine = cases([RECOMMENDED])
    assert len(mine) == 12 * (1 + len(FREQUENCY_ERRORS) + len(DRIVE_LAGS) + 1)
    assert cases(["dashpot", "dashpot"], ["seed_default", "seed_default"], ["nominal"]) == \
        [Case("dashpot", "seed_default")]  # a name given twice runs once


def test_a_perturbed_case_sets_the_design_not_the_plant():
    variant = load_variant("shaper_dashpot")
    o = Case("shaper_dashpot", "h240in_load0lb", frequency_error=-0.1).overrides(variant)
    assert o["controller.frequency_error"] == o["shaper.frequency_error"] == -0.1
    assert not any(k.startswith("plant.frequency") for k in o)
    o = Case("shaper_dashpot", "h240in_load0lb", drive_lag=0.12).overrides(variant)
    assert o["controller.lag_time_constant"] == 0.12
    assert variant.parameters_of("Dashpot", o)["design_lag_time_constant"] == 0.08


@pytest.mark.parametrize("kwargs,message", [({"variants": ["nope"]}, "variant 'nope'"),
                                            ({"conditions": ["h1in"]}, "condition 'h1in'"),
                                            ({"studies": ["wind"]}, "study 'wind'"),
                                            ({"variants": []}, "no variant given"),
                                            ({"conditions": []}, "no condition given")])
def test_unknown_names_are_refused(kwargs, message):
    with pytest.raises(CosimError, match=message):
        cases(**kwargs)


def test_a_row_is_the_co_simulation_at_that_condition(build_dir):
    case = Case("dashpot_scheduled", "h240in_load1500lb", frequency_error=0.1)
    row = run_case(case, STEP, 11.0, build_dir)
    variant = load_variant(case.variant)
    by_hand = run_variant(variant, STEP, 11.0, build_dir, case.overrides(variant))
    for key, value in by_hand.metrics.as_dict().items():
        assert row[key] == value, key
    assert row["study"] == "frequency_error"
    assert row["linear_sway_damping"] == pytest.approx(
        linear_variant(variant, case.overrides(variant)).sway_damping(), rel=1e-12)
    assert row["natural_frequency"] == pytest.approx(1.0814, rel=1e-12)  # Table A2
    assert row["fork_height"] == pytest.approx(240 * 0.0254)


def test_open_loop_damping_is_the_points_damping_ratio(build_dir):
    rows = run_cases(cases(["open_loop"], studies=["nominal"]), STEP, 1.0, build_dir)
    for row in rows:
        assert row["linear_sway_damping"] == pytest.approx(row["damping_ratio"], rel=1e-9)


def test_processes_give_the_same_rows(build_dir):
    todo = cases(["open_loop", "dashpot_scheduled"], ["h180in_load0lb"], ["nominal",
                                                                         "continuous"])
    assert run_cases(todo, STEP, 3.0, build_dir, workers=2) == \
        run_cases(todo, STEP, 3.0, build_dir)


@pytest.mark.long  # 96 runs of 12 s: the long tier (tests/README.md)
def test_the_recommended_variant_meets_the_sway_target_in_every_study(build_dir):
    # Issue 11: 12 points x (nominal, +-10/25% frequency error, 40/120 ms lag, the
    # continuous plant), 80 ms design lag, corrective acceleration limited to
    # 0.5 m/s^2; 1 ms steps as in `python -m cosim benchmark`. A benchmark, not a
    # timing. Stop at 12 s: the residual is taken at 9.49 s and the band from
    # 7.49 s on (the benchmark's 13 s only shows more of the band held).
    studies = STUDIES
    rows = run_cases(cases([RECOMMENDED], studies=studies), 1e-3, 12.0, build_dir,
                     workers=2)
    print()
    print(summary_table(rows))
    print(worst_cases(rows, RECOMMENDED))
    per = summary(rows)[RECOMMENDED]
    ok, missed = verdict(RECOMMENDED, per)
    assert ok, missed
    for study, limits in TARGETS.items():
        if study not in applicable(RECOMMENDED):  # e.g. faults: it reads no sensors
            continue
        for key, limit in limits.items():
            assert per[study][key].worst <= limit, (study, key)
    # every run within the limit the drive allows, with a margin
    assert max(r["peak_corrective_acceleration"] for r in rows) <= 0.45
    assert {r["study"] for r in rows} == set(studies) & applicable(RECOMMENDED)


def test_csv_table_and_command_line(build_dir, tmp_path, capsys):
    rows = run_cases(cases(["open_loop", "dashpot_scheduled"], ["h300in_load750lb"],
                           ["nominal", "continuous"]), STEP, 11.0, build_dir)
    path = write_csv(rows, tmp_path / "b.csv")
    with path.open() as f:
        read = list(csv.DictReader(f))
    assert list(read[0]) == list(COLUMNS) and len(read) == len(rows) == 4
    assert all(r["linear_sway_damping"] == "" for r in read if r["plant"] == "ContinuousPlant")
    # % of open loop: the open loop is 100% of itself at its point and plant
    for r in rows:
        if r["variant"] == "open_loop":
            assert r["residual_percent_of_open_loop"] == pytest.approx(100.0)
    text = summary_table(rows)
    assert "dashpot_scheduled" in text and "not run" in text  # its lag study is missing
    assert main(["benchmark", "--variants", "open_loop,shaper_zv", "--conditions",
                 "h180in_load0lb", "--studies", "nominal,frequency_error", "--step", "0.01",
                 "--out", str(tmp_path), "--build", str(build_dir)]) == 0
    out = capsys.readouterr().out
    assert "6 runs" in out and (tmp_path / "benchmark.csv").exists()
    assert (tmp_path / "benchmark_points.png").stat().st_size > 20_000
    assert (tmp_path / "benchmark_sensitivity.png").stat().st_size > 20_000
    assert main(["benchmark", "--conditions", "nowhere", "--build", str(build_dir)]) == 1
    assert "condition 'nowhere'" in capsys.readouterr().err
    a_file = tmp_path / "benchmark.csv"  # --out must be a folder: refused before any run
    assert main(["benchmark", "--variants", "open_loop", "--conditions", "seed_default",
                 "--out", str(a_file / "sub"), "--build", str(build_dir)]) == 1
    assert "--out" in capsys.readouterr().err


def test_the_report_prints_the_tables_again_from_the_csv(build_dir, tmp_path, capsys):
    # cosim.reports.benchmark_report reads benchmark.csv back: the same summary as
    # the rows the benchmark ran (README's table comes from it).
    from cosim.reports.benchmark_report import main as report_main
    from cosim.studies.benchmark import read_csv

    rows = run_cases(cases(["open_loop", "shaper_zv"], ["h300in_load750lb"], ["nominal"]),
                     STEP, 11.0, build_dir)
    path = write_csv(rows, tmp_path / "benchmark.csv")
    assert read_csv(path) == [{k: r[k] for k in COLUMNS} for r in rows]
    assert report_main([str(path)]) == 0
    out = capsys.readouterr().out
    assert summary_table(rows) in out
    shaper = next(line for line in out.splitlines() if line.startswith("shaper_zv"))
    assert shaper.split()[-3] == f"{rows[1]['command_end_delay']:.2g}"  # the delay column
    # the truck at rest: worst speed (mm/s) / position error (mm), then the verdict
    assert shaper.split()[-2] == (f"{1e3 * rows[1]['rest_speed']:.2g}/"
                                  f"{1e3 * rows[1]['rest_position_error']:.2g}")
    assert rows[1]["at_rest"] is True and read_csv(path)[1]["at_rest"] is True
    assert "trucks not at rest after a stop (1 mm/s, 10 mm against the driver's command): none" in out
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    assert report_main([str(tmp_path / "other.csv")]) == 1
    assert "not a benchmark CSV" in capsys.readouterr().err


def test_the_faults_study_times_each_fault_against_the_release():
    """Only a variant that reads sensors has a faults study; each fault is timed from the
    manoeuvre's release (seed 7.49 s, harsh 6.49 s: Manoeuvre and NAMED['harsh'])."""
    from cosim.studies.benchmark import FAULTS

    assert {c.variant for c in cases(studies=["faults"])} == {"observer_lqg", "observer_dashpot",
                                                              "reach_absorber", "reach_lqg"}
    # the reach variant has no wheel encoder: its faults are the accelerometer's
    reach = {c.fault for c in cases(["reach_lqg"], ["seed_default"], ["faults"])}
    assert reach == set(FAULTS) - {"lost encoder"}
    for manoeuvre, release in ((None, 7.49), ("harsh", 6.49)):
        found = cases(["observer_lqg"], ["h360in_load0lb"], ["faults"], manoeuvre=manoeuvre)
        assert [c.fault for c in found] == list(FAULTS)
        variant = load_variant("observer_lqg")
        times = {c.fault: {k: v for k, v in c.overrides(variant).items() if "fault" in k}
                 for c in found}
        assert times["stuck accelerometer"] == {"accelerometer.fault": 1,
                                                "accelerometer.fault_time": pytest.approx(
                                                    release - 0.3, abs=1e-12)}
        assert times["twice the noise"]["accelerometer.fault_time"] == 0.0
        assert times["three times the noise"] == {"accelerometer.fault": 3,
                                                  "accelerometer.fault_time": 0.0,
                                                  "accelerometer.fault_noise_factor": 3.0}
        assert times["lost encoder"] == {"encoder.fault": 1,
                                         "encoder.fault_time": pytest.approx(release - 1.5,
                                                                              abs=1e-12)}


# --- the noise as a distribution (issue 35) ------------------------------------------
def test_noise_seeds_multiply_the_sensor_cases_of_the_noise_studies_only():
    from cosim.studies.benchmark import FAULTS, NOISE_STUDIES, noise_seed

    points = ["h360in_load0lb", "h180in_load3000lb"]
    once = cases(["observer_lqg", "dashpot_scheduled"], points)
    many = cases(["observer_lqg", "dashpot_scheduled"], points, noise_seeds=20)
    noisy = [c for c in once if c.variant == "observer_lqg" and c.study in NOISE_STUDIES]
    assert len(many) == len(once) + 19 * len(noisy)
    assert all(c.noise_seed is None for c in many
               if c.variant == "dashpot_scheduled" or c.study not in NOISE_STUDIES)
    assert {c.study for c in noisy} == set(NOISE_STUDIES)
    assert sum(c.study == "faults" for c in noisy) == 2 * len(FAULTS)
    seeds = [c.noise_seed for c in many if c.noise_seed is not None]
    # independent streams: no seed twice over 20 draws of 2 x (1 + 4 + 5) cases
    assert len(seeds) == 20 * len(noisy) and len(set(seeds)) == len(seeds)
    assert all(1 <= s <= 2**31 - 1 for s in seeds)
    # the same seeds in every run of the benchmark, the case's own
    assert [c.noise_seed for c in cases(["observer_lqg"], points, noise_seeds=20)] == \
        [c.noise_seed for c in many if c.variant == "observer_lqg"]
    first = noisy[0]
    assert noise_seed(first, 0) != noise_seed(first, 1)
    with pytest.raises(CosimError, match="--noise-seeds 0"):
        cases(["observer_lqg"], points, noise_seeds=0)


def test_each_draw_runs_its_own_seed_and_the_summary_gives_the_distribution(build_dir):
    from cosim.reports.benchmark_report import noise_table

    found = cases(["observer_lqg"], ["h360in_load1500lb"], ["nominal"], noise_seeds=4)
    rows = [run_case(c, 1e-3, 11.0, build_dir) for c in found]
    # the seed each row names is the one the accelerometer reported after initialization
    assert [r["noise_seed"] for r in rows] == [c.noise_seed for c in found]
    residuals = [r["residual_percent_of_braking"] for r in rows]
    assert len(set(residuals)) == 4  # four draws, four different runs
    figure = summary(rows)["observer_lqg"]["nominal"]["residual_percent_of_braking"]
    assert figure.runs == 4 and figure.worst == max(residuals)
    assert figure.median == pytest.approx(float(np.median(residuals)), rel=1e-15)
    assert figure.p95 == max(residuals)  # of 4 runs the 95 % order statistic is the 4th
    assert f"noise seed {rows[int(np.argmax(residuals))]['noise_seed']}" in figure.where
    text = noise_table(rows)
    assert "4 accelerometer seeds per case" in text and "observer_lqg" in text
    assert noise_table([dict(r, noise_seed=None) for r in rows]) == ""


def test_the_reach_variants_run_beside_the_others_with_the_payloads_travel(build_dir):
    # issue 36: the reach variants in the benchmark, the operator's wait (settling from
    # their release) and the payload's travel relative to the mast top in the table; no
    # continuous mast beneath the reach plant, so that study is not applicable, not
    # "not run" (1 ms: the ram's oil column and the accelerometer's 1 kHz need it)
    assert "continuous" not in applicable("reach_lqg")
    rows = run_cases(cases(["dashpot_scheduled", "reach_lqg"], ["h180in_load0lb"],
                           ["nominal", "continuous"]), 1e-3, 11.0, build_dir)
    assert [(r["variant"], r["study"]) for r in rows] == [
        ("dashpot_scheduled", "nominal"), ("reach_lqg", "nominal"),
        ("dashpot_scheduled", "continuous")]
    reach = rows[1]
    assert 1e-3 < reach["peak_stroke"] < 0.1  # the payload moved on the ram, within 100 mm
    line = next(x for x in summary_table(rows).splitlines() if x.startswith("reach_lqg "))
    assert f"{1e3 * reach['peak_stroke']:.3g}" in line.split() and "n/a" in line.split()
    _, missed = verdict("reach_lqg", summary(rows)["reach_lqg"], skip=("frequency_error",
                                                                     "drive_lag", "faults"))
    assert not any("continuous" in m for m in missed)
