"""README is true of a plain clone.

A clone of the committed HEAD in a temporary folder (no ``../shared`` beside it) runs
``make demo``; then every command of the shell code blocks of README and of the READMEs
it links runs there, as written, with no virtual environment activated (the commands
name ``.venv/bin/python``), and must exit 0 (but for :data:`NOT_RUN`, each with its
reason, and :data:`SHORTENED`, run with narrowing options that say why); the table
README shows is what the clone's ``make demo`` prints; and every path README names
(backticked ``path/like/this``, markdown links and images) must exist in the clone after
``make demo``. The Python versions README states are those the project checks.

To keep the clone's ``make demo`` quick, its ``.venv`` is made beforehand as a fresh venv
that reaches this interpreter's installed packages through a ``.pth`` line; ``make demo``
then does everything else as for a user (``pip install -e .``, building the FMUs, running).
"""

from __future__ import annotations

import glob
import os
import re
import subprocess
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"

#: Commands of the READMEs that are not run, with the reason.
NOT_RUN = {
    "make test": "the test suite itself",
    "git clone --quiet --branch main . ../ci-clone && (cd ../ci-clone && CI=true bash .ci/run "
    "</dev/null)": "CI's script: it runs this suite",
    "dask scheduler --port 8786": "a cluster's own scheduler (SCHEDULER is yours): "
    "test_sweep.py runs a study on a real `dask scheduler` and two workers",
    "dask worker tcp://SCHEDULER:8786 --nthreads 1 --nworkers 4": "likewise",
    ".venv/bin/python -m cosim sweep cosim/studies/monte_carlo.toml --out results/mc "
    "--scheduler tcp://SCHEDULER:8786": "likewise",
    "git worktree add /tmp/base BASE": "sets up another checkout for bench_sweep's "
    "--baseline (test_engine_timing.py runs --baseline on another checkout)",
    "PY=$PWD/.venv/bin/python": "likewise",
    "(cd /tmp/base && PYTHONPATH=fmu_src:. $PY -m fmubuild --out build && PYTHONPATH=fmu_src:. "
    "$PY -m cosim.ssp --build build)": "likewise",
    ".venv/bin/python -m cosim.studies.bench_sweep --repeats 5 --skip-study --baseline "
    "/tmp/base": "likewise",
    ".venv/bin/python -m cosim.studies.bench_sweep --skip-engines --skip-study --setup-cases 30 "
    "--repeats 3 --monte-carlo-runs 1 --baseline /tmp/base": "likewise",
}
#: Long commands of the READMEs run with narrowing options (appended): command -> options.
#: Each is the same command on fewer points, designs or cases; its full run is the
#: benchmark or study script it documents (tests/README.md: speed targets are scripts).
SHORTENED = {
    ".venv/bin/python -m cosim benchmark --workers 2 --per-point --out results":
        ["--variants", "dashpot_scheduled", "--studies", "nominal",
         "--conditions", "h360in_load1500lb"],
    ".venv/bin/python -m cosim benchmark --workers 2 --out results":
        ["--variants", "dashpot_scheduled", "--studies", "nominal",
         "--conditions", "h360in_load1500lb"],
    ".venv/bin/python -m cosim.studies.observer_tuning --workers 2 --seeds 2 --out "
    "results/observer_tuning":
        ["--effort", "0.02", "--sway-noise", "0.04", "--conditions", "h360in_load1500lb"],
}
#: Languages of the fenced blocks whose lines are shell commands.
SHELL_BLOCKS = {"sh", "shell", "bash", "console"}


def shell_commands(markdown: str) -> list[str]:
    """The commands of the fenced shell blocks, in order.

    A leading ``$ `` prompt is dropped, ``\\``-continued lines are joined, a trailing
    ``# comment`` and blank lines are dropped, and ``[optional parts]`` of a usage line
    are left out (the command runs in its shortest form).

    >>> shell_commands("```sh\\n$ a --x 1 \\\\\\n  --y [--json]  # note\\n\\n```\\n```\\nno\\n```")
    ['a --x 1 --y']
    """
    commands, block, pending = [], None, ""
    for line in markdown.splitlines():
        fence = re.match(r"^\s*```+\s*([\w+-]*)", line)
        if fence:
            block = None if block is not None else fence.group(1).lower()
            continue
        if block not in SHELL_BLOCKS:
            continue
        text = re.sub(r"^\s*\$\s+", "", line)
        if pending:
            text = pending + " " + text.strip()
        if text.rstrip().endswith("\\"):
            pending = text.rstrip()[:-1].rstrip()
            continue
        pending = ""
        text = re.sub(r"(^|\s)#.*$", "", text)  # comment (a '#' after a blank)
        while re.search(r"\[[^\[\]]*\]", text):
            text = re.sub(r"\s*\[[^\[\]]*\]", "", text)
        text = " ".join(text.split())
        if text:
            commands.append(text)
    return commands


#: A backticked name is a path when it has a '/' and ends in one of these, or starts with
#: a top-level entry of the repository, or with '../' (outside the clone: always missing).
EXTENSIONS = (".md", ".py", ".toml", ".csv", ".png", ".svg", ".ssp", ".ssd", ".ssv", ".fmu",
              ".c", ".h", ".txt", ".json", ".xml", ".cfg", ".sh", ".yml", ".yaml")


