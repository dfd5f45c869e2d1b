"""``python -m cosim.studies.observer_tuning``: the observer's noise floor against its robustness.

``observer_lqg`` has two targets that pull its feedback in opposite directions:

- **nominal** (seed manoeuvre, residual <= 0.2% of a/w^2 at release + 2 s): the
  feedforward does the work, and what is left is the accelerometer's noise,
  which every bit of feedback bandwidth passes into the sway;
- **frequency error +-25%** (harsh manoeuvre, <= 1.5% and <= 1.5 s): the shaper,
  tuned 25% off, leaves tens of % of a/w^2, and only the feedback removes it.

Two parameters set that bandwidth: the LQR's ``effort_weight`` rho (s^2; less is
more feedback) and the Kalman filter's ``sway_noise_psd`` q (m2/s3; more is a
faster estimate, which trusts the accelerometer more). This study runs a grid of
both, each design at every Table A2 point:

- nominal, seed manoeuvre, ``--seeds`` accelerometer noise seeds;
- +25% and -25% frequency error, harsh manoeuvre, the noise seed of the benchmark;

and prints, per design, the worst and median nominal residual, how many nominal
runs exceed 0.2%, the worst residual and settling with the frequency error, the
peak correction, and whether the design is on the Pareto front of (worst nominal
residual, worst frequency-error residual): no other design of the grid is at
least as good in both and better in one. ``--out`` gets ``observer_tuning.csv``
(every run, with its design) and ``observer_tuning.png`` (the front), both or
neither; ``--report`` prints and draws them again from that CSV without running.

The figures are whole co-simulations of the FMUs (the benchmark's
:func:`cosim.studies.benchmark.run_case`), not a linear model: the filter is
time-varying, rejects outliers and the drive limits. About 60 runs per design;
the default grid (12 designs) takes about 15 minutes with ``--workers 2``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import sys
from functools import partial
from pathlib import Path

from ..fmu import CosimError
from ..variants import DEFAULT_BUILD_DIR
from .benchmark import STOP_TIME, TARGETS, Case, default_conditions, run_case

VARIANT = "observer_lqg"
#: The grid: effort weights rho, s^2, and sway process-noise densities, m/s^2/sqrt(Hz)
#: (the FMU takes their square, ``sway_noise_psd``). The shipped design is 0.02, 0.02.
EFFORT_WEIGHTS = (0.01, 0.02, 0.04)
SWAY_NOISES = (0.005, 0.01, 0.02, 0.04)
FREQUENCY_ERRORS = (-0.25, 0.25)
NOMINAL = TARGETS["nominal"]["residual_percent_of_braking"]
ROBUST = TARGETS["frequency_error"]["residual_percent_of_braking"]
ROBUST_SETTLING = TARGETS["frequency_error"]["settling_time"]


def design_parameters(effort_weight: float, sway_noise: float) -> tuple[tuple[str, float], ...]:
    """The controller parameters of one design, as :class:`Case` ``parameters``."""
    return (
        ("controller.effort_weight", float(effort_weight)),
        ("controller.sway_noise_psd", float(sway_noise) ** 2),
    )


def study_cases(
    efforts=EFFORT_WEIGHTS, sway_noises=SWAY_NOISES, seeds: int = 3, conditions=None
) -> list[tuple[tuple[float, float], Case]]:
    """(design, case) for every run of the study (module docstring)."""
    conditions = default_conditions() if conditions is None else list(conditions)
    out = []
    for rho, q in itertools.product(efforts, sway_noises):
        params = design_parameters(rho, q)
        for c in conditions:
            for s in range(1, seeds + 1):
                seeded = (*params, ("accelerometer.seed", float(s)))
                out.append(((rho, q), Case(VARIANT, c, parameters=seeded)))
            for e in FREQUENCY_ERRORS:
                out.append(
                    (
                        (rho, q),
                        Case(VARIANT, c, frequency_error=e, manoeuvre="harsh", parameters=params),
                    )
                )
    return out


def _worst(values):
    values = [math.inf if v is None else v for v in values]
    return max(values) if values else math.nan


def summarize(designs: list[tuple[float, float]], rows: list[dict]) -> list[dict]:
    """One line per design (module docstring), in the order of first appearance."""
    by: dict[tuple[float, float], list[dict]] = {}
    for d, r in zip(designs, rows):
        by.setdefault(d, []).append(r)
    lines = []
    for (rho, q), rs in by.items():
        nominal = [r for r in rs if r["study"] == "nominal"]
        robust = [r for r in rs if r["study"] == "frequency_error"]
        res = sorted(r["residual_percent_of_braking"] for r in nominal)
        lines.append(
            {
                "effort_weight": rho,
                "sway_noise": q,
                "nominal_worst": res[-1],
                "nominal_median": res[len(res) // 2],
                "nominal_over": sum(v > NOMINAL for v in res),
                "nominal_runs": len(res),
                "nominal_settling": _worst(r["settling_time"] for r in nominal),
                "robust_worst": _worst(r["residual_percent_of_braking"] for r in robust),
                "robust_settling": _worst(r["settling_time"] for r in robust),
                "corrective": _worst(r["peak_corrective_acceleration"] for r in rs),
            }
        )
    for line in lines:
        a, b = line["nominal_worst"], line["robust_worst"]
        line["pareto"] = not any(
            o["nominal_worst"] <= a
            and o["robust_worst"] <= b
            and (o["nominal_worst"] < a or o["robust_worst"] < b)
            for o in lines
        )
        line["meets"] = (
            a <= NOMINAL
            and line["nominal_settling"] <= TARGETS["nominal"]["settling_time"]
            and b <= ROBUST
            and line["robust_settling"] <= ROBUST_SETTLING
        )
    return lines


def format_table(lines: list[dict]) -> str:
    head = (
        f"{'rho s2':>7} {'q':>6} | {'nominal %: worst':>16} {'median':>7} {'> 0.2':>6} "
        f"{'settle s':>8} | {'+-25% %':>8} {'settle s':>8} | {'acc.':>6}  front  meets"
    )
    out = [
        "observer_lqg designs: nominal = seed manoeuvre, every point, noise seeds; "
        "+-25% = harsh manoeuvre, every point",
        f"targets: nominal <= {NOMINAL}% and <= 1.0 s; +-25% <= {ROBUST}% and "
        f"<= {ROBUST_SETTLING} s",
        head,
    ]
    for ln in lines:
        out.append(
            f"{ln['effort_weight']:7.3g} {ln['sway_noise']:6.3g} | {ln['nominal_worst']:16.3g} "
            f"{ln['nominal_median']:7.3g} {ln['nominal_over']:>3}/{ln['nominal_runs']:<2} "
            f"{ln['nominal_settling']:8.3g} | {ln['robust_worst']:8.3g} "
            f"{ln['robust_settling']:8.3g} | {ln['corrective']:6.3f}  "
            f"{'yes' if ln['pareto'] else '-':>5}  {'yes' if ln['meets'] else 'no':>5}"
        )
    return "\n".join(out)


def plot(lines: list[dict], path) -> Path:
    """The front's figure at ``path`` (a path, or a :class:`cosim.outputs.Part`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    for ln in lines:
        on = ln["pareto"]
        ax.plot(ln["nominal_worst"], ln["robust_worst"], "o", color="C1" if on else "0.6")
        # the front's labels left of their points, the others' right: they crowd
        ax.annotate(
            f"rho {ln['effort_weight']:g}, q {ln['sway_noise']:g}",
            (ln["nominal_worst"], ln["robust_worst"]),
            fontsize=7,
            xytext=(-5, -3) if on else (5, -3),
            ha="right" if on else "left",
            textcoords="offset points",
        )
    front = sorted((ln for ln in lines if ln["pareto"]), key=lambda ln: ln["nominal_worst"])
    ax.plot(
        [ln["nominal_worst"] for ln in front],
        [ln["robust_worst"] for ln in front],
        "-",
        color="C1",
        label="Pareto front of the grid",
    )
    ax.axvline(NOMINAL, color="k", ls="--", lw=0.8)
    ax.axhline(ROBUST, color="k", ls=":", lw=0.8)
    ax.fill_between([0, NOMINAL], 0, ROBUST, color="C2", alpha=0.15, label="both targets met")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("nominal (seed, noise): worst residual, % of a/w^2")
    ax.set_ylabel("frequency error +-25% (harsh): worst residual, % of a/w^2")
    ax.set_title(
        "observer_lqg: noise floor against robustness (rho: effort weight s2, q: sway "
        "noise m/s2/sqrt(Hz))\nworst of the FMU co-simulations at the 12 Table A2 points "
        "(python -m cosim.studies.observer_tuning)",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    from ..plotting import save

    return save(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.observer_tuning", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds per nominal point")
    parser.add_argument("--effort", type=float, nargs="+", default=list(EFFORT_WEIGHTS))
    parser.add_argument("--sway-noise", type=float, nargs="+", default=list(SWAY_NOISES))
    parser.add_argument("--conditions", nargs="+", default=None, help="Table A2 rows")
    parser.add_argument("--build", default=str(DEFAULT_BUILD_DIR))
    parser.add_argument("--out", default="results/observer_tuning")
    parser.add_argument(
        "--report",
        action="store_true",
        help="no runs: the table and figure again from --out's observer_tuning.csv",
    )
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.report:
        try:
            return report(read_rows(out / "observer_tuning.csv"), out)
        except CosimError as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
    for name, values in (("--effort", args.effort), ("--sway-noise", args.sway_noise)):
        bad = [v for v in values if not (math.isfinite(v) and v > 0)]
        if bad:
            parser.error(f"{name} {bad[0]!r}: must be a positive number")
    if args.seeds < 1:
        parser.error(f"--seeds {args.seeds}: at least 1")
    from .sweep import run_cases

    pairs = study_cases(args.effort, args.sway_noise, args.seeds, args.conditions)
    designs, cases = [d for d, _ in pairs], [c for _, c in pairs]
    try:  # every design's keys before the first run, not in a worker
        from ..variants import load_variant

        variant = load_variant(VARIANT)
        for case in {c.parameters: c for c in cases}.values():
            case.check_parameters(variant)
    except CosimError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    task = partial(run_case, stop_time=STOP_TIME, build_dir=str(args.build))
    try:
        result = run_cases(
            cases,
            task,
            {"step_size": 1e-3, "stop_time": STOP_TIME},
            out / "runs",
            workers=args.workers,
            fmu_dir=args.build,
        )
    except CosimError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if result.errors:
        print(
            f"error: {result.errors[0]['condition']}: {result.errors[0]['error']}", file=sys.stderr
        )
        return 1
    rows = [
        {
            "effort_weight": rho,
            "sway_noise": q,
            "accelerometer_seed": dict(case.parameters).get("accelerometer.seed", ""),
            **{k: r[k] for k in CSV_COLUMNS[3:]},
        }
        for (rho, q), case, r in zip(designs, cases, result.rows)
    ]
    return report(rows, out)


#: The columns of ``observer_tuning.csv``: one row per run.
CSV_COLUMNS = (
    "effort_weight",
    "sway_noise",
    "accelerometer_seed",
    "study",
    "condition",
    "frequency_error",
    "manoeuvre",
    "residual_percent_of_braking",
    "settling_time",
    "peak_corrective_acceleration",
)


def read_rows(path: Path) -> list[dict]:
    """The runs of an ``observer_tuning.csv`` (numbers as floats; a bad file: CosimError)."""
    text = {"study", "condition", "manoeuvre", "accelerometer_seed"}
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in CSV_COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise CosimError(f"{path}: not a tuning study's rows (no column {missing[0]})")
            rows = []
            for n, row in enumerate(reader, start=2):
                try:
                    rows.append({k: _cell(k, row[k], k in text) for k in CSV_COLUMNS})
                except (TypeError, ValueError):
                    raise CosimError(f"{path}, line {n}: not a number where one belongs") from None
    except OSError as error:
        raise CosimError(f"{path}: cannot read ({error.strerror})") from None
    except UnicodeDecodeError:
        raise CosimError(f"{path}: not a text file") from None
    if not rows:
        raise CosimError(f"{path}: no runs")
    return rows


def _cell(column: str, value: str, is_text: bool):
    if is_text:
        return value
    if value == "" and column not in ("effort_weight", "sway_noise"):
        return None  # a figure the run did not reach (as the benchmark's rows have it)
    return float(value)


def report(rows: list[dict], out: Path) -> int:
    """Print the table of ``rows`` and write ``observer_tuning.csv`` and the front's
    figure into ``out``, both or neither (:func:`cosim.outputs.atomic_paths`)."""
    from ..outputs import atomic_paths

    designs = [(r["effort_weight"], r["sway_noise"]) for r in rows]
    lines = summarize(designs, rows)
    print(format_table(lines))
    finals = (out / "observer_tuning.csv", out / "observer_tuning.png")
    with atomic_paths(*finals) as (table, figure):
        with table.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        plot(lines, figure)
    print(f"wrote {finals[0]}, {finals[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
