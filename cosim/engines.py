"""One SSP variant and parameter set in three engines, side by side.

* ``fmpy``: our master (:mod:`cosim.master`), Gauss-Seidel or Jacobi;
* ``libcosim``: the Open Simulation Platform's engine, through libcosimpy
  (``CosimExecution.from_ssp_file``; time in integer nanoseconds). Given an
  archive it runs SystemStructure.ssd; given the path of an .ssd file it runs
  that SSD (resolving ``resources/`` beside it), so another operating point
  is the path of its SSD in the unpacked archive. It applies each
  component's first binding; ours have one.
* ``ecos``: through ecospy (``EcosSimulation(ssp_path=...)``). It reads only
  ``SystemStructure.ssd`` of an archive or folder, and applies a parameter
  set only when it is named, so another operating point is the unpacked
  archive with that point's SSD copied over SystemStructure.ssd, and the set
  is always named. ecospy's library needs ``libtbb.so.12``, loaded from
  the tbb wheel (cosim/tbb_runtime.py).

:func:`engine_routes` says what each engine is given for an SSD; the runs
below use the same routes (``python -m cosim list ARCHIVE`` prints them).

Both other engines run a fixed-step Jacobi algorithm: all components step
from t_k with the inputs of t_k. Our master with ``algorithm="jacobi"`` and no
input extrapolation is the same algorithm, and must agree to rounding.

Command line::

    python -m cosim.engines build/dashpot.ssp --parameters h300in_load750lb \\
        --step 1e-3 --stop 30 --out results/engines_dashpot.csv [--bound]

``--bound`` adds our Gauss-Seidel against Jacobi with the bound derived in
:func:`cosim.analysis.jacobi_delay_bound`.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mastsway.parameters import ParameterError

from .fmu import CosimError
from .master import cosimulate
from .ssp import (
    DEFAULT_SET,
    DEFAULT_SSD,
    SsdEntry,
    archive_index,
    find_ssd,
    load_system,
    point_ssd_name,
    selectable_sets,
)

ENGINES = ("fmpy", "fmpy_jacobi", "libcosim", "ecos")


def _steps(step_size: float, stop_time: float) -> int:
    n = round(stop_time / step_size)
    if n < 1 or abs(n * step_size - stop_time) > 1e-9 * max(1.0, stop_time):
        raise CosimError(
            f"stop time {stop_time!r} s is not a whole number of {step_size!r} s steps"
        )
    return n


def run_fmpy(
    ssp: Path,
    parameter_set: str,
    step_size: float,
    stop_time: float,
    signals: list[str],
    algorithm: str = "gauss-seidel",
) -> np.ndarray:
    """Our master on the SSP: plain (zero-order hold) coupling, like the others."""
    system = load_system(ssp, parameter_set=parameter_set)
    try:
        result = cosimulate(
            system.system, step_size, stop_time, record=signals, algorithm=algorithm
        )
    finally:
        system.close()
    return np.column_stack([result[s] for s in signals])


def _unpack(ssp: Path, target: Path) -> Path:
    """Every member of the archive below ``target``, as untrusted input
    (:class:`cosim.archive.SafeArchive`: names inside, the extraction budget)."""
    from .archive import SafeArchive

    with SafeArchive(ssp, Path(ssp).name, kind="SSP archive") as archive:
        archive.extract_all(Path(target))
    return target


def libcosim_path(ssp: Path, entry: SsdEntry, workdir: Path) -> Path:
    """What libcosim is given for ``entry``: the archive for its default SSD,
    else the SSD's path in the archive unpacked into ``workdir``."""
    if entry.member == DEFAULT_SSD:
        return Path(ssp)
    return _unpack(Path(ssp), Path(workdir)) / entry.member


def ecos_path(ssp: Path, entry: SsdEntry, workdir: Path) -> Path:
    """What ecos is given for ``entry``: the archive for its default SSD, else
    the archive unpacked into ``workdir`` with ``entry``'s SSD copied over
    SystemStructure.ssd (the only SSD ecos reads)."""
    if entry.member == DEFAULT_SSD:
        return Path(ssp)
    folder = _unpack(Path(ssp), Path(workdir))
    shutil.copyfile(folder / entry.member, folder / DEFAULT_SSD)
    return folder


