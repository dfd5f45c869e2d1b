"""Run many cases on dask.distributed: batches, Parquet rows, resume, progress.

One way to run cases, for the benchmark and for every study file:
:func:`run_cases` takes picklable cases (dataclasses) and a picklable
``task`` (case -> row dict of plain values) and returns one row per case, in
the order of the cases, each with

``case_id``
    16 hex digits of a SHA-256 of the case and the settings
    (:func:`cosim.studies.study.case_id`): stable across processes and days.
``error``
    None, or the one-line message of the case's failure (an FMU that reports
    an error, a bad parameter value): the study goes on, the row keeps the
    case's inputs and no metrics.
``wall_time``, ``worker``
    Seconds the case took, and the dask worker's address (``local`` in-process).

Engines. ``workers=1`` without ``scheduler`` runs in this process; otherwise
a :class:`distributed.LocalCluster` of ``workers`` processes (default: one
per core, one thread each) or the existing cluster at ``scheduler``
(``tcp://host:port``). Cases go to the workers in batches (default: about
four batches per worker, at most 16 cases each) so that dask's per-task cost
stays small against a co-simulation.

Lost workers. A case that kills its worker becomes an error row
(:func:`_run_on_dask`); a study's own LocalCluster leaves restarts to its
nannies (:data:`LOST_WORKER_TIMEOUT`). Every wait on dask is bounded: once
the cluster has had no worker for ``patience`` s (:data:`PATIENCE`), or its
scheduler gives no answer for as long, the study ends in one CosimError line,
the rows written kept (cosim/studies/README.md).

FMUs. Each process extracts each FMU of the build folder once, checked as
``cosim run`` checks it, into a private folder with a random name
(:func:`cosim.fmu.extract_fmu`), and instantiates the FMUs from there
(:func:`cosim.fmu.use_extracted`); the folders go with the process. The
instances are kept from case to case (``reuse``, default on:
:func:`cosim.fmu.reuse_instances`): a case takes back the previous case's
instance of the same FMU and name through fmi2Reset, sets its own parameters
and initializes it, instead of loading and instantiating the FMU again; an
instance whose fmi2Reset fails is freed and a new one loaded. A row is the
same to the bit either way (``tests/test_instance_reuse.py``).

Results (with ``out``). Each finished batch is written at once as one
Parquet file ``out/rows/part-*.parquet`` (written to a temporary name, then
renamed, so a file is whole or absent); ``out/meta.json`` holds the project
version, the FMUs' GUIDs and the settings; once every case is done,
``out/results.parquet`` holds every row in case order. A rerun with the same
``out`` reads the parts and runs only the cases whose id is not there. Rows
are written by this (the client) process when dask hands over a batch's
result, and dask hands over each task's result once even if a worker dies and
the task is run again elsewhere: so every case has exactly one row.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..fmu import CosimError
from .study import case_id

ROWS_DIR = "rows"
RESULTS_FILE = "results.parquet"
META_FILE = "meta.json"
#: Largest default batch, cases.
MAX_BATCH = 16
#: Seconds a study waits while its cluster has no worker (or its scheduler gives no
#: answer) before it ends in one line, its rows kept (``run_cases(patience=...)``,
#: ``cosim sweep --patience``).
PATIENCE = 60.0
#: Seconds of one wait between two looks at the cluster's workers.
TICK = 1.0
#: Seconds between two looks at the futures' states within a wait.
POLL = 0.02
#: The study folder's lock file (one sweep writes into a folder at a time).
LOCK_FILE = ".study.lock"
#: ``distributed.deploy.lost-worker-timeout`` while a study's own LocalCluster runs.
#: A nanny restarts its worker after a crash, but the cluster also closes the nanny of a
#: worker still gone when this timeout (dask's default: 15 s) has passed since one of
#: its losses. On a loaded machine a case that kills its worker 8 times made that check
#: fall between a death and the restart, the nanny was closed for good, and no worker
#: was left (issue 31). The study's patience decides instead.
LOST_WORKER_TIMEOUT = "30 days"

# --- worker side ---------------------------------------------------------------------
_CACHE: dict[Path, tuple[int, int, Path]] = {}  # FMU file -> (mtime_ns, size, folder)


def use_fmu_cache(fmu_dir: str | Path | None) -> None:
    """Extract every FMU of ``fmu_dir`` once per process and instantiate from there.

    Each FMU goes through :func:`cosim.fmu.extract_fmu`, as in ``cosim run``: the
    same checks (member names, modelIdentifier, library inside the FMU), a new
    private folder with a random name, and one extraction budget for the whole
    build folder (:func:`cosim.archive.extraction_budget`). An FMU file that
    changed (time or size) since it was extracted is extracted again.
    """
    from ..archive import extraction_budget, remove_folder
    from ..fmu import extract_fmu, use_extracted

    if fmu_dir is None:
        return
    with extraction_budget():
        for found in sorted(Path(fmu_dir).glob("*.fmu")):
            path = found.resolve()
            stat = path.stat()
            known = _CACHE.get(path)
            if known and known[:2] == (stat.st_mtime_ns, stat.st_size) and known[2].is_dir():
                continue
            if known:
                use_extracted(path, None)
                remove_folder(known[2])
            folder, description = extract_fmu(path, f"cache-{path.stem}")
            use_extracted(path, (folder, description))
            _CACHE[path] = (stat.st_mtime_ns, stat.st_size, folder)


def clear_fmu_cache() -> None:
    """Forget this process's extracted FMUs and remove their folders (the instances
    kept from them freed first)."""
    from ..archive import remove_folder
    from ..fmu import reuse_instances, use_extracted

    reuse_instances(False)
    for path, (_, _, folder) in list(_CACHE.items()):
        use_extracted(path, None)
        remove_folder(folder)
    _CACHE.clear()


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def case_inputs(case) -> dict:
    """The case's inputs as columns (``case.inputs()`` if it has one, else its fields)."""
    return case.inputs() if hasattr(case, "inputs") else asdict(case)


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return text if isinstance(error, CosimError) else f"{type(error).__name__}: {text}"


