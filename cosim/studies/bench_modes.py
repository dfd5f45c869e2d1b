"""How a step of the continuous plant costs with its number of modes; prints its figures.

    python -m cosim.studies.bench_modes [--stop 13] [--repeats 5] [--variant dashpot_scheduled]

For n = 1, 2, 4, 8, 16 and 32 modes (the FMU takes 1 to 32: ``mastsway.continuous.MAX_MODES``)
and for the lumped plant beside them: ``--variant`` with that plant, run by our master
as ``cosim run`` runs it (its C step loop, Gauss-Seidel with input ramps, every signal
recorded), ``--stop`` s at 1 ms at the seed default point. Per step, the median of
``--repeats`` rounds with the plants in turn: the CPU of the stepping alone (the
master's own timing: loading and initialization excluded), its ratio to the lumped
plant's, and which step loop ran, read back from the run.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from ..variants import DEFAULT_BUILD_DIR

MODES = (1, 2, 4, 8, 16, 32)
STEP = 1e-3


def measure(build_dir: Path, variant: str, n_modes: int | None, stop: float) -> dict:
    """One run: stepping CPU per step of ``variant`` on the lumped plant (``n_modes``
    None) or on the continuous plant with ``n_modes`` modes."""
    from ..master import cosimulate
    from ..variants import load_variant

    v = load_variant(variant)
    overrides: dict = {}
    if n_modes is not None:
        v = v.with_plant("ContinuousPlant")
        overrides = {"plant.n_modes": n_modes}
    timings: dict = {}
    cosimulate(v.system(Path(build_dir), overrides), STEP, stop, timings=timings)
    return {"cpu": timings["steps_cpu"] / round(stop / STEP), "loop": timings["loop"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.bench_modes", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--stop", type=float, default=13.0, help="s of each run")
    parser.add_argument("--variant", default="dashpot_scheduled", help="the variant")
    parser.add_argument("--repeats", type=int, default=5, help="rounds (median)")
    parser.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR)
    args = parser.parse_args(argv)
    if not args.stop >= STEP or args.repeats < 1:
        parser.error(f"--stop {args.stop}, --repeats {args.repeats}: at least 1 ms and 1")
    cases = [("LumpedPlant", None)] + [("ContinuousPlant", n) for n in MODES]
    runs: dict = {case: [] for case in cases}
    for r in range(args.repeats):
        for case in cases[r % len(cases) :] + cases[: r % len(cases)]:
            runs[case].append(measure(args.build, args.variant, case[1], args.stop))
    print(
        f"{args.variant} per step, stepping only (our master's C loop, every signal "
        f"recorded), {args.stop:g} s at {STEP:g} s, median of {args.repeats} rounds:"
    )
    print(f"  {'plant':<30} {'CPU us':>8} {'/ lumped':>9}  step loop")
    lumped = statistics.median(r["cpu"] for r in runs[cases[0]])
    for model, n in cases:
        cpu = statistics.median(r["cpu"] for r in runs[(model, n)])
        loops = ", ".join(sorted({r["loop"] for r in runs[(model, n)]}))
        name = model if n is None else f"{model}, n_modes = {n}"
        print(f"  {name:<30} {1e6 * cpu:8.2f} {cpu / lumped:9.2f}  {loops}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
