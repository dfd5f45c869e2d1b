"""``python -m cosim.studies.impulse_return``: what the dashpot's impulse return costs and buys.

The dashpot's force limit withholds impulse where its linear law asks for more than
the limit (harsh driving, the double, warehouse, jerk-limited, joystick and inching
profiles at some points); without a return the truck then rolls on after a stop or
stands displaced. The impulse return (``mastsway.dashpot.ImpulseReturn``, the
Dashpot's ``return_frequency``) gives it back, which moves the truck under the mast
after the stop and so sways it again. This command runs a variant with the return at
each frequency given (0: off) at the seed default point and the schedule's four
corners, for each manoeuvre, its last stand 6 s long, and prints per run the truck's
rest figures (speed and position error against the driver's command at the end of
each scored stand, worst over them; :mod:`cosim.metrics`, "truck at rest") beside the
residual at release + 2 s (% of a/w^2), the settling time and the peak corrective
acceleration, each the worst over the scored stops.

    python -m cosim.studies.impulse_return [--variant dashpot_scheduled]
        [--frequencies 0,0.5] [--manoeuvres harsh,joystick,...] [--build build]

``--instance`` names the variant's Dashpot instance when it is not ``controller``
(``observer_dashpot``'s is ``dashpot``).
"""

from __future__ import annotations

import argparse
import math
import sys

from ..api import simulate
from ..helpformat import PlainHelpFormatter, plain
from ..scenarios import command_stops

#: The seed default point (None) and the schedule's corners.
POINTS = (
    (None, None),
    ("180in", "0lb"),
    ("180in", "3000lb"),
    ("360in", "0lb"),
    ("360in", "3000lb"),
)
MANOEUVRES = ("seed", "harsh", "double", "warehouse", "jerk_limited", "joystick", "inching")


def study(variant: str, frequencies, manoeuvres, build=None, instance: str = "controller"):
    """Rows (manoeuvre, point, frequency, metrics) of every run, in order."""
    from mastsway.manoeuvre import NAMED

    for manoeuvre in manoeuvres:
        stop = math.ceil(command_stops(NAMED[manoeuvre])[-1] + 6.0)
        for height, payload in POINTS:
            for frequency in frequencies:
                sim = simulate(
                    variant,
                    manoeuvre=manoeuvre,
                    fork_height=height,
                    payload=payload,
                    stop=stop,
                    build=build,
                    set={f"{instance}.return_frequency": frequency},
                )
                yield manoeuvre, (height, payload), frequency, sim.run.metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.impulse_return",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument("--variant", default="dashpot_scheduled")
    parser.add_argument("--instance", default="controller", help="the Dashpot's instance")
    parser.add_argument("--frequencies", default="0,0.5", help="Hz, 0 = off")
    parser.add_argument("--manoeuvres", default=",".join(MANOEUVRES))
    parser.add_argument("--build", default=None, help="folder of the FMUs (default: build/)")
    args = parser.parse_args(argv)
    try:
        frequencies = [float(f) for f in args.frequencies.split(",") if f]
    except ValueError:
        parser.error(f"--frequencies {args.frequencies!r}: numbers in Hz, comma-separated")
    manoeuvres = [m for m in args.manoeuvres.split(",") if m]
    unknown = [m for m in manoeuvres if m not in MANOEUVRES]
    if unknown:
        parser.error(f"--manoeuvres: {', '.join(unknown)} not among {', '.join(MANOEUVRES)}")
    print(
        f"{args.variant}, {args.instance}.return_frequency; worst over each run's scored "
        "stops (its last stand 6 s)"
    )
    print(
        f"  {'manoeuvre':12s} {'point':16s} {'f Hz':>5s} {'at rest':>7s} {'v mm/s':>8s} "
        f"{'x mm':>7s} {'resid %':>8s} {'settle s':>8s} {'corr m/s2':>9s}"
    )
    for manoeuvre, (h, p), f, m in study(
        args.variant, frequencies, manoeuvres, args.build, args.instance
    ):
        point = "default" if h is None else f"{h} / {p}"
        print(
            f"  {manoeuvre:12s} {point:16s} {f:5.2f} {'yes' if m.at_rest else 'no':>7s} "
            f"{abs(m.rest_speed) * 1e3:8.2f} {abs(m.rest_position_error) * 1e3:7.1f} "
            f"{m.residual_percent_of_braking:8.3f} {m.settling_time:8.2f} "
            f"{m.peak_corrective_acceleration:9.3f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
