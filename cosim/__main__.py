"""Command line of the co-simulation masters.

Examples
--------
``python -m cosim list [build/variants.ssp | build]``
    The variants and what they hold; with a folder, every archive's default
    SSD and parameter set per variant; with an SSP archive, its variants,
    components, connections and operating points, and what each engine
    runs by default (which SSD, which parameter set) and how to select the others.
``python -m cosim run build/dashpot.ssp --parameters h300in_load750lb --step 1e-3 --stop 30``
    Run an SSP archive (``--system NAME`` picks a variant SSD of an archive
    holding several); ``--parameters`` picks the SSD of that operating point
    (default: the variant's default SSD, seed_default).
``python -m cosim run --variant dashpot --step 1e-3 --stop 30 --out results [--json]``
    Co-simulate one variant; write ``results/<run>/<variant>.csv`` and ``.png``,
    ``<run>`` named after the variant or archive, the parameter set and a hash
    of the overrides (cosim.run_outputs; the same again needs ``--force``);
    print the metrics (``--json`` for scripts). ``--set plant.damping_ratio=0.03``
    overrides a parameter (the truck's height and load are ``--fork-height`` and
    ``--payload``, which move its sway frequency too: ``--set plant.payload_mass``
    alone changes the mass, not the frequency); ``--drive-mode force`` is
    ``--set plant.drive_mode=0``.
``python -m cosim analyze --out results``
    Linear analysis: poles and sway damping of every variant, the dashpot's
    root locus and its best gain with an 80 ms drive lag.
``python -m cosim convergence``
    Co-simulation error of every variant against its monolithic linear model
    at 1 ms and 10 ms, with the first-order hold (default) and plain
    Gauss-Seidel, and the measured order of convergence.
``python -m cosim continuous``
    The continuous mast model: root-stiffness calibration per Table A2 row and
    convergence of the first three frequencies with the number of modes.
``python -m cosim compare-plants --out results``
    Every variant with the lumped and the continuous plant at three Table A2
    conditions: a table and ``results/plant_comparison.png``.
``python -m cosim identify record.csv [--tip-mass KG] [--start S --stop S] [--json]``
    Natural frequency and damping ratio of a free-decay record by five
    methods (and k, c with the tip mass). The free decay is found in the
    record (after the last change of ``operator.drive_acceleration``, or the
    longest decaying stretch) unless ``--start/--stop`` choose it; the window
    used is printed.
``python -m cosim identify-benchmark``
    Every identification method on noisy free decays of the plant FMU at
    every Table A2 row: the worst errors at 30 dB and 10 dB.
``python -m cosim schedule [--heights 180,270,360 --loads 0,1000,3000]``
    The operating-point schedule: the physical fit per height, the residual
    at every Table A2 row, and the calibrated schedule on a grid.
``python -m cosim benchmark [--workers 2] [--studies S,..] --out results``
    Every variant at the 12 Table A2 points, nominal and with frequency
    error, drive lag and the continuous plant; per variant the worst and
    median of every metric against the sway target; ``benchmark.csv`` and
    two figures (cosim.studies.benchmark).
``python -m cosim sweep STUDY.toml --out DIR [--workers N | --scheduler tcp://H:P]``
    A study file (cosim/studies/README.md) on dask: one Parquet row per case
    in DIR (a rerun resumes), a summary table, the worst cases and figures.
``python -m cosim demo --out results``
    What ``make demo`` runs: every variant under the seed manoeuvre, a table,
    one CSV each and one comparison figure.

Installed (``pip install .``), the same command line is the ``mastsway``
console script; ``--version`` prints the package version. An FMU's logged
warnings are printed to stderr (one line each) and listed in ``--json``.
Negative numbers are accepted as option values (``--step -1e-3`` is refused
by the check of the value, in one line).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
from pathlib import Path

from mastsway.lumped import DriveMode
from mastsway.parameters import ParameterError
from mastsway.units import parse_decimal

from .fmu import CosimError
from .studies.benchmark import STOP_TIME as BENCHMARK_STOP
from .studies.benchmark import STUDIES as BENCHMARK_STUDIES
from .variants import (
    DEFAULT_BUILD_DIR,
    load_variant,
    parse_heights,
    parse_loads,
    run_variant,
    variant_names,
)


def _drive_mode(text: str) -> DriveMode:
    try:
        return DriveMode[text.upper()]
    except KeyError:
        raise argparse.ArgumentTypeError(
            f"drive mode {text!r}: choose from {', '.join(m.name.lower() for m in DriveMode)}"
        ) from None


def _assignment(text: str) -> tuple[str, float]:
    key, eq, value = text.partition("=")
    try:
        number = parse_decimal(value)  # plain ASCII decimal, finite: no 1_0, nan, inf
    except ValueError:
        number = None
    if not eq or number is None or "." not in key:
        shown = text if len(text) <= 80 else f"{text[:60]}... ({len(text)} characters)"
        raise argparse.ArgumentTypeError(
            f"--set {shown!r}: expected instance.parameter=number (a finite decimal number)"
        )
    return key, (
        int(number) if number.is_integer() and "." not in value and "e" not in value else number
    )


def _number(text: str) -> float:
    """An option's number: a plain finite decimal (no ``1_0``, ``nan``, ``inf``)."""
    try:
        return parse_decimal(text)
    except ValueError:
        shown = text if len(text) <= 40 else text[:40] + "..."
        raise argparse.ArgumentTypeError(
            f"{shown!r}: expected a finite decimal number, e.g. 1e-3"
        ) from None


def _quantity_or_number(text: str, kind: str, unit: str) -> float:
    """A bare plain decimal in ``unit``, or a value with any unit of ``kind`` (``60s``,
    ``100ms``; cosim.scenarios.quantity), in ``unit``."""
    try:
        return parse_decimal(text)
    except ValueError:
        pass
    from .scenarios import UNITS, quantity

    try:
        return quantity(text, kind, "").si / UNITS[kind][unit]
    except CosimError:
        shown = text if len(text) <= 40 else text[:40] + "..."
        raise argparse.ArgumentTypeError(
            f"{shown!r}: expected a finite decimal number, e.g. 1e-3 ({unit}), or one "
            f"with a unit of {', '.join(UNITS[kind])}"
        ) from None


