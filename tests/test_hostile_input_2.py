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
                 "--out", str(tmp_path / "out")]) == 0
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
