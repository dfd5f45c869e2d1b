"""Benchmark of a case and of the study machinery; prints its figures.

    python -m cosim.studies.bench_sweep [--repeats 7] [--stop 10] [--cases 48]
                                        [--skip-engines] [--skip-study] [--no-instructions]

Measured in one run:

1. CPU per communication step (``time.process_time``), the dashpot variant,
   ``--stop`` s at 1 ms, seed parameters:

   - a bare fmpy loop over the same three FMUs (FMU2Slave getReal / setReal /
     doStep on the five connected signals only, set up beforehand, the loop
     alone timed), and the same loop also reading every Real output;
   - our master as ``cosim run`` uses it (Gauss-Seidel with input ramps,
     every output recorded), once with loading and initialization included
     and once without (a one-step run subtracted);
   - ecos on the same SSP archive (``build/dashpot.ssp``, one signal read per
     step, load included);

   with the ratios (targets: master <= 1.2 x the bare loop, < ecos).
2. Instructions per step of the bare loops and the master, counted by
   valgrind's callgrind (two runs of different length differenced), when
   valgrind is installed: the figure the machine's load does not move.
3. A study of ``--cases`` random operating points of ``dashpot_scheduled``
   (13 s at 1 ms, the benchmark's case): wall time of a bare loop of
   ``run_study_case`` in this process; of the sweep machinery in this process
   (``workers=1``); on a dask LocalCluster of 1 and of 2 worker processes
   (cluster start-up included). From these: the speed-up of 2 workers over 1,
   the per-case overhead of the machinery against the bare loop, and the
   cases per second. Also the CPU of a case in a dask worker against the
   same case in this process, paired case by case.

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
import statistics
import sys
import tempfile
import time
from pathlib import Path

# One BLAS/OpenMP thread, as dask's nanny gives its workers (module docstring);
# only effective before numpy is first imported, as under `python -m`.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from ..variants import DEFAULT_BUILD_DIR, load_variant  # noqa: E402

STEP, STOP = 1e-3, 10.0


def master_cpu_per_step(
    build_dir: Path, step: float = STEP, stop: float = STOP
) -> tuple[float, float]:
    """(CPU, wall) s per step of our master as ``cosim run`` uses it (dashpot, seed set)."""
    from ..master import cosimulate

    system = load_variant("dashpot").system(build_dir)
    start, wall = time.process_time(), time.perf_counter()
    cosimulate(system, step, stop, input_extrapolation=True)
    n = round(stop / step)
    return (time.process_time() - start) / n, (time.perf_counter() - wall) / n


def master_loop_cpu_per_step(
    build_dir: Path, step: float = STEP, stop: float = STOP
) -> tuple[float, float]:
    """(CPU, wall) s per step of our master, loading and initialization excluded.

    A one-step run (load, initialization, one step) is subtracted from the
    full run, so that the figure is comparable with the bare loop's, which is
    set up before its timer starts.
    """
    full = master_cpu_per_step(build_dir, step, stop)
    one = master_cpu_per_step(build_dir, step, step)
    n = round(stop / step)
    cpu, wall = ((f * n - o) / (n - 1) for f, o in zip(full, one))
    return cpu, wall


def bare_fmpy_cpu_per_step(
    build_dir: Path, step: float = STEP, stop: float = STOP, every_output: bool = False
) -> tuple[float, float]:
    """(CPU, wall) s per step of a bare fmpy Gauss-Seidel loop over the dashpot variant's FMUs.

    ``every_output``: also read every Real output of each FMU after its step
    (one getReal per FMU), as a master that records them does.
    """
    from ..fmu import FmuComponent

    variant = load_variant("dashpot")
    system = variant.system(build_dir)
    comps = {s.name: FmuComponent.load(s.fmu, s.name) for s in system.components}
    try:
        for s in system.components:
            comps[s.name].initialize(0.0, stop, s.parameters)
        # per target, in order: (source slave, source refs, target refs)
        wiring: dict[str, list] = {name: [] for name in comps}
        for c in system.connections:
            (src, out), (dst, inp) = c.split()
            wiring[dst].append(
                (
                    src,
                    comps[src].variable(out).valueReference,
                    comps[dst].variable(inp).valueReference,
                )
            )
        plan = []
        for name in comps:
            by_source: dict[str, tuple[list, list]] = {}
            for src, o, i in wiring[name]:
                by_source.setdefault(src, ([], []))
                by_source[src][0].append(o)
                by_source[src][1].append(i)
            outputs = (
                [
                    v.valueReference
                    for v in comps[name].model_description.modelVariables
                    if v.causality == "output" and v.type == "Real"
                ]
                if every_output
                else []
            )
            plan.append(
                (
                    comps[name].slave,
                    [(comps[s].slave, o, i) for s, (o, i) in by_source.items()],
                    outputs,
                )
            )
        n = round(stop / step)
        start, wall = time.process_time(), time.perf_counter()
        for k in range(n):
            t = k * step
            for slave, inputs, outputs in plan:
                for source, outs, ins in inputs:
                    slave.setReal(ins, source.getReal(outs))
                slave.doStep(t, step)
                if outputs:
                    slave.getReal(outputs)
        return (time.process_time() - start) / n, (time.perf_counter() - wall) / n
    finally:
        for component in comps.values():
            component.close()


def ecos_cpu_per_step(
    build_dir: Path, step: float = STEP, stop: float = STOP
) -> tuple[float, float]:
    """(CPU, wall) s per step of ecos on ``dashpot.ssp`` (seed set), one signal read per step."""
    from ..engines import run_ecos
    from ..ssp import DEFAULT_SET

    start, wall = time.process_time(), time.perf_counter()
    run_ecos(Path(build_dir) / "dashpot.ssp", DEFAULT_SET, step, stop, ["plant.deflection"])
    n = round(stop / step)
    return (time.process_time() - start) / n, (time.perf_counter() - wall) / n


#: What ``--one`` runs (and ``--instructions`` counts): name -> (CPU, wall) per step.
ONE = {
    "master": lambda b, stop: master_cpu_per_step(b, STEP, stop),
    "bare": lambda b, stop: bare_fmpy_cpu_per_step(b, STEP, stop),
    "bare_every_output": lambda b, stop: bare_fmpy_cpu_per_step(b, STEP, stop, True),
}


def instructions_per_step(engine: str, build_dir: Path, stops=(0.5, 2.5)) -> float:
    """Instructions per step of ``engine`` (a key of ``ONE``), counted by valgrind.

    Two runs of different length under ``valgrind --tool=callgrind`` (in
    parallel), differenced: Python's start-up, the imports, loading and
    initialization cancel, and what is left is the loop. Unlike CPU time,
    the count does not move with the machine's load (it does not see cache
    misses or contention either).
    """
    import re
    import subprocess

    root = Path(__file__).resolve().parents[2]
    with tempfile.TemporaryDirectory() as tmp:
        procs = [
            subprocess.Popen(
                [
                    "valgrind",
                    "--tool=callgrind",
                    f"--callgrind-out-file={tmp}/{i}.out",
                    sys.executable,
                    "-m",
                    "cosim.studies.bench_sweep",
                    "--one",
                    engine,
                    "--stop",
                    repr(stop),
                    "--build",
                    str(Path(build_dir).resolve()),
                ],
                cwd=root,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            for i, stop in enumerate(stops)
        ]
        counts = []
        for proc in procs:
            _, err = proc.communicate()
            found = re.search(r"Collected\s*:\s*(\d+)", err)
            if proc.returncode != 0 or found is None:
                raise RuntimeError(f"valgrind run of {engine!r} failed: {err.strip()[-300:]}")
            counts.append(int(found.group(1)))
    return (counts[1] - counts[0]) / (round(stops[1] / STEP) - round(stops[0] / STEP))


def interleaved(functions: dict, repeats: int, *args) -> dict[str, list[tuple[float, float]]]:
    """(CPU, wall) per step of each function, ``repeats`` rounds, the order rotated."""
    names = list(functions)
    runs: dict[str, list[tuple[float, float]]] = {name: [] for name in names}
    for r in range(repeats):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            runs[name].append(functions[name](*args))
    return runs


def median_ratio(a: list, b: list) -> float:
    """Median over rounds of the CPU ratio a / b measured within each round."""
    return statistics.median(x[0] / y[0] for x, y in zip(a, b))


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
    parser.add_argument("--skip-engines", action="store_true", help="only the study part")
    parser.add_argument("--skip-study", action="store_true", help="only the engine part")
    parser.add_argument(
        "--no-instructions", action="store_true", help="skip the instruction counts (valgrind)"
    )
    parser.add_argument("--one", choices=sorted(ONE), help=argparse.SUPPRESS)
    parser.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR)
    args = parser.parse_args(argv)
    if args.one:  # one engine once (what --instructions runs under valgrind)
        cpu, _wall = ONE[args.one](args.build, args.stop)
        print(f"{args.one}: {1e6 * cpu:.1f} us CPU per step")
        return 0
    print(
        f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')} (set them to measure others)"
    )
    if not args.skip_engines:
        engines(args)
    if not args.skip_study:
        study(args)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


def engines(args) -> None:
    """The engine part of :func:`main`: CPU per step, then instruction counts."""
    functions = {
        "master": master_cpu_per_step,
        "master_loop": master_loop_cpu_per_step,
        "bare": bare_fmpy_cpu_per_step,
        "bare_every_output": lambda b, h, t: bare_fmpy_cpu_per_step(b, h, t, True),
        "ecos": ecos_cpu_per_step,
    }
    try:
        ecos_cpu_per_step(args.build, STEP, 0.1)  # a short run: is ecos there at all?
        ecos_note = ""
    except (ImportError, OSError) as error:  # ecospy without Debian's libtbb12
        del functions["ecos"]
        ecos_note = f"ecos not run: {error} (apt-get install libtbb12)"
    runs = interleaved(functions, args.repeats, args.build, STEP, args.stop)
    med = {
        name: (statistics.median(r[0] for r in rs), statistics.median(r[1] for r in rs))
        for name, rs in runs.items()
    }
    print(
        f"CPU per step, dashpot variant, {args.stop:g} s at {STEP:g} s, {args.repeats} "
        "interleaved rounds (medians; ratios: median of the ratios within a round):"
    )
    print(f"  {'':<38} {'CPU':>9} {'(wall)':>9}")

    def line(label, name, against=None, target=""):
        cpu, wall = med[name]
        ratio = (
            f"   / {against} = {median_ratio(runs[name], runs[against]):.2f} {target}"
            if against
            else ""
        )
        print(f"  {label:<38} {1e6 * cpu:6.1f} us {1e6 * wall:6.1f} us{ratio}")

    line("bare fmpy loop (connected signals)", "bare")
    line("bare fmpy loop reading every output", "bare_every_output", "bare")
    line("our master (cosim run, load included)", "master", "bare", "(target <= 1.2)")
    line("our master, load excluded", "master_loop", "bare", "(target <= 1.2)")
    if "ecos" in med:
        line("ecos (dashpot.ssp, load included)", "ecos")
        print(f"  master / ecos = {median_ratio(runs['master'], runs['ecos']):.2f} (target < 1)")
    else:
        print("  " + ecos_note)
    if args.no_instructions:
        return
    import shutil

    if shutil.which("valgrind") is None:
        print("instructions: valgrind not found (apt-get install valgrind); not counted")
        return
    counts = {name: instructions_per_step(name, args.build) for name in ONE}
    print(
        "instructions per step (valgrind callgrind, runs of 2.5 s and 0.5 s differenced, so "
        "start-up and loading drop out; the load does not move them):"
    )
    for name, label in (
        ("bare", "bare fmpy loop (connected signals)"),
        ("bare_every_output", "bare fmpy loop reading every output"),
        ("master", "our master (cosim run)"),
    ):
        ratio = "" if name == "bare" else f"   / bare = {counts[name] / counts['bare']:.3f}"
        print(f"  {label:<38} {counts[name] / 1e3:7.1f} k{ratio}")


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


if __name__ == "__main__":
    sys.exit(main())
