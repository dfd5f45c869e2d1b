"""Fuzzing the SSP reader and FMU loading with mutated archives (issue 12).

Hypothesis mutates one valid archive (the dashpot variant: three FMUs, their
parameter sets) 500 times in the long tier,
100 in the quick one: an attribute of an SSD, SSV or modelDescription
element set to a hostile value (paths that leave the archive, absolute paths,
URIs, huge, non-finite and non-numeric numbers, long and control-character
strings), an element removed or duplicated, bytes of a member flipped or cut,
a member renamed. Each mutated archive is loaded and, if it is accepted, run
for three steps. The property: every outcome is a run or a one-line
CosimError/ParameterError (never another exception, never a crash of the
process), and nothing is written outside the case's own folder or left in the
temporary directory. ``derandomize`` keeps the cases the same on every
run, so a failure is reproducible.
"""

from __future__ import annotations

import io
import os
import tempfile
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from lxml import etree

from cosim import archive
from cosim.fmu import CosimError
from cosim.master import cosimulate
from cosim.ssp import load_system, write_archive
from cosim.variants import load_variant
from mastsway.parameters import ParameterError

from tiers import sizes

HOSTILE_TEXT = st.sampled_from([
    "", " ", "../x", "../../../../tmp/evil", "/etc/passwd", "file:///etc/passwd",
    "http://example.com/x.fmu", "resources/../../x.fmu", "resources/Dashpot.fmu",
    "resources/dashpot__seed_default__plant.ssv", "C:\\evil", "a\x00b", "\n", "x" * 5000,
    "1e300", "-1e300", "1e-300", "nan", "inf", "-inf", "0", "-1", "1.0000001", "2",
    "18446744073709551616", "0x10", "true", "ü", "\u202e", "{}", "%s%n", "<", "&amp;"])
TARGETS = ["SystemStructure.ssd", "resources/dashpot__seed_default__plant.ssv",
           "resources/dashpot__seed_default__controller.ssv",
           "resources/Dashpot.fmu:modelDescription.xml",
           "resources/LumpedPlant.fmu:modelDescription.xml"]


class Members(dict):
    """An archive's members (name -> bytes), with a short repr for Hypothesis's reports."""

    def __repr__(self):
        return f"<{len(self)} members of the dashpot archive>"


@pytest.fixture(scope="module")
def base_archive(build_dir, tmp_path_factory) -> Members:
    path = write_archive(tmp_path_factory.mktemp("fuzz") / "dashpot.ssp",
                         [load_variant("dashpot")], build_dir)
    with zipfile.ZipFile(path) as z:
        return Members({name: z.read(name) for name in z.namelist()})


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buffer.getvalue()


def _mutate_xml(data: bytes, draw) -> bytes:
    root = etree.fromstring(data)
    elements = list(root.iter())
    element = elements[draw(st.integers(0, len(elements) - 1))]
    operation = draw(st.sampled_from(["set", "set", "set", "remove", "duplicate", "bytes"]))
    if operation == "set":
        names = list(element.attrib) or ["name"]
        name = draw(st.sampled_from(names + ["source", "name", "valueReference"]))
        element.set(name, draw(HOSTILE_TEXT).replace("\x00", "0"))
    elif operation == "remove" and element.getparent() is not None:
        element.getparent().remove(element)
    elif operation == "duplicate" and element.getparent() is not None:
        element.getparent().append(etree.fromstring(etree.tostring(element)))
    elif operation == "bytes":
        text = bytearray(etree.tostring(root))
        i = draw(st.integers(0, len(text) - 1))
        text[i] = draw(st.integers(0, 255))
        return bytes(text)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def _mutate(members: dict[str, bytes], draw) -> dict[str, bytes]:
    members = dict(members)
    kind = draw(st.sampled_from(["xml"] * 6 + ["flip", "cut", "rename"]))
    if kind == "xml":
        target = draw(st.sampled_from(TARGETS))
        outer, _, inner = target.partition(":")
        if inner:
            with zipfile.ZipFile(io.BytesIO(members[outer])) as z:
                fmu = {n: z.read(n) for n in z.namelist()}
            fmu[inner] = _mutate_xml(fmu[inner], draw)
            members[outer] = _zip(fmu)
        else:
            members[outer] = _mutate_xml(members[outer], draw)
        return members
    name = draw(st.sampled_from(sorted(members)))
    data = bytearray(members[name])
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
        members[name] = bytes(data)
    elif kind == "cut":
        members[name] = bytes(data[: draw(st.integers(0, len(data) - 1))])
    else:
        members[draw(HOSTILE_TEXT).replace("\x00", "0") or "x"] = members.pop(name)
    return members


def _files_under(folder: Path) -> set[str]:
    return {str(p) for p in folder.rglob("*")}


@pytest.mark.parametrize("examples", sizes(100, 500))
def test_mutated_archives_give_a_run_or_one_line(base_archive, examples):
    @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(data=st.data())
    def mutated(data):
        tmp_root = Path(tempfile.gettempdir())
        before_tmp = set(os.listdir(tmp_root))
        with tempfile.TemporaryDirectory(prefix="fuzz_case_") as case:
            case = Path(case)
            inner = case / "inside"
            inner.mkdir()
            path = inner / "case.ssp"
            path.write_bytes(_zip(_mutate(base_archive, data.draw)))
            outside_before = _files_under(case)
            try:
                loaded = load_system(path)
            except (CosimError, ParameterError) as error:
                assert "\n" not in str(error)
                event("refused when loading")
            else:
                try:
                    cosimulate(loaded.system, 1e-2, 3e-2)
                    event("ran")
                except (CosimError, ParameterError) as error:
                    assert "\n" not in str(error)
                    event("refused when running")
                finally:
                    loaded.close()
            assert _files_under(case) == outside_before  # nothing written next to the archive
        # this process's run folders only: other processes on the machine make their own
        mine = f"{archive.FOLDER_PREFIX}{os.getpid()}-"
        leftover = {n for n in set(os.listdir(tmp_root)) - before_tmp if n.startswith(mine)}
        assert leftover == set()

    mutated()
