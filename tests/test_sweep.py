"""Studies on dask (`python -m cosim sweep`): the rows do not depend on where
or how the cases ran.

References: a case's row must be the co-simulation of that case run by hand,
one by one in this process (:func:`cosim.studies.study.run_study_case`
called directly, without the engine and without its FMU cache), bit for bit:
the engine only moves cases between processes. A killed worker or an
interrupted run must leave every case exactly once in the Parquet rows.
Short runs (10 ms steps, a few seconds) keep this file quick; the claims do
not depend on the length.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import pytest

from cosim.__main__ import main
from cosim.fmu import CosimError
from cosim.studies import benchmark
from cosim.studies.study import case_id, parse_study, run_study_case
from cosim.studies.sweep import read_parts, read_results, run_cases

#: 2 variants x 3 fork heights x 2 loads x 2 drive lags = 24 cases; 9.6 s is
#: past the residual's instant (release 7.49 s + 2 s).
STUDY_24 = """
name = "small"
variants = ["dashpot_scheduled", "dashpot"]
step_size = 1e-2
stop_time = 9.6
[points]
kind = "grid"
fork_height_in = [180, 270, 360]
payload_lb = [0, 3000]
[sweep]
"controller.lag_time_constant" = [0.04, 0.12]
"""
ENGINE_ONLY = ("case_id", "error", "wall_time", "worker")


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in ENGINE_ONLY} for r in rows]


@pytest.fixture(scope="module")
def study():
    return parse_study(STUDY_24)


@pytest.fixture(scope="module")
def by_hand(study, build_dir):
    """Every case run one by one in this process, no engine."""
    return [run_study_case(c, study.step_size, study.stop_time, build_dir, study.metrics)
            for c in study.cases]


def _short(study, stop=4.0, count=None):
    """The same cases with a shorter run (engine tests that need no residual)."""
    short = replace(study, stop_time=stop)
    return short, list(short.cases[:count])


def test_study_file_gives_the_product_of_its_axes(study):
    assert len(study.cases) == 24
    first = study.cases[0]
    assert (first.variant, first.point, first.parameters) == \
        ("dashpot_scheduled", None, (("controller.lag_time_constant", 0.04),))
    assert abs(first.fork_height - 180 * 0.0254) < 1e-12 and first.payload_mass == 0.0
    overrides = first.overrides()
    # the plant and the scheduled controller at the point, the truck's mass with it
    assert overrides["plant.mast_parameter_source"] == 2
    assert overrides["plant.fork_height"] == overrides["controller.fork_height"] == 180 * 0.0254
    assert overrides["controller.lag_time_constant"] == 0.04
    assert len({case_id(c, study.settings) for c in study.cases}) == 24
    # ids are stable and depend on the settings
    assert case_id(first, study.settings) == case_id(parse_study(STUDY_24).cases[0],
                                                     study.settings)
    assert case_id(first, study.settings) != case_id(first, {**study.settings,
                                                             "step_size": 1e-3})


def test_random_points_follow_the_seed_and_stay_in_the_schedule():
    text = """variants = ["dashpot_scheduled"]