def engine_routes(ssp: str | Path, entry: SsdEntry) -> dict[str, str]:
    """How each engine is pointed at the SSD ``entry`` of archive ``ssp`` (one line each)."""
    ssp = Path(ssp)
    first = entry.system == archive_index(ssp)[0].system
    ours = f"python -m cosim run {ssp.name}" + ("" if first else f" --system {entry.system}")
    if not entry.default:
        ours += f" --parameters {entry.parameter_set}"
    if entry.member == DEFAULT_SSD:
        libcosim = f"CosimExecution.from_ssp_file('{ssp.name}')"
        ecos = f"ecos simulate --path {ssp.name}"
        oms = f"{ssp.name} (its SystemStructure.ssd)"
    else:
        libcosim = f"CosimExecution.from_ssp_file('<{ssp.name} unpacked>/{entry.member}')"
        ecos = f"ecos simulate --path <{ssp.name} unpacked, {entry.member} copied to {DEFAULT_SSD}>"
        oms = f"{ssp.name}, variant {entry.name}"
    if entry.parameter_set is not None:
        ecos += f" --parameterSet {entry.parameter_set}"
    runner = f"python -m cosim ecos {ssp.name}" + ("" if first else f" --system {entry.system}")
    if not entry.default:
        runner += f" --parameters {entry.parameter_set}"
    ecos += f"  (or: {runner})"
    return {"fmpy": ours, "libcosim": libcosim, "ecos": ecos, "OMSimulator": oms}


def engines_listing(ssp: str | Path) -> str:
    """What each engine runs by default for every variant of an archive, and what else it can.

    The text ``python -m cosim list ARCHIVE`` ends with.
    """
    ssp = Path(ssp)
    index = archive_index(ssp)
    lines = [
        "what each engine runs (SSP 1.0: every binding applies, in document order; "
        "each SSD here binds one parameter set):"
    ]
    notes = {"fmpy": "our master", "OMSimulator": "SSP 1.0 order; not run here"}
    for variant in dict.fromkeys(e.system for e in index):
        default = find_ssd(ssp, variant, index=index)
        lines.append(
            f"  variant {variant}: by default {default.member}, parameter set "
            f"{', '.join(default.parameter_sets) or 'none (FMU defaults)'}"
        )
        for engine, route in engine_routes(ssp, default).items():
            note = f"  ({notes[engine]})" if engine in notes else ""
            lines.append(f"    {engine:<12} {route}{note}")
        others = [p for p in selectable_sets(ssp, variant, index) if p != default.parameter_set]
        if others:
            pattern = SsdEntry(
                f"{point_ssd_name(variant, 'SET')}.ssd",
                point_ssd_name(variant, "SET"),
                variant,
                ("SET",),
                False,
            )
            lines.append(
                f"    also selectable, one SSD each ({pattern.member}), SET one of: "
                + ", ".join(others)
            )
            for engine, route in engine_routes(ssp, pattern).items():
                note = "  (not run here)" if engine == "OMSimulator" else ""
                lines.append(f"      {engine:<12} {route}{note}")
    return "\n".join(lines)


def archives_listing(folder: str | Path) -> str:
    """One line per variant of every archive in ``folder``: its default SSD and
    set (what every engine runs when given the archive) and how many other
    operating points it has (``python -m cosim list build``)."""
    archives = sorted(Path(folder).glob("*.ssp"))
    if not archives:
        raise CosimError(f"{folder}: no .ssp archives (run `make build`)")
    lines = [f"{'archive':<27} {'variant':<23} {'default SSD (parameter set)':<42} other points"]
    for ssp in archives:
        index = archive_index(ssp)
        for variant in dict.fromkeys(e.system for e in index):
            default = find_ssd(ssp, variant, index=index)
            others = len(selectable_sets(ssp, variant, index)) - 1
            sets = ", ".join(default.parameter_sets) or "none"
            lines.append(
                f"{ssp.name:<27} {variant:<23} {f'{default.member} ({sets})':<42} "
                f"{others} ({point_ssd_name(variant, '<set>')}.ssd)"
            )
    lines.append(
        "python -m cosim list ARCHIVE: what each engine is given, and how to select another point"
    )
    return "\n".join(lines)


