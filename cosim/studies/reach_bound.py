"""``python -m cosim.studies.reach_bound``: the least settling time a reach ram's limits allow.

Issue 36 asks, where a target cannot be met with any ram, for the least settling
time the limits allow, computed from the plant and the limits, and the stroke it
needs. This is that bound: no controller, whatever it measures or knows in advance,
settles the sway sooner through a ram with these limits.

The reach plant (:mod:`mastsway.reach`, acceleration mode: the tractor follows the
driver's command) in its states (y, y', s, s'), its inputs the ram force F and the
command a_d, both held over steps of h (the exact discrete model, scipy's matrix
exponential). The ram is an ideal force within its limits: |F| <= F_max, its stroke
rate |s'| <= v_max, its stroke |s| <= s_max, at every step from the manoeuvre's start
(the ram may act before the release, the braking being the operator's). For a
settling time T the question "is there a force profile that keeps the mast top's
deflection within 5% of a/w^2 from the release + T on, and leaves the sway at rest
(y = y' = s' = 0) at the horizon's end, release + T + ``--hold``" is a linear
feasibility problem (scipy's ``linprog``, HiGHS); T is bisected to ``--tolerance``.
It prints, per corner and manoeuvre, the least T, and for it the largest stroke,
speed and force the profile uses (the profile of least peak force among the
feasible ones).

The band and a/w^2 are those of :mod:`cosim.metrics` (a the manoeuvre's largest
command, w the locked plant's sway). Grid: h = ``--step`` (default 20 ms, 25 points
a period of the fastest sway); a finer grid can only lower T by about a step.

    python -m cosim.studies.reach_bound [--manoeuvres seed,harsh] [--flow L/MIN]
        [--pressure MPA] [--stroke MM] [--step S] [--hold S] [--tolerance S]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..helpformat import PlainHelpFormatter, plain

#: The corners of Table A2 (as reach_actuator).
CORNERS = ("h180in_load0lb", "h180in_load3000lb", "h360in_load0lb", "h360in_load1500lb")
#: The settling band, a fraction of a/w^2 (cosim.metrics).
BAND = 0.05


def _model(point_name: str, step: float):
    """(mast, Phi, Gamma_F, Gamma_a, a/w^2 band reference w) of a corner."""
    from mastsway.lumped import DriveMode, sway_mode, zoh_discretize
    from mastsway.reach import INPUTS, reach_mast, state_space
    from mastsway.schedule import table_a2_points

    point = next(p for p in table_a2_points() if p.name == point_name)
    mast = reach_mast(point.truck())
    model = state_space(mast, DriveMode.ACCELERATION)
    columns = [INPUTS.index("ram_force"), INPUTS.index("drive_acceleration")]
    phi, gamma = zoh_discretize(model.A[2:, 2:], model.B[2:][:, columns], step)
    w, _ = sway_mode(mast.locked(), DriveMode.ACCELERATION)
    return mast, phi, gamma[:, 0], gamma[:, 1], w


def settling_bound(
    point_name: str,
    manoeuvre: str,
    force_limit: float,
    speed_limit: float,
    stroke_limit: float,
    step: float = 0.02,
    hold: float = 2.0,
    tolerance: float = 0.01,
    longest: float = 6.0,
    preview: bool = False,
) -> dict:
    """The least settling time (module docstring) and what its profile uses; the
    ``settling`` is inf where even ``longest`` s is infeasible. Without ``preview``
    the ram starts at the release from the braking's equilibrium; with it, from the
    manoeuvre's start, knowing when the release comes."""
    from scipy.optimize import linprog

    from mastsway.manoeuvre import NAMED, Manoeuvre

    plan = NAMED[manoeuvre]
    assert isinstance(plan, Manoeuvre)  # the named ones used here are go-stops
    mast, phi, g_f, g_a, w = _model(point_name, step)
    a_max = max(abs(plan.acceleration), abs(plan.deceleration))
    band = BAND * a_max / w**2
    free_start = np.zeros(4)
    if preview:
        release = plan.braking_end
        n = math.ceil((release + longest + hold) / step)
        command = np.array([plan.acceleration_at(k * step) for k in range(n)])
    else:
        # from the release: the braking's equilibrium, the mast leaning by
        # (m_m + m_r) a / k (y'' = 0 under a = -deceleration), the ram still
        release = 0.0
        n = math.ceil((longest + hold) / step)
        command = np.zeros(n)
        free_start[0] = mast.tip_mass * plan.deceleration / mast.stiffness
    # the free response (F = 0) and each state's response to a unit force at step j
    free = np.zeros((n + 1, 4))
    free[0] = free_start
    for k in range(n):
        free[k + 1] = phi @ free[k] + g_a * command[k]
    pulse = np.zeros((n + 1, 4))  # the response k steps after a unit force
    pulse[1] = g_f
    for k in range(1, n):
        pulse[k + 1] = phi @ pulse[k]
    # response[i][k, j]: state i at step k (1..n) from the force at step j (< k)
    lag = np.arange(1, n + 1)[:, None] - np.arange(n)[None, :]
    causal = lag >= 1
    response = [np.where(causal, pulse[np.clip(lag, 0, n), i], 0.0) for i in range(4)]

    def solve(settling: float, least_force: bool):
        first = math.ceil((release + settling) / step)  # the band from this step on
        last = min(n, math.ceil((release + settling + hold) / step))
        rows, bounds_ub = [], []

        def within(i, ks, limit):
            for sign in (1.0, -1.0):
                rows.append(sign * response[i][ks - 1])
                bounds_ub.append(limit - sign * free[ks, i])

        every = np.arange(1, last + 1)
        within(2, every, stroke_limit)
        within(3, every, speed_limit)
        within(0, np.arange(first, last + 1), band)
        end = last - 1  # at rest at the horizon's end: y, y', s' = 0
        a_eq = np.array([response[i][end, :last] for i in (0, 1, 3)])
        b_eq = -free[last, [0, 1, 3]]
        a_ub = np.vstack(rows)[:, :last]
        b_ub = np.concatenate(bounds_ub)
        size = last
        if least_force:  # minimise the peak force p: -p <= F_j <= p
            a_ub = np.hstack([a_ub, np.zeros((a_ub.shape[0], 1))])
            eye = np.eye(size)
            peak = np.vstack(
                [np.hstack([eye, -np.ones((size, 1))]), np.hstack([-eye, -np.ones((size, 1))])]
            )
            a_ub = np.vstack([a_ub, peak])
            b_ub = np.concatenate([b_ub, np.zeros(2 * size)])
            a_eq = np.hstack([a_eq, np.zeros((3, 1))])
            cost = np.zeros(size + 1)
            cost[-1] = 1.0
            bounds = [(-force_limit, force_limit)] * size + [(0.0, force_limit)]
        else:
            cost = np.zeros(size)
            bounds = [(-force_limit, force_limit)] * size
        result = linprog(
            cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs"
        )
        return result if result.status == 0 else None, last

    if solve(longest, False)[0] is None:
        return {"settling": math.inf}
    low, high = 0.0, longest
    if solve(0.0, False)[0] is not None:
        high = 0.0
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        if solve(middle, False)[0] is None:
            low = middle
        else:
            high = middle
    result, last = solve(high, True)
    force = result.x[:last]
    states = free[1 : last + 1] + np.stack([r[:last, :last] @ force for r in response], 1)
    return {
        "settling": high,
        "stroke": float(np.max(np.abs(states[:, 2]))),
        "speed": float(np.max(np.abs(states[:, 3]))),
        "force": float(np.max(np.abs(force))),
        "mu": mast.reach_mass / mast.mast_top_mass,
    }