seed = 7
[points]
kind = "random"
count = 50
fork_height_in = { distribution = "uniform", low = 180, high = 360 }
payload_lb = { distribution = "uniform", low = 0, high = 3000 }
[sweep]
"controller.frequency_error" = { distribution = "uniform", low = -0.25, high = 0.25 }
"""
    a, b = parse_study(text), parse_study(text)
    assert a.cases == b.cases and len(a.cases) == 50
    assert parse_study(text.replace("seed = 7", "seed = 8")).cases != a.cases
    for c in a.cases:
        assert 180 * 0.0254 <= c.fork_height <= 360 * 0.0254
        assert 0.0 <= c.payload_mass <= 3000 * 0.45359237
        assert -0.25 <= dict(c.parameters)["controller.frequency_error"] <= 0.25


def test_table_a2_points_are_the_benchmark_parameter_sets():
    # A Table A2 row is the scenario at the row's fork height and load (cosim.scenarios):
    # the plant follows the schedule there, whose f_n and zeta are the parameter set's
    # (the benchmark's) to rounding, and the controller is told the same point.
    from mastsway.schedule import operating_point

    from cosim.variants import load_variant
    study = parse_study('variants = ["dashpot_scheduled"]\n[points]\nkind = "table_a2"')
    assert [c.point for c in study.cases] == benchmark.default_conditions()
    for case in study.cases:
        mine = case.overrides()
        theirs = load_variant("dashpot_scheduled").condition(case.point)
        assert mine["plant.mast_parameter_source"] == 2
        assert mine["plant.payload_mass"] == theirs["plant.payload_mass"]
        assert mine["controller.fork_height"] == mine["plant.fork_height"] == case.fork_height
        f_n, zeta = operating_point(mine["plant.fork_height"], mine["plant.payload_mass"])
        assert f_n == pytest.approx(theirs["plant.natural_frequency"], rel=1e-12)
        assert zeta == pytest.approx(theirs["plant.damping_ratio"], rel=1e-12)


def test_local_cluster_of_two_gives_the_rows_of_one_by_one_in_process(study, by_hand,
                                                                      build_dir):
    result = run_cases(study.cases, study.task(build_dir), study.settings, workers=2,
                       fmu_dir=build_dir, progress=False)
    assert _strip(result.rows) == by_hand  # bit for bit
    assert len({r["worker"] for r in result.rows}) == 2
    assert not result.errors and result.ran == 24
    assert all(r["residual_percent_of_braking"] is not None for r in result.rows)


def _wait_for_file(path, seconds):
    end = time.monotonic() + seconds
    while not path.is_file():
        if time.monotonic() > end:
            raise TimeoutError(f"{path} did not appear in {seconds} s")
        time.sleep(0.2)


def test_scheduler_and_two_worker_processes_give_the_same_rows(study, by_hand, build_dir,
                                                               tmp_path):
    """`dask scheduler` and two `dask worker` processes on localhost, as by hand."""
    from distributed import Client

    file = tmp_path / "scheduler.json"
    procs = []
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(file)], **quiet))
        _wait_for_file(file, 60)
        for _ in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(file),
                 "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"], **quiet))
        with Client(scheduler_file=str(file), timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
            address = client.scheduler.address
        assert address.startswith("tcp://127.0.0.1:")
        result = run_cases(study.cases, study.task(build_dir), study.settings,
                           scheduler=address, fmu_dir=build_dir, progress=False)
        assert _strip(result.rows) == by_hand
        assert len({r["worker"] for r in result.rows}) == 2
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_a_killed_worker_loses_and_duplicates_no_case(study, build_dir, tmp_path):
    from distributed import Client, LocalCluster

    from cosim.studies.sweep import write_part

    # Cases of 120 s (0.1-0.5 s each), and the first row file's cost (0.8 s: pyarrow's
    # first table) paid before: with 4 s cases every batch was done before the first
    # batch's rows were written, and no worker was busy to kill
    write_part(tmp_path / "warm-up", [{"case_id": "0", "x": 1.0}])
    short, todo = _short(study, stop=120.0, count=16)
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        pids = client.run(os.getpid)

        def kill_a_busy_worker(done):
            if killed:
                return
            # on a loaded machine the scheduler may not yet have handed out the next
            # batch when this one is reported: look for a busy worker for a while
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                busy = [w for w, tasks in client.processing().items() if tasks]
                if busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append(busy[0])
                    return
                time.sleep(0.01)

        result = run_cases(todo, short.task(build_dir), short.settings, tmp_path / "out",
                           client=client, batch_size=2,
                           fmu_dir=build_dir, progress=False, on_batch=kill_a_busy_worker)
    assert killed, "no worker was busy after the first batch"
    written = read_parts(tmp_path / "out")
    ids = [r["case_id"] for r in written]
    assert sorted(ids) == sorted(case_id(c, short.settings) for c in todo)  # each once
    assert len(result.rows) == 16 and not result.errors
    assert [r["case_id"] for r in read_results(tmp_path / "out")] == \
        [case_id(c, short.settings) for c in todo]


def test_resume_runs_only_the_missing_cases(study, build_dir, tmp_path):
    short, todo = _short(study, stop=4.0, count=8)
    out = tmp_path / "out"

    def interrupt_after_two_batches(done):
        if done >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_cases(todo, short.task(build_dir), short.settings, out, workers=1, batch_size=2,
                  fmu_dir=build_dir, progress=False, on_batch=interrupt_after_two_batches)
    assert len(read_parts(out)) == 4 and not (out / "results.parquet").exists()
    again = run_cases(todo, short.task(build_dir), short.settings, out, workers=1,
                      batch_size=2, fmu_dir=build_dir, progress=False)
    assert (again.ran, again.reused) == (4, 4)
    assert sorted(r["case_id"] for r in read_parts(out)) == \
        sorted(case_id(c, short.settings) for c in todo)
    fresh = run_cases(todo, short.task(build_dir), short.settings, workers=1,
                      fmu_dir=build_dir, progress=False)
    assert _strip(read_results(out)) == _strip(fresh.rows)
    done = run_cases(todo, short.task(build_dir), short.settings, out, workers=1,
                     fmu_dir=build_dir, progress=False)
    assert (done.ran, done.reused) == (0, 8)


def test_a_case_whose_fmu_fails_is_recorded_and_the_study_goes_on(build_dir):
    study = parse_study("""variants = ["dashpot_scheduled"]