def run_libcosim(
    ssp: Path,
    parameter_set: str,
    step_size: float,
    stop_time: float,
    signals: list[str],
    timings: dict | None = None,
) -> np.ndarray:
    """libcosim on the SSD of ``parameter_set`` (:func:`libcosim_path`).

    ``timings``, if given, receives ``stepping`` and ``whole``: (CPU, wall) seconds
    of the step loop (the signals read and stored) and of the whole run
    (loading and freeing included).
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    whole = _clock()
    n = _steps(step_size, stop_time)
    entry = find_ssd(ssp, parameter_set=parameter_set)
    with tempfile.TemporaryDirectory(prefix="cosim_libcosim_") as workdir:
        path = libcosim_path(ssp, entry, Path(workdir))
        execution = CosimExecution.from_ssp_file(str(path), step_size=round(step_size * 1e9))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        index = {info.name.decode(): info.index for info in execution.slave_infos()}
        refs = {
            name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()
        }
        # one observer call per slave and step: (slave, references, columns)
        by_slave: dict[int, tuple[list[int], list[int]]] = {}
        for column, s in enumerate(signals):
            name, var = s.split(".", 1)
            r, c = by_slave.setdefault(index[name], ([], []))
            r.append(refs[name][var])
            c.append(column)
        reads = [(i, r, c) for i, (r, c) in by_slave.items()]
        data = np.empty((n + 1, len(signals)))
        data[0] = np.nan  # libcosim initializes on its first step; t0 is not observed
        stepping = _clock()
        for k in range(1, n + 1):
            if not execution.step():
                raise CosimError(f"libcosim: step {k} failed")
            row = data[k]
            for i, r, c in reads:
                row[c] = observer.last_real_values(i, r)
        stepped = _since(stepping)
        del execution
    if timings is not None:
        timings.update(stepping=stepped, whole=_since(whole))
    return data


def run_ecos(
    ssp: Path,
    parameter_set: str,
    step_size: float,
    stop_time: float,
    signals: list[str],
    timings: dict | None = None,
    recorder: str = "python",
) -> np.ndarray:
    """ecos on the SSD of ``parameter_set`` (:func:`ecos_path`), the set named.

    ``timings``: as for :func:`run_libcosim`. ``recorder``: ``"python"`` reads the
    signals through ecospy after every ``step(1)``; ``"csv"`` lets ecos's own CSV
    writer record them (C++, every step) during one ``step(n)`` call, and reads
    the file afterwards (outside the stepping figure). That writer prints six
    decimals (``%f``): a timing mode, not a way to get results.
    """
    if recorder not in ("python", "csv"):
        raise CosimError(f"ecos recorder {recorder!r}: choose python or csv")
    from cosim.tbb_runtime import load_tbb

    load_tbb()  # before ecospy: its library needs libtbb.so.12
    from ecospy import EcosSimulation

    whole = _clock()
    n = _steps(step_size, stop_time)
    entry = find_ssd(ssp, parameter_set=parameter_set)
    with (
        tempfile.TemporaryDirectory(prefix="cosim_ecos_") as workdir,
        _ecos_fmu_errors() as fmu_errors,
    ):
        sim = EcosSimulation(
            ssp_path=str(ecos_path(ssp, entry, Path(workdir))), step_size=step_size
        )
        try:
            ids = [s.replace(".", "::", 1) for s in signals]
            csv_file = Path(workdir) / "ecos_result.csv"
            if recorder == "csv":  # before init: the writer writes its header there
                sim.add_csv_writer(str(csv_file), identifiers=ids)
            if not sim.init(parameter_set=entry.parameter_set):
                raise CosimError(
                    f"ecos: initialization with parameter set {parameter_set!r} failed"
                )
            data = np.empty((n + 1, len(signals)))
            data[0] = [sim.get_real(i) for i in ids]
            if recorder == "csv":
                stepping = _clock()
                sim.step(n)
                stepped = _since(stepping)
            else:
                stepping = _clock()
                for k in range(1, n + 1):
                    sim.step(1)
                    data[k] = [sim.get_real(i) for i in ids]
                stepped = _since(stepping)
            sim.terminate()
            if recorder == "csv":
                data = _ecos_csv(csv_file, ids, n, data[0])
        finally:
            sim.free()
    if fmu_errors:  # ecos logs an FMU's error and goes on: the numbers are not results
        raise CosimError(
            f"ecos: an FMU reported an error, so ecos's numbers are void: {fmu_errors[0]}"
        )
    if timings is not None:
        timings.update(stepping=stepped, whole=_since(whole))
    return data


#: The ``ecos`` program's exit within this many seconds per simulated second (and at
#: least ``ECOS_MIN_TIMEOUT``), or it is stopped: no wait without end.
ECOS_TIMEOUT_FACTOR = 60.0
ECOS_MIN_TIMEOUT = 300.0


def ecos_program(folder: Path) -> Path:
    """ecospy's ``ecos`` program, copied into ``folder`` (private) with its execute bit.

    The wheel ships it without one, and its folder may not be the user's to change.
    """
    import importlib.util
    import stat

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise CosimError("ecos: the ecospy package is not installed (pip install ecospy)")
    source = Path(next(iter(spec.submodule_search_locations))) / "binaries" / "ecos"
    if not source.is_file():
        raise CosimError(f"ecos: {source} is missing from the ecospy package")
    target = Path(folder) / "ecos"
    shutil.copyfile(source, target)
    target.chmod(stat.S_IRWXU)
    return target


def _csv_config(path: Path, variables: list[str]) -> Path:
    """An ecos CSV configuration (``--csvConfig``) that logs ``variables`` only.

    ecos (its ``csv_config::load``) reads ``ecos:CsvConfig/ecos:components``, each
    child a component by ``name`` whose children are its variables by ``name``.
    """
    from xml.sax.saxutils import quoteattr

    by_instance: dict[str, list[str]] = {}
    for name in variables:
        instance, _, variable = name.partition(".")
        by_instance.setdefault(instance, []).append(variable)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ecos:CsvConfig xmlns:ecos="https://github.com/Ecos-platform/ecos">',
        "  <ecos:components>",
    ]
    for instance, names in by_instance.items():
        lines.append(f"    <ecos:component name={quoteattr(instance)}>")
        lines += [f"      <ecos:variable name={quoteattr(v)}/>" for v in names]
        lines.append("    </ecos:component>")
    lines += ["  </ecos:components>", "</ecos:CsvConfig>", ""]
    path.write_text("\n".join(lines))
    return path


def run_ecos_program(
    ssp: str | Path,
    parameter_set: str | None = None,
    step_size: float | None = None,
    stop_time: float | None = None,
    variables: list[str] | None = None,
    system: str | None = None,
) -> tuple[np.ndarray, list[str], list[str], dict]:
    """The ``ecos`` program on one SSD of ``ssp``, as a user runs it from the shell.

    ecos reads only ``SystemStructure.ssd`` and applies a parameter set only when it
    is named (:func:`ecos_path`); its CSV writer logs every variable, text included
    and unquoted (an Operator's ``manoeuvre_table`` shifts every later column), so
    it is given a CSV configuration of the Real ``variables`` only (default: every
    Real output of every component). Step and stop time default to the SSD's
    DefaultExperiment.

    Returns
    -------
    (rows, header, command, run)
        ecos's rows (iterations, time, the variables; six decimals, ecos's
        ``std::to_string``), its header, the command line it ran with (the
        program and the files named as the user would see them) and what ran.

    Raises
    ------
    CosimError
        One line: no ecospy, an unknown set, a failed or stalled run, a CSV that
        is not the variables asked for.
    """
    from .archive import remove_folder, run_folder
    from .tbb_runtime import tbb_environment

    ssp = Path(ssp).resolve()  # ecos runs in a folder of its own
    entry = find_ssd(ssp, system, parameter_set)
    from .fmu import read_description

    loaded = load_system(ssp, entry.system, entry.parameter_set)
    try:
        outputs = [
            f"{c.name}.{v.name}"
            for c in loaded.system.components
            for v in read_description(c.fmu).modelVariables
            if v.causality == "output" and v.type == "Real"
        ]
    finally:
        loaded.close()
    step = step_size if step_size is not None else loaded.step_size or 1e-3
    stop = stop_time if stop_time is not None else loaded.stop_time or 30.0
    _steps(step, stop)
    if variables is None:
        variables = outputs
    unknown = [v for v in variables if v not in outputs]
    if unknown:
        raise CosimError(f"ecos: {unknown[0]!r} is not a Real output of {ssp.name}")
    work = run_folder("ecos")
    try:
        program = ecos_program(work)
        path = ecos_path(ssp, entry, work / ssp.stem)
        config = _csv_config(work / "csv_config.xml", variables)
        # ecos keeps time as t += h and steps while t + h <= stop: the running sum can
        # pass stop by a rounding error and drop the last step (4999 of 5000 at 1 ms to
        # 5 s), so it is given half a step more and the rows are checked below
        command = [
            str(program),
            "simulate",
            "--path",
            str(path),
            "--stepSize",
            repr(step),
            "--stopTime",
            repr(stop + 0.5 * step),
            "--csvConfig",
            str(config),
            "-l",
            "warn",
        ]
        if entry.parameter_set is not None:
            command += ["--parameterSet", entry.parameter_set]
        limit = max(ECOS_MIN_TIMEOUT, ECOS_TIMEOUT_FACTOR * stop)
        results = work / "results"
        results.mkdir()
        try:
            done = subprocess.run(
                command,
                check=False,
                cwd=results,
                env=tbb_environment(),
                capture_output=True,
                text=True,
                timeout=limit,
            )
        except subprocess.TimeoutExpired:
            raise CosimError(f"ecos: no end within {limit:g} s; stopped") from None
        lines = (done.stdout + done.stderr).strip().splitlines()
        errors = [line for line in lines if "error" in line.lower()]
        if done.returncode != 0 or errors:
            reason = " ".join((errors or lines or [f"exit status {done.returncode}"])[0].split())
            raise CosimError(f"ecos: the run failed: {reason[:300]}")
        found = sorted(results.glob("*.csv"))
        if len(found) != 1:
            raise CosimError(f"ecos: expected one CSV file of results, found {len(found)}")
        with found[0].open(newline="") as handle:
            reader = csv.reader(handle)
            header = [h.strip() for h in next(reader)]
            rows = np.array([[float(x) for x in row] for row in reader])
        wanted = ["iterations", "time"] + [v.replace(".", "::", 1) + "[REAL]" for v in variables]
        if sorted(header) != sorted(wanted):
            raise CosimError(f"ecos: its CSV has columns {header[:6]}..., not the ones asked for")
        n = _steps(step, stop)
        times = rows[:, header.index("time")] if rows.size else np.zeros(0)
        if rows.shape[0] != n + 1 or abs(times[-1] - stop) > 1e-6 * max(1.0, stop):
            raise CosimError(
                f"ecos: {rows.shape[0]} rows to {times[-1] if times.size else 0:g} s; expected "
                f"{n + 1} to {stop:g} s"
            )
        shown = [
            "ecos",
            *[("<work>/" + Path(c).name) if c.startswith(str(work)) else c for c in command[1:]],
        ]
        ran = {
            "engine": "ecos",
            "version": _ecos_version(program),
            "ssd": entry.member,
            "system": entry.system,
            "parameter_set": entry.parameter_set,
            "step_size": step,
            "stop_time": stop,
        }
        return rows, header, shown, ran
    finally:
        remove_folder(work)


def _ecos_version(program: Path) -> str:
    from .tbb_runtime import tbb_environment

    try:
        done = subprocess.run(
            [str(program), "--version"],
            check=False,
            env=tbb_environment(),
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return done.stdout.strip() or "unknown"


@contextlib.contextmanager
def _ecos_fmu_errors():
    """The FMU error messages ecos logs while the block runs (a list, filled at exit).

    ecos (ecospy 0.7) logs an FMU's fmi2Error, at instantiation or in a step, at
    debug level only and carries on with the instance it does not have: every
    value it then reports is 0. So its log is raised to debug and the process's
    standard output and error (where its logger writes) are read for those lines
    while it runs; every other line is passed on to standard error.
    """
    from ecospy.lib import EcosLib

    found: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 1)
        os.dup2(captured.fileno(), 2)
        EcosLib.set_log_level("debug")
        try:
            yield found
        finally:
            EcosLib.set_log_level("info")
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            captured.seek(0)
            passed = []
            for line in captured.read().decode("utf-8", "replace").splitlines():
                if "fmi2Error" in line or "fmi2Fatal" in line:
                    found.append(" ".join(line.split("] ", 3)[-1].split())[:400])
                elif "[debug]" not in line:
                    passed.append(line)
            if passed:
                sys.stderr.write("\n".join(passed) + "\n")


def _ecos_csv(path: Path, ids: list[str], n: int, first: np.ndarray) -> np.ndarray:
    """The rows ecos's CSV writer wrote: the signals ``ids`` at t_0 .. t_n."""
    import csv as csv_module

    with open(path, newline="") as handle:
        rows = list(csv_module.reader(handle))
    header = [h.strip() for h in rows[0]]
    # ecos names a column by its identifier, with or without a unit in brackets
    names = [h.split("[", 1)[0].strip() for h in header]
    try:
        columns = [names.index(i) for i in ids]
    except ValueError:
        raise CosimError(f"ecos's CSV has columns {header}, not all of {ids}") from None
    body = np.array([[float(r[j]) for j in columns] for r in rows[1:] if r], dtype=float)
    if body.shape[0] == n:  # the writer starts after the first step
        body = np.vstack([first, body])
    if body.shape != (n + 1, len(ids)):
        raise CosimError(f"ecos's CSV has {body.shape[0]} rows for {n} steps")
    return body


