"""``python -m cosim.studies.reach_actuator``: the reach ram the truck needs.

The seed's last question (issue 36): what stroke, force, speed and valve bandwidth a
reach ram needs to damp the sway. Here the ram is the real one, ``ReachRam.fmu``
(valve, flow limit, relief valve, oil column, end stops), driving ``ReachPlant.fmu``
(the ram free) in a Gauss-Seidel loop of 1 ms written here, the truck following the
driver's command exactly (acceleration mode, the command held over each step), and
the controller the LQR of :mod:`mastsway.reach_control` (designed on the plant with
the ram's valve and oil column) on known states: the plant's deflection, stroke and
their rates, the ram's last mean flow (for its valve's flow) and its oil force over
k_h (for the column's compression). The observer's part comes later: this is what
the ram can do when the states are known. For each actuator -- flow (the speed
limit Q_max / A), supply pressure (the force limit p_s A), valve time constant,
stroke to the end stops --
and each of the four corners of Table A2 and both manoeuvres, it keeps the design of
a small grid of effort and stroke weights that settles soonest and prints its
residual at release + 2 s (target 0.2% of a/w^2), its settling from the driver's
release (target 0.5 s), the stroke, force and speed it used, and whether the ram
hit a limit (flow, pressure, end stop).

    python -m cosim.studies.reach_actuator [--flows L/MIN,...] [--valves S,...]
        [--pressures MPA,...] [--strokes MM,...] [--manoeuvres seed,harsh]
        [--workers N] [--figure FILE.png]

Every run loads the FMUs of ``--build`` (default: this checkout's ``build/``).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..helpformat import PlainHelpFormatter, plain
from ..metrics import SwayReference, compute_metrics

#: The corners of Table A2 (fork height in, load lb) and their point names.
CORNERS = ("h180in_load0lb", "h180in_load3000lb", "h360in_load0lb", "h360in_load1500lb")
#: The design grid: effort weight rho and stroke weight q_s (mastsway.reach_control).
DESIGNS = tuple(itertools.product((0.01, 0.1, 1.0, 10.0), (0.01, 0.1, 1.0)))
#: The targets (issue 36).
RESIDUAL_TARGET = 0.2
SETTLING_TARGET = 0.5


def reach_run(
    point_name: str,
    manoeuvre: str,
    ram_parameters: dict,
    effort_weight: float,
    stroke_weight: float,
    build: Path,
    step: float = 1e-3,
    stop: float = 13.0,
) -> dict:
    """One run (module docstring): the metrics of the mast top's deflection and what
    the ram used."""
    from cosim.fmu import FmuComponent
    from mastsway.configure import reach_ram_from_parameters
    from mastsway.lumped import DriveMode, sway_mode
    from mastsway.manoeuvre import NAMED, Manoeuvre
    from mastsway.reach import reach_mast
    from mastsway.reach_control import ram_lqr
    from mastsway.schedule import table_a2_points

    point = next(p for p in table_a2_points() if p.name == point_name)
    mast = reach_mast(point.truck())
    ram_model = reach_ram_from_parameters(ram_parameters)
    law = ram_lqr(mast, ram_model, effort_weight, stroke_weight)
    k_h = ram_model.oil_stiffness
    plan = NAMED[manoeuvre]
    assert isinstance(plan, Manoeuvre)  # the named ones are go-stops
    plant = FmuComponent.load(build / "ReachPlant.fmu", f"reach plant {point_name}")
    ram = FmuComponent.load(build / "ReachRam.fmu", f"reach ram {point_name}")
    n = round(stop / step)
    rows = np.empty((n + 1, 8))
    try:
        plant.initialize(
            0.0,
            stop,
            {
                "payload_mass": point.load,
                "natural_frequency": point.natural_frequency,
                "damping_ratio": point.damping_ratio,
            },
        )
        ram.initialize(0.0, stop, ram_parameters)
        p_out = plant.value_references(["deflection", "deflection_rate", "stroke", "stroke_rate"])
        p_in = plant.value_references(["drive_acceleration", "ram_force"])
        r_in = ram.value_references(["speed_command", "stroke", "stroke_rate"])
        r_state = ram.value_references(["flow_speed", "hydraulic_force"])
        r_out = ram.value_references(
            ["ram_force", "flow_limited", "pressure_limited", "end_stop_contact"]
        )
        flow, oil = ram.get_reals(r_state)
        for k in range(n + 1):
            t = k * step
            a_d = plan.acceleration_at(t)
            y, yd, s, sd = plant.get_reals(p_out)
            u = law.command((y, yd, s, sd, flow, oil / k_h), a_d)
            ram.set_reals(r_in, [u, s, sd])
            force, *flags = ram.get_reals(r_out)
            rows[k] = (t, y, yd, s, force, *flags)
            if k == n:
                break
            plant.set_reals(p_in, [a_d, force])
            plant.do_step(t, step)
            ram.do_step(t, step)
            flow, oil = ram.get_reals(r_state)
    finally:
        plant.close()
        ram.close()
    times, deflection, rate, stroke = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    command = np.array([plan.acceleration_at(x) for x in times])
    w, zeta = sway_mode(mast.locked(), DriveMode.ACCELERATION)
    a_max = float(np.max(np.abs(command)))
    reference = SwayReference(plan.braking_end, w, zeta, a_max / w**2, a_max, mast.tractor_mass)
    m = compute_metrics(times, deflection, rate, reference, driver_command=command)
    return {
        "residual": m.residual_percent_of_braking,
        "settling": m.settling_time,
        "stroke": float(np.max(np.abs(stroke))),
        "force": float(np.max(np.abs(rows[:, 4]))),
        "speed": float(np.max(np.abs(np.diff(stroke)))) / step,
        "flow_limited": bool(rows[:, 5].any()),
        "pressure_limited": bool(rows[:, 6].any()),
        "end_stop": bool(rows[:, 7].any()),
        "effort_weight": effort_weight,
        "stroke_weight": stroke_weight,
    }


def _run(args):
    return reach_run(*args)


def actuator_parameters(
    flow_l_min: float, valve_s: float, pressure_mpa: float, stroke_mm: float
) -> dict:
    """The ReachRam parameters of one actuator, SI."""
    return {
        "max_flow": flow_l_min * 1e-3 / 60.0,
        "valve_time_constant": valve_s,
        "supply_pressure": pressure_mpa * 1e6,
        "stroke_limit": stroke_mm * 1e-3,
    }


def _floats(text: str, name: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise SystemExit(f"{name} {text!r}: a comma-separated list of numbers") from None
    for v in values:
        if not 0.0 < v < math.inf:
            raise SystemExit(f"{name} {v!r}: must be positive and finite")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.reach_actuator",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument("--flows", default="20", help="valve flows, L/min (default 20)")
    parser.add_argument("--valves", default="0.01", help="valve time constants, s (default 0.01)")
    parser.add_argument("--pressures", default="16", help="supply pressures, MPa (default 16)")
    parser.add_argument(
        "--strokes",
        default="100",
        help="strokes to the end stops, mm, each also the stroke a design may use "
        "(default 100: issue 36's +-100 mm)",
    )
    parser.add_argument("--manoeuvres", default="seed,harsh")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--build", type=Path, default=None)
    parser.add_argument(
        "--figure",
        type=Path,
        default=None,
        help="settling against the flow, per corner and manoeuvre",
    )
    args = parser.parse_args(argv)
    from mastsway.manoeuvre import NAMED, Manoeuvre

    flows = _floats(args.flows, "--flows")
    valves = _floats(args.valves, "--valves")
    pressures = _floats(args.pressures, "--pressures")
    strokes = _floats(args.strokes, "--strokes")
    manoeuvres = args.manoeuvres.split(",")
    go_stops = sorted(k for k, v in NAMED.items() if isinstance(v, Manoeuvre))
    for name in manoeuvres:
        if name not in go_stops:
            parser.error(f"--manoeuvres {name!r}: one of {', '.join(go_stops)} (a go-stop)")
    if args.workers < 1:
        parser.error(f"--workers {args.workers}: at least 1")
    build = args.build or Path(__file__).resolve().parents[2] / "build"
    if not (build / "ReachRam.fmu").is_file():
        parser.error(f"--build {build}: no ReachRam.fmu there (make build)")
    actuators = list(itertools.product(flows, valves, pressures, strokes))
    cases = [(a, p, m) for a in actuators for m in manoeuvres for p in CORNERS]
    jobs = [
        (p, m, actuator_parameters(*a), rho, q_s, build)
        for a, p, m in cases
        for rho, q_s in DESIGNS
    ]
    print(
        f"LQR through ReachRam.fmu on ReachPlant.fmu, known states, 1 ms, "
        f"13 s; {len(jobs)} runs ({len(DESIGNS)} designs a case) on {args.workers} "
        "processes; the design that settles soonest within the stroke to the end stops "
        "(else the soonest); targets "
        f"residual {RESIDUAL_TARGET}% of a/w^2, settled {SETTLING_TARGET} s"
    )
    from cosim.errors import CosimError

    try:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(_run, jobs, chunksize=len(DESIGNS)))
    except CosimError as error:  # an FMU refused: its one line (a stale build, say)
        print(f"reach_actuator: {error}", file=sys.stderr)
        return 1
    print(
        f"  {'L/min':>5s} {'tau_v s':>7s} {'MPa':>4s} {'stop mm':>7s} {'manoeuvre':9s} "
        f"{'point':18s} {'rho':>4s} {'q_s':>4s} {'resid %':>8s} {'settle s':>8s} "
        f"{'stroke mm':>9s} {'force N':>7s} {'m/s':>5s} limits"
    )
    best: dict = {}
    for i, (actuator, point, manoeuvre) in enumerate(cases):
        runs = results[i * len(DESIGNS) : (i + 1) * len(DESIGNS)]
        within = [r for r in runs if r["stroke"] <= 1e-3 * actuator[3]] or runs
        r = min(within, key=lambda x: (x["settling"], x["residual"]))
        best[actuator, point, manoeuvre] = r
        limits = ",".join(
            name
            for name, key in (
                ("flow", "flow_limited"),
                ("pressure", "pressure_limited"),
                ("end stop", "end_stop"),
            )
            if r[key]
        )
        flow, valve, pressure, stroke = actuator
        print(
            f"  {flow:5.0f} {valve:7.3f} {pressure:4.0f} {stroke:7.0f} {manoeuvre:9s} "
            f"{point:18s} {r['effort_weight']:4.2g} {r['stroke_weight']:4.2g} "
            f"{r['residual']:8.3f} {r['settling']:8.2f} {1e3 * r['stroke']:9.1f} "
            f"{r['force']:7.0f} {r['speed']:5.3f} {limits or '-'}",
            flush=True,
        )
    if args.figure is not None:
        _figure(best, flows, manoeuvres, args.figure)
        print(f"wrote {args.figure}")
    return 0


def _figure(best: dict, flows: list[float], manoeuvres: list[str], path: Path) -> None:
    """Settling against the valve's flow, one line per corner, a panel per manoeuvre
    (the first valve, pressure and stroke of the grid)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(manoeuvres), figsize=(5.5 * len(manoeuvres), 4), squeeze=False, sharey=True
    )
    first = {key[0][1:]: None for key in best}
    rest = next(iter(first))
    for ax, manoeuvre in zip(axes[0], manoeuvres):
        for point in CORNERS:
            settle = [best[(f, *rest), point, manoeuvre]["settling"] for f in flows]
            shown = [min(s, 6.0) for s in settle]
            ax.plot(flows, shown, marker="o", label=point)
        ax.axhline(SETTLING_TARGET, color="k", ls="--", lw=0.8, label="target 0.5 s")
        ax.set_xscale("log")
        ax.set_xticks(flows, [f"{f:g}" for f in flows])
        ax.minorticks_off()
        ax.set_xlabel("valve flow, L/min (speed limit = flow / piston area)")
        ax.set_title(f"{manoeuvre} manoeuvre")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("settling from release, s (6: not settled)")
    axes[0][-1].legend(fontsize=8)
    fig.suptitle(
        "Reach ram under LQR, known states: settling against the valve's flow "
        f"(tau_v {rest[0]:g} s, {rest[1]:g} MPa, stops at {rest[2]:g} mm; "
        "python -m cosim.studies.reach_actuator)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
