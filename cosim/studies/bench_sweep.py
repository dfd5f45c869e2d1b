"""Benchmark of a case and of the study machinery; prints its figures.

    python -m cosim.studies.bench_sweep [--repeats 7] [--stop 10] [--cases 48]
                                        [--skip-engines] [--skip-study] [--no-instructions]
                                        [--skip-setup] [--setup-cases 40]
                                        [--skip-monte-carlo] [--monte-carlo-runs 1]
                                        [--baseline CHECKOUT] [--archives A,B,...]
                                        [--engines E,E,...]

Measured in one run:

1. The engines on one archive, like for like (:mod:`cosim.studies.engine_timing`):
   our master as ``cosim run`` drives a variant (Gauss-Seidel, input ramps) and
   in the SSP mode (zero-order hold), a bare fmpy loop, ecos (reading the signals
   in Python after each step, and with its own CSV writer in one ``step(n)``),
   libcosim, each on ``build/dashpot.ssp`` recording the same signals at every
   step, and the numpy floor (the same closed loop by one mat-vec a step). Which
   step loop our master ran is printed, read back from its runs. With
   ``--baseline CHECKOUT``, our master and ecos also run on the FMUs in
   ``CHECKOUT/build`` (another commit's), interleaved, and the ratios of these
   FMUs to those are printed. Per step: CPU and wall
   time of the stepping alone, and of the whole run, loading included. Each
   measurement is a child process pinned to one core (``os.sched_setaffinity``),
   ``--repeats`` rounds with the order rotated; a ratio is the median of the
   ratios within a round. Targets (issue 24): master / numpy <= 9 (stepping
   CPU), master / ecos <= 1.1.
   With ``--archives dashpot_scheduled,observer_lqg`` (any of
   :data:`cosim.studies.engine_timing.OTHER_SIGNALS`, ``dashpot`` included) the
   same engines run on each archive, all interleaved in the same rounds, each
   recording four signals (the plant's three and the archive's correction), and
   ``observer_lqg / dashpot_scheduled`` is printed per engine: stepping CPU and
   the whole run's (loading included). Target (issue 34): <= 4 in our master and
   in ecos, stepping. The numpy floor is the dashpot's only.
2. Instructions per step of each engine (valgrind's callgrind, two runs of
   different length differenced, so loading and start-up drop out), when
   valgrind is installed: the figure the machine's load does not move. Of
   them, those inside the FMUs' FMI calls of the steps, the slaves' Python
   included (``callgrind_annotate --inclusive``, :func:`fmu_call_instructions`):
   what the FMUs cost a host, apart from the host's own work.
3. A study of ``--cases`` random operating points of ``dashpot_scheduled``
   (13 s at 1 ms, the benchmark's case): wall time of a bare loop of
   ``run_study_case`` in this process; of the sweep machinery in this process
   (``workers=1``); on a dask LocalCluster of 1 and of 2 worker processes
   (cluster start-up included). From these: the speed-up of 2 workers over 1,
   the per-case overhead of the machinery against the bare loop, and the
   cases per second. Also the CPU of a case in a dask worker against the
   same case in this process, paired case by case.
4. A study case's set-up against its stepping: the first ``--setup-cases`` cases
   of ``monte_carlo.toml`` run as a study's worker runs them (its FMU cache,
   :func:`cosim.studies.study.run_study_case`), each configuration in a child
   process pinned to one core, ``--repeats`` rounds with the order rotated
   (after two cases of their own, which are not counted: the imports, and the
   instances to reuse). Per case, CPU: loading (extracting or checking the
   FMUs, loading their libraries), instantiation (fmi2Instantiate, or fmi2Reset
   of a kept instance), initialization (the rest of the set-up: the parameters,
   the initialization, the scheduled dashpot's design, the first exchange),
   stepping, and the whole case (its metrics and what ran included), read from
   the master's timings, with how many instances each case took back
   (``cosim.fmu.reuse_instances``). Configurations: these FMUs with their
   instances reused (as a study runs now) and with new instances for every
   case; with ``--baseline``, the baseline checkout's FMUs (and its
   ``mastsway``) with new instances: the study case as it was, the ratios of
   now to it within a round printed. Target: set-up <= stepping.
5. The Monte Carlo study (``monte_carlo.toml``, 1000 cases) on a LocalCluster
   of 2 workers, as ``cosim sweep cosim/studies/monte_carlo.toml --workers 2``
   runs it (:func:`cosim.studies.sweep.run_study`, the cluster's start
   included), ``--monte-carlo-runs`` times; with ``--baseline``, also on the
   baseline's FMUs with new instances for every case, alternating: the wall
   time, and the CPU of this process and its workers (getrusage of itself and
   its children: on a busy machine the wall time is the share of the cores
   the study got, the CPU what it needed); and whether every row (each metric
   and what ran) is the same in all of them. Target: within 15 s.

Interleaved, because a virtual machine's speed drifts from minute to minute
(the same case repeated in one process varied 1.2-2.9 s here): the engines
run in turn, ``--repeats`` rounds with the order rotated, and each ratio is
the median of the ratios within a round; the bare loop and the in-process
sweep run alternately on blocks of ``--block`` cases, and the overhead is
that of their sums. Every configuration runs with one BLAS/OpenMP thread
(set before numpy loads), as dask's nanny sets for its workers, so that a
case computes the same way everywhere.

The machine's load average is printed with the figures: on a shared machine
the speed-up of 2 workers on 2 cores is bounded by the cores left free.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

# One BLAS/OpenMP thread, as dask's nanny gives its workers (module docstring);
# only effective before numpy is first imported, as under `python -m`.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from ..variants import DEFAULT_BUILD_DIR  # noqa: E402
from .engine_timing import ENGINES, measure, recorded_signals  # noqa: E402

STEP, STOP = 1e-3, 10.0


def _measure_command(
    engine: str, build_dir: Path, stop: float, archive: str = "dashpot"
) -> list[str]:
    """The command line of one ``--measure`` child: ``engine`` once, ``stop`` s, on
    ``build_dir/<archive>.ssp``."""
    return [
        sys.executable,
        "-m",
        "cosim.studies.bench_sweep",
        "--measure",
        engine,
        "--stop",
        repr(stop),
        "--build",
        str(Path(build_dir).resolve()),
        "--archives",
        archive,
    ]


#: The suffix of an engine measured on the ``--baseline`` checkout's FMUs.
BASELINE = "@baseline"


def _child_environment(engine: str, baseline: Path | None) -> tuple[str, Path | None, dict]:
    """(engine, FMU folder or None for ``--build``, environment) of one child run.

    An engine named ``<engine>@baseline`` runs on ``<baseline>/build`` with that
    checkout's ``fmu_src`` first on the path: the FMUs refuse to run beside another
    version of the packages they bundle (``mastsway_fmi.check_bundled``).
    """
    env = dict(os.environ)
    if not engine.endswith(BASELINE):
        return engine, None, env
    if baseline is None:
        raise RuntimeError(f"{engine}: no --baseline checkout given")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(baseline / "fmu_src"), *filter(None, [env.get("PYTHONPATH")])]
    )
    return engine[: -len(BASELINE)], baseline / "build", env


def pinned(
    engine: str,
    build_dir: Path,
    stop: float,
    core: int = 0,
    baseline: Path | None = None,
    archive: str = "dashpot",
) -> dict:
    """:func:`cosim.studies.engine_timing.measure` in a child process pinned to ``core``."""
    import json
    import subprocess

    name, other_build, env = _child_environment(engine, baseline)
    out = subprocess.run(
        [*_measure_command(name, other_build or build_dir, stop, archive), "--core", str(core)],
        cwd=Path(__file__).resolve().parents[2],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    if out.returncode != 0:
        raise RuntimeError(f"{engine}: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def instructions_per_step(
    engine: str, build_dir: Path, stops=(0.5, 2.5), baseline: Path | None = None
) -> float:
    """Instructions per step of ``engine`` (:func:`instruction_counts`'s "total")."""
    return instruction_counts(engine, build_dir, stops, baseline)["total"]


#: A line of ``callgrind_annotate --inclusive=yes``: count, share, file:function [object].
_ANNOTATED = re.compile(
    r"^\s*([\d,]+)\s+\([^)]*\)\s+(\S*?):(fmi2[A-Za-z]+)(?:'\d+)?(?:\s+\[(.*)\])?\s*$"
)


#: FMI calls made once a run: they cancel in the difference of two runs (up to noise).
_ONCE_A_RUN = frozenset(
    {
        "fmi2Instantiate",
        "fmi2FreeInstance",
        "fmi2SetupExperiment",
        "fmi2Reset",
        "fmi2EnterInitializationMode",
        "fmi2ExitInitializationMode",
        "fmi2Terminate",
    }
)


def fmu_call_instructions(annotated: str) -> int:
    """Instructions spent inside the FMUs' FMI calls of the steps, from
    ``callgrind_annotate --inclusive=yes`` output: their own code and all they call
    (the Python of a slave included); the calls of a run's start and end
    (:data:`_ONCE_A_RUN`) are left out.

    Only functions named ``fmi2...`` in a shared object under a ``binaries/linux64``
    folder count (an FMU's binary, not a host's wrappers of the same names), or, where
    the annotation names no object, in our runtime's source (``fmi_runtime/``). The
    annotation merges a function of one name and source file over the objects that
    hold it (our FMUs share one runtime source) and lists it once per source file its
    code came from ("???" for code without line information), each line with nearly
    all of its inclusive count: the largest count of each name is taken, a slight
    undercount. FMI calls do not nest (an FMU calls no other FMU), so the sum over
    names counts nothing twice.
    """
    best: dict[str, int] = {}
    for line in annotated.splitlines():
        found = _ANNOTATED.match(line)
        if found is None:
            continue
        _, source, name, obj = found.groups()
        if name in _ONCE_A_RUN:
            continue
        if not ("/binaries/linux64/" in (obj or "") or (obj is None and "fmi_runtime/" in source)):
            continue
        best[name] = max(best.get(name, 0), int(found.group(1).replace(",", "")))
    return sum(best.values())


def instruction_counts(
    engine: str,
    build_dir: Path,
    stops=(0.5, 2.5),
    baseline: Path | None = None,
    archive: str = "dashpot",
) -> dict[str, float]:
    """Instructions per step of ``engine`` (of :data:`engine_timing.ENGINES`), by valgrind:
    {"total": all of them, "fmus": those inside the FMUs' FMI calls
    (:func:`fmu_call_instructions`; absent without ``callgrind_annotate``)}.

    Two runs of different length under ``valgrind --tool=callgrind`` (in
    parallel), differenced: Python's start-up, the imports, loading and
    initialization cancel, and what is left is the loop. Unlike CPU time,
    the count does not move with the machine's load (it does not see cache
    misses or contention either).
    """
    import shutil
    import subprocess

    root = Path(__file__).resolve().parents[2]
    name, other_build, env = _child_environment(engine, baseline)
    annotate = shutil.which("callgrind_annotate")
    with tempfile.TemporaryDirectory() as tmp:
        procs = [
            subprocess.Popen(
                [
                    "valgrind",
                    "--tool=callgrind",
                    f"--callgrind-out-file={tmp}/{i}.out",
                    *_measure_command(name, other_build or build_dir, stop, archive),
                ],
                cwd=root,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            for i, stop in enumerate(stops)
        ]
        counts, inside = [], []
        for i, proc in enumerate(procs):
            _, err = proc.communicate()
            found = re.search(r"Collected\s*:\s*(\d+)", err)
            if proc.returncode != 0 or found is None:
                raise RuntimeError(f"valgrind run of {engine!r} failed: {err.strip()[-300:]}")
            counts.append(int(found.group(1)))
            if annotate is not None:
                listed = subprocess.run(
                    [annotate, "--inclusive=yes", "--threshold=100", f"{tmp}/{i}.out"],
                    capture_output=True,
                    text=True,
                    check=False,
                )
                inside.append(fmu_call_instructions(listed.stdout))
    steps = round(stops[1] / STEP) - round(stops[0] / STEP)
    out = {"total": (counts[1] - counts[0]) / steps}
    if len(inside) == 2 and inside[1] > 0:  # 0: the profile names no FMI call of ours
        out["fmus"] = (inside[1] - inside[0]) / steps
    return out


def interleaved(
    engines,
    repeats: int,
    build_dir: Path,
    stop: float,
    baseline: Path | None = None,
    archive: str = "dashpot",
) -> dict:
    """:func:`pinned` runs of each engine, ``repeats`` rounds, the order rotated.

    ``engines`` may name ``(engine, archive)`` pairs instead, to interleave archives."""
    runs: dict = {name: [] for name in engines}
    for r in range(repeats):
        for name in engines[r % len(engines) :] + engines[: r % len(engines)]:
            engine, on = name if isinstance(name, tuple) else (name, archive)
            runs[name].append(pinned(engine, build_dir, stop, baseline=baseline, archive=on))
    return runs


def median_ratio(a: list, b: list, key: str = "stepping", which: int = 0) -> float:
    """Median over rounds of the ratio a / b (CPU: ``which`` 0, wall: 1) within each round."""
    return statistics.median(x[key][which] / y[key][which] for x, y in zip(a, b))


def study_text(cases: int) -> str:
    return f"""name = "bench_sweep"
variants = ["dashpot_scheduled"]
step_size = 1e-3
stop_time = 13.0
seed = 48
[points]
kind = "random"
count = {cases}
"""


def _timed_case(case, step_size, stop_time, build_dir, metrics) -> float:
    """CPU seconds of one ``run_study_case`` where it runs (this process or a worker)."""
    from .study import run_study_case

    start = time.process_time()
    run_study_case(case, step_size, stop_time, build_dir, metrics)
    return time.process_time() - start


def worker_per_case(build_dir: Path, study, pairs: int) -> tuple[float, int]:
    """Median over ``pairs`` cases of (CPU of the case in a dask worker) / (in this process).

    One LocalCluster(1) is started first; then each case runs here and in
    the worker, one after the other (the order alternating), so that each
    ratio compares two runs a few seconds apart on an idle second core.
    """
    from distributed import Client, LocalCluster

    cases = study.cases[:pairs]
    args = (study.step_size, study.stop_time, build_dir, study.metrics)
    ratios = []
    with (
        LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster,
        Client(cluster) as client,
    ):
        client.submit(_timed_case, cases[0], *args, pure=False).result()  # warm the worker
        _timed_case(cases[0], *args)
        for i, case in enumerate(cases):
            here = there = math.nan
            for place in ("here", "there") if i % 2 == 0 else ("there", "here"):
                if place == "here":
                    here = _timed_case(case, *args)
                else:
                    there = client.submit(_timed_case, case, *args, pure=False).result()
            ratios.append(there / here)
    return statistics.median(ratios), len(ratios)


def machinery(build_dir: Path, cases: int, block: int = 8) -> dict[str, float]:
    """Wall times (s) of the study: bare loop, in-process, LocalCluster(1), LocalCluster(2).

    The bare loop and the in-process sweep alternate on blocks of ``block``
    cases (which one goes first alternates too); the LocalClusters run the
    whole study each.
    """
    from .study import parse_study, run_study_case
    from .sweep import run_cases

    study = parse_study(study_text(cases))
    task = study.task(build_dir)
    out = {"bare": 0.0, "in_process": 0.0}

    def bare(chunk):
        for case in chunk:
            run_study_case(case, study.step_size, study.stop_time, build_dir, study.metrics)

    def in_process(chunk):
        with tempfile.TemporaryDirectory() as tmp:
            run_cases(
                chunk, task, study.settings, Path(tmp), workers=1, fmu_dir=build_dir, progress=False
            )

    for i, first in enumerate(range(0, len(study.cases), block)):
        chunk = study.cases[first : first + block]
        pair = [("bare", bare), ("in_process", in_process)]
        for label, run in pair if i % 2 == 0 else pair[::-1]:
            start = time.perf_counter()
            run(chunk)
            out[label] += time.perf_counter() - start
    out["worker_ratio"], out["worker_pairs"] = worker_per_case(build_dir, study, block)
    for label, workers in (("dask_1", None), ("dask_2", 2)):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            if workers is None:  # a LocalCluster of one worker process
                from distributed import Client, LocalCluster

                with (
                    LocalCluster(
                        n_workers=1, threads_per_worker=1, dashboard_address=":0"
                    ) as cluster,
                    Client(cluster) as c,
                ):
                    run_cases(
                        study.cases,
                        task,
                        study.settings,
                        Path(tmp),
                        client=c,
                        fmu_dir=build_dir,
                        progress=False,
                    )
            else:
                run_cases(
                    study.cases,
                    task,
                    study.settings,
                    Path(tmp),
                    workers=workers,
                    fmu_dir=build_dir,
                    progress=False,
                )
            out[label] = time.perf_counter() - start
    return out


#: The study of parts 4 and 5 (module docstring).
MONTE_CARLO = Path(__file__).with_name("monte_carlo.toml")
#: Cases each set-up child runs first, not counted (the imports; instances to reuse).
WARM_CASES = 2
#: The set-up configurations: name -> whether a case reuses its FMU instances.
SETUPS = {"reused": True, "new": False}
#: What a set-up child reports per case: the master's timings, and the case's CPU.
SETUP_KEYS = ("load_cpu", "instantiate_cpu", "initialize_cpu", "setup_cpu", "steps_cpu")
#: The Monte Carlo's target, s (2 workers).
MONTE_CARLO_TARGET = 15.0


def measure_setup(reuse: bool, build_dir: Path, cases: int) -> dict:
    """Part 4 in this process: ``cases`` cases of :data:`MONTE_CARLO` as a study's
    worker runs them, each case's timings (module docstring)."""
    from ..fmu import reuse_instances
    from .study import load_study, run_study_case
    from .sweep import clear_fmu_cache, use_fmu_cache

    study = load_study(MONTE_CARLO)
    warm = study.cases[cases : cases + WARM_CASES]  # other points: no design is reused
    use_fmu_cache(build_dir)
    reuse_instances(reuse)
    rows, loops = [], set()
    try:
        for i, case in enumerate([*warm, *study.cases[:cases]]):
            timings: dict = {}
            start = time.process_time()
            run_study_case(
                case, study.step_size, study.stop_time, build_dir, study.metrics, timings
            )
            spent = time.process_time() - start
            if i >= len(warm):
                rows.append(
                    {
                        **{k: timings[k] for k in SETUP_KEYS},
                        "case_cpu": spent,
                        "reused": timings["reused"],
                        "components": timings["components"],
                    }
                )
                loops.add(timings["loop"])
    finally:
        clear_fmu_cache()
    return {"cases": rows, "loop": sorted(loops)}


def measure_monte_carlo(reuse: bool, build_dir: Path, workers: int = 2) -> dict:
    """Part 5 in this process: the Monte Carlo on a LocalCluster of ``workers``; its
    wall time, its cases and errors, and a digest of its rows (every column but the
    engine's: ``wall_time``, ``worker``)."""
    import hashlib
    import json
    import resource

    from .sweep import run_study

    def cpu() -> float:  # this process and its waited-for children (the workers)
        own, children = (
            resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        )
        return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime

    with tempfile.TemporaryDirectory() as tmp:
        start, start_cpu = time.perf_counter(), cpu()
        _, result = run_study(
            MONTE_CARLO,
            Path(tmp) / "mc",
            workers=workers,
            build_dir=build_dir,
            progress=False,
            reuse=reuse,
        )
        wall, spent = time.perf_counter() - start, cpu() - start_cpu
    rows = [{k: v for k, v in r.items() if k not in ("wall_time", "worker")} for r in result.rows]
    digest = hashlib.sha256(json.dumps(rows, sort_keys=True, default=repr).encode()).hexdigest()
    return {
        "wall": wall,
        "cpu": spent,
        "cases": len(rows),
        "errors": len(result.errors),
        "digest": digest[:16],
        "workers": result.workers,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--repeats", type=int, default=7, help="rounds of the engines (median)")
    parser.add_argument(
        "--stop",
        type=float,
        default=STOP,
        help="simulated seconds of each engine run (default %(default)s)",
    )
    parser.add_argument("--cases", type=int, default=48, help="cases of the study")
    parser.add_argument(
        "--block",
        type=int,
        default=8,
        help="cases per block of the bare loop / in-process alternation, and "
        "pairs of the worker / in-process comparison",
    )
    parser.add_argument("--skip-engines", action="store_true", help="skip the engine part")
    parser.add_argument("--skip-study", action="store_true", help="skip the study part")
    parser.add_argument(
        "--skip-setup", action="store_true", help="skip the set-up per case (part 4)"
    )
    parser.add_argument(
        "--setup-cases",
        type=int,
        default=40,
        help="cases of each set-up child (part 4; default %(default)s)",
    )
    parser.add_argument(
        "--skip-monte-carlo", action="store_true", help="skip the Monte Carlo (part 5)"
    )
    parser.add_argument(
        "--monte-carlo-runs",
        type=int,
        default=1,
        help="runs of the Monte Carlo in each configuration (part 5; default %(default)s)",
    )
    parser.add_argument(
        "--no-instructions", action="store_true", help="skip the instruction counts (valgrind)"
    )
    parser.add_argument("--measure", choices=ENGINES, help=argparse.SUPPRESS)
    parser.add_argument("--measure-setup", choices=list(SETUPS), help=argparse.SUPPRESS)
    parser.add_argument("--measure-monte-carlo", choices=list(SETUPS), help=argparse.SUPPRESS)
    parser.add_argument("--core", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR)
    parser.add_argument(
        "--engines",
        default=None,
        help=f"the engine part's engines, comma-separated (default: all of {', '.join(ENGINES)})",
    )
    parser.add_argument(
        "--archives",
        default="dashpot",
        help="the engine part's archives, comma-separated, of build/ (default: dashpot; "
        f"with {REFERENCE_ARCHIVE} and {SENSOR_ARCHIVE}: their ratio per engine)",
    )
    parser.add_argument(
        "--baseline",
        type=Path,
        default=None,
        help="a checkout of another commit with its FMUs and archives built in its build/ "
        "(see cosim/studies/README.md): our master and ecos also run on those FMUs, "
        "interleaved, and their ratio is printed",
    )
    args = parser.parse_args(argv)
    unknown = [e for e in (args.engines or "").split(",") if args.engines and e not in ENGINES]
    if unknown:
        parser.error(
            f"--engines {args.engines}: unknown {', '.join(unknown)}; known: {', '.join(ENGINES)}"
        )
    if args.baseline is not None and not (args.baseline / "build" / "dashpot.ssp").is_file():
        parser.error(f"--baseline {args.baseline}: no build/dashpot.ssp in it (build it first)")
    if args.measure or args.measure_setup or args.measure_monte_carlo:
        # one measurement in this process (what the rounds and valgrind run)
        import json

        if args.core is not None:
            os.sched_setaffinity(0, {args.core})
        if args.measure_setup:
            got = measure_setup(SETUPS[args.measure_setup], Path(args.build), args.setup_cases)
        elif args.measure_monte_carlo:
            got = measure_monte_carlo(SETUPS[args.measure_monte_carlo], Path(args.build))
        else:
            got = measure(args.measure, Path(args.build) / f"{args.archives}.ssp", args.stop)
        print(json.dumps(got))
        return 0
    if args.setup_cases < 1 or args.monte_carlo_runs < 1:
        parser.error("--setup-cases and --monte-carlo-runs: at least 1")
    print(
        f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')} (set them to measure others)"
    )
    if not args.skip_engines:
        engines(args)
    if not args.skip_study:
        study(args)
    if not args.skip_setup:
        setup(args)
    if not args.skip_monte_carlo:
        monte_carlo(args)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


#: The variants compared per step (``--archives``): target (issue 34) observer_lqg /
#: dashpot_scheduled <= 4 in our master and in ecos.
REFERENCE_ARCHIVE, SENSOR_ARCHIVE, SENSOR_TARGET = "dashpot_scheduled", "observer_lqg", 4.0

_LABELS = {
    "master": "our master, as cosim run (ramps)",
    "master_ssp": "our master, SSP mode (zero-order hold)",
    "fmpy": "bare fmpy loop (zero-order hold)",
    "ecos": "ecos (signals read in Python)",
    "ecos_csv": "ecos (its CSV writer, one step(n))",
    "libcosim": "libcosim",
    "numpy": "numpy floor (one mat-vec a step)",
}


def _label(engine: str) -> str:
    if engine.endswith(BASELINE):
        return f"{_LABELS[engine[: -len(BASELINE)]]}, baseline FMUs"
    return _LABELS[engine]


def engines(args) -> None:
    """The engine part of :func:`main` (module docstring, items 1 and 2), on each of
    ``--archives``, interleaved: the per-archive tables, the sensor-based variant's
    ratio to the dashpot's, then the instruction counts."""
    archives = args.archives.split(",")
    installed, notes = _installed_engines(args)
    compared: list[str] = [n for n in ("master", "ecos", "ecos_csv") if n in installed]
    chosen = args.engines.split(",") if args.engines else list(ENGINES)
    per_archive: dict[str, list[str]] = {}
    for archive in archives:
        # the numpy floor is the dashpot's closed loop (engine_timing._numpy)
        with_floor = archive == "dashpot" and "numpy" in chosen
        names = [*installed, "numpy"] if with_floor else list(installed)
        if args.baseline is not None:
            names += [n + BASELINE for n in compared]
        per_archive[archive] = names
    keys = [(name, archive) for archive, names in per_archive.items() for name in names]
    runs = interleaved(keys, args.repeats, args.build, args.stop, args.baseline)
    for archive, names in per_archive.items():
        _print_archive(archive, names, runs, compared, args)
    _print_sensor_ratio(per_archive, runs)
    for note in notes:
        print("  " + note)
    if not args.no_instructions:
        _print_instructions(keys, per_archive, archives, compared, args)


def _installed_engines(args) -> tuple[list[str], list[str]]:
    """The chosen engines this machine can run (numpy apart), and a note per one it cannot."""
    chosen = args.engines.split(",") if args.engines else list(ENGINES)
    installed = [e for e in ENGINES if e != "numpy" and e in chosen]
    notes = []
    for optional in [e for e in ("ecos", "ecos_csv", "libcosim") if e in installed]:
        try:
            pinned(optional, args.build, 0.01)
        except RuntimeError as error:  # not installed here (ecos: Debian's libtbb12)
            installed.remove(optional)
            notes.append(f"{optional} not run: {error}")
    return installed, notes


def _print_archive(archive: str, names: list[str], runs: dict, compared: list[str], args):
    """One archive's table: each engine's stepping and whole run per step, its ratio to
    the numpy floor, which step loop ran, and the ratios to ecos and to the baseline."""

    def med(key, figure, which):
        return statistics.median(r[figure][which] for r in runs[key])

    signals = recorded_signals(archive)
    print(
        f"per step, {archive}.ssp, {args.stop:g} s at {STEP:g} s, every engine recording "
        f"{len(signals)} signals ({', '.join(signals)}) at every step; each run a child "
        f"process pinned to one core; {args.repeats} interleaved rounds (medians; ratios: "
        "median of the ratios within a round):"
    )
    floor_key = ("numpy", archive) if "numpy" in names else None
    print(f"  {'':<52} {'stepping only':>21} {'whole run (loading incl.)':>27} {'/ numpy':>8}")
    heads = ("CPU us", "wall us")
    print(f"  {'':<52} {heads[0]:>10} {heads[1]:>10} {heads[0]:>13} {heads[1]:>13} {'CPU':>8}")
    for name in names:
        key = (name, archive)
        shown = f"{median_ratio(runs[key], runs[floor_key]):8.1f}" if floor_key else f"{'-':>8}"
        print(
            f"  {_label(name):<52} {1e6 * med(key, 'stepping', 0):10.1f} "
            f"{1e6 * med(key, 'stepping', 1):10.1f} {1e6 * med(key, 'whole', 0):13.1f} "
            f"{1e6 * med(key, 'whole', 1):13.1f} {shown}"
        )
    for name in ("master", "master_ssp"):
        if name in names:  # what ran, read back from each run
            loops = sorted({r["loop"] for r in runs[(name, archive)]})
            print(f"  {_label(name)}: step loop {', '.join(loops)} (cosim.step_loop)")
    if floor_key:
        print("  target (issue 24): master / numpy <= 9 (stepping CPU)")
    for ecos in ("ecos", "ecos_csv"):
        if ecos not in names:
            continue
        for name in [n for n in ("master", "master_ssp", "fmpy") if n in names]:
            a, b = runs[(name, archive)], runs[(ecos, archive)]
            print(
                f"  {name} / {ecos}: stepping CPU {median_ratio(a, b):.2f}, "
                f"wall {median_ratio(a, b, which=1):.2f}; whole run CPU "
                f"{median_ratio(a, b, 'whole'):.2f}"
                + ("  (target <= 1.1)" if name == "master" and archive == "dashpot" else "")
            )
    if args.baseline is not None:
        print(f"  baseline: the FMUs of {args.baseline} ({_commit(args.baseline)})")
        for name in compared:
            a, b = runs[(name, archive)], runs[(name + BASELINE, archive)]
            print(
                f"  {name}, these FMUs / baseline FMUs: stepping CPU "
                f"{median_ratio(a, b):.2f}, whole run CPU {median_ratio(a, b, 'whole'):.2f}"
            )


def _print_sensor_ratio(per_archive: dict[str, list[str]], runs: dict) -> None:
    """observer_lqg / dashpot_scheduled per engine, when both archives ran."""
    if REFERENCE_ARCHIVE not in per_archive or SENSOR_ARCHIVE not in per_archive:
        return
    print(
        f"{SENSOR_ARCHIVE} / {REFERENCE_ARCHIVE}, the same engine and recorded signals, "
        f"interleaved (target <= {SENSOR_TARGET:g} in our master and in ecos, stepping CPU):"
    )
    for name in per_archive[SENSOR_ARCHIVE]:
        if name not in per_archive[REFERENCE_ARCHIVE]:
            continue
        a, b = runs[(name, SENSOR_ARCHIVE)], runs[(name, REFERENCE_ARCHIVE)]
        print(
            f"  {_label(name):<52} stepping CPU {median_ratio(a, b):6.2f}, whole run "
            f"(loading incl.) CPU {median_ratio(a, b, 'whole'):6.2f}"
        )


def _print_instructions(keys, per_archive, archives, compared, args) -> None:
    """Instructions per step of every run (valgrind), and their ratios."""
    import shutil

    if shutil.which("valgrind") is None:
        print("instructions: valgrind not found (apt-get install valgrind); not counted")
        return
    measured = {
        key: instruction_counts(key[0], args.build, baseline=args.baseline, archive=key[1])
        for key in keys
    }
    print(
        "instructions per step (valgrind callgrind, runs of 2.5 s and 0.5 s differenced, so "
        "start-up and loading drop out; the load does not move them); in the FMUs: inside "
        "their fmi2 calls, the slaves' Python included (callgrind_annotate --inclusive):"
    )
    floor: float | None = measured.get(("numpy", "dashpot"), {}).get("total")
    for (name, archive), m in measured.items():
        total = m["total"]
        ratio = "" if name == "numpy" or floor is None else f"   / numpy = {total / floor:.1f}"
        fmus = m.get("fmus")
        if name == "numpy":
            share = ""
        elif fmus is None:  # seen with fmpy's ctypes calls: callgrind names them otherwise
            share = "   in the FMUs: not named in the profile"
        else:
            share = f"   in the FMUs {fmus / 1e3:6.1f} k ({fmus / total:.0%})"
        print(f"  {archive + ': ' + _label(name):<72} {total / 1e3:9.1f} k{ratio}{share}")
    if args.baseline is not None:
        for archive in archives:
            for name in compared:
                now, then = measured[(name, archive)], measured[(name + BASELINE, archive)]
                print(
                    f"  {archive}: {name}, these FMUs / baseline FMUs: "
                    f"{now['total'] / then['total']:.2f} of the instructions"
                )
    if REFERENCE_ARCHIVE in per_archive and SENSOR_ARCHIVE in per_archive:
        for name in per_archive[SENSOR_ARCHIVE]:
            if (name, REFERENCE_ARCHIVE) in measured:
                part = (
                    measured[(name, SENSOR_ARCHIVE)]["total"]
                    / measured[(name, REFERENCE_ARCHIVE)]["total"]
                )
                print(
                    f"  {SENSOR_ARCHIVE} / {REFERENCE_ARCHIVE}, {_label(name)}: "
                    f"{part:.2f} of the instructions"
                )


def _commit(checkout: Path) -> str:
    """The commit a checkout is at, or a note that it is not a git checkout."""
    import subprocess

    done = subprocess.run(
        ["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        check=False,
    )
    return done.stdout.strip() if done.returncode == 0 else "not a git checkout"


def study(args) -> None:
    """The study part of :func:`main`."""
    t = machinery(args.build, args.cases, args.block)
    n = args.cases
    print(f"study of {n} cases (dashpot_scheduled, random points, 13 s at 1 ms), wall s:")
    print(
        f"  bare run_study_case loop {t['bare']:7.1f}  ({t['bare'] / n:.2f} s/case; "
        f"alternating with the next line on blocks of {args.block})"
    )
    print(
        f"  sweep, in-process        {t['in_process']:7.1f}  per-case overhead "
        f"{100 * (t['in_process'] / t['bare'] - 1):+.1f}% (target <= 5%)"
    )
    print(
        f"  a case in a dask worker / in this process: {t['worker_ratio']:.3f} CPU "
        f"(median of {t['worker_pairs']} cases, each run in both, one after the other)"
    )
    print(
        f"  sweep, LocalCluster(1)   {t['dask_1']:7.1f}  per-case overhead "
        f"{100 * (t['dask_1'] / t['bare'] - 1):+.1f}% (cluster start-up included)"
    )
    print(f"  sweep, LocalCluster(2)   {t['dask_2']:7.1f}  {n / t['dask_2']:.2f} cases/s")
    print(
        f"  speed-up 2 workers over 1: {t['dask_1'] / t['dask_2']:.2f} (LocalCluster), "
        f"{t['bare'] / t['dask_2']:.2f} (over the bare loop); target >= 1.8"
    )


def _child(kind: str, config: str, args, core: int | None = None) -> dict:
    """One ``--measure-setup`` or ``--measure-monte-carlo`` child (``config`` with
    :data:`BASELINE` on the baseline's FMUs and ``mastsway``), its JSON answer."""
    import json
    import subprocess

    name, other_build, env = _child_environment(config, args.baseline)
    command = [
        sys.executable,
        "-m",
        "cosim.studies.bench_sweep",
        f"--measure-{kind}",
        name,
        "--setup-cases",
        str(args.setup_cases),
        "--build",
        str(Path(other_build or args.build).resolve()),
    ]
    if core is not None:
        command += ["--core", str(core)]
    out = subprocess.run(
        command,
        cwd=Path(__file__).resolve().parents[2],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    if out.returncode != 0:
        raise RuntimeError(f"{kind} {config}: {out.stderr.strip().splitlines()[-3:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


_SETUP_LABELS = {
    "reused": "these FMUs, instances reused",
    "new": "these FMUs, new instances",
    "new" + BASELINE: "baseline FMUs, new instances",
}


def setup(args) -> None:
    """Part 4 (module docstring)."""
    configs = ["reused", "new"] + (["new" + BASELINE] if args.baseline is not None else [])
    rounds: list[dict[str, list[dict]]] = []
    loops: set = set()
    for r in range(args.repeats):
        got = {}
        for config in configs[r % len(configs) :] + configs[: r % len(configs)]:
            answer = _child("setup", config, args, core=0)
            got[config] = answer["cases"]
            loops.update(answer["loop"])
        rounds.append(got)

    def every(config, key):
        return [c[key] for one in rounds for c in one[config]]

    def med(config, key):
        return statistics.median(every(config, key))

    def ratio(config, key, other, other_key):
        # case by case within a round (the same case in both), then the median
        return statistics.median(
            a[key] / b[other_key]
            for one in rounds
            for a, b in zip(one[config], one[other])
            if b[other_key] > 0
        )

    n = args.setup_cases
    print(
        f"set-up per case: the first {n} cases of {MONTE_CARLO.name} (dashpot_scheduled, random "
        "points, 13 s at 1 ms) as a study's worker runs them (FMU cache, run_study_case), "
        f"after {WARM_CASES} of its own; each configuration a child process pinned to one core, "
        f"{args.repeats} interleaved rounds; CPU ms per case, medians; ratios: median over the "
        "cases of the ratio within a round:"
    )
    header = ("loading", "instantiation", "initialization", "set-up", "stepping", "whole case")
    print(f"  {'':<34}" + "".join(f"{h:>15}" for h in header) + f"{'set-up/stepping':>17}")
    for config in configs:
        values = [med(config, k) for k in (*SETUP_KEYS, "case_cpu")]
        print(
            f"  {_SETUP_LABELS[config]:<34}"
            + "".join(f"{1e3 * v:15.2f}" for v in values)
            + f"{ratio(config, 'setup_cpu', config, 'steps_cpu'):17.2f}"
        )
    for config in configs:
        reused, parts = every(config, "reused"), every(config, "components")
        print(
            f"  {_SETUP_LABELS[config]}: {sum(reused)} of {sum(parts)} instances taken back "
            "through fmi2Reset (read from each run)"
        )
    print(f"  step loop: {', '.join(sorted(loops))} (cosim.step_loop)")
    print(
        f"  target: set-up <= stepping; set-up / stepping of a case, instances reused: "
        f"{ratio('reused', 'setup_cpu', 'reused', 'steps_cpu'):.2f}"
    )
    print(
        "  reused / new instances, these FMUs: set-up "
        f"{ratio('reused', 'setup_cpu', 'new', 'setup_cpu'):.2f}, whole case "
        f"{ratio('reused', 'case_cpu', 'new', 'case_cpu'):.2f}"
    )
    if args.baseline is not None:
        base = "new" + BASELINE
        print(f"  baseline: the FMUs and mastsway of {args.baseline} ({_commit(args.baseline)})")
        print(
            "  these FMUs reused / baseline FMUs new: set-up "
            f"{ratio('reused', 'setup_cpu', base, 'setup_cpu'):.2f}, initialization "
            f"{ratio('reused', 'initialize_cpu', base, 'initialize_cpu'):.2f}, stepping "
            f"{ratio('reused', 'steps_cpu', base, 'steps_cpu'):.2f}, whole case "
            f"{ratio('reused', 'case_cpu', base, 'case_cpu'):.2f}"
        )


def monte_carlo(args) -> None:
    """Part 5 (module docstring)."""
    configs = ["reused"] + (["new" + BASELINE] if args.baseline is not None else [])
    runs: dict[str, list[dict]] = {c: [] for c in configs}
    for r in range(args.monte_carlo_runs):
        for config in configs[r % len(configs) :] + configs[: r % len(configs)]:
            runs[config].append(_child("monte-carlo", config, args))
    first = runs["reused"][0]
    print(
        f"Monte Carlo: {MONTE_CARLO.name}, {first['cases']} cases on a LocalCluster of "
        f"{first['workers']} workers (run_study, as `cosim sweep {MONTE_CARLO.name} --workers "
        f"2`; the cluster's start included), {args.monte_carlo_runs} run(s) each, wall s:"
    )
    for config in configs:
        walls = [one["wall"] for one in runs[config]]
        cpus = [one["cpu"] for one in runs[config]]
        errors = {one["errors"] for one in runs[config]}
        print(
            f"  {_SETUP_LABELS[config]:<34} wall {statistics.median(walls):6.1f} s "
            f"(runs: {', '.join(f'{w:.1f}' for w in walls)}), "
            f"{first['cases'] / statistics.median(walls):5.1f} cases/s; CPU "
            f"{statistics.median(cpus):6.1f} s (/ {first['workers']} cores: "
            f"{statistics.median(cpus) / first['workers']:5.1f} s)  errors {sorted(errors)}"
        )
    digests = {one["digest"] for config in configs for one in runs[config]}
    print(
        "  every row the same in every run (each metric and what ran; a digest of the rows): "
        + ("yes" if len(digests) == 1 else f"no ({len(digests)} different)")
    )
    best = statistics.median(one["wall"] for one in runs["reused"])
    best_cpu = statistics.median(one["cpu"] for one in runs["reused"])
    against = ""
    if args.baseline is not None:
        before = statistics.median(one["wall"] for one in runs["new" + BASELINE])
        before_cpu = statistics.median(one["cpu"] for one in runs["new" + BASELINE])
        against = f"; now / baseline: wall {best / before:.2f}, CPU {best_cpu / before_cpu:.2f}"
    print(
        f"  target: within {MONTE_CARLO_TARGET:g} s on 2 workers: wall {best:.1f} s, CPU / "
        f"{first['workers']} cores {best_cpu / first['workers']:.1f} s{against}"
    )
    print(
        "  (CPU: this process and its workers, getrusage SELF + CHILDREN; on a loaded "
        "machine the wall time is the share it got, the CPU what it needed)"
    )


if __name__ == "__main__":
    sys.exit(main())