def _clock() -> tuple[float, float]:
    """(CPU of every thread of the process, wall) now, in seconds."""
    return time.process_time(), time.perf_counter()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    now = _clock()
    return now[0] - start[0], now[1] - start[1]


def run_engines(
    ssp: str | Path,
    parameter_set: str = DEFAULT_SET,
    step_size: float = 1e-3,
    stop_time: float = 30.0,
    signals: list[str] | None = None,
    engines=ENGINES,
) -> dict[str, np.ndarray]:
    """Run the SSP in each engine; arrays of shape (steps + 1, signals)."""
    ssp = Path(ssp)
    signals = ["plant.deflection"] if signals is None else signals
    out = {}
    for engine in engines:
        if engine == "fmpy":
            out[engine] = run_fmpy(ssp, parameter_set, step_size, stop_time, signals)
        elif engine == "fmpy_jacobi":
            out[engine] = run_fmpy(ssp, parameter_set, step_size, stop_time, signals, "jacobi")
        elif engine == "libcosim":
            out[engine] = run_libcosim(ssp, parameter_set, step_size, stop_time, signals)
        elif engine == "ecos":
            out[engine] = run_ecos(ssp, parameter_set, step_size, stop_time, signals)
        else:
            raise CosimError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
    return out


def gauss_seidel_against_jacobi(
    ssp: str | Path,
    parameter_set: str = DEFAULT_SET,
    step_size: float = 1e-3,
    stop_time: float = 10.0,
    jacobi_deflection: np.ndarray | None = None,
) -> tuple[float, float]:
    """(max |deflection(GS) - deflection(Jacobi)|, its bound), m, for one archive and set.

    Both runs in our master with plain coupling; the bound is
    :func:`cosim.analysis.jacobi_delay_bound` on the archive's variant (for a
    ``*_continuous`` twin, with the continuous plant) and the set's values.
    ``jacobi_deflection``: the Jacobi run's deflection if already at hand.
    """
    from .analysis import jacobi_delay_bound
    from .variants import load_variant

    loaded = load_system(ssp, parameter_set=parameter_set)
    try:
        gs = cosimulate(loaded.system, step_size, stop_time)
        if jacobi_deflection is None:
            jacobi_deflection = cosimulate(loaded.system, step_size, stop_time, algorithm="jacobi")[
                "plant.deflection"
            ]
    finally:
        loaded.close()
    difference = float(np.max(np.abs(gs["plant.deflection"] - jacobi_deflection)))
    overrides = {
        f"{c.name}.{k}": v for c in loaded.system.components for k, v in c.parameters.items()
    }
    variant = load_variant(loaded.name.removesuffix("_continuous"))
    if loaded.name.endswith("_continuous"):
        variant = variant.with_plant("ContinuousPlant")
    return difference, jacobi_delay_bound(variant, gs, overrides)


