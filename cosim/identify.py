"""``python -m cosim identify record.csv [--tip-mass KG] [--column NAME] [--json]``

Reads a free-decay record (CSV: a time column first, in s, then one or more
signal columns; the deflection, or the tip acceleration, is taken by name or
as the first signal column), runs every method of
:mod:`mastsway.identification` and prints a table of the natural frequency
and damping ratio with their uncertainties, and k and c when the tip mass is
given, marking the recommended method.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import warnings
from pathlib import Path

import numpy as np

from mastsway.identification import (
    METHODS,
    RECOMMENDED,
    identify,
    input_settled_time,
    longest_decay,
)
from mastsway.parameters import ParameterError

from .fmu import CosimError

#: Lines parsed per chunk: memory beyond the two float64 columns is independent of the length.
CHUNK_LINES = 200_000
#: Longest header line read.
MAX_HEADER = 2**20


def _shown(row, n: int = 80) -> str:
    text = repr(row)
    return text if len(text) <= n else text[:n] + "..."


def read_record(path: str | Path, column: str | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """(time, signal, column name) from a CSV whose header names its columns.

    Streamed: the rows are parsed in chunks of :data:`CHUNK_LINES` lines
    (numpy's parser, the csv module for a chunk it cannot read, to name the
    bad line), so memory is the two float64 columns plus one chunk.
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            first = f.readline(MAX_HEADER + 1)
            while first.startswith("#"):  # comment lines (our own records name their run)
                first = f.readline(MAX_HEADER + 1)
            if len(first) > MAX_HEADER:
                raise CosimError(f"{path}: the header line is longer than {MAX_HEADER} characters")
            try:
                header_row = next(csv.reader([first]), [])
            except csv.Error as error:
                raise CosimError(f"{path}, line 1: {error}") from None
            if len(header_row) < 2:
                raise CosimError(
                    f"{path}: a record needs a header and at least two columns (time and a signal)"
                )
            header = [h.strip() for h in header_row]
            names = [h.split(" [")[0] for h in header]
            if column is None:
                pick = next((i for i, n in enumerate(names) if n.endswith("deflection")), 1)
            else:
                matches = [i for i, n in enumerate(names) if n == column or header[i] == column]
                if not matches:
                    shown = ", ".join(names)
                    raise CosimError(
                        f"{path}: no column {column!r} (has "
                        f"{shown if len(shown) < 300 else shown[:300] + '...'})"
                    )
                pick = matches[0]
            chunks, line_number = [], 2
            while True:
                lines = list(itertools.islice(f, CHUNK_LINES))
                if not lines:
                    break
                chunks.append(
                    _parse_chunk(path, lines, line_number, pick, names[pick], len(header))
                )
                line_number += len(lines)
    except (OSError, UnicodeDecodeError) as error:
        raise CosimError(f"{path}: cannot read the record ({error})") from None
    values = np.concatenate(chunks) if chunks else np.empty((0, 2))
    if values.size == 0:
        raise CosimError(
            f"{path}: a record needs a header and at least two columns "
            "(time and a signal), and data rows"
        )
    if len(values) < MIN_ROWS:
        raise CosimError(
            f"{path}: {len(values)} data row(s); a free decay needs at least {MIN_ROWS} "
            "samples (several periods)"
        )
    return np.ascontiguousarray(values[:, 0]), np.ascontiguousarray(values[:, 1]), names[pick]