def _seconds(text: str) -> float:
    """A time option: seconds (``30``) or with its unit (``30s``, ``500ms``)."""
    return _quantity_or_number(text, "time", "s")


def _kilograms(text: str) -> float:
    """A mass option: kilograms (``70``) or with its unit (``70kg``, ``154lb``)."""
    return _quantity_or_number(text, "mass", "kg")


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


#: ``--build``'s help (its default is the checkout's folder, not a path to print).
BUILD_HELP = "folder of the FMUs (default: build/ of this checkout, where make build puts them)"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--step",
        type=_seconds,
        default=None,
        help="communication step, s or with its unit (default 1e-3, or the SSP's)",
    )
    p.add_argument(
        "--stop",
        type=_seconds,
        default=None,
        help="stop time, s or with its unit (default 30, or the SSP's); a manoeuvre's stops "
        "after it are named on the ran: line",
    )
    p.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    p.add_argument(
        "--drive-mode",
        type=_drive_mode,
        default=None,
        help="acceleration or force (default: the plant's, acceleration)",
    )
    p.add_argument(
        "--set",
        type=_assignment,
        action="append",
        default=[],
        metavar="X.P=V",
        help="override a parameter, e.g. plant.damping_ratio=0.03 (repeatable; default: "
        "none). The truck's point is --fork-height and --payload, which move the sway "
        "frequency too: plant.payload_mass alone changes the mass, not the frequency",
    )


def _scenario_options(p: argparse.ArgumentParser, design: bool = True) -> None:
    """The scenario: values with their units (cosim.scenarios)."""
    g = p.add_argument_group(
        "scenario", "your truck, given once with units, applied to every component"
    )
    g.add_argument(
        "--fork-height",
        metavar="H",
        help="fork height with its unit, e.g. 250in, 6.35m, 6350mm (default: the "
        "variant as it is, at the seed default point 360in, 1500lb)",
    )
    g.add_argument(
        "--payload",
        metavar="L",
        help="load on the forks with its unit, e.g. 1000lb, 453kg (default: 1500lb, the "
        "seed default point)",
    )
    g.add_argument(
        "--drive-lag",
        metavar="T",
        help="the drive's first-order lag with its unit, e.g. 100ms, 0.1s: the "
        "TractionDrive's lag_time_constant where the variant has one (observer_*), else "
        "its Dashpot's; refused for a variant with neither (default: the variant's own)",
    )
    if design:
        g.add_argument(
            "--design-fork-height",
            metavar="H",
            help="fork height the scheduled components are told (default: --fork-height)",
        )
        g.add_argument(
            "--design-payload",
            metavar="L",
            help="load the scheduled components are told (default: --payload)",
        )
    g.add_argument(
        "--manoeuvre",
        metavar="NAME|FILE.csv",
        help="seed (default), harsh, double, warehouse, or a CSV of time [s], acceleration [m/s2]",
    )