#: The conditions the tests compare the engines at.
TEST_SETS = ("seed_default", "h300in_load750lb", "h180in_load3000lb")


def bound_table(
    build_dir: str | Path, sets=TEST_SETS, step_size: float = 1e-3, stop_time: float = 10.0
) -> str:
    """Gauss-Seidel against Jacobi and its bound, every variant archive x ``sets``."""
    archives = [p for p in sorted(Path(build_dir).glob("*.ssp")) if p.stem != "variants"]
    if not archives:
        raise CosimError(f"{build_dir}: no .ssp archives (run `make build`)")
    lines = [
        f"our Gauss-Seidel against Jacobi, step {step_size:g} s, {stop_time:g} s: "
        "max |deflection difference| and the bound of cosim.analysis.jacobi_delay_bound",
        f"  {'archive':<26} {'parameter set':<18} {'difference [m]':>14} "
        f"{'bound [m]':>10} {'share':>6}",
    ]
    for ssp in archives:  # variants.ssp left out: the same SSDs again
        for name in sets:
            difference, limit = gauss_seidel_against_jacobi(ssp, name, step_size, stop_time)
            share = f"{100 * difference / limit:5.0f}%" if limit > 0 else "     -"
            lines.append(f"  {ssp.name:<26} {name:<18} {difference:>14.3e} {limit:>10.3e} {share}")
    return "\n".join(lines)


