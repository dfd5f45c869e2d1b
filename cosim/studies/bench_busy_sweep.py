"""Soak benchmark: a study whose case kills its worker, run again and again on busy cores.

Issue 31: on a loaded machine the test of a case that kills its dask worker
(``tests/test_hostile_input_2.py``) waited for ever once the nannies gave up
restarting the workers. This script starts a busy loop on every core (plain
``while True`` processes, ``--nice`` to lower them), then runs that study
``--runs`` times, each in a child process of its own: six cases on a
``LocalCluster`` of two workers in batches of three, where case 2 calls
``os._exit`` in its worker. A run is right when the study ends with case 2
an error row ("its worker died while running it"), the other five with their
values, and a rerun into the same folder finds every case done; it prints
each run's outcome, its time and the load average, and exits 1 if any run
was wrong, ended in an error, or hung (no end within ``--hang`` s, when its
process group is killed). A benchmark script, not a test: it prints its
figures.

    python -m cosim.studies.bench_busy_sweep [--runs 10] [--load 1] [--nice 0]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

#: The case that kills the worker running it.
POISON = 2
#: The study: cases, local workers, cases per batch (those of the test).
CASES, WORKERS, BATCH = 6, 2, 3
MODULE = "cosim.studies.bench_busy_sweep"


@dataclass(frozen=True)
class Case:
    """One case of the study: its number."""

    n: int

    def inputs(self) -> dict:
        return {"n": self.n}


def run(case: Case) -> dict:
    """The study's task: n squared, except that case :data:`POISON` kills its process."""
    if case.n == POISON:
        os._exit(1)  # as a segfault or the worker's memory limit would end it
    return {"n": case.n, "value": case.n**2}


def check_rows(rows: list[dict]) -> str | None:
    """What is wrong with a run's rows, or None when they are what the study must give."""
    errors = [r for r in rows if r["error"]]
    if [r["n"] for r in errors] != [POISON]:
        return f"error rows for cases {[r['n'] for r in errors]}, not [{POISON}]"
    if "its worker died while running it (KilledWorker" not in errors[0]["error"]:
        return f"case {POISON}'s error is {errors[0]['error']!r}"
    values = sorted(r["value"] for r in rows if not r["error"])
    expected = sorted(c * c for c in range(CASES) if c != POISON)
    if values != expected:
        return f"values {values}, not {expected}"
    return None


def one_run(out: Path, patience: float) -> dict:
    """Run the study into ``out`` and rerun it; what happened, as a dict (one JSON line)."""
    from ..fmu import CosimError
    from .sweep import run_cases

    cases = [Case(i) for i in range(CASES)]
    start = time.perf_counter()
    try:
        result = run_cases(
            cases,
            run,
            {},
            out,
            workers=WORKERS,
            batch_size=BATCH,
            progress=False,
            patience=patience,
        )
    except CosimError as error:
        return {"outcome": "error", "detail": str(error), "time": time.perf_counter() - start}
    elapsed = time.perf_counter() - start
    wrong = check_rows(result.rows)
    again = run_cases(cases, run, {}, out, workers=1, progress=False)
    if wrong is None and not (again.ran == 0 and len(again.rows) == CASES):
        wrong = f"the rerun ran {again.ran} cases again"
    return {"outcome": "wrong rows" if wrong else "ok", "detail": wrong or "", "time": elapsed}


def busy_loops(count: int, nice: int) -> list[subprocess.Popen]:
    """``count`` processes that each keep one core busy until killed."""
    code = f"import os; os.nice({nice})\nwhile True:\n    pass"
    return [
        subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL)
        for _ in range(count)
    ]


def run_child(out: Path, patience: float, hang: float) -> tuple[dict, float]:
    """One run in a child process (its own process group, killed whole if it hangs)."""
    start = time.perf_counter()
    child = subprocess.Popen(
        [sys.executable, "-m", MODULE, "--one", str(out), "--patience", str(patience)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its workers too: a hung run is killed with them
    )
    try:
        stdout, stderr = child.communicate(timeout=hang)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.communicate()
        return {"outcome": "hung", "detail": f"no end within {hang:g} s"}, hang
    wall = time.perf_counter() - start
    lines = [line for line in stdout.splitlines() if line.startswith("{")]
    if child.returncode != 0 or not lines:
        tail = " ".join(stderr.strip().splitlines()[-1:])[:200]
        return {"outcome": "crashed", "detail": f"exit {child.returncode}: {tail}"}, wall
    return json.loads(lines[-1]), wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_busy_sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--runs", type=int, default=10, help="runs of the study (default 10)")
    parser.add_argument(
        "--load", type=int, default=1, help="busy-loop processes per core (default 1; 0: none)"
    )
    parser.add_argument("--nice", type=int, default=0, help="their nice value (default 0)")
    parser.add_argument(
        "--patience",
        type=float,
        default=None,
        help="the study's patience, s (default: cosim.studies.sweep.PATIENCE)",
    )
    parser.add_argument(
        "--hang", type=float, default=300.0, help="a run not ended after this many s hung"
    )
    parser.add_argument("--one", type=Path, default=None, help=argparse.SUPPRESS)  # a child
    args = parser.parse_args(argv)
    from .sweep import PATIENCE

    patience = PATIENCE if args.patience is None else args.patience
    if args.runs < 1:
        parser.error(f"--runs {args.runs}: at least 1")
    if args.one is not None:
        # the task and its cases by their module's name, not __main__'s: the workers
        # import them from there
        import importlib

        by_name = importlib.import_module(MODULE)
        print(json.dumps(by_name.one_run(args.one, patience)), flush=True)
        return 0
    cores = os.cpu_count() or 1
    print(
        f"load average at start: {os.getloadavg()[0]:.2f} on {cores} cores; "
        f"{args.load * cores} busy-loop processes (nice {args.nice}); "
        f"the study: {CASES} cases, {WORKERS} workers, batches of {BATCH}, case {POISON} "
        f"kills its worker; patience {patience:g} s, a run hangs after {args.hang:g} s"
    )
    loops = busy_loops(args.load * cores, args.nice)
    failed = 0
    times = []
    try:
        time.sleep(2.0 if loops else 0.0)  # the load average starts to show them
        with tempfile.TemporaryDirectory(prefix="bench-busy-sweep-") as tmp:
            for k in range(1, args.runs + 1):
                result, wall = run_child(Path(tmp) / f"run{k}", patience, args.hang)
                failed += result["outcome"] != "ok"
                times.append(wall)
                detail = f"  {result['detail']}" if result["detail"] else ""
                print(
                    f"run {k:2d}: {result['outcome']:<10} {wall:6.1f} s  "
                    f"load average {os.getloadavg()[0]:.2f}{detail}",
                    flush=True,
                )
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()
    ordered = sorted(times)
    print(
        f"{args.runs - failed} of {args.runs} runs right; time min {ordered[0]:.1f} s, "
        f"median {ordered[len(ordered) // 2]:.1f} s, max {ordered[-1]:.1f} s; "
        f"load average at end: {os.getloadavg()[0]:.2f}"
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