step_size = 1e-2
stop_time = 4.0
[points]
kind = "grid"
fork_height_in = [270]
payload_lb = [1500]
[sweep]
"controller.lag_time_constant" = [0.08, -1.0, 0.1]
""")
    result = run_cases(study.cases, study.task(build_dir), study.settings, workers=1,
                       fmu_dir=build_dir, progress=False)
    errors = [r["error"] for r in result.rows]
    assert errors[0] is None and errors[2] is None
    assert errors[1] == ("controller: exitInitializationMode failed: lag_time_constant = "
                         "-1.0 s: must be a finite number >= 0")
    assert result.rows[1]["controller.lag_time_constant"] == -1.0  # its inputs kept


BAD = {
    "unknown variant": ('variants = ["dashpot_schedueld"]', "'variants': unknown variant "
                        "'dashpot_schedueld'"),
    "unknown parameter": ('variants = ["dashpot"]\n[sweep]\n"controller.gian" = [1.0]',
                          "'sweep.controller.gian': unknown parameter 'gian' of Dashpot"),
    "unknown instance": ('variants = ["open_loop"]\n[sweep]\n"controller.gain" = [1.0]',
                         "'sweep.controller.gain': variant open_loop has no instance"),
    "output, not a parameter": ('variants = ["dashpot"]\n[sweep]\n'
                                '"plant.deflection" = [1.0]', "unknown parameter 'deflection'"),
    "empty list": ('variants = ["dashpot"]\n[sweep]\n"controller.gain" = []',
                   "'sweep.controller.gain': empty list"),
    "empty range (num)": ('variants = ["dashpot"]\n[sweep]\n'
                          '"controller.gain" = { start = 1, stop = 2, num = 0 }',
                          "'sweep.controller.gain': num = 0: must be a whole number >= 1"),
    "empty range (step)": ('variants = ["dashpot"]\n[sweep]\n'
                           '"controller.gain" = { start = 2, stop = 1, step = 0.5 }',
                           "'sweep.controller.gain': start = 2.0, stop = 1.0, step = 0.5: "
                           "empty range"),
    "unknown distribution": ('variants = ["dashpot"]\n[sweep]\n'
                             '"controller.gain" = { distribution = "gauss", mean = 1 }',
                             "distribution 'gauss': choose from uniform"),
    "low above high": ('variants = ["dashpot"]\n[sweep]\n"controller.gain" = '
                       '{ distribution = "uniform", low = 2, high = 1 }', "needs low < high"),
    "negative std": ('variants = ["dashpot"]\n[sweep]\n"controller.gain" = '
                     '{ distribution = "normal", mean = 1, std = -1 }', "std = -1.0: must be > 0"),
    "missing bound": ('variants = ["dashpot"]\n[sweep]\n"controller.gain" = '
                      '{ distribution = "uniform", low = 1 }', "missing high"),
    "point out of schedule": ('variants = ["dashpot"]\n[points]\nkind = "grid"\n'
                              'fork_height_in = [100]\npayload_lb = [0]',
                              "'points.fork_height_in': 100.0 is outside the schedule"),
    "bad point kind": ('variants = ["dashpot"]\n[points]\nkind = "lattice"',
                       "'points.kind': 'lattice': choose from table_a2, grid, random"),
    "unknown key": ('variants = ["dashpot"]\nstop = 3', "'stop': unknown key"),
    "unknown metric": ('variants = ["dashpot"]\nmetrics = ["residual"]',
                       "'metrics': unknown metric 'residual'"),
    "not whole steps": ('variants = ["dashpot"]\nstep_size = 0.03\nstop_time = 1.0',
                        "'stop_time': 1.0 s is not a whole number of steps"),
    "integers of floats": ('variants = ["observer_lqg"]\n[sweep]\n"accelerometer.seed" = '
                           '{ distribution = "integers", low = 1.5, high = 9 }',
                           "integers distribution low = 1.5: must be an integer"),
    "integers reversed": ('variants = ["observer_lqg"]\n[sweep]\n"accelerometer.seed" = '
                          '{ distribution = "integers", low = 9, high = 1 }', "needs low <= high"),
    "tied, one instance missing": ('variants = ["observer_lqg"]\n[sweep]\n'
                                   '"controller+shaperr.frequency_error" = [0.1]',
                                   "variant observer_lqg has no instance 'shaperr'"),
    "tied twice the same": ('variants = ["observer_lqg"]\n[sweep]\n'
                            '"shaper+shaper.frequency_error" = [0.1]', "distinct instance names"),
}


def test_a_tied_key_sets_one_draw_on_each_instance_and_seeds_are_whole_numbers():
    """``a+b.parameter`` gives both instances the same value in every case (the
    schedule's frequency error on the observer and the shaper, as the benchmark sets
    it); an ``integers`` draw gives Python ints from low to high inclusive."""
    study = parse_study("""
