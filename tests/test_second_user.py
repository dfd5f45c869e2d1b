"""What another local user can plant, and what the masters do with it.

Each test puts in place what a second account on the machine could: a file
or a symbolic link at a name the masters used to compute, a library in a
shared cache, a ``ziglang.py`` in the folder a command runs in, an FMU whose
library lies outside it. The answer must be: none of it runs or is written
through, and the run goes on (or stops in one line). The planted libraries'
constructors write a marker file; a marker that exists means code of the
other user ran as the victim. References: the markers and the victims' own
files, byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cosim import step_loop
from cosim.__main__ import main
from cosim.fmu import CosimError
from cosim.outputs import check_out_dir

from test_hostile_input import one_line_error
from test_hostile_input_2 import SMALL_STUDY, _with_identifier, evil_library  # noqa: F401

SHORT = ["--step", "1e-2", "--stop", "0.5"]
REPO = Path(__file__).resolve().parent.parent


def _cli(args, env=None, cwd=None):
    """``python -m cosim ARGS`` in a fresh process (the step loop not yet loaded)."""
    full = {**os.environ, **(env or {})}
    full["PYTHONPATH"] = str(REPO)  # the checkout's cosim, wherever the process runs
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, env=full, cwd=cwd, timeout=300)


def _loop_of_a_run(build_dir, setup: str = "", env=None, cwd=None):
    """A fresh process that runs the dashpot variant for 0.05 s and prints its loop."""
    code = (
        "import sys; from pathlib import Path\n"
        "from cosim import step_loop\n"
        f"{setup}\n"
        "from cosim.master import cosimulate\n"
        "from cosim.variants import load_variant\n"
        f"system = load_variant('dashpot').system(Path({str(build_dir)!r}))\n"
        "timings = {}\n"
        "result = cosimulate(system, 1e-3, 0.05, timings=timings)\n"
        "print(result.loop); print(timings['loop'])\n"
    )
    full = {**os.environ, **(env or {}), "PYTHONPATH": str(REPO)}
    full.pop("MASTSWAY_LOOP", None)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=full, cwd=cwd, timeout=300)


# --- the step loop: nothing compiled or loaded from a cache at run time ----------------
def _old_cache_name() -> str:
    """The name the step loop's run-time cache used (before it was built at install)."""
    key = hashlib.sha256(step_loop.SOURCE.read_bytes()).hexdigest()[:16]
    return f"step_loop-{key}.so"


def test_a_library_planted_in_the_shared_cache_never_runs(evil_library, build_dir, tmp_path):
    # 1. With the home cache unusable (a library of 50 bytes there that does not load),
    # the loop fell back to $TMPDIR/mastsway-cache/ and loaded a file already there
    # without any check: another user's library ran its constructor in `cosim run`.
    library, marker = evil_library
    home, tmp = tmp_path / "home", tmp_path / "tmp"
    (home / ".cache" / "mastsway").mkdir(parents=True)
    (home / ".cache" / "mastsway" / _old_cache_name()).write_bytes(b"\0" * 50)
    (tmp / "mastsway-cache").mkdir(parents=True)
    shutil.copy(library, tmp / "mastsway-cache" / _old_cache_name())
    env = {"HOME": str(home), "TMPDIR": str(tmp), "XDG_CACHE_HOME": ""}
    done = _cli(["run", "--variant", "dashpot", *SHORT, "--build", str(build_dir), "--out",
                 str(tmp_path / "out")], env=env)
    assert done.returncode == 0, done.stderr
    assert not marker.exists(), "a library from the shared temporary folder ran"
    ran = _loop_of_a_run(build_dir, env=env)
    assert ran.stdout.split("\n")[0] == "c", ran.stderr  # the install's library, checked