def coupling_table(
    build_dir: str | Path,
    parameter_set: str = DEFAULT_SET,
    step_size: float = 1e-3,
    stop_time: float = 12.0,
) -> str:
    """How much our master's couplings differ from the engines', every variant archive.

    For each shipped variant at ``parameter_set``: the deflection of our Gauss-Seidel
    with input ramps (``cosim run --variant``'s coupling), of our Gauss-Seidel with
    the inputs held and of Jacobi with the inputs held (``cosim run ARCHIVE``'s, and
    libcosim's and ecos's: tests/test_ssp.py holds them to 1e-9 m) run on the same
    archive; the largest difference from Jacobi as a share of the peak, and each
    run's residual (% of a/w^2, cosim.metrics).
    """
    from .variants import load_variant, variant_metrics

    archives = [
        p
        for p in sorted(Path(build_dir).glob("*.ssp"))
        if p.stem != "variants" and not p.stem.endswith("_continuous")
    ]
    if not archives:
        raise CosimError(f"{build_dir}: no .ssp archives (run `make build`)")
    lines = [
        f"coupling against Jacobi with the inputs held (libcosim, ecos, cosim run ARCHIVE), "
        f"{parameter_set}, step {step_size:g} s, {stop_time:g} s: max |deflection difference| "
        "/ peak deflection, and the residual, % of a/w^2",
        f"  {'variant':<24} {'GS ramps':>9} {'GS held':>9}   {'residual: Jacobi':>16} "
        f"{'GS ramps':>9} {'GS held':>9}",
    ]
    for ssp in archives:
        variant = load_variant(ssp.stem)
        loaded = load_system(ssp, parameter_set=parameter_set)
        try:
            runs = {
                name: cosimulate(
                    loaded.system,
                    step_size,
                    stop_time,
                    algorithm=algorithm,
                    input_extrapolation=ramps,
                )
                for name, algorithm, ramps in (
                    ("jacobi", "jacobi", False),
                    ("gs_ramps", "gauss-seidel", True),
                    ("gs_held", "gauss-seidel", False),
                )
            }
        finally:
            loaded.close()
        overrides = {
            f"{c.name}.{k}": v for c in loaded.system.components for k, v in c.parameters.items()
        }
        reference = runs["jacobi"]["plant.deflection"]
        peak = float(np.max(np.abs(reference)))
        shares = {
            name: float(np.max(np.abs(run["plant.deflection"] - reference))) / peak
            for name, run in runs.items()
        }
        residual = {
            name: variant_metrics(variant, run, overrides).residual_percent_of_braking
            for name, run in runs.items()
        }
        lines.append(
            f"  {ssp.stem:<24} {100 * shares['gs_ramps']:>8.3f}% {100 * shares['gs_held']:>8.3f}%"
            f"   {residual['jacobi']:>16.4f} {residual['gs_ramps']:>9.4f} "
            f"{residual['gs_held']:>9.4f}"
        )
    return "\n".join(lines)