def _scenario(args):
    from .scenarios import Scenario

    return Scenario.from_options(
        args.fork_height,
        args.payload,
        args.drive_lag,
        getattr(args, "design_fork_height", None),
        getattr(args, "design_payload", None),
        args.manoeuvre,
    )


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """``--help`` as plain text: every option's default said (appended where its help
    does not say it already)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (
            action.option_strings
            and "default" not in text
            and default not in (None, False, [], argparse.SUPPRESS)
        ):
            text += " (default: %(default)s)"
        return text


def plain(text: str) -> str:
    """Text of a docstring as ``--help`` prints it: without RST's double backticks.

    >>> plain("``python -m cosim list``")
    'python -m cosim list'
    """
    return text.replace("``", "")


def _parser() -> argparse.ArgumentParser:
    prog = "mastsway" if Path(sys.argv[0]).name == "mastsway" else "python -m cosim"
    parser = argparse.ArgumentParser(
        prog=prog, description=plain(__doc__ or ""), formatter_class=_HelpFormatter
    )
    from mastsway import __version__

    parser.add_argument("--version", action="version", version=f"mastsway {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    listing = sub.add_parser("list", help="list the variants, or an SSP archive's content")
    listing.add_argument("ssp", nargs="?", type=Path, help="an .ssp archive, or a folder of them")
    run = sub.add_parser("run", help="co-simulate one variant or SSP archive")
    run.add_argument(
        "ssp", nargs="?", type=Path, help="an .ssp archive to run instead of --variant"
    )
    run.add_argument(
        "--variant",
        default="open_loop",
        help=f"one of {', '.join(variant_names())}, or a .toml file",
    )
    run.add_argument(
        "--system",
        default=None,
        help="variant SSD inside the archive (default: the archive's default SSD)",
    )
    run.add_argument(
        "--parameters",
        default=None,
        help="parameter set: an archive's SSD, or with --variant a set's fork height and load "
        "(default: an archive's default SSD; a variant at the seed default point)",
    )
    run.add_argument(
        "--algorithm",
        default=None,
        choices=["gauss-seidel", "jacobi"],
        help="the master's algorithm (default: gauss-seidel for --variant; jacobi for an "
        "archive, as libcosim and ecos run it)",
    )
    run.add_argument(
        "--zero-order-hold",
        action="store_true",
        help="--variant: hold the inputs over each step instead of ramping them (an "
        "archive holds them unless --input-ramps, as libcosim and ecos)",
    )
    run.add_argument(
        "--input-ramps",
        action="store_true",
        help="an archive: ramp the inputs of FMUs that can interpolate them (as --variant "
        "runs do by default; libcosim and ecos hold them)",
    )
    run.add_argument(
        "--plant",
        default="LumpedPlant",
        choices=["LumpedPlant", "ContinuousPlant"],
        help="plant FMU of the variant (the controllers stay as they are)",
    )
    run.add_argument("--json", action="store_true", help="print the metrics as JSON")
    run.add_argument(
        "--force",
        action="store_true",
        help="replace the result of the same configuration under --out",
    )
    _common(run)
    _scenario_options(run)
    export = sub.add_parser(
        "export", help="write an SSP archive of one variant for your scenario (every engine)"
    )
    export.add_argument(
        "--variant", required=True, help=f"one of {', '.join(variant_names())}, or a .toml file"
    )
    export.add_argument(
        "--plant",
        default="LumpedPlant",
        choices=["LumpedPlant", "ContinuousPlant"],
        help="plant FMU of the variant (the controllers stay as they are)",
    )
    export.add_argument("--out", type=Path, required=True, help="the .ssp file to write")
    export.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    export.add_argument(
        "--parameters",
        default=None,
        help="a parameter set's fork height and load (default: --fork-height and --payload, "
        "or the seed default point)",
    )
    export.add_argument("--step", type=_seconds, default=1e-3, help="default experiment's step, s")
    export.add_argument("--stop", type=_seconds, default=30.0, help="default experiment's stop, s")
    export.add_argument(
        "--set",
        type=_assignment,
        action="append",
        default=[],
        metavar="X.P=V",
        help="override a parameter, e.g. plant.damping_ratio=0.03 (repeatable; default: none)",
    )
    _scenario_options(export)
    ecos = sub.add_parser(
        "ecos", help="run an SSP archive in the ecos program (the ecospy wheel's), as from a shell"
    )
    ecos.add_argument("ssp", type=Path, help="an .ssp archive (cosim export, build/)")
    ecos.add_argument(
        "--system",
        default=None,
        help="variant SSD inside the archive (default: the archive's default SSD)",
    )
    ecos.add_argument(
        "--parameters", default=None, help="parameter set (default: the default SSD's)"
    )
    ecos.add_argument(
        "--step", type=_seconds, default=None, help="step, s (default: the SSD's DefaultExperiment)"
    )
    ecos.add_argument(
        "--stop", type=_seconds, default=None, help="stop, s (default: the SSD's DefaultExperiment)"
    )
    ecos.add_argument(
        "--variables",
        type=_names,
        default=None,
        help="instance.variable,... to record (default: every Real output)",
    )
    ecos.add_argument("--out", type=Path, default=Path("results"), help="folder of the CSV")
    demo = sub.add_parser("demo", help="what `make demo` runs")
    _common(demo)
    analyze = sub.add_parser("analyze", help="linear analysis with python-control")
    analyze.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    analyze.add_argument(
        "--lag", type=_seconds, default=0.08, help="drive lag for the best dashpot gain, s"
    )
    analyze.add_argument("--json", action="store_true", help="print the results as JSON")
    ident = sub.add_parser("identify", help="f_n and zeta from a free-decay record")
    ident.add_argument("record", type=Path, help="CSV: time, then signal columns")
    ident.add_argument(
        "--tip-mass",
        type=_kilograms,
        default=None,
        help="kg or with its unit, for k and c (default: none, f_n and zeta only)",
    )
    ident.add_argument("--column", default=None, help="signal column (default: *deflection*)")
    ident.add_argument(
        "--start",
        type=_seconds,
        default=None,
        help="start of the free decay, s (default: found in the record)",
    )
    ident.add_argument(
        "--stop",
        type=_seconds,
        default=None,
        help="end of the free decay, s (default: found in the record)",
    )
    ident.add_argument("--json", action="store_true", help="print JSON")
    bench = sub.add_parser("identify-benchmark", help="identification errors on Table A2 decays")
    bench.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    bench.add_argument(
        "--per-row", action="store_true", help="also every row's errors, method by method"
    )
    bench.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write identify_benchmark.csv (every row) into this folder (default: no CSV)",
    )
    bench_all = sub.add_parser("benchmark", help="every variant at every operating point")
    bench_all.add_argument(
        "--variants", type=_names, default=None, metavar="V,V,...", help="variants (default: all)"
    )
    bench_all.add_argument(
        "--conditions",
        type=_names,
        default=None,
        metavar="SET,SET,...",
        help="parameter sets (default: the 12 Table A2 points)",
    )
    bench_all.add_argument(
        "--studies",
        type=_names,
        default=list(BENCHMARK_STUDIES),
        metavar="S,S,...",
        help="studies: " + ", ".join(BENCHMARK_STUDIES) + " (default: all)",
    )
    bench_all.add_argument(
        "--manoeuvre",
        metavar="NAME|FILE.csv",
        default=None,
        help="seed (default), harsh, double, warehouse, or a CSV table, for every case",
    )
    bench_all.add_argument(
        "--per-point",
        action="store_true",
        help="also the nominal residual and settling at every point",
    )
    bench_all.add_argument("--step", type=_seconds, default=1e-3, help="communication step, s")
    bench_all.add_argument("--stop", type=_seconds, default=BENCHMARK_STOP, help="stop time, s")
    bench_all.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    bench_all.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on this dask cluster instead (default: --workers local processes)",
    )
    bench_all.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    bench_all.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    sweep = sub.add_parser("sweep", help="run a study file on dask (cosim/studies/README.md)")
    sweep.add_argument("study", type=Path, help="study TOML file")
    sweep.add_argument("--out", type=Path, required=True, help="study folder (rows, resume)")
    sweep.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: one per core; 1: in-process)",
    )
    sweep.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="an existing dask scheduler instead of a local cluster (default: a local one)",
    )
    sweep.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help="cases per dask task (default: from the number of cases and workers)",
    )
    sweep.add_argument(
        "--limit",
        type=int,
        default=None,
        metavar="N",
        help="only the study's first N cases (a later run without it goes on; default: all)",
    )
    sweep.add_argument(
        "--patience",
        type=float,
        default=None,
        metavar="S",
        help="end the study (rows kept) once its cluster has had no worker for S seconds "
        "(default 60; more for a cluster whose workers come later)",
    )
    sweep.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    sched = sub.add_parser(
        "schedule",
        help="operating-point schedule: fit, residual at every Table A2 row, optional grid",
    )
    sched.add_argument(
        "--heights",
        type=parse_heights,
        metavar="H,H,...",
        help="with --loads: print the schedule on this grid of fork heights, each with its "
        "unit (290in, 7.366m) or a bare number in inches (default: no grid)",
    )
    sched.add_argument(
        "--loads",
        type=parse_loads,
        metavar="L,L,...",
        help="with --heights: the loads, each with its unit (1000lb, 453kg) or a bare "
        "number in pounds (default: no grid)",
    )
    sub.add_parser("continuous", help="calibration and convergence of the continuous mast")
    cmp_ = sub.add_parser("compare-plants", help="lumped against continuous plant")
    cmp_.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    cmp_.add_argument("--step", type=_seconds, default=1e-3, help="communication step, s")
    cmp_.add_argument("--stop", type=_seconds, default=30.0, help="stop time, s")
    cmp_.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    conv = sub.add_parser("convergence", help="co-simulation error against the linear model")
    conv.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR, help=BUILD_HELP)
    conv.add_argument("--stop", type=_seconds, default=30.0, help="stop time, s")
    helps = {choice.dest: choice.help for choice in sub._choices_actions}
    for command, subparser in sub.choices.items():
        subparser.formatter_class = _HelpFormatter
        if subparser.description is None:  # `cosim run --help` says what run does
            subparser.description = helps.get(command)
    return parser


def _convergence(args) -> None:
    import numpy as np

    from .analysis import linear_variant

    print(
        "max |deflection error| / peak deflection, seed manoeuvre, "
        f"{args.stop:g} s; order = log10(e(10 ms) / e(1 ms))"
    )
    print(f"{'variant':<34} {'master':<22} {'h = 1 ms':>9} {'h = 10 ms':>10} {'order':>6}")
    cases = [
        ("open_loop", {}),
        ("dashpot", {}),
        ("dashpot", {"controller.lag_time_constant": 0.08}),
        ("pma_passive", {}),
        ("pma_active", {}),
    ]
    for variant, overrides in cases:
        label = variant + ("" if not overrides else " (80 ms drive lag)")
        for ramp, master in ((True, "first-order hold"), (False, "plain Gauss-Seidel")):
            errors = []
            for h in (1e-3, 1e-2):
                run = run_variant(
                    variant, h, args.stop, args.build, overrides, input_extrapolation=ramp
                )
                ref = linear_variant(variant, overrides).response(run.result.time)
                errors.append(
                    np.max(np.abs(run.result["plant.deflection"] - ref)) / np.max(np.abs(ref))
                )
            order = f"{math.log10(errors[1] / errors[0]):.2f}" if errors[0] > 1e-12 else "exact"
            print(f"{label:<34} {master:<22} {errors[0]:>9.1e} {errors[1]:>10.1e} {order:>6}")


def _overrides(args) -> dict:
    overrides = dict(args.set)
    if args.drive_mode is not None:
        overrides["plant.drive_mode"] = int(args.drive_mode)
    return overrides


def _fmt(value, scale=1.0, digits=2) -> str:
    if value is None:
        return "-"
    if math.isinf(value):
        return "> run"
    return f"{scale * value:.{digits}f}"


def metrics_table(runs, damping: dict | None = None, marked: frozenset = frozenset()) -> str:
    """The run's and the demo's table: one row per run (cosim.metrics definitions).

    ``damping``: run name -> the sway damping ratio of its linear model (a last
    column); ``marked``: runs whose linear model is not their loop (a ``*``).
    """
    open_loop = next((r.metrics.residual_amplitude for r in runs if r.name == "open_loop"), None)
    head = (
        f"{'variant':<22} {'residual':>9} {'% a/w2':>8} {'% open':>7} {'settling':>8} "
        f"{'peak':>6} {'peak acc.':>9} {'peak force':>10} {'stroke':>7} {'after rel.':>10} "
        f"{'delay':>5}"
    )
    units = (
        f"{'':<22} {'[mm]':>9} {'':>8} {'loop':>7} {'[s]':>8} {'[mm]':>6} "
        f"{'[m/s2]':>9} {'[N]':>10} {'[mm]':>7} {'max [mm]':>10} {'[s]':>5}"
    )
    if damping is not None:
        head += f" {'sway':>6}"
        units += f" {'zeta':>6}"
    lines = [head, units]
    for run in runs:
        m = run.metrics
        share = (
            None
            if open_loop in (None, 0.0) or m.residual_amplitude is None
            else 100.0 * m.residual_amplitude / open_loop
        )
        line = (
            f"{run.name:<22} {_fmt(m.residual_amplitude, 1e3, 3):>9} "
            f"{_fmt(m.residual_percent_of_braking, 1, 3):>8} {_fmt(share, 1, 2):>7} "
            f"{_fmt(m.settling_time):>8} {_fmt(m.peak_deflection, 1e3, 1):>6} "
            f"{_fmt(m.peak_corrective_acceleration, 1, 3):>9} "
            f"{_fmt(m.peak_controller_force, 1, 0):>10} {_fmt(m.peak_stroke, 1e3, 1):>7} "
            f"{_fmt(m.max_deflection_after_release, 1e3, 1):>10} "
            f"{_fmt(m.command_end_delay):>5}"
        )
        if damping is not None:
            line += f" {damping[run.name]:>6.3f}" + ("*" if run.name in marked else "")
        lines.append(line)
    return "\n".join(lines)


METRICS_NOTE = (
    "release: the end of the driver's command, for every variant (cosim.metrics); "
    "residual: free-vibration amplitude of the sway at release + 2 s, in mm, % of the "
    "braking deflection a/w^2 and % of the open loop; settling: s from release until |y| "
    "stays within 5% of a/w^2 (a shaper's delay is inside it); 'after rel. max' is max |y| "
    "from release on; delay: how much later the command the plant received ends than the "
    "driver's (informational: inside the settling, not added to it)"
)


def _write(
    run, out: Path, manoeuvre, reference=None, described: str | None = None, stops=None
) -> tuple[Path, Path]:
    """``<out>/<name>.csv`` and ``.png``, renamed into place together (cosim.outputs);
    ``described`` (cosim.run_outputs.describe_run) heads the CSV and the title."""
    from .outputs import atomic_paths, safe_name

    name = safe_name(run.name)
    csv_path, png_path = out / f"{name}.csv", out / f"{name}.png"
    with atomic_paths(csv_path, png_path) as (csv_part, png_part):
        run.result.write_csv(csv_part, comment=described)
        shown = dataclasses.replace(run, name=name[:60])  # a legend of 5000 characters collapses
        title = f"Mast deflection, {shown.name}"
        if described:
            import textwrap

            # what ran first (read back from the FMUs), wrapped to the figure's width
            asked, _, ran = described.partition("; ran: ")
            text = f"{ran} ({asked})" if ran else asked
            lines = textwrap.wrap(text, 120)
            title += "\n" + "\n".join(lines[:3]) + (" ..." if len(lines) > 3 else "")
        from .plotting import plot_deflection  # matplotlib only when a figure is drawn

        plot_deflection(
            [shown],
            png_part,
            title=title,
            manoeuvre=manoeuvre,
            reference=reference,
            stops=stops,
        )
    return csv_path, png_path


def _analyze(args) -> dict:
    import numpy as np

    from mastsway.configure import plant_from_parameters

    from .analysis import best_dashpot_gain, dashpot_root_locus, linear_variant

    report: dict = {"variants": {}}
    times = np.arange(0, 30001) * 1e-3
    open_zeta = linear_variant("open_loop").sway_damping()
    for name in variant_names():
        lv = linear_variant(name)
        poles = lv.poles()
        entry: dict = {
            "sway_damping_ratio": lv.sway_damping(),
            "linear_model": lv.note,
            "poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=abs)],
        }
        if "stroke" in lv.model.outputs:
            # Seed manoeuvre, limits inactive: added damping per metre of peak stroke.
            stroke = float(np.max(np.abs(lv.response(times, "stroke"))))
            entry["peak_stroke"] = stroke
            entry["added_damping_per_metre_of_stroke"] = (
                entry["sway_damping_ratio"] - open_zeta
            ) / stroke
        report["variants"][name] = entry
    mast, mode, _ = plant_from_parameters({})
    gain, zeta = best_dashpot_gain(mast, mode, args.lag)
    report["dashpot_best_gain"] = {
        "lag_time_constant": args.lag,
        "gain": gain,
        "sway_damping_ratio": zeta,
    }
    report["root_locus"] = [
        str(dashpot_root_locus(mast, mode, args.out / "root_locus.png")),
        str(dashpot_root_locus(mast, mode, args.out / "root_locus_lag.png", lag=args.lag)),
    ]
    return report


def _list(args) -> None:
    if args.ssp is not None and args.ssp.is_dir():
        from .engines import archives_listing

        print(archives_listing(args.ssp))
        return
    if args.ssp is not None:
        from .engines import engines_listing
        from .ssp import describe

        print(describe(args.ssp))
        print(engines_listing(args.ssp))
        return
    for name in variant_names():
        v = load_variant(name)
        parts = ", ".join(f"{n} ({m})" for n, m, _ in v.components)
        print(f"{name:<12} {v.description}\n{'':<12} components: {parts}")


def _run(args) -> None:
    from .outputs import check_out_dir, output_lock
    from .run_outputs import claim_run_folder, describe_run, run_folder_name

    check_out_dir(args.out)  # before simulating
    scenario = _scenario(args)
    if args.ssp is not None:
        _run_ssp(args, scenario)
        return
    from .api import report, simulate
    from .scenarios import predicted_tag

    if args.system is not None:
        raise CosimError("--system picks a variant SSD inside an archive; give the archive")
    if args.input_ramps:
        raise CosimError(
            "--input-ramps: a --variant run ramps its inputs already (--zero-order-hold "
            "holds them); --input-ramps is for an archive"
        )
    plant = None if args.plant == "LumpedPlant" else args.plant
    user = _overrides(args)
    # refused before simulating: the folder the run will have (named again from what ran)
    asked = predicted_tag(scenario, args.parameters)
    label = Path(args.variant).stem
    folder = claim_run_folder(
        args.out
        / run_folder_name(label + (f"-{asked}" if asked else ""), plant=plant, overrides=user),
        args.force,
    )
    sim = simulate(
        args.variant,
        scenario=scenario,
        parameters=args.parameters,
        set=user,
        plant=args.plant,
        step=args.step,
        stop=args.stop,
        build=args.build,
        algorithm=args.algorithm or "gauss-seidel",
        zero_order_hold=args.zero_order_hold,
    )
    ran_folder = args.out / run_folder_name(sim.name, plant=plant, overrides=user)
    if ran_folder != folder:  # what ran names the folder
        folder = claim_run_folder(ran_folder, args.force)
    described = describe_run(label, None, user, args.step, plant, ran=sim.ran["text"])
    check_out_dir(folder)
    with output_lock(folder):
        csv_path, png_path = _write(
            sim.run,
            folder,
            sim.variant.manoeuvre(sim.overrides),
            None,
            described,
            stops=sim.run.metrics.stops,
        )
    if args.json:
        print(json.dumps(report(sim), indent=2))
    else:
        print(f"ran: {sim.ran['text']}")
        print(metrics_table([sim.run]))
        if sim.run.metrics.stop_count > 1:
            print(stops_table(sim.run.metrics))
        _note_no_stop(sim.run.metrics)
        print(f"wrote {csv_path} and {png_path}")


def _export(args) -> None:
    from .api import prepare
    from .master import step_count
    from .scenarios import Scenario
    from .ssp import SCENARIO_SET, write_scenario_archive

    if args.out.suffix != ".ssp":
        raise CosimError(f"--out {args.out}: the archive's name must end in .ssp")
    if not args.out.parent.is_dir():
        raise CosimError(f"--out {args.out}: folder {args.out.parent} does not exist")
    step_count(0.0, args.stop, args.step)  # a default experiment every engine can run
    scenario = _scenario(args)
    if args.parameters is not None:
        if scenario.gives_point:
            raise CosimError("--parameters and --fork-height/--payload: give one of them")
        from dataclasses import replace

        point = Scenario.from_parameter_set(args.parameters)
        scenario = replace(scenario, fork_height=point.fork_height, payload=point.payload)
    variant, overrides = prepare(args.variant, scenario, dict(args.set), args.plant)
    path = write_scenario_archive(
        args.out, variant, args.build, overrides, step_size=args.step, stop_time=args.stop
    )
    print(
        f"wrote {path}: variant {variant.name}, parameter set {SCENARIO_SET!r} in "
        f"SystemStructure.ssd, {len(overrides)} values set by the scenario and --set"
        + _cut_note(variant, overrides, args.stop)
    )


def _cut_note(variant, overrides: dict, stop: float) -> str:
    """``; its default experiment stops at 30 s, before ...`` when the archive's stop time
    cuts stops of its manoeuvre (cosim.scenarios.cut_stops), else ''."""
    from .scenarios import command_stops, cut_stops

    if not any(model == "Operator" for _, model, _ in variant.components):
        return ""
    command = variant.manoeuvre(overrides)
    cut = cut_stops(command, stop)
    if not cut:
        return ""
    return (
        f"; its default experiment stops at {stop:g} s, before {len(cut)} of the "
        f"manoeuvre's {len(command_stops(command))} stops, at "
        f"{', '.join(f'{t:.4g}' for t in cut)} s (--stop)"
    )


def _run_ssp(args, scenario) -> None:
    from .outputs import check_out_dir, output_lock
    from .run_outputs import claim_run_folder, describe_run, run_folder_name
    from .ssp import run_ssp

    if args.set or args.drive_mode is not None:
        raise CosimError(
            "--set and --drive-mode apply to --variant runs; an SSP "
            "archive takes its values from --parameters"
        )
    if not scenario.is_empty():
        raise CosimError(
            "--fork-height, --payload, --drive-lag, --design-* and --manoeuvre apply to "
            "--variant runs; an archive's operating points are its SSDs (--parameters), "
            "and `cosim export --variant V --fork-height ...` writes one for yours"
        )
    if args.zero_order_hold and args.input_ramps:
        raise CosimError("--zero-order-hold and --input-ramps: choose one")
    label = args.ssp.stem
    folder = claim_run_folder(
        args.out / run_folder_name(label, args.system, args.parameters, None, {}), args.force
    )
    # an archive runs as the SSP engines run it (libcosim, ecos: Jacobi, inputs held)
    # unless told otherwise; the ran line says which coupling ran
    run = run_ssp(
        args.ssp,
        args.system,
        args.parameters,
        args.step,
        args.stop,
        args.input_ramps,
        args.algorithm or "jacobi",
    )
    from .scenarios import what_ran

    ran = what_ran(
        _ssp_models(args.ssp, args.system, args.parameters),
        run.result.parameters,
        coupling=run.result.coupling,
        stop_time=float(run.result.time[-1]),
    )
    described = describe_run(
        label if args.system is None else f"{label}/{args.system}",
        args.parameters,
        {},
        args.step,
        None,
        ran=ran["text"],
    )
    check_out_dir(folder)
    with output_lock(folder):
        csv_path, png_path = _write(
            run, folder, _ssp_manoeuvre(run), None, described, stops=run.metrics.stops
        )
    if args.json:
        print(
            json.dumps(
                {
                    "variant": run.name,
                    "step_size": float(run.result.time[1] - run.result.time[0]),
                    "stop_time": float(run.result.time[-1]),
                    **run.metrics.as_dict(),
                    "stops": [dict(s) for s in run.metrics.stops],
                    "ran": ran,
                    "warnings": _warnings(),
                },
                indent=2,
            )
        )
    else:
        print(f"ran: {ran['text']}")
        print(metrics_table([run]))
        _note_no_stop(run.metrics)
        print(f"wrote {csv_path} and {png_path}")


def _ssp_models(ssp, system, parameters) -> dict[str, str]:
    from .ssp import load_system

    loaded = load_system(ssp, system, parameters)
    loaded.close()
    return {c.name: c.fmu.stem for c in loaded.system.components}


def _ssp_manoeuvre(run):
    """The Operator's command as the archive's run had it (read back), or None."""
    from mastsway.configure import operator_from_parameters

    from .scenarios import _OPERATOR_PARAMETERS

    by_instance: dict[str, dict] = {}
    for key, value in run.result.parameters.items():
        instance, _, name = key.partition(".")
        by_instance.setdefault(instance, {})[name] = value
    for values in by_instance.values():
        if _OPERATOR_PARAMETERS <= set(values):
            return operator_from_parameters({k: values[k] for k in _OPERATOR_PARAMETERS})[0]
    return None


def _warnings() -> list[str]:
    from .fmu import logged_warnings

    return logged_warnings()


def _note_no_stop(metrics) -> None:
    """One line when the command never left the truck at rest (an archive's table; a
    ``--manoeuvre`` or ``--set`` that does so is refused): what was scored instead."""
    for stop in metrics.stops:
        if not stop["stopped"]:
            print(
                f"note: the command never leaves the truck at rest: no stop to score; the "
                f"figures are taken from the end of its last command, at "
                f"{stop['release_time']:g} s, with the truck still moving"
            )


def stops_table(metrics) -> str:
    """One line per stop of the command (cosim.metrics: release, stand, residual, settling)."""
    lines = [
        f"{'stop':>4} {'release':>8} {'stand to':>9} {'a [m/s2]':>9} {'residual':>9} "
        f"{'% a/w2':>8} {'settling':>8}  measured"
    ]
    for i, s in enumerate(metrics.stops, 1):
        lines.append(
            f"{i:>4} {s['release_time']:>8.3f} {s['stand_end']:>9.3f} "
            f"{s['braking_acceleration']:>9.3f} {_fmt(s['residual_amplitude'], 1e3, 3):>9} "
            f"{_fmt(s['residual_percent_of_braking'], 1, 3):>8} "
            f"{_fmt(s['settling_time']):>8}  "
            + ("yes" if s["measured"] else "no: the stand is shorter than 2 s")
        )
    return "\n".join(lines)


def _identify(args) -> None:
    from .identify import as_json, run, table

    report = run(args.record, args.tip_mass, args.column, args.start, args.stop)
    print(as_json(report) if args.json else table(report))


def _identify_benchmark(args) -> None:
    from .identify import benchmark, benchmark_rows_table, benchmark_table, write_benchmark_csv

    rows = benchmark(args.build)
    print(
        "free decays of the plant FMU at every Table A2 row (30 s, 10 ms), white "
        "noise added; worst relative error over the 12 rows"
    )
    print(benchmark_table(rows))
    if args.per_row:
        print("\nrelative error at every row (f_n % / zeta %):")
        print(benchmark_rows_table(rows))
    if args.out is not None:
        print(f"wrote {write_benchmark_csv(rows, args.out / 'identify_benchmark.csv')}")


def _benchmark(args) -> None:
    from .reports.benchmark_report import (
        plot_point_map,
        plot_sensitivity,
        point_table,
        summary_table,
        worst_cases,
    )
    from .studies.benchmark import cases, run_cases, summary, verdict, write_csv

    if args.workers < 1:
        raise CosimError(f"--workers {args.workers}: must be at least 1")
    _check_benchmark_stop(args.manoeuvre, args.stop)
    todo = cases(args.variants, args.conditions, args.studies, args.manoeuvre)
    try:  # before the runs, so that a bad folder does not waste them
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CosimError(f"--out {args.out}: {error.strerror}") from None
    rows = run_cases(
        todo, args.step, args.stop, args.build, args.workers, args.scheduler, progress=None
    )
    print(
        f"{args.manoeuvre or 'seed'} manoeuvre at every point, step {args.step:g} s, "
        f"{args.stop:g} s, {len(todo)} runs"
    )
    print(summary_table(rows))
    stats = summary(rows)
    meeting = [v for v, per in stats.items() if verdict(v, per)[0]]
    lumped = [
        v
        for v, per in stats.items()
        if verdict(v, {k: f for k, f in per.items() if k != "continuous"}, skip=("continuous",))[0]
    ]
    print("variants that meet every target: " + (", ".join(meeting) or "none"))
    print("... every target but the continuous plant's: " + (", ".join(lumped) or "none"))
    for variant in (meeting or lumped or list(stats))[:1]:
        print(worst_cases(rows, variant))
    if args.per_point:
        print(point_table(rows))
    paths = [write_csv(rows, args.out / "benchmark.csv")]
    if any(r["study"] == "nominal" for r in rows):
        paths.append(plot_point_map(rows, args.out / "benchmark_points.png"))
    if any(r["study"] == "frequency_error" for r in rows):
        paths.append(plot_sensitivity(rows, args.out / "benchmark_sensitivity.png"))
    print("wrote " + ", ".join(str(p) for p in paths))


def _check_benchmark_stop(manoeuvre: str | None, stop: float) -> None:
    """Refuse a benchmark ``--stop`` that ends before the manoeuvre's last stop is scored
    (its residual 2 s after it): every case would leave a stop out, in one line."""
    from .metrics import RESIDUAL_DELAY
    from .scenarios import command_stops, manoeuvre_spec

    spec = manoeuvre_spec(manoeuvre or "seed")
    stops = command_stops(spec.command)
    if stops and stop + 1e-9 < stops[-1] + RESIDUAL_DELAY:
        raise CosimError(
            f"--stop {stop:g} s: manoeuvre {spec.name}'s last stop is at {stops[-1]:.4g} s and "
            f"its residual {RESIDUAL_DELAY:g} s later; give --stop "
            f"{stops[-1] + RESIDUAL_DELAY:.4g} or more"
        )


def _sweep(args) -> None:
    import signal

    from .reports.study_report import plot_axes, plot_point_map, summary_table, worst_cases
    from .studies.sweep import PATIENCE, run_study

    if args.batch_size is not None and args.batch_size < 1:
        raise CosimError(f"--batch-size {args.batch_size}: must be at least 1")

    def stop(_signum, _frame):  # a batch system's SIGTERM: stop as on Ctrl-C, rows kept
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    from .studies.sweep import quiet_dask_logs

    quiet_dask_logs()  # for the process: a lost scheduler's client keeps logging as it exits
    try:
        study, result = run_study(
            args.study,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            build_dir=args.build,
            batch_size=args.batch_size,
            limit=args.limit,
            patience=PATIENCE if args.patience is None else args.patience,
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
    sample = (
        ""
        if args.limit is None or args.limit >= len(study.cases)
        else f" (the first {len(result.rows)} of {len(study.cases)}: --limit)"
    )
    print(
        f"study {study.name}{sample}: {len(result.rows)} cases ({result.ran} run now on "
        f"{result.workers} worker(s), {result.reused} already in {args.out}), "
        f"{result.wall_time:.1f} s, step {study.step_size:g} s, stop {study.stop_time:g} s"
    )
    for note in study.notes:
        print(f"note: {note}")
    print(summary_table(result.rows, study.swept))
    print(worst_cases(result.rows, study.swept))
    title = f"{study.name}: {len(result.rows)} cases (python -m cosim sweep)"
    paths = [
        args.out / "results.parquet",
        plot_axes(result.rows, study.swept, args.out / "axes.png", title),
        plot_point_map(result.rows, args.out / "points.png", title),
    ]
    print("wrote " + ", ".join(str(p) for p in paths if p is not None))


def _schedule(args) -> None:
    from .reports.schedule_report import report

    print(report(args.heights, args.loads))


def _continuous(args) -> None:
    from .reports.plant_report import calibration_table, convergence_table

    print(calibration_table())
    print()
    print(convergence_table())


def _compare_plants(args) -> None:
    from .reports.plant_report import compare_plants

    table, png = compare_plants(args.out, args.step, args.stop, args.build)
    print(table)
    print(f"wrote {png}")


def _analyze_command(args) -> None:
    report = _analyze(args)
    if args.json:
        print(json.dumps(report, indent=2))
        return
    for name, entry in report["variants"].items():
        line = f"{name:<12} sway damping ratio {entry['sway_damping_ratio']:.4f}"
        if "peak_stroke" in entry:
            line += (
                f"; peak stroke {1e3 * entry['peak_stroke']:.1f} mm, added "
                f"damping {entry['added_damping_per_metre_of_stroke']:.3f} "
                "per metre of stroke"
            )
        if entry["linear_model"]:  # a sensor-based variant: the model is not its loop
            line += f" ({entry['linear_model']})"
        print(line)
    best = report["dashpot_best_gain"]
    print(
        f"dashpot with a {1e3 * best['lag_time_constant']:g} ms drive lag: best gain "
        f"{best['gain']:.0f} N s/m gives sway damping ratio "
        f"{best['sway_damping_ratio']:.3f}"
    )
    print("wrote " + " and ".join(report["root_locus"]))


#: Variants drawn in the demo's figure (the table has every variant): open loop, the
#: seed's dashpot, the recommended ones (README), a proof mass and two shapers.
DEMO_PLOTTED = (
    "open_loop",
    "dashpot",
    "dashpot_scheduled",
    "observer_lqg",
    "shaper_zv",
    "shaper_dashpot",
    "pma_active_scheduled",
)


def _demo(args) -> None:
    from .analysis import linear_variant
    from .outputs import atomic_paths, check_out_dir, output_lock
    from .run_outputs import describe_run

    check_out_dir(args.out)  # before simulating
    overrides = _overrides(args)
    names = sorted(variant_names(), key=lambda v: (v != "open_loop", v))
    from .progress import progress

    runs = [
        run_variant(name, args.step, args.stop, args.build, overrides)
        for name in progress(names, len(names), "demo")
    ]
    linear = {run.name: linear_variant(run.name, overrides) for run in runs}
    damping = {name: lv.sway_damping() for name, lv in linear.items()}
    marked = frozenset(name for name, lv in linear.items() if lv.note)
    base = load_variant("open_loop")
    manoeuvre = base.manoeuvre(overrides)
    png = args.out / "deflection.png"
    with (
        output_lock(args.out),
        atomic_paths(*[args.out / f"{r.name}.csv" for r in runs], png) as parts,
    ):
        for run, part in zip(runs, parts):
            run.result.write_csv(part, comment=describe_run(run.name, None, overrides, args.step))
        from .plotting import plot_variants

        plotted = [r for r in runs if r.name in DEMO_PLOTTED]
        plot_variants(
            plotted,
            parts[-1],
            title=f"Seed manoeuvre at the seed default (360 in, 1500 lb): mast deflection of "
            f"{len(plotted)} of the {len(runs)} variants (the table has every one)\n"
            + describe_run(f"{len(runs)} variants run", None, overrides, args.step, kind=""),
            manoeuvre=manoeuvre,
            reference=base.reference(overrides),
        )
    braking = manoeuvre.phases()[-1]
    print(
        f"Seed manoeuvre (0.5 m/s^2 for 2 s, braking {braking[0]:g}-"
        f"{braking[1]:g} s), seed default point, step {args.step:g} s, "
        f"{args.stop:g} s"
    )
    print(METRICS_NOTE)
    print(metrics_table(runs, damping, marked))
    if marked:
        print(
            f"* {', '.join(sorted(marked))}: sway zeta of a linear model without the "
            "sensors, the observer and the drive (`cosim analyze` says what it holds)"
        )
    print(f"wrote {len(runs)} CSV files ({', '.join(r.name for r in runs[:2])}, ...) and {png}")


def _ecos(args) -> None:
    from .engines import run_ecos_program
    from .outputs import atomic_file, check_out_dir, safe_name

    check_out_dir(args.out)
    rows, header, command, ran = run_ecos_program(
        args.ssp, args.parameters, args.step, args.stop, args.variables, args.system
    )
    path = args.out / f"{safe_name(args.ssp.stem)}-ecos.csv"
    with atomic_file(path, "w", newline="") as handle:
        import csv

        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows.tolist())
    print(
        f"ran: ecos {ran['version']} on {args.ssp.name}: {ran['ssd']}, parameter set "
        f"{ran['parameter_set']}, step {ran['step_size']:g} s, stop {ran['stop_time']:g} s "
        "(Jacobi, inputs held)"
    )
    print(f"  {' '.join(command)}")
    print(
        f"wrote {path}: {rows.shape[0]} rows of {', '.join(header[:4])}"
        f"{', ...' if len(header) > 4 else ''} (ecos's own CSV writer: six decimals)"
    )


#: Sub-command -> the function that carries it out (each prints its own report).
COMMANDS = {
    "list": _list,
    "run": _run,
    "export": _export,
    "ecos": _ecos,
    "demo": _demo,
    "analyze": _analyze_command,
    "identify": _identify,
    "identify-benchmark": _identify_benchmark,
    "benchmark": _benchmark,
    "sweep": _sweep,
    "schedule": _schedule,
    "continuous": _continuous,
    "compare-plants": _compare_plants,
    "convergence": _convergence,
}


def main(argv: list[str] | None = None) -> int:
    """Run one sub-command: 0 on success; 1 with one line on stderr on an error;
    2 (argparse) for a usage error."""
    parser = _parser()
    args = parser.parse_args(_joined_negatives(sys.argv[1:] if argv is None else list(argv)))
    if args.command == "schedule" and (args.heights is None) != (args.loads is None):
        parser.error("schedule: --heights and --loads go together")
    if args.command in ("run", "demo") and getattr(args, "ssp", None) is None:
        args.step = 1e-3 if args.step is None else args.step
        args.stop = 30.0 if args.stop is None else args.stop
    from .archive import Terminated, install_signal_handlers, raise_if_signalled
    from .fmu import WARNINGS

    install_signal_handlers()  # SIGTERM unwinds like SIGINT: temporary files removed
    WARNINGS.clear()  # each command reports the warnings of its own runs
    try:
        COMMANDS[args.command](args)
        raise_if_signalled()  # one whose exception a library swallowed: not a success
    except (CosimError, ParameterError) as error:
        _show_warnings()
        print(f"error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.command == "sweep":
            print(
                f"interrupted: the cases done are in {args.out}; the same command resumes",
                file=sys.stderr,
            )
            return 130
        print("error: interrupted; no output was replaced by a partial file", file=sys.stderr)
        return 130
    except Terminated as stop:
        print("error: terminated; no output was replaced by a partial file", file=sys.stderr)
        return stop.code if isinstance(stop.code, int) else 143
    _show_warnings()
    return 0


def _show_warnings() -> None:
    """Each distinct warning an FMU logged, one line on stderr."""
    from .fmu import logged_warnings

    for line in logged_warnings():
        print(f"warning: {line}", file=sys.stderr)


#: An option's value that is a negative number (argparse takes "-1e-3" for an option).
# a negative number, with a unit too (--payload -1kg)
_NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*[a-z]*$|^-inf$|^-nan$", re.IGNORECASE)


def _joined_negatives(argv: list[str]) -> list[str]:
    """``--step -1e-3`` as ``--step=-1e-3``, so that argparse reads it as the value.

    >>> _joined_negatives(["run", "--step", "-1e-3", "--stop", "5"])
    ['run', '--step=-1e-3', '--stop', '5']
    """
    out: list[str] = []
    for token in argv:
        if out and _NEGATIVE.match(token) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def console() -> int:
    """The ``mastsway`` console script: ``python -m cosim`` under another name."""
    return main()


if __name__ == "__main__":
    sys.exit(main())
