"""Soak benchmark: 10^6 communication steps, resident-memory growth.

Plant and dashpot are stepped in a Gauss-Seidel loop through fmpy, with a
drive force that keeps the truck swaying, 10^6 communication steps of 1 ms
(1000 s). The resident set size (VmRSS) is sampled after a warm-up of 2 x 10^4
steps and every 10^5 steps; the script prints the growth, with the target of
under 5 MB. A benchmark script, not a test: it prints its figures.

    python -m cosim.studies.bench_soak [--steps 1000000]
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from ..fmu import FmuComponent
from ..variants import DEFAULT_BUILD_DIR


def resident_kib() -> int:
    """VmRSS of this process, KiB (Linux /proc)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_soak",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--build", default=str(DEFAULT_BUILD_DIR))
    args = parser.parse_args(argv)
    h, warm_up, every = 1e-3, 20_000, 100_000
    plant = FmuComponent.load(f"{args.build}/LumpedPlant.fmu", "plant")
    dashpot = FmuComponent.load(f"{args.build}/Dashpot.fmu", "controller")
    try:
        plant.initialize(0.0, None, {"drive_mode": 0})
        dashpot.initialize(0.0, None, {"lag_time_constant": 0.08})
        p_in = plant.value_references(["drive_force", "tractor_control_force"])
        p_out = plant.value_references(["tractor_velocity", "tip_velocity", "deflection"])
        d_in = dashpot.value_references(["tractor_velocity", "tip_velocity"])
        d_out = dashpot.value_references(["tractor_control_force"])
        force = [0.0]
        baseline = None
        start = time.perf_counter()
        print(f"{'steps':>9} {'RSS [MiB]':>10} {'growth [MiB]':>13} {'us/step':>8}")
        for k in range(args.steps):
            t = k * h
            plant.set_reals(p_in, [2000.0 * math.sin(0.5 * t), force[0]])
            plant.do_step(t, h)
            v_t, v_tip, _ = plant.get_reals(p_out)
            dashpot.set_reals(d_in, [v_t, v_tip])
            dashpot.do_step(t, h)
            force = dashpot.get_reals(d_out)
            done = k + 1
            if done == warm_up:
                baseline = resident_kib()
                start = time.perf_counter()
            if baseline is not None and (done % every == 0 or done == args.steps):
                rss = resident_kib()
                rate = 1e6 * (time.perf_counter() - start) / max(done - warm_up, 1)
                print(
                    f"{done:>9} {rss / 1024:>10.1f} {(rss - baseline) / 1024:>13.2f} {rate:>8.1f}",
                    flush=True,
                )
        growth = (resident_kib() - baseline) / 1024 if baseline is not None else float("nan")
    finally:
        plant.close()
        dashpot.close()
    verdict = "within" if growth < 5.0 else "ABOVE"
    print(
        f"resident-memory growth over {args.steps - warm_up} steps after warm-up: "
        f"{growth:.2f} MiB ({verdict} the 5 MB target)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
