"""Memory of a long run.

``python -m cosim.studies.bench_long_run [--steps 1000000] [--variant open_loop]``

Runs a variant for ``--steps`` communication steps of 1 ms (recording every
Real output), computes its metrics and writes its CSV into a temporary
folder, the way ``cosim run`` does, while a thread samples the process's
anonymous resident memory (``RssAnon`` in /proc/self/status: the heap and
numpy arrays, not the pages of a memory-mapped file, which the operating
system can write out and drop). Prints the peak anonymous memory, the size
the rows would take in memory, and the time of each phase. With the rows on
disk (cosim.recording) the peak stays near the interpreter's own memory plus
a few columns while the rows grow with the step count.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path


def _rss_anon_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("RssAnon:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_long_run", description=__doc__
    )
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--variant", default="open_loop")
    args = parser.parse_args(argv)
    from ..master import cosimulate
    from ..variants import load_variant, variant_metrics

    variant = load_variant(args.variant)
    peak = [_rss_anon_mb()]
    done = threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], _rss_anon_mb())
            time.sleep(0.2)

    threading.Thread(target=sample, daemon=True).start()
    base = _rss_anon_mb()
    t0 = time.perf_counter()
    result = cosimulate(variant.system(), 1e-3, args.steps * 1e-3)
    t1 = time.perf_counter()
    variant_metrics(variant, result)
    with tempfile.TemporaryDirectory(prefix="bench_long_run_") as tmp:
        result.to_csv(Path(tmp) / "run.csv")
        t2 = time.perf_counter()
        size = (Path(tmp) / "run.csv").stat().st_size
    done.set()
    peak[0] = max(peak[0], _rss_anon_mb())
    rows_mb = (args.steps + 1) * (1 + len(result.columns)) * 8 / 2**20
    print(
        f"{args.variant}, {args.steps} steps, {len(result.columns)} columns: rows "
        f"{rows_mb:.0f} MB if held in memory; peak anonymous memory {peak[0]:.0f} MB "
        f"({base:.0f} MB before the run); simulation {t1 - t0:.0f} s, metrics and CSV "
        f"({size / 1e6:.0f} MB) {t2 - t1:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