def write_side_by_side(
    path: Path, results: dict[str, np.ndarray], signals: list[str], step_size: float
) -> Path:
    """CSV: time, then each signal in each engine (units from the plant: m)."""
    from .outputs import atomic_file

    path = Path(path)
    n = next(iter(results.values())).shape[0]
    with atomic_file(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["time [s]"] + [f"{e}:{s}" for s in signals for e in results])
        for k in range(n):
            row = [repr(k * step_size)]
            for j in range(len(signals)):
                row += [repr(float(results[e][k, j])) for e in results]
            writer.writerow(row)
    return path


def ecos_to_csv(
    ssp: str | Path,
    out: Path,
    parameter_set: str | None = None,
    step_size: float | None = None,
    stop_time: float | None = None,
    variables: list[str] | None = None,
    system: str | None = None,
) -> str:
    """``cosim ecos``: :func:`run_ecos_program`, its rows written to
    ``out/<archive>-ecos.csv`` (whole or not at all); returns what ran, the command
    and the file, as the command line prints them."""
    import csv

    from .outputs import atomic_file, check_out_dir, safe_name

    ssp = Path(ssp)
    check_out_dir(out)
    rows, header, command, ran = run_ecos_program(
        ssp, parameter_set, step_size, stop_time, variables, system
    )
    path = out / f"{safe_name(ssp.stem)}-ecos.csv"
    with atomic_file(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows.tolist())
    return "\n".join(
        [
            f"ran: ecos {ran['version']} on {ssp.name}: {ran['ssd']}, parameter set "
            f"{ran['parameter_set']}, step {ran['step_size']:g} s, stop {ran['stop_time']:g} s "
            "(Jacobi, inputs held)",
            f"  {' '.join(command)}",
            f"wrote {path}: {rows.shape[0]} rows of {', '.join(header[:4])}"
            f"{', ...' if len(header) > 4 else ''} (ecos's own CSV writer: six decimals)",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    from .helpformat import PlainHelpFormatter, plain

    parser = argparse.ArgumentParser(
        prog="python -m cosim.engines",
        description=plain(__doc__ or ""),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument(
        "ssp",
        type=Path,
        help="an SSP archive from build/; with --bound, "
        "or the folder: every archive at the tests' three conditions",
    )
    parser.add_argument(
        "--parameters",
        default=None,
        help=f"parameter set name (default {DEFAULT_SET}; with a folder: the "
        "tests' three conditions)",
    )
    parser.add_argument("--step", type=float, default=1e-3, help="communication step, s")
    parser.add_argument(
        "--stop", type=float, default=None, help="stop time, s (default 30, with a folder 10)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="CSV to write (default: none, a summary only)"
    )
    parser.add_argument(
        "--bound",
        action="store_true",
        help="also our Gauss-Seidel against Jacobi and its derived bound",
    )
    parser.add_argument(
        "--couplings",
        action="store_true",
        help="with a folder: every variant archive in our couplings against the engines'",
    )
    args = parser.parse_args(argv)
    if args.couplings:
        if not args.ssp.is_dir() or args.bound or args.out is not None:
            parser.error("--couplings takes the folder of the archives, without --bound, --out")
        try:
            print(
                coupling_table(
                    args.ssp,
                    args.parameters or DEFAULT_SET,
                    args.step,
                    12.0 if args.stop is None else args.stop,
                )
            )
        except (CosimError, ParameterError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        return 0
    if args.ssp.is_dir():
        if not args.bound:
            parser.error(f"{args.ssp} is a folder: give an archive, or --bound for all of them")
        if args.out is not None:
            parser.error("--out writes one archive's results: give an archive, not a folder")
        try:
            print(
                bound_table(
                    args.ssp,
                    TEST_SETS if args.parameters is None else (args.parameters,),
                    args.step,
                    10.0 if args.stop is None else args.stop,
                )
            )
        except (CosimError, ParameterError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        return 0
    args.parameters = DEFAULT_SET if args.parameters is None else args.parameters
    args.stop = 30.0 if args.stop is None else args.stop
    try:
        results = run_engines(args.ssp, args.parameters, args.step, args.stop)
        bound = (
            gauss_seidel_against_jacobi(args.ssp, args.parameters, args.step, args.stop)
            if args.bound
            else None
        )
    except (CosimError, ParameterError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    reference = results["fmpy_jacobi"][1:, 0]
    print(
        f"{args.ssp.name}, parameter set {args.parameters}, step {args.step:g} s, "
        f"{args.stop:g} s: max |deflection difference| against fmpy (Jacobi)"
    )
    notes = {"fmpy": "our master, Gauss-Seidel", "fmpy_jacobi": "our master, Jacobi (reference)"}
    for engine, data in results.items():
        print(
            f"  {engine:<12} {np.max(np.abs(data[1:, 0] - reference)):.3e} m"
            f"{'  (' + notes[engine] + ')' if engine in notes else ''}"
        )
    if bound is not None:
        difference, limit = bound
        share = f"{100 * difference / limit:.0f}% of it" if limit > 0 else "no delay to bound"
        print(
            f"  Gauss-Seidel - Jacobi {difference:.3e} m; bound "
            f"(cosim.analysis.jacobi_delay_bound) {limit:.3e} m: {share}"
        )
    out = args.out or Path("results") / f"engines_{args.ssp.stem}_{args.parameters}.csv"
    print(f"wrote {write_side_by_side(out, results, ['plant.deflection'], args.step)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
