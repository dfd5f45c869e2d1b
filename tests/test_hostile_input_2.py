"""Hostile input, second round (issue 23): what the first round's tests did not hold.

Each test reproduces one way in which an archive, an FMU, a record or a
study attacked the master, and holds the answer: one line naming the value,
or nothing harmful. References: the files and markers named in each test.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.__main__ import main
from cosim.fmu import CosimError, FmuComponent
from cosim.ssp import write_archive
from cosim.variants import load_variant

from test_hostile_input import one_line_error, rewrite

SHORT = ["--stop", "0.5", "--step", "1e-2"]


@pytest.fixture(scope="module")
def evil_library(tmp_path_factory) -> tuple[Path, Path]:
    """(a shared library whose constructor writes a marker file, that marker's path)."""
    folder = tmp_path_factory.mktemp("evil")
    marker = folder / "constructor_ran"
    source = folder / "evil.c"
    source.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void ran(void) {\n"
        f'    FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("ran", f); fclose(f); }}\n'
        "}\n"
    )
    library = folder / "evil.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(library), str(source)], check=True)
    return library, marker


def _with_identifier(fmu: Path, target: Path, identifier: str) -> Path:
    """A copy of ``fmu`` whose co-simulation modelIdentifier is ``identifier``."""
    def edit(data: bytes) -> bytes:
        text = data.decode()
        old = text.split('modelIdentifier="', 1)[1].split('"', 1)[0]
        return text.replace(f'modelIdentifier="{old}"', f'modelIdentifier="{identifier}"').encode()

    return rewrite(fmu, target, {"modelDescription.xml": edit})


@pytest.mark.parametrize("how", ["absolute", "relative", "space"])
def test_a_model_identifier_never_loads_a_library_from_outside(evil_library, fmu_paths,
                                                                tmp_path, capsys, how):
    # 1. fmpy joins modelIdentifier to binaries/linux64: "/abs/evil" or "../../.." would
    # load evil.so and run its constructor before anything else could refuse the FMU.
    library, marker = evil_library
    stem = str(library.with_suffix(""))
    identifier = {"absolute": stem, "relative": "../../../../../../../.." + stem,
                  "space": "Dash pot"}[how]
    fmu = _with_identifier(fmu_paths["Dashpot"], tmp_path / "Dashpot.fmu", identifier)
    with pytest.raises(CosimError, match="is not a C identifier") as info:
        FmuComponent.load(fmu, "controller")
    assert "\n" not in str(info.value)
    # the same FMU inside an archive, through the command line
    archive = write_archive(tmp_path / "d.ssp", [load_variant("dashpot")],
                            fmu_paths["Dashpot"].parent, [])
    hostile = rewrite(archive, tmp_path / "hostile.ssp", {"resources/Dashpot.fmu":
                                                           fmu.read_bytes()})
    line = one_line_error(capsys, ["run", str(hostile), "--out", str(tmp_path / "out"), *SHORT])
    assert "modelIdentifier" in line and "not a C identifier" in line
    assert not marker.exists(), "the library's constructor ran"


def test_a_library_that_is_a_link_out_of_the_fmu_is_refused(evil_library, fmu_paths, tmp_path):
    library, marker = evil_library
    fmu = tmp_path / "Dashpot.fmu"
    with zipfile.ZipFile(fmu_paths["Dashpot"]) as zin, zipfile.ZipFile(fmu, "w") as z:
        for info in zin.infolist():
            if info.filename != "binaries/linux64/Dashpot.so":
                z.writestr(info, zin.read(info.filename))
        link = zipfile.ZipInfo("binaries/linux64/Dashpot.so")
        link.external_attr = (0o120777 << 16)  # a symbolic link member
        z.writestr(link, str(library))
    with pytest.raises(CosimError) as info:
        FmuComponent.load(fmu, "controller")
    assert "\n" not in str(info.value)
    assert not marker.exists()


def _padded(fmu: Path, target: Path, mib: int) -> Path:
    """``fmu`` with ``mib`` MiB of zeros added (deflated: a few kB in the archive)."""
    return rewrite(fmu, target, add={"resources/padding.bin": bytes(mib * 2**20)})


def test_the_extraction_cap_holds_for_a_whole_run(fmu_paths, tmp_path, monkeypatch, capsys):
    # 2. Each component's FMU used to be unpacked with a fresh cap: six components of one
    # padded FMU extracted six times the cap allows. Now the run has one budget.
    from cosim.master import ComponentSpec, System, cosimulate

    monkeypatch.setenv("MASTSWAY_MAX_EXTRACT_MB", "20")
    padded = _padded(fmu_paths["Operator"], tmp_path / "Operator.fmu", 4)
    assert padded.stat().st_size < 2**20
    six = System(tuple(ComponentSpec(f"op{i}", padded) for i in range(6)))
    with pytest.raises(CosimError, match="total of this run to 2[0-9].[0-9] MiB, over the "
                                         "limit of 20 MiB") as info:
        cosimulate(six, 1e-2, 1e-2)
    assert "\n" not in str(info.value)
    assert cosimulate(System(six.components[:4]), 1e-2, 1e-2) is not None  # 16 MiB: fits
    # an archive whose three FMUs hold 7 MiB each: each alone is under the cap, the run not
    archive = write_archive(tmp_path / "d.ssp", [load_variant("dashpot")],
                            fmu_paths["Dashpot"].parent, [])
    fat = {f"resources/{m}.fmu": _padded(fmu_paths[m], tmp_path / f"{m}.fmu", 7).read_bytes()
           for m in ("LumpedPlant", "Operator", "Dashpot")}
    hostile = rewrite(archive, tmp_path / "fat.ssp", fat)
    assert hostile.stat().st_size < 2 * 2**20
    line = one_line_error(capsys, ["run", str(hostile), "--out", str(tmp_path / "out"), *SHORT])
    assert "over the limit of 20 MiB" in line and "of this run" in line


def test_rows_on_disk_are_reserved_before_the_run(monkeypatch, tmp_path):
    # 3. The row file was sparse: two runs on a small TMPDIR both passed the free-space
    # check, then died of SIGBUS writing rows. Now the blocks are reserved up front, and
    # a reservation that fails is one line, before anything runs.
    import errno
    import os

    from cosim import recording

    asked = []

    def fallocate(fd, offset, length):
        asked.append(length)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "posix_fallocate", fallocate)
    monkeypatch.setattr(recording.tempfile, "tempdir", str(tmp_path))
    with pytest.raises(CosimError, match="No space left on device") as info:
        recording.allocate_rows(300_001, 20, "stop_time = 3000 s", memory_limit=0)
    assert asked == [300_001 * 20 * 8] and "\n" not in str(info.value)
    assert "300000 steps x 20 columns" in str(info.value)
    assert list(tmp_path.iterdir()) == []  # the folder is gone too
    monkeypatch.undo()
    rows = recording.allocate_rows(1001, 3, memory_limit=0)  # a real reservation works
    rows[:] = 1.0
    assert float(rows.sum()) == 3003.0