def main(argv: list[str] | None = None) -> int:
    from mastsway.manoeuvre import NAMED, Manoeuvre
    from mastsway.reach_ram import ReachRam

    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.reach_bound",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    ram = ReachRam()
    parser.add_argument("--manoeuvres", default="seed,harsh")
    parser.add_argument(
        "--flow",
        type=float,
        default=ram.max_flow * 60e3,
        help="valve flow, L/min: the speed limit flow / piston area (default the ram's 20)",
    )
    parser.add_argument(
        "--pressure",
        type=float,
        default=ram.supply_pressure / 1e6,
        help="supply pressure, MPa: the force limit (default 16)",
    )
    parser.add_argument(
        "--stroke",
        type=float,
        default=100.0,
        help="stroke either way, mm (default 100: issue 36's)",
    )
    parser.add_argument("--step", type=float, default=0.02, help="grid step, s")
    parser.add_argument(
        "--hold",
        type=float,
        default=2.0,
        help="how long the band must hold before the sway is at rest, s",
    )
    parser.add_argument("--tolerance", type=float, default=0.01, help="of T, s")
    parser.add_argument(
        "--preview",
        action="store_true",
        help="the ram acts from the manoeuvre's start, knowing when the "
        "release comes (default: from the release, the mast leaning as "
        "the braking left it)",
    )
    args = parser.parse_args(argv)
    for name in ("flow", "pressure", "stroke", "step", "hold", "tolerance"):
        value = getattr(args, name)
        if not 0.0 < value < math.inf:
            parser.error(f"--{name} {value!r}: must be positive and finite")
    manoeuvres = args.manoeuvres.split(",")
    go_stops = sorted(k for k, v in NAMED.items() if isinstance(v, Manoeuvre))
    for name in manoeuvres:
        if name not in go_stops:
            parser.error(f"--manoeuvres {name!r}: one of {', '.join(go_stops)} (a go-stop)")
    speed = args.flow * 1e-3 / 60.0 / ram.piston_area
    force = args.pressure * 1e6 * ram.piston_area
    stroke = args.stroke * 1e-3
    print(
        f"least settling a reach ram allows: force {force:.0f} N, speed {speed:.3f} m/s, "
        f"stroke +-{1e3 * stroke:.0f} mm; band {BAND:.0%} of a/w^2 from release + T, "
        f"held {args.hold:g} s, then at rest; grid {1e3 * args.step:g} ms; "
        + (
            "with preview of the release"
            if args.preview
            else "from the release, the mast leaning as the braking left it"
        )
    )
    print(
        f"  {'manoeuvre':9s} {'point':18s} {'mu':>5s} {'T s':>6s} {'stroke mm':>9s} "
        f"{'m/s':>6s} {'force N':>8s}"
    )
    for manoeuvre in manoeuvres:
        for point in CORNERS:
            r = settling_bound(
                point,
                manoeuvre,
                force,
                speed,
                stroke,
                args.step,
                args.hold,
                args.tolerance,
                preview=args.preview,
            )
            if math.isinf(r["settling"]):
                print(f"  {manoeuvre:9s} {point:18s} infeasible within 6 s", flush=True)
                continue
            print(
                f"  {manoeuvre:9s} {point:18s} {r['mu']:5.2f} {r['settling']:6.2f} "
                f"{1e3 * r['stroke']:9.1f} {r['speed']:6.3f} {r['force']:8.0f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