def test_no_compiler_runs_when_a_run_starts_even_with_a_ziglang_py_in_the_folder(
        build_dir, tmp_path):
    # 2. The loop was compiled at first use with `python -m ziglang` in the caller's
    # folder, which `-m` puts first on sys.path: a ziglang.py there ran. Now nothing is
    # compiled when a run starts, and the install's compiler runs with -P.
    marker = tmp_path / "ziglang_ran"
    (tmp_path / "ziglang.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    empty = tmp_path / "empty-cache"
    empty.mkdir()
    done = _cli(["run", "--variant", "dashpot", *SHORT, "--build", str(build_dir), "--out",
                 str(tmp_path / "out")], env={"MASTSWAY_CACHE": str(empty)}, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert not marker.exists(), "a ziglang.py in the working folder ran"
    assert list(empty.iterdir()) == []  # and no cache is written
    # the install's build, from that folder, does not run it either
    from cosim import step_loop_build

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        step_loop_build.build(tmp_path / "built")
    finally:
        os.chdir(cwd)
    assert not marker.exists(), "the build ran a ziglang.py of its working folder"
    assert step_loop.check_library(tmp_path / "built" / step_loop_build.LIBRARY_NAME,
                                   tmp_path / "built" / step_loop_build.RECORD_NAME) > 2


@pytest.mark.parametrize("size", [1500, 2100])
def test_a_truncated_library_is_refused_in_one_line_not_a_signal(build_dir, tmp_path, size):
    # 7. A truncated library in the cache (1500 or 2100 bytes) made every `cosim run` die
    # of SIGSEGV until the user found it. Now it fails the hash recorded at the build,
    # is not loaded, and the run takes the Python loop and says why.
    cache = tmp_path / "cache"  # the old cache, with such a library: no longer read
    cache.mkdir()
    (cache / _old_cache_name()).write_bytes(step_loop.LIBRARY.read_bytes()[:size])
    done = _cli(["run", "--variant", "dashpot", *SHORT, "--build", str(build_dir), "--out",
                 str(tmp_path / "out")], env={"MASTSWAY_CACHE": str(cache)})
    assert done.returncode == 0, (done.returncode, done.stderr)
    # the install's own library damaged the same way
    folder = tmp_path / "package"
    folder.mkdir()
    shutil.copy(step_loop.RECORD, folder / step_loop.RECORD.name)
    (folder / step_loop.LIBRARY.name).write_bytes(step_loop.LIBRARY.read_bytes()[:size])
    setup = (f"step_loop.LIBRARY = Path({str(folder / step_loop.LIBRARY.name)!r}); "
             f"step_loop.RECORD = Path({str(folder / step_loop.RECORD.name)!r})")
    ran = _loop_of_a_run(build_dir, setup)
    assert ran.returncode == 0, (ran.returncode, ran.stderr)
    loop, why = ran.stdout.splitlines()[:2]
    assert loop == "python"
    assert why.startswith("python (the C step loop is not available: ") and "damaged" in why
    assert f"{size} bytes" in why


def _library_copy(tmp_path) -> tuple[Path, Path]:
    folder = tmp_path / "lib"
    folder.mkdir(mode=0o755)
    library, record = folder / step_loop.LIBRARY.name, folder / step_loop.RECORD.name
    shutil.copy(step_loop.LIBRARY, library)
    shutil.copy(step_loop.RECORD, record)
    os.chmod(library, 0o644)
    os.chmod(record, 0o644)
    return library, record


def test_the_library_is_checked_before_it_is_loaded(tmp_path, monkeypatch):
    library, record = _library_copy(tmp_path)
    os.close(step_loop.check_library(library, record))  # as the install wrote it: accepted

    def refused(pattern):
        with pytest.raises(OSError, match=pattern) as info:
            step_loop.check_library(library, record)
        assert "\n" not in str(info.value)

    os.chmod(library, 0o666)  # another user could write it
    refused("writable by other users")
    os.chmod(library, 0o644)
    os.chmod(library.parent, 0o777)  # or its folder
    refused("can be written by another user")
    os.chmod(library.parent, 0o755)
    if os.geteuid() == 0:  # root can give the file away
        os.chown(library, 4242, -1)
        refused(r"belongs to another user \(uid 4242\)")
        os.chown(library, 0, -1)
    else:  # the file seen from another account (root's files are trusted by everyone)
        mine = os.geteuid()
        monkeypatch.setattr(os, "geteuid", lambda: mine + 4242)
        refused(f"belongs to another user \\(uid {mine}\\)")
        monkeypatch.undo()
    real = library.with_name("real.so")
    library.rename(real)
    library.symlink_to(real)  # a link is not followed
    refused("cannot be opened")
    library.unlink()
    real.rename(library)
    source = json.loads(record.read_text())
    record.write_text(json.dumps({**source, "source_sha256": "0" * 64}))
    refused("built from another step_loop.c")
    record.write_text("{not json")
    refused("is not a record of the build")
    record.unlink()
    refused("is not built: reinstall")


# --- the studies' FMU cache: the same loader as `cosim run` ---------------------------
def _study(tmp_path) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(SMALL_STUDY)
    return path


def test_sweep_refuses_an_fmu_whose_identifier_leads_outside(evil_library, fmu_paths,
                                                               tmp_path, capsys):
    # 3. `cosim sweep --build DIR` loaded an FMU whose modelIdentifier is an absolute path
    # (its library's constructor ran), which `cosim run` refuses: the sweep's cache took
    # another way into FmuComponent.load. Now both go through extract_fmu.
    library, marker = evil_library
    build = tmp_path / "build"
    shutil.copytree(fmu_paths["Dashpot"].parent, build)
    _with_identifier(fmu_paths["Dashpot"], build / "Dashpot.fmu",
                     str(library.with_suffix("")))
    line = one_line_error(capsys, ["sweep", str(_study(tmp_path)), "--out",
                                   str(tmp_path / "out"), "--workers", "1",
                                   "--build", str(build)])
    assert "is not a C identifier" in line
    assert not marker.exists(), "the library's constructor ran"


def test_the_sweep_cache_is_private_and_never_a_planted_folder(evil_library, fmu_paths,
                                                                tmp_path, monkeypatch):
    # 4. With --workers 1 the cache was $TMPDIR/mastsway-fmus-<pid>/<stem>-<hash of path,
    # time and size>, which anyone who can stat the FMU can compute, and a folder already
    # there was used as it was: a planted FMU binary ran. Now each extraction is a new
    # folder with a random name, only the user's.
    import tempfile

    from cosim.studies import sweep

    library, marker = evil_library
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    build = tmp_path / "build"
    shutil.copytree(fmu_paths["Dashpot"].parent, build)
    for fmu in build.glob("*.fmu"):  # what the old cache would have used, planted
        path, stat = fmu.resolve(), fmu.stat()
        tag = hashlib.sha256(f"{path}{stat.st_mtime_ns}{stat.st_size}".encode()).hexdigest()
        planted = tmp / f"mastsway-fmus-{os.getpid()}" / f"{path.stem}-{tag[:12]}"
        (planted / "binaries" / "linux64").mkdir(parents=True)
        import zipfile

        with zipfile.ZipFile(fmu) as z:
            (planted / "modelDescription.xml").write_bytes(z.read("modelDescription.xml"))
        shutil.copy(library, planted / "binaries" / "linux64" / f"{path.stem}.so")
    result = sweep.run_study(_study(tmp_path), tmp_path / "out", workers=1, build_dir=build,
                             progress=False)[1]
    assert not result.errors, result.errors[0]["error"]
    assert not marker.exists(), "a planted FMU folder was used"
    sweep.use_fmu_cache(build)  # the folders the cache uses: private, random names
    try:
        folders = [folder for _, _, folder in sweep._CACHE.values()]
        assert len(folders) == len(list(build.glob("*.fmu")))
        for folder in folders:
            assert folder.parent == tmp and folder.name.startswith("mastsway-run-")
            assert os.stat(folder).st_mode & 0o077 == 0
    finally:
        sweep.clear_fmu_cache()


def test_the_sweep_cache_has_the_extraction_budget(fmu_paths, tmp_path, capsys, monkeypatch):
    # 6. The sweep's cache extracted an FMU in full whatever its size (a 1.2 MB FMU with a
    # 700 MiB member); `cosim run` refuses it. Here the budget is lowered to 4 MiB (the
    # FMUs extracted before the Dashpot's, in name order, take about 1.4 MiB, the
    # Dashpot's own 0.7) and one FMU holds a member of 5 MiB of zeros (a few kB
    # compressed): that member is the one refused.
    from test_hostile_input import rewrite

    build = tmp_path / "build"
    shutil.copytree(fmu_paths["Dashpot"].parent, build)
    rewrite(fmu_paths["Dashpot"], build / "Dashpot.fmu",
            add={"resources/padding.bin": b"\0" * (5 * 2**20)})
    monkeypatch.setenv("MASTSWAY_MAX_EXTRACT_MB", "4")
    line = one_line_error(capsys, ["sweep", str(_study(tmp_path)), "--out",
                                   str(tmp_path / "out"), "--workers", "1",
                                   "--build", str(build)])
    assert "over the limit of 4 MiB" in line and "padding.bin" in line


# --- files the masters write: never through a planted link ----------------------------
def _victim(tmp_path) -> Path:
    victim = tmp_path / "victim.txt"
    victim.write_text("the victim's own file\n")
    return victim


def test_export_never_writes_through_a_link_at_its_temporary_name(build_dir, tmp_path,
                                                                   capsys):
    # 5a. `cosim export` wrote .<name>.ssp.<pid>.part: a link planted there made it
    # overwrite the victim's file with the zip, and the exported .ssp became the link.
    victim = _victim(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / f".mine.ssp.{os.getpid()}.part").symlink_to(victim)
    argv = ["export", "--variant", "dashpot", "--build", str(build_dir), "--out",
            str(out / "mine.ssp")]
    assert main(argv) == 0, capsys.readouterr().err
    assert victim.read_text() == "the victim's own file\n"
    assert (out / "mine.ssp").is_file() and not (out / "mine.ssp").is_symlink()


def test_the_writability_probe_opens_no_planted_name(tmp_path):
    # 5b. `cosim run` probed --out with .cosim-probe.<pid>, truncating a file linked there.
    victim = _victim(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / f".cosim-probe.{os.getpid()}").symlink_to(victim)
    check_out_dir(out)
    assert victim.read_text() == "the victim's own file\n"


def test_study_metadata_is_never_written_through_a_link(tmp_path):
    # 5c. The sweep wrote meta.json through .meta.json.<pid>.tmp, following a link there.
    from cosim.studies.sweep import write_json

    victim = _victim(tmp_path)
    (tmp_path / f".meta.json.{os.getpid()}.tmp").symlink_to(victim)
    write_json(tmp_path / "meta.json", {"cases": 1})
    assert victim.read_text() == "the victim's own file\n"
    assert json.loads((tmp_path / "meta.json").read_text()) == {"cases": 1}


def test_a_final_name_that_is_a_link_is_replaced_not_followed(tmp_path):
    # the final file itself planted as a link: the atomic rename replaces the link
    from cosim.outputs import write_atomic

    victim = _victim(tmp_path)
    (tmp_path / "study.toml").symlink_to(victim)
    write_atomic(tmp_path / "study.toml", "mine\n")
    assert victim.read_text() == "the victim's own file\n"
    assert not (tmp_path / "study.toml").is_symlink()


def test_a_temporary_swapped_while_written_is_never_written_through_or_renamed(tmp_path):
    # someone who can write the folder replaces the temporary by a link, or by another
    # file, between its creation and the rename: the part is written through the
    # descriptor made with O_EXCL, and a name that is no longer that file is refused
    from cosim.outputs import atomic_paths

    victim = _victim(tmp_path)
    for swap in ("link", "file"):
        with pytest.raises(CosimError, match="replaced while it was written") as info:
            with atomic_paths(tmp_path / "result.csv") as (part,):
                part.path.unlink()
                if swap == "link":
                    part.path.symlink_to(victim)
                else:
                    part.path.write_text("another file\n")
                with part.open("w") as handle:
                    handle.write("mine\n")
        assert "\n" not in str(info.value)
        assert victim.read_text() == "the victim's own file\n"
        assert not (tmp_path / "result.csv").exists()


def test_the_output_lock_is_never_a_planted_link(tmp_path):
    # 5d. .cosim.lock was opened without O_NOFOLLOW: a link there was followed (and its
    # target made).
    from cosim.outputs import output_lock

    out = tmp_path / "out"
    out.mkdir()
    (out / ".cosim.lock").symlink_to(tmp_path / "made-by-the-lock")
    with pytest.raises(CosimError, match="is a symbolic link") as info:
        with output_lock(out):
            pass
    assert "\n" not in str(info.value)
    assert not (tmp_path / "made-by-the-lock").exists()