def _parse_chunk(
    path: Path, lines: list[str], first_line: int, pick: int, name: str, width: int
) -> np.ndarray:
    """Rows (time, signal) of ``lines``; CosimError naming the first bad line.

    Every row has the header's ``width`` fields, and both values are finite.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an empty chunk is not "no data"
            data = np.loadtxt(
                lines, delimiter=",", usecols=(0, pick), dtype=float, ndmin=2, comments=None
            )
        widths_ok = all(line.count(",") == width - 1 for line in lines if line.strip())
        if len(data) == sum(1 for line in lines if line.strip()) and widths_ok:
            if np.all(np.isfinite(data)):
                return data
    except (ValueError, UserWarning, IndexError):
        pass
    rows = []
    reader = csv.reader(lines)
    number = first_line
    try:
        for number, row in enumerate(reader, start=first_line):
            if not row:
                continue
            if len(row) != width:
                raise CosimError(
                    f"{path}, line {number}: {len(row)} fields, the header has {width}: "
                    f"{_shown(row)}"
                )
            try:
                pair = (float(row[0]), float(row[pick]))
            except (ValueError, IndexError):
                raise CosimError(
                    f"{path}, line {number}: not a number in the time or "
                    f"{name} column: {_shown(row)}"
                ) from None
            if not all(np.isfinite(pair)):
                raise CosimError(
                    f"{path}, line {number}: time or {name} is not finite "
                    f"({pair[0]!r}, {pair[1]!r}); a record needs finite samples"
                )
            rows.append(pair)
    except csv.Error as error:
        raise CosimError(f"{path}, line {number}: {error}") from None
    return np.array(rows, dtype=float).reshape(-1, 2)


#: Fewest samples a record may have (three peaks need more than a dozen samples).
MIN_ROWS = 16
#: Records longer than this are decimated (anti-aliased) before identification.
MAX_SAMPLES = 200_000
#: Samples per period of the fastest oscillation kept after decimation.
MIN_SAMPLES_PER_PERIOD = 40


def decimated(
    t: np.ndarray, y: np.ndarray, max_samples: int = MAX_SAMPLES
) -> tuple[np.ndarray, np.ndarray, int]:
    """(t, y, q): a long record low-pass filtered and kept every q-th sample.

    The identification methods zero-pad FFTs to 16 n and fit n residuals, so
    their memory and time grow with the record; a free decay sampled far
    above its frequency carries the same information at a lower rate. q is
    the smallest factor that brings the record to ``max_samples``, but never
    so large that fewer than :data:`MIN_SAMPLES_PER_PERIOD` samples per period
    of the dominant oscillation (Welch's spectral peak) remain: the kept
    band reaches 20 times that frequency, five times the 4 f_peak low-pass
    that the peak methods apply anyway. Each kept sample is the mean of a
    block of q (time: the block's centre): no start-up transient at the
    record's large first cycles, and the amplitude loss, sinc(q h f) =
    1 - 2e-4 at q h f = 0.025, is the same for every cycle, so the decay
    rate and period are kept. q = 1: unchanged.
    """
    n = len(y)
    if n <= max_samples:
        return t, y, 1
    dt = np.diff(t)
    h = float(np.median(dt))
    if not (h > 0 and np.all(np.isfinite(y)) and np.max(np.abs(dt - h)) <= 1e-6 * h + 1e-9):
        return t, y, 1  # identify() refuses such a record with its own message
    del dt
    import scipy.signal

    segment = min(n, 2**16)
    freq, power = scipy.signal.welch(y, fs=1.0 / h, nperseg=segment)
    frequency = float(freq[1 + int(np.argmax(power[1:]))])  # the dominant oscillation
    q = min(-(-n // max_samples), int(1.0 / (h * frequency * MIN_SAMPLES_PER_PERIOD)))
    if q < 2:
        return t, y, 1
    m = n // q
    y_q = y[: m * q].reshape(m, q).mean(axis=1)
    return t[0] + 0.5 * (q - 1) * h + np.arange(m) * (q * h), y_q, q


#: The drive input column of our own records (the operator's commanded acceleration).
DRIVE_COLUMN = "operator.drive_acceleration"


def free_decay_window(
    t: np.ndarray,
    y: np.ndarray,
    drive: np.ndarray | None = None,
    start: float | None = None,
    stop: float | None = None,
) -> tuple[float, float, str]:
    """(start, stop, how it was chosen) of the free decay in a record.

    ``--start``/``--stop`` win; otherwise the decay starts after the last
    change of the drive input when the record has one
    (:func:`mastsway.identification.input_settled_time`), else it is the
    longest run of decreasing peaks (:func:`mastsway.identification.longest_decay`).
    """
    if start is not None or stop is not None:
        t0 = float(t[0]) if start is None else float(start)
        t1 = float(t[-1]) if stop is None else float(stop)
        how = "--start/--stop"
    else:
        settled = None if drive is None else input_settled_time(t, drive)
        if settled is not None:
            t0, t1 = settled, float(t[-1])
            how = f"after the last change of {DRIVE_COLUMN}"
        elif drive is not None:
            t0, t1, how = float(t[0]), float(t[-1]), f"{DRIVE_COLUMN} never changes"
        else:
            try:
                t0, t1 = longest_decay(t, y)
            except ParameterError as error:
                raise CosimError(str(error)) from None
            how = "the longest decaying stretch"
    for name, value in (("--start", t0), ("--stop", t1)):
        if not math.isfinite(value):
            raise CosimError(f"{name} {value!r}: must be a finite time in s")
    if not t0 < t1:
        raise CosimError(f"window {t0:g}-{t1:g} s: --start must be before --stop")
    if t1 <= t[0] or t0 >= t[-1]:
        raise CosimError(f"window {t0:g}-{t1:g} s: outside the record ({t[0]:g}-{t[-1]:g} s)")
    return t0, t1, how


def run(
    path: str | Path,
    tip_mass: float | None = None,
    column: str | None = None,
    start: float | None = None,
    stop: float | None = None,
) -> dict:
    """Identify the record's free decay; the report says which window was used."""
    t, y, name = read_record(path, column)
    rows = len(t)
    try:
        drive = read_record(path, DRIVE_COLUMN)[1]
    except CosimError:
        drive = None
    t0, t1, how = free_decay_window(t, y, drive, start, stop)
    keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    t, y = t[keep], y[keep]
    t, y, q = decimated(t, y)
    try:
        results = identify(t, y, tip_mass)
    except ParameterError as error:
        raise CosimError(f"{Path(path).name}, window {t0:g}-{t1:g} s: {error}") from None
    return {
        "record": str(path),
        "column": name,
        "rows": rows,
        "decimation": q,
        "window": {"start": t0, "stop": t1, "chosen": how},
        "recommended": RECOMMENDED,
        "methods": {m: e.as_dict() for m, e in results.items()},
        "failed": [m for m in METHODS if m not in results],
    }


def table(report: dict) -> str:
    note = (
        f", {report['rows']} rows decimated by {report['decimation']} (anti-aliased)"
        if report.get("decimation", 1) > 1
        else ""
    )
    w = report["window"]
    lines = [
        f"{report['record']} ({report['column']}{note}):",
        f"free decay {w['start']:g}-{w['stop']:g} s ({w['chosen']})",
        f"{'method':<15} {'f_n [Hz]':>10} {'+-':>9} {'zeta':>8} {'+-':>8} "
        f"{'k [N/m]':>10} {'c [N s/m]':>10}",
    ]
    for m, e in report["methods"].items():
        k = f"{e['stiffness']:.4g}" if e["stiffness"] is not None else "-"
        c = f"{e['damping']:.4g}" if e["damping"] is not None else "-"
        mark = "  <- recommended" if m == report["recommended"] else ""
        lines.append(
            f"{m:<15} {e['natural_frequency']:>10.5f} "
            f"{e['natural_frequency_uncertainty']:>9.2g} {e['damping_ratio']:>8.5f} "
            f"{e['damping_ratio_uncertainty']:>8.2g} {k:>10} {c:>10}{mark}"
        )
    for m in report["failed"]:
        lines.append(f"{m:<15} (not applicable to this record)")
    return "\n".join(lines)


def as_json(report: dict) -> str:
    """The report as JSON; a non-finite number becomes null, with its reason in ``"null"``.

    ``"null"`` maps the dotted path of each such value to ``"nan"``, ``"inf"``
    or ``"-inf"`` (JSON has no non-finite numbers; Python's ``NaN`` is not JSON).
    """
    reasons: dict[str, str] = {}
    clean = _finite(report, "", reasons)
    if reasons:
        clean["null"] = reasons
    return json.dumps(clean, indent=2, allow_nan=False)


def _finite(value, path: str, reasons: dict):
    if isinstance(value, dict):
        return {k: _finite(v, f"{path}.{k}" if path else str(k), reasons) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v, f"{path}[{i}]", reasons) for i, v in enumerate(value)]
    if isinstance(value, (float, np.floating)) and not math.isfinite(value):
        reasons[path] = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value


def free_decay(
    build_dir: Path, point, step: float = 1e-2, stop: float = 30.0, signal: str = "deflection"
):
    """A free decay of the plant FMU at an operating point (clamped base, 5 cm release).

    ``signal``: the plant output recorded (``deflection``, ``tip_acceleration``, ...).
    """
    from .master import ComponentSpec, System, cosimulate

    system = System(
        (
            ComponentSpec(
                "plant",
                Path(build_dir) / "LumpedPlant.fmu",
                {
                    "drive_mode": 1,
                    "natural_frequency": point.natural_frequency,
                    "damping_ratio": point.damping_ratio,
                    "payload_mass": point.load,
                    "initial_deflection": 0.05,
                },
            ),
        )
    )
    result = cosimulate(system, step, stop, record=[f"plant.{signal}"])
    return result.time, result[f"plant.{signal}"]


def with_noise(signal: np.ndarray, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """Add white noise at a signal-to-noise ratio (mean-square) of ``snr_db``."""
    power = float(np.mean(signal**2))
    return signal + rng.normal(0.0, np.sqrt(power / 10 ** (snr_db / 10)), signal.shape)


def benchmark(build_dir: Path, snrs=(30.0, 10.0), seed: int = 2026) -> list[tuple]:
    """Every method on every Table A2 row's free decay with noise.

    Rows: (condition, snr dB, method, relative error of f_n, of zeta) with None
    where a method gave up.
    """
    from mastsway.schedule import table_a2_points

    rng = np.random.default_rng(seed)
    rows = []
    for point in table_a2_points():
        t, y = free_decay(build_dir, point)
        for snr in snrs:
            results = {}
            try:
                results = identify(t, with_noise(y, snr, rng))
            except ParameterError:
                pass
            for method in METHODS:
                e = results.get(method)
                rows.append(
                    (
                        point.name,
                        snr,
                        method,
                        None if e is None else e.natural_frequency / point.natural_frequency - 1,
                        None if e is None else e.damping_ratio / point.damping_ratio - 1,
                    )
                )
    return rows


def benchmark_table(rows) -> str:
    """Worst relative error of each method over the 12 rows, per noise level."""
    lines = [
        f"{'method':<15} {'SNR [dB]':>8} {'max |f_n error|':>16} {'max |zeta error|':>17} "
        f"{'gave up':>8}"
    ]
    keys = sorted(
        {(m, snr) for _, snr, m, _, _ in rows}, key=lambda k: (METHODS.index(k[0]), -k[1])
    )
    for method, snr in keys:
        sel = [r for r in rows if r[2] == method and r[1] == snr]
        ok = [r for r in sel if r[3] is not None]
        f = max(abs(r[3]) for r in ok) if ok else float("nan")
        z = max(abs(r[4]) for r in ok) if ok else float("nan")
        lines.append(
            f"{method:<15} {snr:>8.0f} {100 * f:>15.3f}% {100 * z:>16.2f}% {len(sel) - len(ok):>8}"
        )
    return "\n".join(lines)


def benchmark_rows_table(rows) -> str:
    """Every row: the error of f_n and zeta (%) of each method, per noise level."""
    methods = [m for m in METHODS if any(r[2] == m for r in rows)]
    lines = [
        f"{'condition':<19} {'SNR':>4} " + " ".join(f"{m:>19}" for m in methods),
        f"{'':<19} {'[dB]':>4} " + " ".join(f"{'f_n % / zeta %':>19}" for _ in methods),
    ]
    by = {(r[0], r[1], r[2]): r for r in rows}
    for condition, snr in dict.fromkeys((r[0], r[1]) for r in rows):
        cells = []
        for m in methods:
            r = by.get((condition, snr, m))
            cells.append(
                f"{'gave up':>19}"
                if r is None or r[3] is None
                else f"{f'{100 * r[3]:+.3f} / {100 * r[4]:+.2f}':>19}"
            )
        lines.append(f"{condition:<19} {snr:>4.0f} " + " ".join(cells))
    return "\n".join(lines)


def write_benchmark_csv(rows, path: Path) -> Path:
    """The benchmark rows as CSV: condition, snr_db, method, f_n and zeta relative errors."""
    from .outputs import atomic_file

    path = Path(path)
    with atomic_file(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["condition", "snr_db", "method", "natural_frequency_error", "damping_ratio_error"]
        )
        for r in rows:
            writer.writerow(
                [r[0], r[1], r[2], "" if r[3] is None else r[3], "" if r[4] is None else r[4]]
            )
    return path


def benchmark_report(build_dir: Path, per_row: bool = False, out: Path | None = None) -> str:
    """``cosim identify-benchmark``: :func:`benchmark`'s worst errors over the rows (every
    row's too with ``per_row``), and with ``out`` its CSV written there."""
    rows = benchmark(build_dir)
    lines = [
        "free decays of the plant FMU at every Table A2 row (30 s, 10 ms), white "
        "noise added; worst relative error over the 12 rows",
        benchmark_table(rows),
    ]
    if per_row:
        lines += ["", "relative error at every row (f_n % / zeta %):", benchmark_rows_table(rows)]
    if out is not None:
        lines.append(f"wrote {write_benchmark_csv(rows, out / 'identify_benchmark.csv')}")
    return "\n".join(lines)
