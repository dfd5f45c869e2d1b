"""A study whose cluster loses every worker ends in one line, its rows kept (issue 31).

`make test` once waited more than 50 minutes in the sweep engine's completion
loop: the case that kills its worker had killed them all, and the nannies of
the loaded machine had given up restarting them. Every wait of a study on
dask now ends once the cluster has had no worker for the patience
(``cosim.studies.sweep.PATIENCE``, 60 s; a few seconds here): one CosimError
line that says so, the rows written so far kept in ``out/rows``, and the same
call resumes from them. References: the rows a complete study gives (case n
gives n squared, `deadly_task.py`); the time limit of two minutes is the
issue's.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.fmu import CosimError

#: Seconds of patience here: long enough for a worker's restart between two looks.
PATIENCE = 5.0
#: The issue's bound on a study that lost its cluster, s.
BOUND = 120.0


def _resumed_rows(out, kept):
    """The study rerun in this process: it must run only the cases not kept."""
    import deadly_task

    from cosim.studies.sweep import run_cases

    cases = [deadly_task.Case(i) for i in range(6)]
    again = run_cases(cases, deadly_task.harmless, {}, out, workers=1, progress=False)
    assert again.reused == len(kept) and again.ran == 6 - len(kept)
    assert sorted(r["n"] for r in again.rows) == list(range(6))
    return again


def test_a_study_whose_workers_are_not_restarted_ends_in_one_line(tmp_path, monkeypatch):
    # What the CI run saw, made certain: a case kills its worker, and the nannies fail to
    # start a new one (as on the loaded machine: "Failed to restart worker after its
    # process exited"), so once the poison has killed both workers none is left.
    import cloudpickle
    from distributed import Nanny

    import deadly_task
    from cosim.studies.sweep import read_parts, run_cases

    started = Nanny.instantiate

    async def first_start_only(self):
        if getattr(self, "_started_once", False):
            raise RuntimeError("no new worker process (the test's nanny gave up)")
        self._started_once = True
        return await started(self)

    monkeypatch.setattr(Nanny, "instantiate", first_start_only)
    cloudpickle.register_pickle_by_value(deadly_task)
    cases = [deadly_task.Case(i) for i in range(6)]
    out = tmp_path / "out"
    begin = time.monotonic()
    with pytest.raises(CosimError) as raised:
        run_cases(cases, deadly_task.run, {}, out, workers=2, batch_size=1, progress=False,
                  patience=PATIENCE)
    took = time.monotonic() - begin
    message = str(raised.value)
    assert "\n" not in message
    assert f"dask: the cluster has had no worker for {PATIENCE:g} s" in message, message
    assert f"are in {out}, and the same command resumes" in message
    assert took < BOUND
    kept = read_parts(out)
    assert all(r["error"] is None and r["value"] == r["n"] ** 2 for r in kept)
    assert deadly_task.POISON not in [r["n"] for r in kept]
    assert len({r["case_id"] for r in kept}) == len(kept)
    assert f"the {len(kept)} cases done" in message
    monkeypatch.undo()
    _resumed_rows(out, kept)


def test_a_slow_restart_does_not_cost_the_cluster_its_worker(tmp_path, monkeypatch):
    # Why the nannies "stopped restarting": dask's cluster closes the nanny of a worker
    # still gone `distributed.deploy.lost-worker-timeout` (15 s) after one of its losses.
    # The poison kills 8 workers; on the loaded machine one of those checks fell between a
    # death and the restart, and the nanny was closed for good. A study's own LocalCluster
    # now leaves restarts to the nannies (sweep.LOST_WORKER_TIMEOUT): here restarts take
    # 1 s more and the timeout is set to 0.3 s, and the study still gives its rows.
    import asyncio

    import cloudpickle
    import dask
    from distributed import Nanny

    import deadly_task
    from cosim.studies.sweep import run_cases

    started = Nanny.instantiate

    async def slowly(self):
        if getattr(self, "_started_once", False):
            await asyncio.sleep(1.0)  # a loaded machine's restart
        self._started_once = True
        return await started(self)

    monkeypatch.setattr(Nanny, "instantiate", slowly)
    cloudpickle.register_pickle_by_value(deadly_task)
    cases = [deadly_task.Case(i) for i in range(6)]
    with dask.config.set({"distributed.deploy.lost-worker-timeout": "0.3s"}):
        result = run_cases(cases, deadly_task.run, {}, tmp_path / "out", workers=2,
                           batch_size=3, progress=False, patience=30.0)
        assert dask.config.get("distributed.deploy.lost-worker-timeout") == "0.3s"  # given back
    assert [r["n"] for r in result.rows if r["error"]] == [deadly_task.POISON]
    assert sorted(r["value"] for r in result.rows if not r["error"]) == [0, 1, 9, 16, 25]


def _start(args):
    """``dask ARGS`` in a child process, this folder on its path (``deadly_task``)."""
    path = os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": path})


def test_a_sweep_whose_workers_are_killed_from_outside_ends_in_one_line(build_dir, tmp_path):
    # `cosim sweep --scheduler` on a scheduler whose two workers (no nannies: nothing
    # restarts them) are SIGKILLed while the study runs: one line, within two minutes.
    from test_hostile_input_2 import SMALL_STUDY, _study_file
    from test_sweep import _wait_for_file

    from cosim.studies.sweep import read_parts

    file = tmp_path / "scheduler.json"
    scheduler = _start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--scheduler-file", str(file)])
    workers = []
    try:
        _wait_for_file(file, 60)
        address = json.loads(file.read_text())["address"]
        workers = [_start(["worker", address, "--nthreads", "1", "--no-nanny",
                           "--no-dashboard"]) for _ in range(2)]
        # 16 cases of 120 s, about 0.5 s each: still running when the workers die
        heights = ", ".join(str(h) for h in range(180, 361, 12))
        study = _study_file(tmp_path, SMALL_STUDY.replace("stop_time = 1.0", "stop_time = 120.0")
                            .replace("[180, 360]", f"[{heights}]"))
        out = tmp_path / "out"
        sweep = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", str(study), "--out",
                                  str(out), "--scheduler", address, "--batch-size", "1",
                                  "--patience", str(PATIENCE), "--build", str(build_dir)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + BOUND
        while not list((out / "rows").glob("part-*.parquet")):
            assert time.monotonic() < deadline and sweep.poll() is None, "no case finished"
            time.sleep(0.1)
        for worker in workers:
            worker.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        _, err = sweep.communicate(timeout=BOUND)
        assert time.monotonic() - killed < BOUND
        assert sweep.returncode == 1, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert f"dask: the cluster has had no worker for {PATIENCE:g} s" in lines[0], err
        assert "the same command resumes" in lines[0]
        kept = read_parts(out)  # every part whole, one row per case
        assert kept and len({r["case_id"] for r in kept}) == len(kept) < 16
        assert all(r["error"] is None for r in kept)
        assert f"the {len(kept)} cases done are in {out}" in lines[0]
    finally:
        for p in (*workers, scheduler):
            if p.poll() is None:
                p.kill()
            p.wait()


def test_a_scheduler_without_workers_is_one_line_after_the_patience(tmp_path):
    # No worker ever came (a cluster whose jobs never started): the same end, and the
    # time it took is the patience, not for ever.
    import deadly_task

    from cosim.studies.sweep import run_cases

    file = tmp_path / "scheduler.json"
    scheduler = _start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--scheduler-file", str(file)])
    try:
        from test_sweep import _wait_for_file

        _wait_for_file(file, 60)
        address = json.loads(file.read_text())["address"]
        begin = time.monotonic()
        with pytest.raises(CosimError, match=r"no worker for 2 s .*the 0 cases done are in"):
            run_cases([deadly_task.Case(0)], deadly_task.harmless, {}, tmp_path / "out",
                      scheduler=address, progress=False, patience=2.0)
        assert time.monotonic() - begin < 30
    finally:
        scheduler.kill()
        scheduler.wait()


def test_a_cluster_left_without_workers_is_one_line_not_a_wait_forever(monkeypatch):
    # Every wait on the study's tasks (issue 31: the main loop waited for ever when the
    # nannies gave up restarting the workers of a CI machine under load) goes through one
    # helper: no worker for the patience is one CosimError, a scheduler that does not
    # answer counts as one without workers, and a worker seen again restarts the count.
    import types

    from cosim.fmu import CosimError
    from cosim.studies import sweep

    clock = [0.0]
    monkeypatch.setattr(sweep, "time", types.SimpleNamespace(monotonic=lambda: clock[0]))

    def attempts(succeed_at=None):
        count = [0]

        def attempt(seconds):  # a wait of ``seconds`` that sees nothing done
            count[0] += 1
            clock[0] += seconds
            if count[0] == succeed_at:
                return "done"
            raise TimeoutError

        return attempt

    class Scheduler:
        def __init__(self, answers):
            self.answers, self.asked = list(answers), 0

        def nthreads(self, callback_timeout=None):
            self.asked += 1
            answer = self.answers.pop(0) if self.answers else {}
            if isinstance(answer, Exception):
                raise answer
            return answer

    with pytest.raises(CosimError, match="the cluster has had no worker for 2.5 s"):
        sweep._patiently(Scheduler([]), attempts(), patience=2.5)
    assert clock[0] == 4 * sweep.TICK  # the first look without a worker, then 2.5 s more
    with pytest.raises(sweep.NoWorkers):
        sweep._patiently(Scheduler([OSError("gone"), TimeoutError()] * 9), attempts(),
                         patience=2.5)
    worker = {"tcp://127.0.0.1:1": 1}
    flickering = Scheduler(([{}, {}, worker]) * 20)  # two looks without, one with
    assert sweep._patiently(flickering, attempts(succeed_at=50), patience=2.5) == "done"
    assert flickering.asked == 49


@pytest.mark.long
@pytest.mark.exclusive  # its busy loops would slow every other test process
@pytest.mark.timeout(1800)
def test_the_kill_its_worker_study_is_right_ten_times_on_busy_cores(capsys):
    # Issue 31's soak: a busy loop on every core, the study of a case that kills its
    # worker ten times in a row; each run must give its rows (no hang, no lost worker).
    from cosim.studies.bench_busy_sweep import main

    code = main(["--runs", "10", "--hang", "170"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "10 of 10 runs right" in printed
