"""issue 15, a CLI that guides: negative option values, the FMUs' warnings on the terminal
and in --json, --version, progress only on a terminal, the ``mastsway`` console script."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

import mastsway
from cosim.__main__ import _joined_negatives

REPO = Path(__file__).resolve().parent.parent


def run_cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, timeout=600, **kwargs)


@pytest.mark.parametrize("argv, joined", [
    (["run", "--step", "-1e-3"], ["run", "--step=-1e-3"]),
    (["run", "--stop", "-5"], ["run", "--stop=-5"]),
    (["run", "--stop", "-.5"], ["run", "--stop=-.5"]),
    (["run", "--step=-1e-3"], ["run", "--step=-1e-3"]),
    (["identify", "r.csv", "--start", "-2.5E+1"], ["identify", "r.csv", "--start=-2.5E+1"]),
    (["run", "--json", "--stop", "3"], ["run", "--json", "--stop", "3"]),
])
def test_negative_values_are_joined_to_their_option(argv, joined):
    assert _joined_negatives(argv) == joined


@pytest.mark.parametrize("form", [["--step", "-1e-3"], ["--step=-1e-3"], ["--step", "-0.001"]])
def test_a_negative_step_is_one_line_about_the_value(build_dir, tmp_path, form):
    done = run_cli("run", *form, "--build", str(build_dir), "--out", str(tmp_path))
    assert done.returncode == 1
    assert done.stderr == "error: step_size = -0.001 s: must be > 0\n"
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_seed_sign_warning_reaches_the_terminal_and_json(build_dir, tmp_path):
    done = run_cli("run", "--variant", "dashpot", "--set", "controller.gain=-5000", "--step",
                   "1e-2", "--stop", "5", "--build", str(build_dir), "--out", str(tmp_path),
                   "--json")
    assert done.returncode == 0, done.stderr
    # the Dashpot FMU's fmi2Warning (fmu_src/dashpot/mastsway_dashpot.py), once, one line
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: controller: gain = -5000")
    assert "seed's sign" in lines[0]
    report = json.loads(done.stdout)  # stdout stays pure JSON (and no progress bar: piped)
    assert report["warnings"] == [lines[0].removeprefix("warning: ")]
    quiet = run_cli("run", "--variant", "dashpot", "--step", "1e-2", "--stop", "5", "--build",
                    str(build_dir), "--out", str(tmp_path), "--json")
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert json.loads(quiet.stdout)["warnings"] == []


def test_version():
    done = run_cli("--version")
    assert done.returncode == 0 and done.stdout.strip() == f"mastsway {mastsway.__version__}"


def test_console_script_after_pip_install_in_a_fresh_venv(tmp_path):
    """``pip install .`` puts a ``mastsway`` script that runs the installed package.

    The fresh venv reaches the dependencies (and pip, setuptools) through a ``.pth`` line
    naming this interpreter's site-packages, after its own: nothing is downloaded, and the
    package it imports is the one pip installed (checked below)."""
    import shutil
    import sysconfig
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    own = subprocess.run([str(python), "-c", "import sysconfig; "
                          "print(sysconfig.get_paths()['purelib'])"], capture_output=True,
                         text=True, check=True).stdout.strip()
    Path(own, "zz_deps.pth").write_text(
        f"import site; site.addsitedir({sysconfig.get_paths()['purelib']!r})\n")
    copy = tmp_path / "src"  # a copy, so that the install does not write into the worktree
    shutil.copytree(REPO, copy, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "results", "__pycache__", "*.egg-info"))
    done = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps",
                           "--disable-pip-version-check", str(copy)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    script = env_dir / "bin" / "mastsway"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    helped = subprocess.run([str(script), "--help"], capture_output=True, text=True,
                            cwd=tmp_path, env=env, timeout=120)
    assert helped.returncode == 0, helped.stderr
    assert helped.stdout.startswith("usage: mastsway") and "identify" in helped.stdout
    version = subprocess.run([str(script), "--version"], capture_output=True, text=True,
                             cwd=tmp_path, env=env, timeout=120)
    assert version.stdout.strip() == f"mastsway {mastsway.__version__}"
    where = subprocess.run([str(python), "-c", "import cosim; print(cosim.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path, env=env)
    assert str(env_dir) in where.stdout  # the installed copy, not the checkout


def _modules_with_a_command_line() -> list[str]:
    """Every cosim module that runs as ``python -m`` (it has a ``__main__`` block)."""
    root = Path(__file__).resolve().parent.parent
    found = []
    for path in sorted((root / "cosim").rglob("*.py")):
        if 'if __name__ == "__main__"' in path.read_text():
            parts = path.relative_to(root).with_suffix("").parts
            found.append(".".join(parts[:-1] if parts[-1] == "__main__" else parts))
    return found


@pytest.mark.parametrize("module", _modules_with_a_command_line())
def test_every_command_line_answers_help(module):
    # noise_floor_bound's --help died of a '%' in a help text (argparse formats them)
    done = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-500:]
    assert done.stdout.startswith("usage: ") and "Traceback" not in done.stderr