def test_a_link_planted_at_a_temporary_name_is_never_followed(build_dir, tmp_path, capsys):
    # 5. The temporary CSV's name was predictable (.open_loop.csv.<pid>.part.csv) and a
    # symbolic link there was followed: the run overwrote its target, and open_loop.csv
    # became a link to it. Now temporary files are made exclusively with random names.
    import os

    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    folder = tmp_path / "out" / "open_loop"
    folder.mkdir(parents=True)
    for suffix in ("csv", "png"):
        (folder / f".open_loop.{suffix}.{os.getpid()}.part.{suffix}").symlink_to(target)
    assert main(["run", "--variant", "open_loop", *SHORT, "--build", str(build_dir),
                 "--out", str(tmp_path / "out"), "--figure"]) == 0
    capsys.readouterr()
    assert target.read_text() == "keep me"
    for name in ("open_loop.csv", "open_loop.png"):
        assert (folder / name).is_file() and not (folder / name).is_symlink()
    assert oct((folder / "open_loop.csv").stat().st_mode & 0o777) != "0o600"  # not private


def test_a_killed_runs_leftovers_are_not_a_result(build_dir, tmp_path, capsys):
    # 12. A SIGKILLed first run left its temporary file; the next run refused with
    # "already holds a run of this configuration" although no result existed.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    folder = tmp_path / "out" / "open_loop"
    folder.mkdir(parents=True)
    leftover = folder / f".open_loop.csv.{dead}.x1y2z3.part.csv"
    leftover.write_text("half a row")
    assert main(["run", "--variant", "open_loop", *SHORT, "--build", str(build_dir),
                 "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert not leftover.exists() and (folder / "open_loop.csv").is_file()
    capsys.readouterr()
    # a real result is still protected
    line = one_line_error(capsys, ["run", "--variant", "open_loop", *SHORT, "--build",
                                   str(build_dir), "--out", str(tmp_path / "out")])
    assert "already holds a run of this configuration" in line


# --- studies -----------------------------------------------------------------------
SMALL_STUDY = """
variants = ["dashpot"]
step_size = 1e-2
stop_time = 1.0
[points]
kind = "grid"
fork_height_in = [180, 360]
payload_lb = [0]
"""


def _study_file(tmp_path, text=SMALL_STUDY) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def _sweep(tmp_path, build_dir, study, out, *extra):
    return ["sweep", str(study), "--out", str(out), "--workers", "1", "--build",
            str(build_dir), *extra]


def test_an_empty_or_garbled_meta_file_does_not_stop_a_study(build_dir, tmp_path, capsys):
    # 6. A full disk left meta.json with 0 bytes, and every later run failed with a
    # JSONDecodeError traceback. Now it is written whole or not at all, and one that is
    # unreadable anyway is read from the row files' own metadata.
    study, out = _study_file(tmp_path), tmp_path / "out"
    assert main(_sweep(tmp_path, build_dir, study, out)) == 0
    for garbage in (b"", b"{not json", b"[1, 2]"):
        (out / "meta.json").write_bytes(garbage)
        assert main(_sweep(tmp_path, build_dir, study, out)) == 0, capsys.readouterr().err
        import json
        assert json.loads((out / "meta.json").read_text())["cases"] == 2
    capsys.readouterr()


def test_a_full_disk_during_a_study_is_one_line(build_dir, tmp_path, capsys, monkeypatch):
    import errno
    import os

    import pyarrow.parquet as pq

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pq, "write_table", full)
    line = one_line_error(capsys, _sweep(tmp_path, build_dir, _study_file(tmp_path),
                                         tmp_path / "out"))
    assert "No space left on device" in line and "the same command resumes" in line
    assert not list((tmp_path / "out" / "rows").glob(".*"))  # no temporary left


def test_two_sweeps_into_one_folder_are_refused(build_dir, tmp_path, capsys):
    # 8. Two sweeps into one --out both ran every case and wrote duplicate rows.
    from cosim.studies.sweep import _lock_study

    out = tmp_path / "out"
    out.mkdir()
    held = _lock_study(out)
    try:
        line = one_line_error(capsys, _sweep(tmp_path, build_dir, _study_file(tmp_path), out))
    finally:
        held.close()
    assert "another sweep is writing into this folder" in line
    assert not (out / "rows").exists()


def _plant_lock_link(folder: Path, name: str, target: Path, existing: bool) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if existing:
        target.write_bytes(b"keep me\n")
    (folder / name).symlink_to(target)


def _target_untouched(target: Path, existing: bool) -> None:
    if existing:
        assert target.read_bytes() == b"keep me\n"
    else:
        assert not target.exists() and not target.is_symlink()  # never created through it


@pytest.mark.parametrize("existing", [True, False], ids=["to-a-file", "dangling"])
def test_a_link_planted_at_the_study_lock_is_refused(build_dir, tmp_path, capsys, existing):
    # Issue 31: .study.lock was opened with open(..., "a+"), which follows a symbolic
    # link: a planted one made the sweep create or append to the file it points to.
    out, target = tmp_path / "out", tmp_path / "elsewhere"
    _plant_lock_link(out, ".study.lock", target, existing)
    before = target.stat() if existing else None
    line = one_line_error(capsys, _sweep(tmp_path, build_dir, _study_file(tmp_path), out))
    assert "cannot lock it (.study.lock is a symbolic link; remove it)" in line
    _target_untouched(target, existing)
    if before is not None:
        assert target.stat().st_mtime_ns == before.st_mtime_ns
    assert not (out / "rows").exists()


@pytest.mark.parametrize("existing", [True, False], ids=["to-a-file", "dangling"])
def test_a_link_planted_at_the_run_lock_is_refused(archives, tmp_path, capsys, existing):
    # The same for a run's .cosim.lock (cosim/outputs.py, output_lock): os.open with
    # O_CREAT but without O_NOFOLLOW created the file a dangling link named.
    out, target = tmp_path / "out", tmp_path / "elsewhere"
    _plant_lock_link(out / "dashpot", ".cosim.lock", target, existing)
    line = one_line_error(capsys, ["run", str(archives["dashpot"]), "--out", str(out),
                                   "--stop", "0.5", "--step", "1e-2"])
    assert ".cosim.lock is a symbolic link; remove it" in line
    _target_untouched(target, existing)
    assert sorted(p.name for p in (out / "dashpot").iterdir()) == [".cosim.lock"]


def test_the_lock_files_are_the_users_own(build_dir, archives, tmp_path, capsys):
    # created 0o600 (the umask may only take away): nobody else can hold them
    study_out, run_out = tmp_path / "study", tmp_path / "run"
    assert main(_sweep(tmp_path, build_dir, _study_file(tmp_path), study_out)) == 0
    assert main(["run", str(archives["dashpot"]), "--out", str(run_out), "--stop", "0.5",
                 "--step", "1e-2"]) == 0
    capsys.readouterr()
    for lock in (study_out / ".study.lock", run_out / "dashpot" / ".cosim.lock"):
        assert lock.stat().st_mode & 0o077 == 0, oct(lock.stat().st_mode)


@pytest.mark.parametrize("text,message", [
    ('variants = ["dashpot"]\nstep_size = 1e-300\nstop_time = 1e300',
     "steps, more than 1e+12 in one case"),
    ('variants = ["dashpot"]\n[points]\nkind = "random"\ncount = 1000000000',
     "more than 1000000 cases in one study"),
    ('variants = ["dashpot"]\n[points]\nkind = "grid"\nfork_height_in = '
     + str(list(range(180, 361)) * 6) + '\npayload_lb = ' + str(list(range(0, 3001)) * 1),
     "cases, more than 1000000 in one study"),
])
def test_a_study_too_big_is_refused_before_it_is_built(text, message, tmp_path, capsys):
    # 9. count = 1e9 tried to allocate 7.45 GiB; 1e300 / 1e-300 steps overflowed.
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    line = one_line_error(capsys, ["sweep", str(_study_file(tmp_path, text)), "--out",
                                   str(tmp_path / "out")])
    assert message in line
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 500_000  # kB


def test_a_garbled_row_file_is_one_line(build_dir, tmp_path, capsys):
    # 14. A garbage rows/part-*.parquet gave an ArrowInvalid traceback, a part without
    # case_id a KeyError.
    import pyarrow as pa
    import pyarrow.parquet as pq

    study, out = _study_file(tmp_path), tmp_path / "out"
    (out / "rows").mkdir(parents=True)
    bad = out / "rows" / "part-0-x.parquet"
    bad.write_bytes(b"PAR1 not really")
    line = one_line_error(capsys, _sweep(tmp_path, build_dir, study, out))
    assert "part-0-x.parquet: not a row file of a study" in line
    pq.write_table(pa.table({"variant": ["dashpot"]}), bad)
    line = one_line_error(capsys, _sweep(tmp_path, build_dir, study, out))
    assert "a row without a case_id" in line


def test_a_bad_scheduler_address_is_one_line(tmp_path, capsys):
    line = one_line_error(capsys, ["sweep", str(_study_file(tmp_path)), "--out",
                                   str(tmp_path / "out"), "--scheduler", "http://x"])
    assert "--scheduler http://x: cannot connect" in line


def test_a_case_that_kills_its_worker_is_an_error_row(tmp_path):
    # 7. A case that killed its worker (os._exit, a memory limit) aborted the study with
    # a KilledWorker traceback and no row; a rerun retried the same batch forever.
    import cloudpickle
    import dask
    import distributed  # noqa: F401  loads the distributed.* defaults into dask.config

    import deadly_task
    from cosim.studies.sweep import run_cases

    cloudpickle.register_pickle_by_value(deadly_task)
    cases = [deadly_task.Case(i) for i in range(6)]
    # dask's default: a task is retried on another worker after 3 deaths of its worker.
    # The poison is first a batch, then a single case, killing 4 workers each time; a case
    # queued beside it on a dying worker is blamed too (a CI run once gave [1, 2]), and
    # then each blamed case is tried alone, where only the poison dies
    assert dask.config.get("distributed.scheduler.allowed-failures") == 3
    result = run_cases(cases, deadly_task.run, {}, tmp_path / "out", workers=2,
                       batch_size=3, progress=False)
    errors = [r for r in result.rows if r["error"]]
    assert [r["n"] for r in errors] == [deadly_task.POISON]
    assert "its worker died while running it (KilledWorker" in errors[0]["error"]
    assert sorted(r["value"] for r in result.rows if not r["error"]) == [0, 1, 9, 16, 25]
    # the rerun finds every case done: the study ends
    again = run_cases(cases, deadly_task.run, {}, tmp_path / "out", workers=1, progress=False)
    assert again.ran == 0 and len(again.rows) == 6


def test_a_killed_scheduler_is_one_line(build_dir, tmp_path):
    # 7. A killed scheduler gave a 60-line FutureCancelledError traceback.
    import signal
    import time

    from test_sweep import _wait_for_file

    file = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host",
                                  "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(file)], **quiet)
    worker = None
    try:
        _wait_for_file(file, 60)
        import json
        address = json.loads(file.read_text())["address"]
        worker = subprocess.Popen([sys.executable, "-m", "dask", "worker", address,
                                   "--nthreads", "1", "--no-dashboard"], **quiet)
        # long enough that the study is still running when the scheduler dies: 61
        # cases of 3000 s at 10 ms (16 cases of 120 s ended within a second once the
        # cases reused their instances: the study was done before the kill)
        heights = ", ".join(str(h) for h in range(180, 361, 3))
        study = _study_file(tmp_path, SMALL_STUDY.replace("stop_time = 1.0", "stop_time = 3000.0")
                            .replace("[180, 360]", f"[{heights}]"))
        sweep = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", str(study), "--out",
                                  str(tmp_path / "out"), "--scheduler", address,
                                  "--batch-size", "1", "--build", str(build_dir)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while not list((tmp_path / "out" / "rows").glob("part-*.parquet")):
            assert time.monotonic() < deadline and sweep.poll() is None, "no case finished"
            time.sleep(0.2)
        scheduler.send_signal(signal.SIGKILL)
        _, err = sweep.communicate(timeout=120)
        assert sweep.returncode == 1, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert "dask: the cluster went away" in lines[0] and "the same command resumes" in lines[0]
    finally:
        for p in (worker, scheduler):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


# --- archives: the rest -------------------------------------------------------------
def test_a_zero_step_in_an_archive_is_refused(fmu_paths, tmp_path, capsys):
    archive = write_archive(tmp_path / "d.ssp", [load_variant("dashpot")],
                            fmu_paths["Dashpot"].parent, [])
    zero = rewrite(archive, tmp_path / "zero.ssp", {"SystemStructure.ssd": lambda d: d.replace(
        b'baseStepSize="0.001"', b'baseStepSize="0"')})
    line = one_line_error(capsys, ["run", str(zero), "--out", str(tmp_path / "out")])
    assert "baseStepSize = 0.0: must be > 0 s" in line


def test_a_huge_xml_member_is_refused_before_it_is_parsed(fmu_paths, tmp_path, capsys):
    # 14. An 846 KB archive holding a 400 MiB SSD of whitespace reached 915 MB before it
    # was refused.
    import resource

    archive = write_archive(tmp_path / "d.ssp", [load_variant("dashpot")],
                            fmu_paths["Dashpot"].parent, [])
    huge = rewrite(archive, tmp_path / "huge.ssp", {"SystemStructure.ssd": lambda d: d.replace(
        b"<ssd:System", b" " * (100 * 2**20) + b"<ssd:System", 1)})
    assert huge.stat().st_size < 2**20
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    line = one_line_error(capsys, ["run", str(huge), "--out", str(tmp_path / "out")])
    assert "more than the 32 MiB an XML document of an archive may have" in line
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # kB


def test_a_huge_set_is_echoed_short(capsys):
    try:
        main(["run", "--set", "x" * 100_000])
    except SystemExit:
        pass
    err = capsys.readouterr().err
    assert len(err) < 2000 and "(100000 characters)" in err


# --- identify -------------------------------------------------------------------------
@pytest.mark.parametrize("text,message", [
    ("time,deflection\n0,0.1\n", "1 data row(s); a free decay needs at least 16 samples"),
    ("time,deflection\n" + "".join(f"{i / 100},{(-1) ** i * 0.01}\n" for i in range(40))
     + "0.4,nan\n", "line 42: time or deflection is not finite (0.4, nan)"),
    ("time,deflection\n" + "".join(f"{i / 100},{(-1) ** i * 0.01}\n" for i in range(40))
     + "0.4,inf\n", "is not finite (0.4, inf)"),
    ("time,deflection\n0,0.1\n0.1,0.2,7\n" + "".join(f"{i},0\n" for i in range(1, 30)),
     "line 3: 3 fields, the header has 2"),
])
def test_identify_refuses_a_record_it_cannot_use_in_one_line(text, message, tmp_path, capsys):
    # 13. One data row gave an IndexError traceback; a NaN sample "no run of 3 decreasing
    # peaks"; a row with extra fields was accepted.
    record = tmp_path / "r.csv"
    record.write_text(text)
    line = one_line_error(capsys, ["identify", str(record)])
    assert message in line


def test_an_fmu_never_runs_the_hosts_physics_when_its_own_differs(fmu_paths, tmp_path):
    # 4. In a Python host that has imported mastsway (cosim, any fmpy script), an FMU used
    # the host's copy, never its own: an FMU of another build ran this host's physics.
    # Now it runs only where the copy in use is the same code as its own.
    import mastsway  # the host's copy, as cosim has it

    assert mastsway.__file__
    same = FmuComponent.load(fmu_paths["Dashpot"], "same")  # built from these sources
    same.close()
    changed = rewrite(fmu_paths["Dashpot"], tmp_path / "Dashpot.fmu", {
        "resources/mastsway/dashpot.py": lambda d: d + b"\n# another build\n"})
    with pytest.raises(CosimError, match="this FMU bundles its own mastsway") as info:
        FmuComponent.load(changed, "other")
    assert "which it would use instead" in str(info.value) and "\n" not in str(info.value)


# --- SSP parts this master does not apply are refused, not skipped ------------------
def _first_binding(root):
    from cosim.ssp import NS

    return root.find(".//ssd:ParameterBinding", NS)


def _add_mapping(root):
    from lxml import etree

    from cosim.ssp import NS

    mapping = etree.SubElement(_first_binding(root), f"{{{NS['ssd']}}}ParameterMapping")
    mapping.set("source", "resources/map.ssm")


@pytest.mark.parametrize("edit,message", [
    (_add_mapping, "has a ParameterMapping: parameter mappings are not supported"),
    (lambda r: _first_binding(r).set("prefix", "plant."), "has prefix=plant.: prefixes"),
    (lambda r: _first_binding(r).set("sourceBase", "component"),
     "has sourceBase=component: only SSD is supported"),
    (lambda r: _first_binding(r).set("type", "text/csv"), "has type=text/csv: only"),
], ids=["mapping", "prefix", "sourceBase", "type"])
def test_a_binding_part_the_master_would_not_apply_is_refused(fmu_paths, tmp_path, capsys,
                                                              edit, message):
    # A parameter mapping, a prefix or another source base changes which value reaches
    # which variable; running without them used to give a run the archive did not describe.
    from test_hostile_input import edit_ssd

    archive = write_archive(tmp_path / "d.ssp", [load_variant("dashpot")],
                            fmu_paths["Dashpot"].parent, [])
    edited = edit_ssd(archive, tmp_path / "e.ssp", edit)
    line = one_line_error(capsys, ["run", str(edited), "--out", str(tmp_path / "out")])
    assert message in line and "ParameterBinding" in line
