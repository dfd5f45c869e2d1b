"""Shared fixtures: FMUs built fresh from the sources, once per test session.

Building into a temporary folder (about a second) means the tests always
check the current sources, whatever is in build/.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fmubuild import build_all

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def build_dir(tmp_path_factory) -> Path:
    """A folder holding every FMU, built from the current sources."""
    out = tmp_path_factory.mktemp("build")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def fmu_paths(build_dir) -> dict[str, Path]:
    """Model identifier -> built FMU path."""
    return {p.stem: p for p in sorted(build_dir.glob("*.fmu"))}