def run_batch(
    task: Callable,
    batch: Sequence[tuple[str, object]],
    fmu_dir: str | None = None,
    reuse: bool = True,
) -> list[dict]:
    """Rows of ``task`` for each (id, case) of ``batch``; a failure is a row with its error.

    With ``fmu_dir`` (the FMU cache) and ``reuse``, the FMU instances are kept from
    case to case and taken back through fmi2Reset (module docstring).
    """
    from ..fmu import reuse_instances

    use_fmu_cache(fmu_dir)
    reuse_instances(reuse and fmu_dir is not None)
    worker = _worker_name()
    rows = []
    for cid, case in batch:
        start = time.perf_counter()
        try:
            row, error = task(case), None
        except Exception as exc:  # noqa: BLE001  recorded, and the study goes on
            row, error = case_inputs(case), _one_line(exc)
        rows.append(
            {
                "case_id": cid,
                **row,
                "error": error,
                "wall_time": time.perf_counter() - start,
                "worker": worker,
            }
        )
    return rows


# --- results on disk ----------------------------------------------------------------
def _columns(rows: list[dict]) -> list[str]:
    return list(dict.fromkeys(k for r in rows for k in r))


def _table(rows: list[dict], meta: dict | None = None):
    import pyarrow as pa

    columns = _columns(rows)
    table = pa.Table.from_pylist([{k: r.get(k) for k in columns} for r in rows])
    if meta:
        table = table.replace_schema_metadata({"mastsway": json.dumps(meta)})
    return table


def write_part(out: Path, rows: list[dict], meta: dict | None = None) -> Path:
    """One batch's rows as a new Parquet file in ``out/rows`` (whole or absent)."""
    import pyarrow.parquet as pq

    from ..outputs import atomic_file

    folder = Path(out) / ROWS_DIR
    name = f"part-{time.time_ns():x}-{rows[0]['case_id']}.parquet"
    try:
        with atomic_file(folder / name, "wb") as handle:
            pq.write_table(_table(rows, meta), handle)
    except (CosimError, OSError) as error:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise CosimError(
            f"writing rows into {folder}: {reason}; the rows written so "
            "far are kept, and the same command resumes from them"
        ) from None
    return folder / name


def write_json(path: Path, data: dict) -> None:
    """``data`` as JSON at ``path``, whole or not at all (a full disk leaves the old file)."""
    from ..outputs import write_atomic

    write_atomic(path, json.dumps(data, indent=1))


