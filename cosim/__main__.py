"""Command line of the co-simulation masters.

Examples
--------
``python -m cosim run --drive-mode acceleration --step 1e-3 --stop 20 --out results``
    Operator and plant; writes ``results/<run>.csv`` and ``<run>.png`` and
    prints the figures of merit (``--json`` for scripts).
``python -m cosim demo --out results``
    What ``make demo`` runs: both drive modes, one CSV each, one plot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mastsway.lumped import DriveMode
from mastsway.manoeuvre import Manoeuvre

from .fmu import CosimError
from .plotting import plot_deflection
from .scenarios import DEFAULT_BUILD_DIR, run_open_loop


def _drive_mode(text: str) -> DriveMode:
    try:
        return DriveMode[text.upper()]
    except KeyError:
        raise argparse.ArgumentTypeError(
            f"drive mode {text!r}: choose from {', '.join(m.name.lower() for m in DriveMode)}"
        ) from None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m cosim", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="co-simulate operator and plant")
    run.add_argument("--drive-mode", type=_drive_mode, default=DriveMode.ACCELERATION,
                     help="acceleration (prescribed tractor acceleration, default) or force")
    run.add_argument("--step", type=float, default=1e-3, help="communication step, s")
    run.add_argument("--stop", type=float, default=20.0, help="stop time, s")
    run.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help="folder of the FMUs")
    run.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    run.add_argument("--json", action="store_true", help="print the metrics as JSON")

    demo = sub.add_parser("demo", help="what `make demo` runs")
    demo.add_argument("--step", type=float, default=1e-3, help="communication step, s")
    demo.add_argument("--stop", type=float, default=20.0, help="stop time, s")
    demo.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help="folder of the FMUs")
    demo.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    return parser


def _write(run, out: Path) -> tuple[Path, Path]:
    csv_path = run.result.to_csv(out / f"{run.name}.csv")
    png_path = plot_deflection([run], out / f"{run.name}.png",
                               title=f"Mast deflection, {run.name}", manoeuvre=Manoeuvre())
    return csv_path, png_path


def _table(runs) -> str:
    lines = [f"{'run':<28} {'peak deflection [mm]':>21} {'residual sway [mm]':>19}"]
    for run in runs:
        m = run.metrics
        lines.append(f"{run.name:<28} {1e3 * m.peak_deflection:>21.2f} "
                     f"{1e3 * m.residual_amplitude:>19.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            run = run_open_loop(args.step, args.stop, args.drive_mode, args.build)
            csv_path, png_path = _write(run, args.out)
            if args.json:
                print(json.dumps({"run": run.name, **run.metrics.as_dict()}, indent=2))
            else:
                print(_table([run]))
                print(f"wrote {csv_path} and {png_path}")
        else:
            runs = [run_open_loop(args.step, args.stop, mode, args.build)
                    for mode in (DriveMode.ACCELERATION, DriveMode.FORCE)]
            for run in runs:
                run.result.to_csv(args.out / f"{run.name}.csv")
            png = plot_deflection(runs, args.out / "deflection.png",
                                  title="Seed manoeuvre, open loop: mast deflection",
                                  manoeuvre=Manoeuvre())
            print(f"Seed manoeuvre (0.5 m/s^2 for 2 s, braking 5.49-7.49 s), "
                  f"step {args.step:g} s, {args.stop:g} s; residual sway = max |y| after 7.49 s")
            print(_table(runs))
            print(f"wrote {', '.join(str(args.out / f'{r.name}.csv') for r in runs)} and {png}")
    except CosimError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
