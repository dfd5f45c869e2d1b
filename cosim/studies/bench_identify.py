"""``python -m cosim.studies.bench_identify [--rows 3000000]``: memory and time of ``identify``.

Writes a free-decay record of ``--rows`` rows (the seed's 0.5812 Hz and
0.0239, 1 ms sampling, light noise) to a temporary CSV, runs
``python -m cosim identify`` on it in a child process and prints the
child's peak resident memory (``getrusage`` of the children, which counts
the interpreter with numpy and scipy) and its wall time. Targets (issue
12): under 300 MB and under 15 s for 3 M rows.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_record(path: Path, rows: int, seed: int = 12) -> None:
    """A decaying sine in the project's CSV format, written in chunks."""
    wn, zeta, dt = 2 * np.pi * 0.5812, 0.0239, 1e-3
    wd = wn * np.sqrt(1 - zeta**2)
    rng = np.random.default_rng(seed)
    from ..outputs import atomic_file

    with atomic_file(path, "w") as f:
        f.write("time [s],plant.deflection [m]\n")
        for first in range(0, rows, 500_000):
            t = np.arange(first, min(rows, first + 500_000)) * dt
            y = 0.05 * np.exp(-zeta * wn * t) * np.cos(wd * t) + rng.normal(0, 1e-5, t.size)
            np.savetxt(f, np.column_stack([t, y]), delimiter=",", fmt="%.10g")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_identify", description=__doc__
    )
    parser.add_argument("--rows", type=int, default=3_000_000, help="rows of the record")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_identify_") as tmp:
        record = Path(tmp) / "record.csv"
        write_record(record, args.rows)
        size = record.stat().st_size
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "cosim", "identify", str(record)],
            capture_output=True,
            text=True,
            check=False,
        )
        elapsed = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # KiB on Linux
    if done.returncode != 0:
        print(f"identify failed: {done.stderr.strip()}", file=sys.stderr)
        return 1
    print(done.stdout.strip())
    print(
        f"rows {args.rows}, CSV {size / 1e6:.0f} MB: peak memory {peak_mb:.0f} MB "
        f"(target < 300), time {elapsed:.1f} s (target < 15)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