def _read_meta(out: Path) -> dict | None:
    """What ``out/meta.json`` records, or else the first part's; None if neither is readable."""
    import pyarrow.parquet as pq

    try:
        data = json.loads((out / META_FILE).read_text())
        if isinstance(data, dict):
            return data
    except (OSError, ValueError):
        pass  # missing, empty or not JSON: the parts carry the same in their schema
    for path in sorted((out / ROWS_DIR).glob("part-*.parquet")):
        try:
            stored = (pq.read_schema(path).metadata or {}).get(b"mastsway")
            data = json.loads(stored) if stored else None
        except (OSError, ValueError, ArithmeticError, TypeError) as error:
            raise _bad_part(path, error) from None
        if isinstance(data, dict):
            return data
    return None


def _bad_part(path: Path, error: Exception) -> CosimError:
    text = " ".join(str(error).split())[:160]
    return CosimError(
        f"{path}: not a row file of a study ({type(error).__name__}: {text}); remove it, "
        "or choose another --out"
    )


def read_parts(out: str | Path) -> list[dict]:
    """Every row of every part file in ``out``, as written (no de-duplication)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = []
    for path in sorted((Path(out) / ROWS_DIR).glob("part-*.parquet")):
        try:
            part = pq.read_table(path).to_pylist()
        except (pa.ArrowException, OSError, ValueError) as error:
            raise _bad_part(path, error) from None
        if any(not isinstance(r.get("case_id"), str) for r in part):
            raise _bad_part(path, KeyError("a row without a case_id"))
        rows += part
    return rows


def read_results(out: str | Path) -> list[dict]:
    """The rows of a study folder: ``results.parquet`` if finished, else the parts."""
    import pyarrow.parquet as pq

    path = Path(out) / RESULTS_FILE
    return pq.read_table(path).to_pylist() if path.is_file() else read_parts(out)


def fmu_guids(fmu_dir: str | Path) -> dict[str, str]:
    """Model identifier -> GUID of every FMU in ``fmu_dir`` (read as untrusted input)."""
    from ..fmu import read_description

    return {p.stem: read_description(p).guid for p in sorted(Path(fmu_dir).glob("*.fmu"))}


def project_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mastsway")
    except PackageNotFoundError:
        return "unknown"


# --- client side --------------------------------------------------------------------
@dataclass
class SweepResult:
    """What :func:`run_cases` did."""

    rows: list[dict]  # one per case, in case order
    ran: int  # cases run now
    reused: int  # cases found done in ``out``
    wall_time: float  # s
    workers: int
    dashboard: str | None = None
    errors: list[dict] = field(default_factory=list)  # rows with an error


def default_batch_size(cases: int, workers: int) -> int:
    """About four batches per worker, at most :data:`MAX_BATCH` cases each."""
    return max(1, min(MAX_BATCH, math.ceil(cases / (4 * max(workers, 1)))))


def _batches(items: list, size: int) -> list[list]:
    return [items[i : i + size] for i in range(0, len(items), size)]


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401

        return True
    except ImportError:
        return False


def quiet_dask_logs() -> dict:
    """Raise every ``distributed`` logger, and ``asyncio``'s, to CRITICAL; their previous
    levels, to restore.

    ``asyncio``: dask's event loop reports through it the tasks dask itself left
    behind, e.g. the fetch of a result whose worker died, abandoned at its timeout
    ("Task exception was never retrieved ... AllExit" as the client closes).
    """
    import distributed.client  # noqa: F401  its import configures dask's loggers: after that

    names = ["distributed", "asyncio"] + [
        n for n in logging.root.manager.loggerDict if n.startswith("distributed.")
    ]
    levels = {}
    for name in names:
        logger = logging.getLogger(name)
        levels[logger] = logger.level
        logger.setLevel(logging.CRITICAL)
    return levels


def _lock_study(out: Path):
    """Hold ``out/.study.lock`` while this process writes the study (one writer at a time).

    Two sweeps into one folder would both run every missing case and write
    duplicate rows; the second is refused in one line. The lock file is
    opened with ``O_NOFOLLOW``: a symbolic link planted at its name is refused,
    and what it points to is never opened.
    """
    import fcntl

    try:
        fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600)
    except OSError as error:
        raise CosimError(
            f"--out {out}: cannot lock it ({_lock_refusal(out / LOCK_FILE, error)})"
        ) from None
    handle = os.fdopen(fd, "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise CosimError(
            f"--out {out}: another sweep is writing into this folder; wait for it to end "
            "(the same command then goes on from its rows) or choose another --out"
        ) from None
    return handle


def _lock_refusal(path: Path, error: OSError) -> str:
    """Why a lock file could not be opened: ELOOP from O_NOFOLLOW said as what it means."""
    import errno

    if error.errno == errno.ELOOP and path.is_symlink():
        return f"{path.name} is a symbolic link; remove it"
    return error.strerror or str(error)


def _quietly(close) -> None:
    """Close a dask client or cluster whose scheduler may be gone, without its noise."""
    try:
        close()
    except Exception:  # noqa: BLE001, S110  already gone: nothing left to release
        pass


class NoWorkers(CosimError):
    """The cluster has had no worker for the patience (or its scheduler did not answer)."""


def _worker_count(client, patience: float) -> int:
    """Workers the scheduler knows now; 0 if it does not answer within ``patience`` s."""
    try:
        return len(client.nthreads(callback_timeout=patience))
    except (OSError, TimeoutError):  # a scheduler gone or stuck: no worker to be had there
        return 0


def _patiently(client, attempt: Callable[[float], object], patience: float):
    """``attempt(TICK)`` until it returns, for as long as the cluster has a worker.

    ``attempt`` waits at most the time it is given and raises TimeoutError
    when nothing came. Between attempts the scheduler is asked for its
    workers; once it has had none for ``patience`` s (their nannies gave up
    restarting them, they were killed from outside, none ever came, or the
    scheduler stopped answering), :class:`NoWorkers` ends the wait.
    Every wait of a study on its tasks goes through here.
    """
    idle_since = None
    while True:
        try:
            return attempt(TICK)
        except TimeoutError:
            pass
        if _worker_count(client, patience):
            idle_since = None
            continue
        now = time.monotonic()
        if idle_since is None:
            idle_since = now
        elif now - idle_since >= patience:
            raise NoWorkers(
                f"dask: the cluster has had no worker for {patience:g} s (they died and "
                "none was restarted, or none came)"
            )


def _first_done(pending) -> Callable[[float], list]:
    """An ``attempt`` for :func:`_patiently`: the futures of ``pending`` that are done."""

    def attempt(seconds: float) -> list:
        end = time.monotonic() + seconds
        while True:
            # Future.done() reads the client's own state: no call to the scheduler
            done = [f for f in pending if f.done()]
            if done:
                return done
            if time.monotonic() >= end:
                raise TimeoutError
            time.sleep(POLL)

    return attempt


def _resume_hint(out, done) -> str:
    if out is None:
        return ""
    return f"; the {len(done)} cases done are in {out}, and the same command resumes"


def _run_on_dask(client, task, batches, fmu_arg, finished, out, done, patience, reuse=True) -> None:
    """Submit every batch and record each as it completes.

    A batch whose worker died (``KilledWorker``: the case crashed the process,
    or hit the worker's memory limit) is split into single cases. A single case
    that dies with its worker is recorded as an error row, so that the study
    finishes and a rerun does not try it forever; but the scheduler also blames
    a task queued beside a killer on the same worker, so when several single
    cases died, each is tried once more at the end, alone on the cluster, and
    only one that kills its worker there is an error row. Losing the scheduler
    or the connection, or every worker for ``patience`` s, ends the study in
    one line; the rows written are kept.
    """
    import asyncio

    from distributed.client import FutureCancelledError

    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover - older distributed
        from distributed import KilledWorker  # type: ignore[no-redef]

    def submit(batch):
        key = f"mastsway-batch-{batch[0][0]}-{len(batch)}-{time.time_ns():x}"
        return client.submit(run_batch, task, batch, fmu_arg, reuse, pure=False, key=key)

    def killed_row(one, error):
        cid, case = one
        reason = " ".join(str(error).split())[:160]
        return {
            "case_id": cid,
            **case_inputs(case),
            "error": f"its worker died while running it (KilledWorker: {reason})",
            "wall_time": None,
            "worker": None,
        }

    pending = {submit(batch): batch for batch in batches}

    def completed():
        """(batch, its rows or the KilledWorker) of each pending future as it completes."""
        while pending:
            for future in _patiently(client, _first_done(pending), patience):
                if not future.done():  # pending again: its rows were lost with their worker
                    continue
                try:
                    # its rows are fetched from its worker, at once unless that one died
                    # with them: then dask runs the task again, and after the patience
                    # this reads the states again (dask resets each whose rows were lost)
                    got = future.result(timeout=patience)
                except TimeoutError:
                    break
                except KilledWorker as error:
                    got = error
                yield pending.pop(future), got

    suspects = []
    try:
        for batch, got in completed():
            if not isinstance(got, KilledWorker):
                finished(got)
            elif len(batch) > 1:
                for one in batch:
                    pending[submit([one])] = [one]
            else:
                suspects.append((batch[0], got))
        if len(suspects) == 1:  # the one that died: nobody else was blamed
            finished([killed_row(*suspects[0])])
            suspects = []
        for one, _ in suspects:  # alone now: nothing else of this study is pending
            pending[submit([one])] = [one]
            for _, got in completed():
                finished([killed_row(one, got)] if isinstance(got, KilledWorker) else got)
    except NoWorkers as error:
        _quietly(lambda: client.cancel(list(pending)))
        raise NoWorkers(f"{error}{_resume_hint(out, done)}") from None
    except (FutureCancelledError, asyncio.CancelledError, OSError, TimeoutError) as error:
        _quietly(lambda: client.cancel(list(pending)))
        raise CosimError(
            f"dask: the cluster went away ({type(error).__name__}){_resume_hint(out, done)}"
        ) from None
    except BaseException:
        _quietly(lambda: client.cancel(list(pending)))
        raise


def _client(workers: int | None, scheduler: str | None, patience: float):
    """A client of the cluster at ``scheduler``, or of a new LocalCluster; and that cluster.

    Each wait is bounded: the connection by ``patience`` s, and a LocalCluster
    starts with its scheduler only and then asks for its workers, whose start
    (or failure to start) the study waits for as for a worker it lost
    (:func:`_patiently`).
    """
    from distributed import Client, LocalCluster
    from distributed.worker_memory import parse_memory_limit

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=patience), None
        except (OSError, TimeoutError, ValueError) as error:
            text = " ".join(str(error).split())[:160]
            raise CosimError(
                f"--scheduler {scheduler[:80]}: cannot connect ({type(error).__name__}: {text}); "
                "give tcp://HOST:PORT"
            ) from None
    n = workers or os.cpu_count() or 1
    for attempt in (1, 2):
        cluster = None
        try:
            # ":0": a free port for the scheduler's HTTP server (it starts even without a
            # dashboard), never a warning that 8787 is taken by another study
            cluster = LocalCluster(
                n_workers=0,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                silence_logs=logging.ERROR,
                # what LocalCluster(n_workers=n) gives each worker: its share of the memory
                memory_limit=parse_memory_limit(
                    "auto", 1, n, logger=logging.getLogger("distributed")
                ),
            )
            cluster.scale(n)  # returns at once; the workers start in the background
            return Client(cluster, timeout=patience), cluster
        except (OSError, TimeoutError, RuntimeError, AssertionError) as error:
            if cluster is not None:
                _quietly(lambda c=cluster: c.close(timeout=patience))
            # dask waits a fixed 10 s for its event loop's thread, and asserts it came:
            # on a machine whose cores are busy it may not have; once more, then one line
            if isinstance(error, AssertionError) and attempt == 1:
                continue
            text = " ".join(str(error).split())[:160] or "its event loop did not start in 10 s"
            raise CosimError(
                f"dask: cannot start a local cluster ({type(error).__name__}: {text})"
            ) from None
    raise AssertionError("unreachable")


def _dashboard_link(client, cluster, patience: float) -> str | None:
    """The dashboard's address, asking a remote scheduler at most ``patience`` s."""
    from distributed.utils import format_dashboard_link

    if cluster is not None or getattr(client, "cluster", None) is not None:
        return client.dashboard_link  # the cluster object knows it: no call
    try:
        info = client.sync(client.scheduler.identity, n_workers=0, callback_timeout=patience)
        port = info["services"]["dashboard"]
    except (OSError, TimeoutError, KeyError, TypeError):
        return None
    host = client.scheduler.address.split("://")[-1].rsplit(":", 1)[0]
    return format_dashboard_link(host, port)


def run_cases(
    cases: Sequence,
    task: Callable,
    settings: dict | None = None,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    batch_size: int | None = None,
    progress: bool | None = None,
    fmu_dir: str | Path | None = None,
    meta: dict | None = None,
    on_batch: Callable | None = None,
    client=None,
    patience: float = PATIENCE,
    reuse: bool = True,
) -> SweepResult:
    """Run ``task`` on every case (module docstring); rows in case order.

    Parameters
    ----------
    cases : sequence of dataclass instances
        Each picklable; equal cases (same id) are run once.
    task : callable
        Picklable, case -> dict of plain values.
    settings : dict
        What else decides a row (step size, stop time, ...): part of the ids.
    out : path, optional
        Study folder for the Parquet rows and resume; None keeps rows in memory.
    workers, scheduler
        The engine (module docstring); ``workers=1`` and no scheduler: in-process.
    progress : bool, optional
        A progress bar on stderr; default: when stderr is a terminal.
    fmu_dir : path, optional
        The FMUs' folder, extracted once per process; its GUIDs go into ``meta``.
    meta : dict, optional
        Stored in ``out/meta.json`` and every part's schema metadata.
    on_batch : callable, optional
        Called with the number of cases done after each batch (for tests).
    client : distributed.Client, optional
        Run on this client's cluster (left open) instead of ``workers``/``scheduler``.
    patience : float, optional
        Seconds the study waits while the cluster has no worker (a LocalCluster's
        workers starting included), and at most for the connection to its
        scheduler, each of its answers, a result's fetch and the close, before
        it ends (:data:`PATIENCE`).
    reuse : bool, optional
        Keep the FMU instances from case to case in each process (with ``fmu_dir``),
        taken back through fmi2Reset (module docstring); False loads and
        instantiates every case's FMUs anew.

    Raises
    ------
    CosimError
        If ``out`` holds a study run with other FMUs (their GUIDs differ); if
        the cluster cannot be started or reached, went away, or has had no
        worker for ``patience`` s (:class:`NoWorkers`): the rows done are
        kept in ``out`` and the same call resumes from them.
    """
    from tqdm import tqdm

    began = time.perf_counter()
    settings = dict(settings or {})
    ids: list[str] = []
    unique: dict = {}
    for case in cases:
        cid = case_id(case, settings)
        ids.append(cid)
        unique.setdefault(cid, case)
    meta = {
        "project_version": project_version(),
        "settings": settings,
        "cases": len(unique),
        **(meta or {}),
    }
    if fmu_dir is not None:
        meta["fmu_guids"] = fmu_guids(fmu_dir)
    done: dict[str, dict] = {}
    if out is not None:
        out = Path(out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise CosimError(f"--out {out}: {error.strerror}") from None
        lock = _lock_study(out)
        try:
            recorded = _read_meta(out)
            old = None if recorded is None else recorded.get("fmu_guids")
            new = meta.get("fmu_guids")
            if isinstance(old, dict) and new is not None and old != new:
                changed = sorted(k for k in new if old.get(k) != new[k])
                raise CosimError(
                    f"--out {out}: its rows were made with other FMUs "
                    f"({', '.join(changed)} changed); use another folder"
                )
            write_json(out / META_FILE, meta)
            for row in read_parts(out):
                if row["case_id"] in unique:
                    done.setdefault(row["case_id"], row)
        except BaseException:
            lock.close()
            raise
    pending = [(cid, case) for cid, case in unique.items() if cid not in done]
    in_process = client is None and scheduler is None and workers == 1
    own_client = client is None
    cluster = None
    dashboard = None
    show = sys.stderr.isatty() if progress is None else progress
    # dask's own loggers print tracebacks on stderr when a worker or the scheduler dies;
    # what happened is told in one line here (an error row, or the study's end)
    levels = quiet_dask_logs()
    settings_of_dask = contextlib.ExitStack()
    try:
        if pending and not in_process:
            if own_client:
                if scheduler is None:
                    import dask

                    # read by the cluster whenever it loses a worker: kept until it is closed
                    settings_of_dask.enter_context(
                        dask.config.set(
                            {"distributed.deploy.lost-worker-timeout": LOST_WORKER_TIMEOUT}
                        )
                    )
                client, cluster = _client(workers, scheduler, patience)
            # a LocalCluster's workers are still starting: count those asked for
            n_workers = (
                max(1, _worker_count(client, patience))
                if cluster is None
                else len(cluster.worker_spec)
            )
            if _has_bokeh() or not own_client or scheduler is not None:
                dashboard = _dashboard_link(client, cluster, patience)
        else:
            n_workers = 1
        size = batch_size or default_batch_size(len(pending), n_workers)
        batches = _batches(pending, size)
        if show and not in_process and pending:
            print(
                f"dask: {n_workers} worker(s), {len(batches)} batches of up to {size} cases; "
                f"dashboard: {dashboard or 'none (pip install bokeh for one)'}",
                file=sys.stderr,
            )
        bar = tqdm(
            total=len(unique),
            initial=len(done),
            unit="case",
            disable=not show,
            file=sys.stderr,
            smoothing=0.05,
            dynamic_ncols=True,
        )
        fmu_arg = None if fmu_dir is None else str(Path(fmu_dir).resolve())

        def finished(rows):
            if out is not None:
                write_part(out, rows, meta)
            for row in rows:
                done[row["case_id"]] = row
            bar.update(len(rows))
            if on_batch is not None:
                on_batch(len(done))

        try:
            if in_process:
                try:
                    for batch in batches:
                        finished(run_batch(task, batch, fmu_arg, reuse))
                finally:
                    clear_fmu_cache()
            elif batches:
                _run_on_dask(client, task, batches, fmu_arg, finished, out, done, patience, reuse)
        finally:
            bar.close()
    finally:
        if client is not None and own_client:
            _quietly(lambda: client.close(timeout=patience))
        if cluster is not None:
            _quietly(lambda: cluster.close(timeout=patience))
        settings_of_dask.close()
        if out is not None:
            lock.close()
        for logger, level in levels.items():
            logger.setLevel(level)
    rows = [done[cid] for cid in ids]
    if out is not None:
        import pyarrow.parquet as pq

        from ..outputs import atomic_file

        try:
            with atomic_file(out / RESULTS_FILE, "wb") as handle:
                pq.write_table(_table(rows, meta), handle)
        except (CosimError, OSError) as error:
            reason = error.strerror if isinstance(error, OSError) and error.strerror else error
            raise CosimError(
                f"writing {out / RESULTS_FILE}: {reason}; every case's row "
                f"is in {out / ROWS_DIR}, and the same command writes it again"
            ) from None
    return SweepResult(
        rows=rows,
        ran=len(pending),
        reused=len(unique) - len(pending),
        wall_time=time.perf_counter() - began,
        workers=n_workers,
        dashboard=dashboard,
        errors=[r for r in rows if r["error"]],
    )


def run_study(
    path: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    build_dir: str | Path | None = None,
    batch_size: int | None = None,
    progress: bool | None = None,
    limit: int | None = None,
    patience: float = PATIENCE,
    reuse: bool = True,
):
    """Check the study file at ``path``, then run it into ``out`` (resuming).

    ``limit`` runs only the study's first cases (a sample of a large study
    on a busy machine): their ids are the full study's, so a later run
    without it goes on from there; ``patience`` and ``reuse`` are
    :func:`run_cases`'. Returns
    (:class:`~cosim.studies.study.Study`, :class:`SweepResult`);
    ``out`` gets ``study.toml`` (the file as run) besides the rows.
    """
    from ..variants import DEFAULT_BUILD_DIR
    from .study import load_study

    study = load_study(path)  # every key checked before any work
    build_dir = Path(DEFAULT_BUILD_DIR if build_dir is None else build_dir)
    if not build_dir.is_dir() or not any(build_dir.glob("*.fmu")):
        raise CosimError(f"--build {build_dir}: no FMUs there (run `make build`)")
    if workers is not None and workers < 1:
        raise CosimError(f"--workers {workers}: must be at least 1")
    if limit is not None and limit < 1:
        raise CosimError(f"--limit {limit}: must be at least 1")
    if not (patience > 0 and math.isfinite(patience)):
        raise CosimError(f"--patience {patience:g}: must be a positive number of seconds")
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        from ..outputs import write_atomic

        write_atomic(out / "study.toml", study.source)
    except OSError as error:
        raise CosimError(f"--out {out}: {error.strerror}") from None
    result = run_cases(
        study.cases[:limit],
        study.task(build_dir),
        study.settings,
        out,
        workers=workers,
        scheduler=scheduler,
        batch_size=batch_size,
        progress=progress,
        fmu_dir=build_dir,
        meta={"study": study.name, "study_file": str(Path(path).name)},
        patience=patience,
        reuse=reuse,
    )
    return study, result
