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
    Co-simulate one variant; write ``results/<run>/<variant>.csv`` (and with
    ``--figure`` its ``.png``), ``<run>`` named after the variant or archive, the
    parameter set and a hash of the overrides (cosim.run_outputs; the same again
    needs ``--force``);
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
import json
import re
import sys
from pathlib import Path

from mastsway.lumped import DriveMode
from mastsway.parameters import ParameterError
from mastsway.units import parse_decimal

from .fmu import CosimError
from .helpformat import PlainHelpFormatter as _HelpFormatter
from .helpformat import plain
from .studies.benchmark import STOP_TIME as BENCHMARK_STOP
from .studies.benchmark import STUDIES as BENCHMARK_STUDIES
from .variants import (
    DEFAULT_BUILD_DIR,
    load_variant,
    parse_heights,
    parse_loads,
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
        help="seed (default), harsh, double, warehouse, jerk_limited, joystick, inching, or a "
        "CSV of time [s], acceleration [m/s2]",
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
    run.add_argument(
        "--figure",
        action="store_true",
        help="also draw <variant>.png (matplotlib: about as much CPU as a 15 s run)",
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
        help="seed (default), harsh, double, warehouse, jerk_limited, joystick, inching, or a CSV "
        "table, for every case",
    )
    bench_all.add_argument(
        "--per-point",
        action="store_true",
        help="also the nominal residual and settling at every point",
    )
    bench_all.add_argument("--step", type=_seconds, default=1e-3, help="communication step, s")
    bench_all.add_argument("--stop", type=_seconds, default=BENCHMARK_STOP, help="stop time, s")
    bench_all.add_argument(
        "--noise-seeds",
        type=int,
        default=1,
        metavar="N",
        help="run each nominal, frequency-error and fault case of a variant that reads the "
        "accelerometer with N noise seeds of its own, and report the distribution "
        "(default 1: the accelerometer's default seed)",
    )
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


def _overrides(args) -> dict:
    overrides = dict(args.set)
    if args.drive_mode is not None:
        overrides["plant.drive_mode"] = int(args.drive_mode)
    return overrides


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
    scenario = _scenario(args)
    if args.ssp is not None:
        _run_archive(args, scenario)
        return
    if args.system is not None:
        raise CosimError("--system picks a variant SSD inside an archive; give the archive")
    if args.input_ramps:
        raise CosimError(
            "--input-ramps: a --variant run ramps its inputs already (--zero-order-hold "
            "holds them); --input-ramps is for an archive"
        )
    from .api import report, simulate_into
    from .reports.run_report import run_text

    sim, written = simulate_into(
        args.out,
        args.variant,
        force=args.force,
        figure=args.figure,
        scenario=scenario,
        parameters=args.parameters,
        set=_overrides(args),
        plant=args.plant,
        step=args.step,
        stop=args.stop,
        build=args.build,
        algorithm=args.algorithm or "gauss-seidel",
        zero_order_hold=args.zero_order_hold,
    )
    if args.json:
        print(json.dumps(report(sim), indent=2))
    else:
        print(run_text(sim.ran["text"], sim.run, (written.csv, written.png)))


def _run_archive(args, scenario) -> None:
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
    from .api import run_archive
    from .fmu import logged_warnings
    from .reports.run_report import archive_json, run_text

    done = run_archive(
        args.ssp,
        args.out,
        system=args.system,
        parameters=args.parameters,
        step=args.step,
        stop=args.stop,
        input_ramps=args.input_ramps,
        algorithm=args.algorithm or "jacobi",
        force=args.force,
        figure=args.figure,
    )
    if args.json:
        print(json.dumps(archive_json(done.run, done.ran, logged_warnings()), indent=2))
    else:
        print(run_text(done.ran["text"], done.run, (done.written.csv, done.written.png)))


def _export(args) -> None:
    from .api import export

    print(
        export(
            args.variant,
            args.out,
            scenario=_scenario(args),
            parameters=args.parameters,
            set=dict(args.set),
            plant=args.plant,
            build=args.build,
            step=args.step,
            stop=args.stop,
        )
    )


def _ecos(args) -> None:
    from .engines import ecos_to_csv

    print(
        ecos_to_csv(
            args.ssp, args.out, args.parameters, args.step, args.stop, args.variables, args.system
        )
    )


def _demo(args) -> None:
    from .reports.demo import demo

    print(demo(args.out, args.step, args.stop, args.build, _overrides(args)))


def _analyze(args) -> None:
    from .reports.analysis_report import analysis_text, analyze

    report = analyze(args.out, args.lag)
    print(json.dumps(report, indent=2) if args.json else analysis_text(report))


def _convergence(args) -> None:
    from .reports.analysis_report import convergence_text

    print(convergence_text(args.build, args.stop))


def _identify(args) -> None:
    from .identify import as_json, run, table

    report = run(args.record, args.tip_mass, args.column, args.start, args.stop)
    print(as_json(report) if args.json else table(report))


def _identify_benchmark(args) -> None:
    from .identify import benchmark_report

    print(benchmark_report(args.build, args.per_row, args.out))


def _benchmark(args) -> None:
    from .reports.benchmark_report import verdicts_text, write_outputs
    from .studies.benchmark import run_benchmark

    rows = run_benchmark(
        args.variants,
        args.conditions,
        args.studies,
        args.manoeuvre,
        args.step,
        args.stop,
        args.build,
        args.workers,
        args.scheduler,
        args.out,
        args.noise_seeds,
    )
    print(
        f"{args.manoeuvre or 'seed'} manoeuvre at every point, step {args.step:g} s, "
        f"{args.stop:g} s, {len(rows)} runs"
    )
    print(verdicts_text(rows, args.per_point))
    print("wrote " + ", ".join(str(p) for p in write_outputs(rows, args.out)))


def _sweep(args) -> None:
    import signal

    from .reports.study_report import study_text
    from .studies.sweep import PATIENCE, quiet_dask_logs, run_study

    if args.batch_size is not None and args.batch_size < 1:
        raise CosimError(f"--batch-size {args.batch_size}: must be at least 1")

    def stop(_signum, _frame):  # a batch system's SIGTERM: stop as on Ctrl-C, rows kept
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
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
    print(study_text(study, result, args.out, args.limit))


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


#: Sub-command -> the function that carries it out: each checks what only the command
#: line can get wrong (options that go together), calls the layer that does the work
#: and prints what it returns.
COMMANDS = {
    "list": _list,
    "run": _run,
    "export": _export,
    "ecos": _ecos,
    "demo": _demo,
    "analyze": _analyze,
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
