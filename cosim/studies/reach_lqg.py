"""``python -m cosim.studies.reach_lqg``: the reach variants against issue 36's targets.

Runs a variant that damps the sway through the reach ram (default ``reach_lqg``: the
ReachLqg's Kalman filter on the truck's own sensors and LQR through ReachRam.fmu) at
the 12 points of Table A2 and the seed and harsh manoeuvres, as ``cosim run`` runs it
(:func:`cosim.simulate`: 1 ms, Gauss-Seidel with input ramps, 13 s), and prints per
run the residual (% of a/w^2 at release + 2 s, target 0.2), the settling from the
operator's release (target 0.5 s: the operator's wait, the drive being his command),
the peak deflection (% of a/w^2, target 100), the stroke used (target +-100 mm), the
ram's largest force, the limits it met, the largest error of the deflection estimate
and whether the truck ended at rest; then the worst of each with its point.

With ``--noise-seeds N`` each case runs N times, the accelerometer's and the stroke
sensor's seeds drawn per case and draw (:func:`cosim.studies.benchmark.noise_seed`'s
streams), and the table gives the worst draw. ``--grid`` instead runs the tuning grid
the ReachLqg's default process noise comes from: sway x flow noise x effort x stroke
weights at the corners and the seed default, both manoeuvres, and prints each
setting's worst residual and settling over the points but 360 in unladen (where the
law limits, whatever the filter).

    python -m cosim.studies.reach_lqg [--variant NAME] [--manoeuvres seed,harsh]
        [--points corners|all] [--noise-seeds N] [--set X.P=V ...] [--grid]
        [--workers N]
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np

from ..helpformat import PlainHelpFormatter, plain

#: The corners of Table A2 (fork height in, load lb).
CORNERS = ((180, 0), (180, 3000), (360, 0), (360, 1500))
#: Issue 36's targets.
RESIDUAL_TARGET, SETTLING_TARGET, PEAK_TARGET, STROKE_TARGET = 0.2, 0.5, 100.0, 100.0
#: The tuning grid of ``--grid`` (ReachLqg parameters).
GRID = {
    "sway_noise_psd": (1.6e-3, 1e-4, 1.6e-5),
    "flow_noise_psd": (4e-4, 9e-6),
    "effort_weight": (0.1, 1.0),
    "stroke_weight": (0.01, 0.1),
}


def reach_case(variant, height_in, load_lb, manoeuvre, settings, seed=None) -> dict:
    """One run (module docstring): its figures as a dict."""
    from cosim import simulate

    given = dict(settings)
    if seed is not None:
        given.update({"accelerometer.seed": seed[0], "ram.seed": seed[1]})
    sim = simulate(
        variant,
        fork_height=f"{height_in}in",
        payload=f"{load_lb}lb",
        manoeuvre=manoeuvre,
        stop=13.0,
        set=given,
    )
    m, r = sim.metrics, sim.run.result
    braking = m["braking_deflection"]
    estimate = (
        np.max(np.abs(r["controller.deflection_estimate"] - r["plant.deflection"]))
        if "controller.deflection_estimate" in r.columns
        else float("nan")
    )
    limits = [
        name
        for name, column in (
            ("flow", "ram.flow_limited"),
            ("pressure", "ram.pressure_limited"),
            ("end stop", "ram.end_stop_contact"),
        )
        if column in r.columns and np.any(r[column] > 0.5)
    ]
    return {
        "point": f"{height_in} in / {load_lb} lb",
        "manoeuvre": manoeuvre,
        "residual": m["residual_percent_of_braking"],
        "settling": m["settling_time"],
        "peak": 100.0 * m["peak_deflection"] / braking,
        "stroke": 1e3 * float(np.max(np.abs(r["plant.stroke"]))),
        "force": float(np.max(np.abs(r["ram.ram_force"]))),
        "limits": ",".join(limits) or "-",
        "estimate": 1e3 * estimate,
        "at_rest": m["at_rest"],
    }


def _run(job):
    return reach_case(*job)


def _seeds(variant, point, manoeuvre, draws):
    """(accelerometer seed, stroke sensor seed) per draw: independent streams."""
    import zlib

    key = f"{variant}|{point}|{manoeuvre}".encode()
    out = []
    for draw in range(draws):
        state = np.random.SeedSequence(36, spawn_key=(zlib.crc32(key), draw))
        a, b = state.generate_state(2, dtype=np.uint32)
        out.append((1 + int(a) % (2**31 - 2), 1 + int(b) % (2**31 - 2)))
    return out


def _points(which: str):
    from mastsway.schedule import table_a2_points
    from mastsway.units import kg_to_lb, m_to_in

    if which == "corners":
        return list(CORNERS)
    return [(round(m_to_in(p.fork_height)), round(kg_to_lb(p.load))) for p in table_a2_points()]


def _settings(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq or "." not in key:
            raise SystemExit(f"--set {pair!r}: expected instance.parameter=value")
        try:
            out[key] = float(value)
        except ValueError:
            raise SystemExit(f"--set {pair!r}: {value!r} is not a number") from None
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.reach_lqg",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument("--variant", default="reach_lqg")
    parser.add_argument("--manoeuvres", default="seed,harsh")
    parser.add_argument(
        "--points",
        choices=("corners", "all"),
        default="all",
        help="Table A2's 4 corners or all 12 points (default all)",
    )
    parser.add_argument("--noise-seeds", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="X.P=V")
    parser.add_argument("--grid", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    from cosim.errors import CosimError
    from cosim.variants import load_variant
    from mastsway.manoeuvre import NAMED, Manoeuvre

    go_stops = sorted(k for k, v in NAMED.items() if isinstance(v, Manoeuvre))
    manoeuvres = args.manoeuvres.split(",")
    for name in manoeuvres:
        if name not in go_stops:
            parser.error(f"--manoeuvres {name!r}: one of {', '.join(go_stops)} (a go-stop)")
    if args.workers < 1 or args.noise_seeds < 1:
        parser.error(f"--workers {args.workers}, --noise-seeds {args.noise_seeds}: at least 1")
    try:
        variant = load_variant(args.variant)
    except CosimError as error:
        parser.error(f"--variant: {error}")
    if variant.plant_model() != "ReachPlant":
        parser.error(
            f"--variant {args.variant}: not a reach variant (its plant is {variant.plant_model()})"
        )
    settings = _settings(args.set)
    from concurrent.futures import ProcessPoolExecutor

    if args.grid:
        return _grid(args.variant, manoeuvres, settings, args.workers)
    points = _points(args.points)
    cases = [(p, m) for m in manoeuvres for p in points]
    jobs = [
        (args.variant, h, load, m, settings, seed)
        for (h, load), m in cases
        for seed in (
            _seeds(args.variant, (h, load), m, args.noise_seeds) if args.noise_seeds > 1 else [None]
        )
    ]
    print(
        f"{args.variant} as cosim run runs it (1 ms, Gauss-Seidel with input ramps, "
        f"13 s): {len(jobs)} runs on {args.workers} processes"
        + (
            f", {args.noise_seeds} noise draws a case (the worst shown)"
            if args.noise_seeds > 1
            else ""
        )
        + (f"; set {settings}" if settings else "")
    )
    try:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(_run, jobs, chunksize=args.noise_seeds))
    except CosimError as error:
        print(f"reach_lqg: {error}", file=sys.stderr)
        return 1
    print(
        f"  {'point':18s} {'manoeuvre':9s} {'resid %':>8s} {'settle s':>8s} "
        f"{'peak %':>7s} {'stroke mm':>9s} {'force N':>8s} {'est mm':>6s} at rest  limits"
    )
    rows = []
    for i, _ in enumerate(cases):
        draws = results[i * args.noise_seeds : (i + 1) * args.noise_seeds]
        r = max(draws, key=lambda x: (x["residual"], x["settling"]))
        rows.append(r)
        print(
            f"  {r['point']:18s} {r['manoeuvre']:9s} {r['residual']:8.3f} "
            f"{r['settling']:8.2f} {r['peak']:7.1f} {r['stroke']:9.1f} {r['force']:8.0f} "
            f"{r['estimate']:6.2f} {'yes' if r['at_rest'] else 'NO':7s} {r['limits']}",
            flush=True,
        )
    print("worst, against issue 36's targets:")
    for key, target, unit in (
        ("residual", RESIDUAL_TARGET, "% of a/w^2"),
        ("settling", SETTLING_TARGET, "s"),
        ("peak", PEAK_TARGET, "% of a/w^2"),
        ("stroke", STROKE_TARGET, "mm"),
    ):
        worst = max(rows, key=lambda x: x[key])
        held = sum(x[key] <= target for x in rows)
        print(
            f"  {key:9s} {worst[key]:9.3f} {unit:10s} at {worst['point']}, "
            f"{worst['manoeuvre']} (target {target:g}; {held} of {len(rows)} within)"
        )
    print(f"  at rest   {sum(bool(x['at_rest']) for x in rows)} of {len(rows)} runs")
    return 0


def _grid(variant, manoeuvres, settings, workers) -> int:
    from concurrent.futures import ProcessPoolExecutor

    points = [*CORNERS, (250, 1000)]
    combos = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]
    jobs = [
        (variant, h, load, m, {**settings, **{f"controller.{k}": v for k, v in c.items()}})
        for c in combos
        for m in manoeuvres
        for h, load in points
    ]
    print(
        f"the tuning grid: {len(combos)} settings x {len(points)} points x "
        f"{len(manoeuvres)} manoeuvres = {len(jobs)} runs; worst over the points but "
        "360 in / 0 lb (the law's limit)"
    )
    with ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(_run, jobs, chunksize=len(points)))
    n = len(points) * len(manoeuvres)
    print(
        f"  {'sway psd':>8s} {'flow psd':>8s} {'rho':>4s} {'q_s':>4s} {'worst resid %':>13s} "
        f"{'worst settle s':>14s} {'360/0 resid %':>13s}"
    )
    for i, c in enumerate(combos):
        runs = results[i * n : (i + 1) * n]
        kept = [r for r in runs if r["point"] != "360 in / 0 lb"]
        tall = max(r["residual"] for r in runs if r["point"] == "360 in / 0 lb")
        print(
            f"  {c['sway_noise_psd']:8.2g} {c['flow_noise_psd']:8.2g} "
            f"{c['effort_weight']:4.2g} {c['stroke_weight']:4.2g} "
            f"{max(r['residual'] for r in kept):13.3f} "
            f"{max(r['settling'] for r in kept):14.2f} {tall:13.3f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
