"""``python -m cosim.studies.reach_lqr``: what an active reach ram could do, at best.

The next step after the tuned absorber (``reach_absorber``, issue 36): full-state
LQR on the reach plant (:mod:`mastsway.reach`, acceleration mode, so the tractor
follows the driver's command exactly and nothing acts through the drive) with an
*ideal* ram (the force as asked: no valve, oil column, flow, pressure or stroke
limit) and exact states. The ram force F_ram = -K (y, y', s, s') minimises

.. math:: J = \\int k y^2 + m_m \\dot y^2 + q_s (k s^2 + m_r \\dot s^2)
          + \\rho F_{ram}^2 / k \\; dt

(each term an energy, J; python-control's ``lqr`` on the mast-top and stroke
states, which the ram controls; the tractor's two it cannot). For each Table A2
point it sweeps the effort weight rho and the stroke weight q_s and keeps, among
the designs whose run (1 ms steps, the exact discrete closed loop, 13 s) meets
keep the ram within +-100 mm, the reach ram's default force limit p_s A and its
speed limit Q_max / A (:mod:`mastsway.reach_ram`), the one that settles soonest
(5% of a/w^2, from the driver's release; :mod:`cosim.metrics`). It prints that
design's residual at release + 2 s (target 0.2% of a/w^2), settling (target
0.5 s), stroke, force and speed, or ``none`` where no design of the grid keeps
within the limits.

The cost is taken about the equilibrium the driver's command holds (the mast
leaning by (m_m + m_r) a_d / k, the ram carrying the reach carriage along with
m_r a_d), so the ram does not fight the quasi-static lean of an acceleration
phase, which no stroke could hold off (a constant force on the reach carriage
runs the stroke away).

This is an upper bound on what the ram's real controllers can do (they read the
truck's sensors through an observer, and the ram has its valve and its oil
column): if even this misses the 0.5 s target at a point, no controller through
this ram meets it there. Its settling is the sway's, measured as every variant's.

    python -m cosim.studies.reach_lqr [--manoeuvre seed|harsh] [--speed-limit M/S]
        [--stroke-limit M]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..helpformat import PlainHelpFormatter, plain
from .reach_absorber import state_feedback_run

#: The grids: effort weight rho (1) and stroke weight q_s (1).
EFFORT_WEIGHTS = tuple(float(x) for x in np.logspace(-3, 2, 11))
STROKE_WEIGHTS = (0.01, 0.1, 1.0, 10.0)
#: The ram's working range, m: +-100 mm around its working position (issue 36).
STROKE_RANGE = 0.1
#: The residual target, % of a/w^2.
RESIDUAL_TARGET = 0.2


def lqr_gain(mast, effort_weight: float, stroke_weight: float) -> tuple[np.ndarray, float]:
    """(row, feedforward kg): the ram force F_ram = row . z + feedforward a_d on
    z = (x_t, v_t, y, y', s, s') (row zero on the tractor's states), from the cost in
    the module docstring, taken about the equilibrium the driver's command a_d holds:
    y_eq = -(m_m + m_r) a_d / k, s at rest, F_eq = m_r a_d (the force that carries
    the reach carriage along), so F_ram = F_eq - K (y - y_eq, y', s, s')."""
    import control

    from mastsway.lumped import DriveMode
    from mastsway.reach import INPUTS, state_space

    model = state_space(mast, DriveMode.ACCELERATION)
    a = model.A[2:, 2:]
    b = model.B[2:, [INPUTS.index("ram_force")]]
    k = mast.stiffness
    q = np.diag([k, mast.mast_top_mass, stroke_weight * k, stroke_weight * mast.reach_mass])
    gain, _, _ = control.lqr(a, b, q, np.array([[effort_weight / k]]))
    row = np.zeros(6)
    row[2:] = -np.asarray(gain)[0]
    tip = mast.mast_top_mass + mast.reach_mass
    # -K_y (y - y_eq) = row_y y + K_y y_eq, y_eq = -tip a_d / k
    return row, mast.reach_mass + row[2] * tip / k


def best_design(
    point,
    manoeuvre,
    speed_limit: float | None = None,
    stroke_limit: float = STROKE_RANGE,
    step: float = 1e-3,
    stop: float = 13.0,
) -> dict | None:
    """The design of the grids that settles soonest within the ram's limits at
    ``point`` (module docstring; the residual reported, not required), with its run's
    figures and weights; None if none keeps within them. ``speed_limit`` (m/s; default
    the ram's Q_max / A) and ``stroke_limit`` (m) ask what a larger ram would do."""
    from mastsway.reach import reach_mast
    from mastsway.reach_ram import ReachRam

    mast = reach_mast(point.truck())
    ram = ReachRam()
    speed = ram.speed_limit if speed_limit is None else speed_limit
    best = None
    for q_s in STROKE_WEIGHTS:
        for rho in EFFORT_WEIGHTS:
            row, feedforward = lqr_gain(mast, rho, q_s)
            run = state_feedback_run(mast, row, manoeuvre, step, stop, feedforward)
            within = (
                run["stroke"] <= stroke_limit
                and run["force"] <= ram.force_limit
                and run["rate"] <= speed
            )
            if within and (
                best is None
                or (run["settling"], run["residual"]) < (best["settling"], best["residual"])
            ):
                best = dict(run, effort_weight=rho, stroke_weight=q_s)
    return best


def main(argv: list[str] | None = None) -> int:
    from mastsway.manoeuvre import NAMED
    from mastsway.reach_ram import ReachRam
    from mastsway.schedule import table_a2_points

    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.reach_lqr",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument("--manoeuvre", default="seed", choices=("seed", "harsh"))
    parser.add_argument(
        "--speed-limit",
        type=float,
        default=None,
        metavar="M/S",
        help="the ram's speed limit (default: its Q_max / A, 0.170 m/s)",
    )
    parser.add_argument(
        "--stroke-limit",
        type=float,
        default=STROKE_RANGE,
        metavar="M",
        help=f"the stroke it may use (default {STROKE_RANGE} m)",
    )
    args = parser.parse_args(argv)
    for name, value in (("--speed-limit", args.speed_limit), ("--stroke-limit", args.stroke_limit)):
        if value is not None and not 0.0 < value < float("inf"):
            parser.error(f"{name} {value!r}: must be positive and finite")
    manoeuvre = NAMED[args.manoeuvre]
    ram = ReachRam()
    speed = ram.speed_limit if args.speed_limit is None else args.speed_limit
    print(
        f"full-state LQR through an ideal reach ram, {args.manoeuvre} manoeuvre, 1 ms, 13 s; "
        f"limits: stroke {1e3 * args.stroke_limit:.0f} mm, force {ram.force_limit:.0f} N, "
        f"speed {speed:.3f} m/s; the design of rho {EFFORT_WEIGHTS[0]:g}.."
        f"{EFFORT_WEIGHTS[-1]:g} x q_s {STROKE_WEIGHTS} that settles soonest within them "
        f"(targets: residual {RESIDUAL_TARGET}% of a/w^2 at release + 2 s, settled 0.5 s)"
    )
    print(
        f"  {'point':20s} {'mu':>5s} {'rho':>8s} {'q_s':>5s} {'zeta min':>8s} "
        f"{'resid %':>8s} {'settle s':>8s} {'stroke mm':>9s} {'force N':>8s} {'rate m/s':>8s}"
    )
    for point in table_a2_points():
        r = best_design(point, manoeuvre, speed, args.stroke_limit)
        if r is None:
            print(f"  {point.name:20s} none of the grid within the limits", flush=True)
            continue
        print(
            f"  {point.name:20s} {r['mu']:5.2f} {r['effort_weight']:8.2g} "
            f"{r['stroke_weight']:5.2g} {r['least_damping']:8.3f} {r['residual']:8.3f} "
            f"{r['settling']:8.2f} {1e3 * r['stroke']:9.1f} {r['force']:8.0f} "
            f"{r['rate']:8.3f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
