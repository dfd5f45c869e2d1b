"""Hostile and broken files (issue 12): nothing escapes its folder, nothing is lost,
every error is one line.

Each case below was tried on the main branch before this work and wrote outside
its folder, loaded files from outside the archive, crashed, printed a traceback
or gave a wrong answer. Here each one either gives one line naming the problem
and a non-zero exit, leaves a named file byte-identical, or gives the right
answer. Archives are the project's own (cosim.ssp.write_archive), edited.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from lxml import etree

from cosim import archive
from cosim.__main__ import main
from cosim.fmu import CosimError, FmuComponent
from cosim.ssp import NS, load_system, write_archive
from cosim.variants import load_variant

REPO = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def ssps(build_dir, tmp_path_factory):
    """The dashpot and active proof-mass archives, written from the built FMUs."""
    out = tmp_path_factory.mktemp("ssps")
    return {name: write_archive(out / f"{name}.ssp", [load_variant(name)], build_dir)
            for name in ("dashpot", "pma_active")}


def rewrite(source: Path, target: Path, replace: dict | None = None,
            add: dict | None = None) -> Path:
    """Copy a zip, replacing members (name -> bytes, or a function of the old bytes)."""
    replace, add = replace or {}, add or {}
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename in replace:
                new = replace[info.filename]
                if new is None:
                    continue
                data = new(data) if callable(new) else new
            z.writestr(info.filename, data)
        for name, data in add.items():
            z.writestr(name, data)
    return target


def edit_ssd(source: Path, target: Path, edit, **kwargs) -> Path:
    """Copy an archive with ``edit(root)`` applied to its SystemStructure.ssd tree."""
    def change(data):
        root = etree.fromstring(data)
        edit(root)
        return etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    return rewrite(source, target, {"SystemStructure.ssd": change}, **kwargs)


def one_line_error(capsys, argv) -> str:
    """Run the command line in-process; it must fail with exactly one line."""
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code != 0 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def tree_snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def own_run_folders() -> list[str]:
    prefix = f"{archive.FOLDER_PREFIX}{os.getpid()}-"
    return sorted(n for n in os.listdir(tempfile.gettempdir()) if n.startswith(prefix))


SHORT = ["--stop", "0.5", "--step", "1e-2"]


# --------------------------------------------------------------------------- writing outside
@pytest.mark.parametrize("hostile", ["ABS", "../../x/ESCAPED", "a/../../../x/up"])
def test_system_name_cannot_write_outside_out(ssps, tmp_path, capsys, hostile):
    outside = tmp_path / "x"
    outside.mkdir()
    target = (tmp_path / "x" / "important") if hostile == "ABS" else None
    name = str(target) if target else hostile
    sentinel = {p: b"keep me\n" for p in ("important.csv", "important.png", "ESCAPED.csv",
                                           "up.csv")}
    for p, data in sentinel.items():
        (outside / p).write_bytes(data)
    evil = edit_ssd(ssps["dashpot"], tmp_path / "evil.ssp", lambda r: r.set("name", name))
    out = tmp_path / "a" / "b" / "results"
    assert main(["run", str(evil), "--out", str(out), *SHORT, "--figure"]) == 0
    capsys.readouterr()
    for p, data in sentinel.items():
        assert (outside / p).read_bytes() == data  # byte-identical
    # one run folder (named after the archive, cosim.run_outputs) holding the CSV and PNG
    (folder,) = out.iterdir()
    assert folder.name == "evil"
    written = sorted(p.name for p in folder.iterdir() if p.name != ".cosim.lock")
    assert len(written) == 2 and all("/" not in w and not w.startswith(".") for w in written)
    assert sorted(tree_snapshot(tmp_path)) == sorted(
        [f"x/{p}" for p in sentinel] + ["evil.ssp"]
        + [f"a/b/results/evil/{w}" for w in written] + ["a/b/results/evil/.cosim.lock"])


def test_very_long_system_name_is_shortened(ssps, tmp_path, capsys):
    # the run is named after the system (the variant), so lengthen that name too
    def lengthen(root):
        root.set("name", "n" * 5000)
        root.find("{http://ssp-standard.org/SSP1/SystemStructureDescription}System").set(
            "name", "n" * 5000)

    evil = edit_ssd(ssps["dashpot"], tmp_path / "long.ssp", lengthen)
    assert main(["run", str(evil), "--out", str(tmp_path / "out"), *SHORT, "--figure"]) == 0
    names = [p.name for p in (tmp_path / "out" / "long").iterdir()
             if p.suffix in (".csv", ".png")]
    assert sorted(names) == ["n" * 100 + ".csv", "n" * 100 + ".png"]
    capsys.readouterr()


def test_very_long_system_option_is_one_line(ssps, tmp_path, capsys):
    line = one_line_error(capsys, ["run", str(ssps["dashpot"]), "--system", "v" * 100000,
                                   "--out", str(tmp_path / "out")])
    assert "--system" in line and len(line) < 400


# --------------------------------------------------------------------------- reading outside
@pytest.mark.parametrize("kind", ["absolute", "parent", "uri"])
def test_component_source_outside_the_archive_is_refused(ssps, build_dir, tmp_path, capsys,
                                                         kind):
    source = {"absolute": str(build_dir / "Dashpot.fmu"), "parent": "../../x.fmu",
              "uri": (build_dir / "Dashpot.fmu").as_uri()}[kind]
    shutil.copy(build_dir / "Dashpot.fmu", tmp_path / "x.fmu")

    def edit(root):
        comp = root.find(".//ssd:Component[@name='controller']", NS)
        comp.set("source", source)
    evil = edit_ssd(ssps["dashpot"], tmp_path / "evil.ssp", edit)
    line = one_line_error(capsys, ["run", str(evil), "--out", str(tmp_path / "out"), *SHORT])
    assert "component controller" in line and source in line
    assert not (tmp_path / "out").exists()


def test_parameter_file_outside_the_archive_is_refused(ssps, tmp_path, capsys):
    with zipfile.ZipFile(ssps["dashpot"]) as z:
        ssv = z.read("resources/dashpot__seed_default__controller.ssv")
    (tmp_path / "outside.ssv").write_bytes(ssv.replace(b'name="gain"', b'name="gain"'))

    def edit(root):
        binding = root.find(".//ssd:Component[@name='controller']//ssd:ParameterBinding", NS)
        binding.set("source", "../outside.ssv")
    evil = edit_ssd(ssps["dashpot"], tmp_path / "evil.ssp", edit)
    line = one_line_error(capsys, ["run", str(evil), "--out", str(tmp_path / "out"), *SHORT])
    assert "../outside.ssv" in line and "outside the archive" in line


@pytest.mark.parametrize("system", ["../../x/evil", "/abs/evil", "sub/evil"])
def test_system_option_cannot_name_an_ssd_outside(ssps, tmp_path, capsys, system):
    (tmp_path / "x").mkdir()
    shutil.copy(ssps["dashpot"], tmp_path / "x" / "evil.ssd")
    line = one_line_error(capsys, ["run", str(ssps["dashpot"]), "--system", system,
                                   "--out", str(tmp_path / "out")])
    assert system in line


def test_member_names_that_leave_the_folder_are_refused(tmp_path):
    for bad in ("../evil.txt", "/etc/evil", "a/../../evil", "a\\..\\evil"):
        path = tmp_path / "bad.zip"
        with zipfile.ZipFile(path, "w") as z:
            z.writestr(zipfile.ZipInfo(bad), b"x")
        with pytest.raises(CosimError, match="member name"):
            archive.SafeArchive(path)


# --------------------------------------------------------------------------- extraction limits
def test_unused_members_are_not_extracted(ssps, tmp_path, capsys, monkeypatch):
    # 64 MiB of zeros (64 kB compressed) that the SSD never uses, under a 20 MiB limit.
    monkeypatch.setenv(archive.LIMIT_VARIABLE, "20")
    evil = rewrite(ssps["dashpot"], tmp_path / "big.ssp", add={"resources/zeros.bin":
                                                                 bytes(64 * 2**20)})
    assert evil.stat().st_size < 2 * 2**20
    loaded = load_system(evil)
    try:
        extracted = sum(p.stat().st_size for p in loaded.workdir.rglob("*") if p.is_file())
        assert extracted < 2 * 2**20  # the two FMUs only
    finally:
        loaded.close()
    assert own_run_folders() == []


def test_an_fmu_over_the_limit_is_refused_and_nothing_is_left(ssps, tmp_path, capsys,
                                                              monkeypatch, build_dir):
    monkeypatch.setenv(archive.LIMIT_VARIABLE, "20")
    fat = rewrite(build_dir / "Dashpot.fmu", tmp_path / "Dashpot.fmu",
                  add={"resources/zeros.bin": bytes(64 * 2**20)})
    evil = rewrite(ssps["dashpot"], tmp_path / "fat.ssp",
                   {"resources/Dashpot.fmu": fat.read_bytes()})
    line = one_line_error(capsys, ["run", str(evil), "--out", str(tmp_path / "out"), *SHORT])
    assert "over the limit of 20 MiB" in line and archive.LIMIT_VARIABLE in line
    assert own_run_folders() == []
    monkeypatch.setenv(archive.LIMIT_VARIABLE, "200")  # raised: it runs
    assert main(["run", str(evil), "--out", str(tmp_path / "out"), *SHORT]) == 0
    capsys.readouterr()


def test_a_member_lying_about_its_size_is_stopped(tmp_path):
    path = tmp_path / "liar.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("big.bin", bytes(4 * 2**20))
    data = bytearray(path.read_bytes())
    # declare 10 bytes in the central directory and the local header
    for sig, offset in ((b"PK\x01\x02", 24), (b"PK\x03\x04", 22)):
        i = data.find(sig)
        data[i + offset:i + offset + 4] = struct.pack("<I", 10)
    path.write_bytes(bytes(data))
    with archive.SafeArchive(path, limit=2**20) as z, pytest.raises(CosimError):
        z.read("big.bin")


def test_folders_of_killed_runs_are_removed_by_the_next_run(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = Path(tempfile.gettempdir()) / f"{archive.FOLDER_PREFIX}{dead.pid}-stale"
    (stale / "resources").mkdir(parents=True, exist_ok=True)
    (stale / "resources" / "big.bin").write_bytes(b"x" * 1000)
    mine = archive.run_folder("test")
    try:
        assert not stale.exists()
        assert mine.exists()
    finally:
        archive.remove_folder(mine)


# --------------------------------------------------------------------------- huge runs
@pytest.mark.parametrize("edit,args,value", [
    (lambda r: r.find("ssd:DefaultExperiment", NS).set("stopTime", "1e12"), [], "1e+12"),
    (None, ["--stop", "1e7"], "10000000.0"),
    (None, ["--step", "1e-9"], "1e-09"),
    (None, ["--stop", "1e300", "--step", "1e-300"], "1e+300"),
])
def test_huge_runs_are_refused_with_one_line(ssps, tmp_path, capsys, edit, args, value):
    ssp = ssps["dashpot"] if edit is None else edit_ssd(ssps["dashpot"], tmp_path / "e.ssp", edit)
    line = one_line_error(capsys, ["run", str(ssp), "--out", str(tmp_path / "out"), *args])
    assert value in line
    assert not (tmp_path / "out").exists()


def test_large_runs_record_to_disk_not_memory(build_dir, monkeypatch):
    # Above the memory limit the rows are a memmap of an unlinked file: same numbers.
    from cosim import master, recording
    system = load_variant("dashpot").system(build_dir)
    small = master.cosimulate(system, 1e-2, 5.0)
    monkeypatch.setattr(recording, "MEMORY_LIMIT", 0)
    large = master.cosimulate(system, 1e-2, 5.0)
    assert isinstance(large.columns["plant.deflection"].base, np.memmap) or isinstance(
        large.time, np.memmap)
    assert np.array_equal(small.time, large.time)
    assert np.array_equal(small["plant.deflection"], large["plant.deflection"])


# --------------------------------------------------------------------------- output folder
def test_out_that_is_a_file_is_refused_before_simulating(tmp_path, capsys, build_dir):
    target = tmp_path / "results"
    target.write_bytes(b"not a folder")
    started = time.perf_counter()
    # 3e6 steps would take many minutes if simulated first
    line = one_line_error(capsys, ["run", "--variant", "dashpot", "--stop", "3000",
                                   "--build", str(build_dir), "--out", str(target)])
    assert time.perf_counter() - started < 30
    assert "--out" in line and "not a folder" in line
    assert target.read_bytes() == b"not a folder"
    line = one_line_error(capsys, ["run", "--variant", "dashpot", "--stop", "3000",
                                   "--build", str(build_dir), "--out", str(target / "sub")])
    assert "is not a folder" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_out_is_refused_before_simulating(tmp_path, capsys, build_dir):
    target = tmp_path / "ro"
    target.mkdir()
    target.chmod(0o500)
    try:
        line = one_line_error(capsys, ["run", "--variant", "dashpot", "--stop", "3000",
                                       "--build", str(build_dir), "--out", str(target)])
        assert "not writable" in line
    finally:
        target.chmod(0o700)


def _default_sigint():
    # a test runner started in the background without job control ignores SIGINT, and a
    # child inherits that (Python then keeps it ignored): the run must see Ctrl-C
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run_cosim(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "cosim", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO,
                            preexec_fn=_default_sigint, **kwargs)


def _wait_for_part(out: Path, process, timeout=300.0) -> Path:
    """The temporary CSV of a running process, once it has some rows."""
    deadline = time.monotonic() + timeout
    pattern = re.compile(rf"^\.open_loop\.csv\.{process.pid}\.[a-z0-9_]+\.part\.csv$")
    while time.monotonic() < deadline:
        for p in out.iterdir():
            if pattern.match(p.name) and p.stat().st_size > 100_000:
                return p
        if process.poll() is not None:
            pytest.fail("the run ended before its CSV was being written")
        time.sleep(0.01)
    pytest.fail("no CSV being written")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL, signal.SIGTERM])
def test_interrupted_writing_keeps_the_previous_result(build_dir, tmp_path, sig):
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "cosim", "run", "--variant", "open_loop",
                           "--stop", "1", "--step", "1e-2", "--build", str(build_dir),
                           "--out", str(out)], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    before = tree_snapshot(out)
    # 30 000 rows: a fraction of a second of writing. The run is stopped (SIGSTOP) as soon as
    # its CSV is being written, so that the signal arrives while it writes however busy
    # the machine is; a stopped process gets SIGKILL at once, the others when continued.
    big = _run_cosim("run", "--variant", "open_loop", "--stop", "300", "--step", "1e-2",
                     "--build", str(build_dir), "--out", str(out), "--force")
    part = _wait_for_part(out / "open_loop", big)
    big.send_signal(signal.SIGSTOP)
    assert big.poll() is None and part.exists(), "the run finished before it was stopped"
    big.send_signal(sig)
    big.send_signal(signal.SIGCONT)
    _, err = big.communicate(timeout=120)
    assert big.returncode != 0
    if sig != signal.SIGKILL:
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert not part.exists()  # removed on the way out
    after = tree_snapshot(out)
    for name, data in before.items():
        if name != ".cosim.lock":
            assert after[name] == data, name  # previous CSV and PNG byte-identical
    finals = {n for n in after if not Path(n).name.startswith(".")}
    assert finals == {n for n in before if not Path(n).name.startswith(".")}
    # after SIGKILL the next run removes the dead process's partial file
    done = subprocess.run([sys.executable, "-m", "cosim", "run", "--variant", "open_loop",
                           "--stop", "1", "--step", "1e-2", "--build", str(build_dir),
                           "--out", str(out), "--force"], capture_output=True, text=True,
                          cwd=REPO)
    assert done.returncode == 0 and not part.exists()


def test_two_runs_into_one_folder_both_write_whole_files(build_dir, tmp_path):
    out = tmp_path / "out"
    args = ("run", "--variant", "open_loop", "--stop", "100", "--step", "1e-2", "--build",
            str(build_dir), "--out", str(out), "--force")
    first, second = _run_cosim(*args), _run_cosim(*args)
    results = [p.communicate(timeout=600) for p in (first, second)]
    assert first.returncode == 0 and second.returncode == 0, results
    text = (out / "open_loop" / "open_loop.csv").read_text()
    assert "\0" not in text
    rows = text.splitlines()[1:]  # the first line names the configuration
    assert len(rows) == 10002 and rows[-1].startswith("100.0,")
    assert {len(r.split(",")) for r in rows} == {len(rows[0].split(","))}
    assert [p.name for p in out.rglob("*") if p.name.endswith(".part.csv")] == []


# --------------------------------------------------------------------------- silent wrong results
def _edited_fmu(source: Path, target: Path, edit) -> Path:
    return rewrite(source, target, {"modelDescription.xml": lambda d: edit(d.decode()).encode()})


def test_duplicate_value_references_are_refused(fmu_paths, tmp_path):
    def edit(xml):
        vr = re.search(r'name="tip_velocity" valueReference="(\d+)"', xml).group(1)
        return re.sub(r'(name="deflection" valueReference=")\d+"', rf'\g<1>{vr}"', xml)
    bad = _edited_fmu(fmu_paths["LumpedPlant"], tmp_path / "LumpedPlant.fmu", edit)
    with pytest.raises(CosimError, match="'tip_velocity' and 'deflection' share Real "
                                         "valueReference"):
        FmuComponent.load(bad, "plant")
    assert own_run_folders() == []


def test_a_model_description_of_another_build_is_refused(fmu_paths, tmp_path):
    bad = _edited_fmu(fmu_paths["LumpedPlant"], tmp_path / "LumpedPlant.fmu",
                      lambda xml: re.sub(r'guid="[^"]*"',
                                         'guid="00000000-0000-0000-0000-000000000000"', xml))
    with pytest.raises(CosimError, match="GUID '00000000-0000-0000-0000-000000000000' does "
                                         "not match"):
        FmuComponent.load(bad, "plant")
    assert own_run_folders() == []


def test_an_unvalidated_algebraic_loop_is_refused_naming_it(ssps, tmp_path, capsys):
    # The actuator fed the carriage's acceleration instead of the tip's: the same kind of
    # loop (both depend on tip_force directly) but not the one validated against the
    # monolithic model, so it is refused.
    def edit(root):
        conn = root.find(".//ssd:Connection[@endElement='actuator']"
                         "[@endConnector='tip_acceleration']", NS)
        conn.set("startConnector", "carriage_acceleration")
    evil = edit_ssd(ssps["pma_active"], tmp_path / "loop.ssp", edit)
    line = one_line_error(capsys, ["run", str(evil), "--out", str(tmp_path / "out"), *SHORT])
    assert "algebraic loop of direct feedthrough" in line
    assert "plant.carriage_acceleration -> actuator.tip_acceleration" in line
    assert "actuator.tip_force -> plant.tip_force" in line


def test_the_validated_proof_mass_loop_still_runs(ssps, tmp_path, capsys):
    assert main(["run", str(ssps["pma_active"]), "--out", str(tmp_path / "out"), *SHORT]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("start,factor,message", [
    ("tip_velocity", "1.0000001", "factor 1.0000001 is not the conversion from m/s to m/s"),
    ("deflection", "2.0", "unit m (m^1) does not convert to m/s (m^1 s^-1)"),
    ("deflection", "1.0", "unit m (m^1) does not convert to m/s"),
])
def test_a_unit_mismatch_behind_a_factor_is_refused(ssps, tmp_path, capsys, start, factor,
                                                    message):
    def edit(root):
        conn = root.find(".//ssd:Connection[@endElement='controller']"
                         "[@endConnector='tip_velocity']", NS)
        conn.set("startConnector", start)
        for t in conn.findall("ssc:LinearTransformation", NS):
            conn.remove(t)
        etree.SubElement(conn, f"{{{NS['ssc']}}}LinearTransformation", factor=factor,
                         offset="0.0")
    evil = edit_ssd(ssps["dashpot"], tmp_path / "unit.ssp", edit)
    line = one_line_error(capsys, ["run", str(evil), "--out", str(tmp_path / "out"), *SHORT])
    assert message in line


def test_a_unit_conversion_that_is_right_is_accepted():
    from types import SimpleNamespace as NS_

    from cosim.checks import check_conversion

    def md(name, factor):
        return NS_(unitDefinitions=[NS_(name=name, baseUnit=NS_(kg=0, m=1, s=0, A=0, K=0,
                                                                mol=0, cd=0, rad=0,
                                                                factor=factor, offset=0.0))])
    mm, m = NS_(unit="mm", type="Real"), NS_(unit="m", type="Real")
    check_conversion("mm -> m", mm, md("mm", 1e-3), m, md("m", 1.0), 1e-3, 0.0)
    with pytest.raises(CosimError, match="factor 1.0 is not the conversion from mm to m"):
        check_conversion("mm -> m", mm, md("mm", 1e-3), m, md("m", 1.0), 1.0, 0.0)


@pytest.mark.parametrize("value", ["1e300", "-1e300", "11"])
def test_overflowing_parameter_values_are_refused(build_dir, tmp_path, capsys, value):
    line = one_line_error(capsys, ["run", "--variant", "open_loop", "--set",
                                   f"plant.initial_deflection={value}", *SHORT,
                                   "--build", str(build_dir), "--out", str(tmp_path / "out")])
    assert f"initial_deflection = {float(value)!r}" in line and "outside its range" in line


# --------------------------------------------------------------------------- crashes
def test_calls_after_close_are_clean_errors(fmu_paths):
    plant = FmuComponent.load(fmu_paths["LumpedPlant"], "plant")
    plant.initialize(0.0, 1.0)
    plant.close()
    with pytest.raises(CosimError, match="after close"):
        plant.get("deflection")
    with pytest.raises(CosimError, match="after close"):
        plant.do_step(0.0, 1e-3)


def test_setting_an_output_says_it_is_an_output(fmu_paths):
    with FmuComponent.load(fmu_paths["LumpedPlant"], "plant") as plant:
        with pytest.raises(CosimError, match="plant.deflection is an output"):
            plant.set("deflection", 1.0)
        plant.slave.setupExperiment(startTime=0.0)
        plant.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            plant.slave.setReal([plant.variable("deflection").valueReference], [1.0])
        assert any("deflection is an output" in r.message for r in plant.log)
        assert not any("NoneType" in r.message for r in plant.log)


@pytest.mark.parametrize("content", [None, b"", b"not a zip at all", b"PK\x03\x04 truncated",
                                     b"PK\x05\x06" + bytes(18)])
def test_list_of_a_missing_or_broken_archive_is_one_line(tmp_path, capsys, content):
    path = tmp_path / "broken.ssp"
    if content is not None:
        path.write_bytes(content)
    line = one_line_error(capsys, ["list", str(path)])
    assert "broken.ssp" in line


def _patch_member(path: Path, member: str, flags: int | None = None,
                  method: int | None = None, corrupt: bool = False) -> None:
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    local = info.header_offset
    name_len, extra_len = struct.unpack("<HH", data[local + 26:local + 30])
    start = local + 30 + name_len + extra_len
    if corrupt:
        for i in range(start + 100, start + 200):
            data[i] ^= 0x5A
    central = data.find(b"PK\x01\x02")
    while data[central + 46:central + 46 + len(member)] != member.encode():
        n, m, k = struct.unpack("<HHH", data[central + 28:central + 34])
        central += 46 + n + m + k
    for header, off in ((local, 6), (central, 8)):
        if flags is not None:
            data[header + off:header + off + 2] = struct.pack("<H", flags)
        if method is not None:
            data[header + off + 2:header + off + 4] = struct.pack("<H", method)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage,message", [
    ({"flags": 1}, "is encrypted"),
    ({"method": 99}, "compression method 99"),
    ({"corrupt": True}, "cannot be read"),
])
def test_run_on_damaged_members_is_one_line(ssps, tmp_path, capsys, damage, message):
    damaged = tmp_path / "damaged.ssp"
    shutil.copy(ssps["dashpot"], damaged)
    _patch_member(damaged, "resources/Dashpot.fmu", **damage)
    line = one_line_error(capsys, ["run", str(damaged), "--out", str(tmp_path / "out"), *SHORT])
    assert "resources/Dashpot.fmu" in line and message in line
    assert own_run_folders() == []


@pytest.mark.parametrize("binary", [None, b"\x7fELF garbage"])
def test_missing_or_bad_shared_library_is_one_line_and_leaves_nothing(fmu_paths, tmp_path,
                                                                      binary):
    bad = rewrite(fmu_paths["LumpedPlant"], tmp_path / "LumpedPlant.fmu",
                  {"binaries/linux64/LumpedPlant.so": binary})
    with pytest.raises(CosimError, match="cannot load its shared library") as info:
        FmuComponent.load(bad, "plant")
    assert "\n" not in str(info.value)
    assert own_run_folders() == []


def test_identify_field_over_128_kb_is_one_line(tmp_path, capsys):
    for content in ("time," + "x" * 200_000 + "\n0,1\n",
                    "time,deflection\n0,1\n0.1,\"" + "9" * 200_000 + "\n"):
        record = tmp_path / "wide.csv"
        record.write_text(content)
        line = one_line_error(capsys, ["identify", str(record)])
        assert "wide.csv" in line and len(line) < 400


def test_identify_json_is_valid_for_a_huge_record(tmp_path, capsys):
    t = np.arange(3000) * 1e-2
    y = 1e300 * 0.05 * np.exp(-0.0239 * 2 * np.pi * 0.5812 * t) * np.cos(2 * np.pi * 0.5812 * t)
    record = tmp_path / "huge.csv"
    record.write_text("time [s],plant.deflection [m]\n"
                      + "".join(f"{a!r},{b!r}\n" for a, b in zip(t, y)))
    code = main(["identify", str(record), "--json"])
    out = capsys.readouterr().out
    if code == 0:
        def no_constants(name):
            raise ValueError(f"not JSON: {name}")
        report = json.loads(out, parse_constant=no_constants)
        for path, reason in report.get("null", {}).items():
            assert reason in ("nan", "inf", "-inf")


def test_identify_json_turns_non_finite_numbers_into_null():
    from cosim.identify import as_json
    text = as_json({"methods": {"era": {"natural_frequency": float("nan"),
                                        "damping": float("inf")}}})
    report = json.loads(text, parse_constant=lambda name: pytest.fail(name))
    assert report["methods"]["era"] == {"natural_frequency": None, "damping": None}
    assert report["null"] == {"methods.era.natural_frequency": "nan",
                              "methods.era.damping": "inf"}


def test_identify_streams_and_decimates_long_records(tmp_path):
    from cosim.identify import decimated, read_record, run
    wn, zeta, h = 2 * np.pi * 0.5812, 0.0239, 1e-3
    t = np.arange(600_000) * h
    y = 0.05 * np.exp(-zeta * wn * t) * np.cos(wn * np.sqrt(1 - zeta**2) * t)
    record = tmp_path / "long.csv"
    with record.open("w") as f:
        f.write("time [s],plant.deflection [m]\n")
        np.savetxt(f, np.column_stack([t, y]), delimiter=",", fmt="%.12g")
    t2, y2, _ = read_record(record)
    assert np.allclose(t2, t, rtol=0, atol=1e-9) and np.allclose(y2, y, rtol=0, atol=1e-13)
    _, y_q, q = decimated(t2, y2)
    assert q == 3 and len(y_q) == 200_000
    best = run(record)["methods"]["least_squares"]
    # exact record: the fit recovers Table A2's seed values to 1e-5 relative
    assert best["natural_frequency"] == pytest.approx(0.5812, rel=1e-5)
    assert best["damping_ratio"] == pytest.approx(0.0239, rel=1e-5)


def test_a_full_disk_keeps_the_previous_result(build_dir, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    argv = ["run", "--variant", "open_loop", *SHORT, "--build", str(build_dir), "--out",
            str(out), "--force"]
    assert main(argv) == 0
    capsys.readouterr()
    before = tree_snapshot(out)
    from cosim.master import Result
    original = Result.write_csv

    def full(self, part, *args, **kwargs):
        original(self, part, *args, **kwargs)
        with open(part.path, "a") as f:
            f.write("0.5,1")  # half a row, then the disk is full
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(Result, "write_csv", full)
    line = one_line_error(capsys, argv)
    assert "No space left on device" in line and "previous files are kept" in line
    assert tree_snapshot(out) == before


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_a_library_swallowed_still_keeps_the_previous_files(tmp_path, sig):
    """A library with a bare ``except`` can swallow the exception a signal handler raises
    (the race behind a CI run where SIGTERM during writing ended with status 0): the
    files are still not put in place, and the exception comes again."""
    from cosim.archive import Terminated, install_signal_handlers
    from cosim.outputs import atomic_paths

    final = tmp_path / "result.csv"
    final.write_text("previous\n")
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
        install_signal_handlers()
        expected = KeyboardInterrupt if sig == signal.SIGINT else Terminated
        with pytest.raises(expected):
            with atomic_paths(final) as (part,):
                with part.open("w") as handle:
                    handle.write("new\n")
                try:  # what a careless library does
                    os.kill(os.getpid(), sig)
                    time.sleep(0.1)  # the handler runs here and its exception is lost
                except BaseException:  # noqa: BLE001
                    pass
        assert final.read_text() == "previous\n"
        assert not part.path.exists()
    finally:
        from cosim import archive

        archive._SIGNALLED.clear()  # this process goes on with other tests
        for s, handler in saved.items():
            signal.signal(s, handler)
