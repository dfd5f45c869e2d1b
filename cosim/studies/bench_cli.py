"""What a ``cosim run`` costs from the shell: CPU of the whole command; prints its figures.

    python -m cosim.studies.bench_cli [--variants dashpot_scheduled,observer_lqg]
                                      [--stop 15] [--repeats 5] [--build build]

Each round runs, one after another in a new process each (the order rotated per
round), ``python -m cosim run --variant V --stop 15 --out TMP --force`` for every
variant, the same with ``--figure``, and two floors: the interpreter alone
(``python -c pass``) and the imports every run needs (numpy, scipy.linalg, fmpy).
The CPU of each command (user + system, the process and its children: ``wait4``)
is printed per variant as the median and the least over the rounds; the target
(issue 34) is a 15 s run within 1 s of CPU. Whether Python may write its bytecode
caches (``PYTHONDONTWRITEBYTECODE``) is printed: without them every module is
compiled again in every run. Wall time is not the figure: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ..helpformat import PlainHelpFormatter, plain

ROOT = Path(__file__).resolve().parents[2]


def measure(command: list[str], env: dict, timeout: float = 300.0) -> float:
    """User + system CPU of ``command`` and its children, s: the growth of this
    process's RUSAGE_CHILDREN across the command (it runs alone, reaped before the
    second reading). A failed command, or one still running after ``timeout`` s,
    raises RuntimeError naming it."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    process = subprocess.Popen(
        command, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        _, error = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        raise RuntimeError(f"{' '.join(command[:6])}: no end within {timeout:g} s") from None
    if process.returncode != 0:
        raise RuntimeError(f"{' '.join(command[:6])} failed: {error.decode()[-300:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_cli",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument("--variants", default="dashpot_scheduled,observer_lqg")
    parser.add_argument("--stop", type=float, default=15.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--build", default=None, help="folder of the FMUs (default: build/)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats {args.repeats}: must be >= 1")
    variants = [v for v in args.variants.split(",") if v]
    out = Path(tempfile.mkdtemp(prefix="bench-cli-"))
    env = dict(os.environ)
    python = sys.executable
    jobs: dict[str, list[str]] = {
        "python -c pass": [python, "-c", "pass"],
        "imports: numpy, scipy.linalg, fmpy": [python, "-c", "import numpy, scipy.linalg, fmpy"],
    }
    for variant in variants:
        run = [
            python,
            "-m",
            "cosim",
            "run",
            "--variant",
            variant,
            "--stop",
            f"{args.stop:g}",
            "--out",
            str(out),
            "--force",
        ]
        if args.build:
            run += ["--build", args.build]
        jobs[f"cosim run --variant {variant}"] = run
        jobs[f"cosim run --variant {variant} --figure"] = run + ["--figure"]
    times: dict[str, list[float]] = {name: [] for name in jobs}
    try:
        for command in jobs.values():  # once each first: bytecode caches written
            measure(command, env)
        names = list(jobs)
        for r in range(args.repeats):
            shift = r % len(names)
            for name in names[shift:] + names[:shift]:
                times[name].append(measure(jobs[name], env))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    load = os.getloadavg()[0]
    bytecode = "off (PYTHONDONTWRITEBYTECODE set)" if env.get("PYTHONDONTWRITEBYTECODE") else "on"
    print(
        f"CPU of whole commands (user + system, with children), {args.stop:g} s runs, "
        f"{args.repeats} rounds after one warm-up each; bytecode caches {bytecode}; "
        f"load average {load:.2f} on {os.cpu_count()} cores"
    )
    print(f"  {'command':58s} {'median s':>9s} {'least s':>8s}")
    for name, values in times.items():
        print(f"  {name:58s} {statistics.median(values):9.2f} {min(values):8.2f}")
    print("  target: a 15 s cosim run within 1 s of CPU (the run without --figure)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