def named_paths(markdown: str, top_level: set[str]) -> list[str]:
    """Paths README names: markdown link and image targets (not URLs or anchors) and
    backticked path-like words.

    >>> named_paths("see [x](cosim/README_ssp.md#a), `fmu_src/x.py`, `m/s2`, [w](https://e)",
    ...             {"cosim", "fmu_src"})
    ['cosim/README_ssp.md', 'fmu_src/x.py']
    """
    found = []
    text = re.sub(r"```.*?```", "", markdown, flags=re.S)  # code blocks are commands
    for target in re.findall(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        found.append(target.split("#")[0])
    for word in re.findall(r"`([^`\s]+)`", text):
        word = word.rstrip(".,;:")
        if "/" not in word or "://" in word:
            continue
        first = word.split("/")[0]
        if word.startswith("../") or word.endswith(EXTENSIONS) or first in top_level:
            found.append(word)
    return list(dict.fromkeys(p for p in found if p))


def exists(clone: Path, path: str) -> bool:
    """``path`` (placeholders ``<x>``, ``{x}`` and ``*`` match any name) exists in the clone."""
    pattern = re.sub(r"<[^>]*>|\{[^}]*\}", "*", path)
    return bool(glob.glob(str(clone / pattern)))


@pytest.fixture(scope="module")
def clone_after_demo(tmp_path_factory):
    """(clone folder, environment, make demo's completed process)."""
    root = tmp_path_factory.mktemp("plain")
    clone = root / "mastsway"
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True)
    assert not (root / "shared").exists()
    venv.EnvBuilder(with_pip=False).create(clone / ".venv")
    python = clone / ".venv" / "bin" / "python"
    own = subprocess.run([str(python), "-c", "import sysconfig; "
                          "print(sysconfig.get_paths()['purelib'])"], capture_output=True,
                         text=True, check=True).stdout.strip()
    Path(own, "zz_deps.pth").write_text(
        f"import site; site.addsitedir({sysconfig.get_paths()['purelib']!r})\n")
    # no venv activated: .venv/bin is not on PATH; a command names .venv/bin/python
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "MAKEFLAGS", "MFLAGS")}
    demo = subprocess.run(["make", "demo"], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=1800)
    return clone, env, demo


@pytest.mark.long
def test_make_demo_in_a_plain_clone(clone_after_demo):
    clone, _, demo = clone_after_demo
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    assert (clone / "results" / "open_loop.csv").exists()
    assert (clone / "results" / "deflection.png").exists()


def linked_readmes(markdown: str) -> list[str]:
    """The Markdown files README links to (relative paths, anchors dropped).

    >>> linked_readmes("[a](cosim/README.md#x) [b](https://e/x.md) [c](LICENSE)")
    ['cosim/README.md']
    """
    found = re.findall(r"\]\(\s*<?([^)\s>#]+\.md)(?:#[^)]*)?>?\s*\)", markdown)
    return list(dict.fromkeys(f for f in found if "://" not in f))


@pytest.mark.long
def test_every_readme_command_runs_in_the_clone(clone_after_demo):
    clone, env, demo = clone_after_demo
    assert demo.returncode == 0
    readme = (clone / "README.md").read_text()
    commands = [("README.md", c) for c in shell_commands(readme)]
    assert ("README.md", "make demo") in commands
    for name in linked_readmes(readme):
        commands += [(name, c) for c in shell_commands((clone / name).read_text())]
    failed = []
    for where, command in commands:
        if command in NOT_RUN:
            print(f"not run: {command} ({NOT_RUN[command]})")
            continue
        ran = command + "".join(f" {a}" for a in SHORTENED.get(command, []))
        done = subprocess.run(["bash", "-c", ran], cwd=clone, env=env, capture_output=True,
                              text=True, timeout=1800)
        if done.returncode != 0:
            tail = " ".join((done.stderr or done.stdout).split())[-300:]
            failed.append(f"{where}: {ran!r} -> exit {done.returncode}: {tail}")
    assert not failed, "README commands that fail in a plain clone:\n" + "\n".join(failed)


def _table(text: str) -> list[str]:
    """The rows of the demo's table (from the header line to the first line that is not
    a variant's row), spaces folded."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("variant "))
    rows = []
    for line in lines[start:]:
        if rows and not re.match(r"^[a-z_]+\s+[-0-9.]", line) and not line.startswith(" "):
            break
        rows.append(" ".join(line.split()))
    return rows


@pytest.mark.long
def test_readmes_table_is_what_make_demo_prints(clone_after_demo):
    clone, _, demo = clone_after_demo
    readme = (clone / "README.md").read_text()
    block = readme[readme.index("```\nvariant "):]
    assert _table(block.split("```")[1]) == _table(demo.stdout)


def test_readme_states_the_python_versions_the_project_checks():
    """One statement: the project on CPython 3.11 to 3.13, its FMUs on 3.10 to 3.13; the
    numbers are those pyproject.toml, .ci/run and the FMU runtime check, and the ones
    the relocation test runs the FMUs in."""
    import tomllib

    text = " ".join(README.read_text().split())
    assert "Needs CPython 3.11, 3.12 or 3.13" in text
    assert "run in any CPython 3.10 to 3.13 that has numpy and scipy" in text
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["requires-python"] == ">=3.11"
    assert "sys.version_info < (3, 11)" in (REPO / ".ci" / "run").read_text()
    loader = (REPO / "fmu_src" / "fmi_runtime" / "python_loader.c").read_text()
    assert re.search(r"#define MIN_MINOR 10\b", loader)
    from test_relocation import VERSIONS

    assert set(VERSIONS) <= {"3.10", "3.11", "3.12", "3.13"}


@pytest.mark.long
def test_every_path_readme_names_exists_in_the_clone(clone_after_demo):
    clone, _, _ = clone_after_demo
    readme = (clone / "README.md").read_text()
    top = {p.name for p in clone.iterdir()}
    missing = [p for p in named_paths(readme, top) if not exists(clone, p)]
    assert not missing, f"README names paths a plain clone does not have: {missing}"