name = "tied"
variants = ["observer_lqg"]
seed = 3
[points]
kind = "random"
count = 50
[sweep]
"controller+shaper.frequency_error" = { distribution = "uniform", low = -0.25, high = 0.25 }
"accelerometer.seed" = { distribution = "integers", low = 1, high = 3 }
""")
    assert len(study.cases) == 50
    for case in study.cases:
        p = dict(case.parameters)
        assert p["controller.frequency_error"] == p["shaper.frequency_error"]
        assert -0.25 <= p["controller.frequency_error"] <= 0.25
        assert type(p["accelerometer.seed"]) is int and 1 <= p["accelerometer.seed"] <= 3
    assert {dict(c.parameters)["accelerometer.seed"] for c in study.cases} == {1, 2, 3}
    assert "controller.frequency_error" in study.swept and "shaper.frequency_error" in study.swept


@pytest.mark.parametrize("name", BAD)
def test_a_bad_study_is_refused_in_one_line_naming_the_key(name):
    text, expected = BAD[name]
    with pytest.raises(CosimError) as info:
        parse_study(text)
    message = str(info.value)
    assert expected in message and "\n" not in message


def test_cli_refuses_a_bad_study_before_any_work(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(BAD["unknown parameter"][0])
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: study key 'sweep.controller.gian'")
    assert not (tmp_path / "out").exists()


def test_cli_runs_a_study_and_writes_rows_and_figures(build_dir, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(STUDY_24.replace("[180, 270, 360]", "[270]").replace("[0, 3000]", "[1500]"))
    args = ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
            "--build", str(build_dir)]
    assert main(args + ["--limit", "1"]) == 0  # a sample first: the study's first case
    assert "(the first 1 of 4: --limit): 1 cases (1 run now" in capsys.readouterr().out
    assert main(args) == 0  # the rest
    out = capsys.readouterr().out
    assert "4 cases (3 run now on 1 worker(s), 1 already in" in out and "worst residual" in out
    for name in ("results.parquet", "meta.json", "study.toml", "axes.png", "points.png"):
        assert (tmp_path / "out" / name).is_file(), name
    assert main(args) == 0  # a rerun resumes: nothing left to run
    assert "4 cases (0 run now" in capsys.readouterr().out


def test_benchmark_runs_through_the_engine_unchanged(build_dir):
    todo = benchmark.cases(["open_loop", "dashpot_scheduled"], ["h180in_load0lb"],
                           ["nominal", "drive_lag"])
    by_hand = benchmark.add_open_loop_share(
        [benchmark.run_case(c, 1e-2, 4.0, build_dir) for c in todo])
    assert benchmark.run_cases(todo, 1e-2, 4.0, build_dir, workers=2) == by_hand


def test_the_summary_quantiles_of_cases_not_settled_are_not_settled():
    """A 95% quantile at or past a case that never settled (settling inf) is '> run',
    without numpy's warning of inf - inf (it printed 'invalid value' to the user)."""
    import warnings

    from cosim.reports.study_report import summary_table

    rows = [{"variant": "v", "plant": "p", "error": None, "residual_percent_of_braking": 0.1,
             "settling_time": s} for s in [0.5] * 18 + [float("inf")] * 2]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        text = summary_table(rows)
    # settling: worst, 95%, median, then the count not settled
    settling = text.splitlines()[-1].split("0.1")[-1].split()
    assert settling == [">", "run", ">", "run", "0.5", "2"], text
