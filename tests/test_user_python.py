"""Our FMUs in a user's own Python, which has no ``mastsway`` of its own (issue 32, item 1).

In a venv with only fmpy, numpy and scipy, the first FMU ``fmpy.simulate_fmu``
ran worked, and then 5 of the other 9 failed in the same process ("No module
named mastsway.drive"): the first FMU's bundled ``mastsway`` stayed imported
from its temporary folder, which ``simulate_fmu`` had deleted, and later FMUs
could not import the submodules they needed. Inside the project's venv it did
not show, because the project's own mastsway is installed there.

The user's Python here is the venv's interpreter with ``-S`` (no site: the
editable install's finder is absent) and a folder holding links to numpy,
scipy, fmpy and what fmpy imports (attrs, lxml) on ``PYTHONPATH``; the test
checks that neither ``mastsway`` nor pythonfmu imports there. In it, every FMU
of the build runs through ``fmpy.simulate_fmu`` one after another, in forward
and reverse order; two different FMUs are instantiated at the same time from
extractions that are deleted while the other runs, and a third runs after; a
bundled mastsway that differs is still refused (``mastsway_fmi.check_bundled``,
and the bundle loader before it); ``sys.path`` is what it was, no folder of an
FMU left on it. Reference: the same script in the project's venv (its own
mastsway installed), which must give the same numbers bit for bit.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mastsway.interfaces import all_interfaces

SCRIPT = Path(__file__).parent / "hosts" / "user_python.py"
MODELS = list(all_interfaces())
#: What fmpy imports to simulate an FMU, besides numpy (scipy: the FMUs need it).
DISTRIBUTIONS = ("numpy", "scipy", "fmpy", "attrs", "attr", "lxml")


@pytest.fixture(scope="module")
def user_site(tmp_path_factory) -> Path:
    """A folder of links to the packages a user's venv with fmpy, numpy and scipy has."""
    folder = tmp_path_factory.mktemp("user-site")
    for name in DISTRIBUTIONS:
        spec = importlib.util.find_spec(name)
        assert spec is not None and spec.submodule_search_locations, name
        package = Path(next(iter(spec.submodule_search_locations)))
        for path in (package, package.with_name(name + ".libs")):  # wheels' shared libraries
            if path.exists():
                (folder / path.name).symlink_to(path)
    return folder


def _run(python: list[str], env: dict, tmp_path: Path, build_dir: Path, *scenarios,
         name: str) -> dict:
    out = tmp_path / f"{name}.json"
    done = subprocess.run([*python, str(SCRIPT), str(out), str(build_dir), *scenarios],
                          capture_output=True, text=True, env=env, timeout=900,
                          cwd=tmp_path, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


def _both(user_site, tmp_path, build_dir, *scenarios) -> tuple[dict, dict]:
    """(the user's Python's report, the project venv's) for the same scenarios."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    user = _run([sys.executable, "-S"], {**base, "PYTHONPATH": str(user_site)}, tmp_path,
                build_dir, *scenarios, name="user")
    ours = _run([sys.executable], base, tmp_path, build_dir, *scenarios, name="project")
    return user, ours


def _check(user: dict, ours: dict, expected: list[str]) -> None:
    assert user["imports"] == {"mastsway": False, "pythonfmu": False}  # a user's Python
    assert ours["imports"]["mastsway"]  # the project's own is installed there
    assert [name for name, _ in user["runs"]] == expected
    for (name, rows), (_, reference) in zip(user["runs"], ours["runs"]):
        assert rows == reference, name  # bit for bit (JSON floats round-trip)
        assert len(rows) > 1, name
    for report in (user, ours):
        assert report["path_after"] == report["path_before"]  # nothing left on sys.path


def test_every_fmu_runs_one_after_another_in_a_users_python(build_dir, user_site, tmp_path):
    # LumpedPlant first (the interfaces' order): it imports the fewest of mastsway's
    # modules (the failure: the TractionDrive's mastsway.drive, the observer's
    # mastsway.observer were then missing)
    assert MODELS[0] == "LumpedPlant" and len(MODELS) == 13
    forward, reverse = ",".join(MODELS), ",".join(reversed(MODELS))
    user, ours = _both(user_site, tmp_path, build_dir, f"simulate:{forward}",
                       f"simulate:{reverse}")
    _check(user, ours, MODELS + MODELS[::-1])


def test_two_fmus_at_once_survive_their_extractions_being_deleted(build_dir, user_site,
                                                                   tmp_path):
    user, ours = _both(user_site, tmp_path, build_dir,
                       "together:Operator,WheelEncoder,ProofMassActuator")
    _check(user, ours, ["Operator", "WheelEncoder", "ProofMassActuator"])


def test_a_changed_bundled_mastsway_is_still_refused_in_a_users_python(build_dir, user_site,
                                                                      tmp_path):
    user, _ = _both(user_site, tmp_path, build_dir, "simulate:LumpedPlant", "changed:Dashpot")
    assert "NOT REFUSED" not in user["refused"]
    errors = [line for line in user["refused"] if "this FMU bundles its own mastsway" in line]
    assert errors and "which it would use instead" in errors[0] and "\n" not in errors[0]


def test_the_bundle_loader_digests_as_check_bundled_does(tmp_path):
    # the loader records a digest that check_bundled compares with its own: one algorithm
    import mastsway_fmi
    from fmubuild import BUNDLE_LOADER, SRC

    spec = importlib.util.spec_from_file_location("_bundle_loader_under_test", BUNDLE_LOADER)
    loader = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loader)
    for path in (SRC / "mastsway", SRC / "mastsway_fmi", SRC / "operator" / "mastsway_operator.py"):
        assert loader.digest(str(path)) == mastsway_fmi._digest(str(path)), path
