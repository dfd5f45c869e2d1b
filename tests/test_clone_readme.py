"""issue 15: README is true of a plain clone.

A clone of the committed HEAD in a temporary folder (no ``../shared`` beside it) runs
``make demo``; then every command of README's shell code blocks runs there and must exit 0
(``make test`` only is not run: it is this suite); and every path README names (backticked
``path/like/this``, markdown links and images) must exist in the clone after ``make demo``.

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

#: Commands of README that are not run, with the reason.
NOT_RUN = {"make test": "the test suite itself"}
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
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "MAKEFLAGS", "MFLAGS")}
    env["PATH"] = f"{clone / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    demo = subprocess.run(["make", "demo"], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=1800)
    return clone, env, demo


@pytest.mark.long
def test_make_demo_in_a_plain_clone(clone_after_demo):
    clone, _, demo = clone_after_demo
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    assert (clone / "results" / "open_loop.csv").exists()
    assert (clone / "results" / "deflection.png").exists()


@pytest.mark.long
def test_every_readme_command_runs_in_the_clone(clone_after_demo):
    clone, env, demo = clone_after_demo
    assert demo.returncode == 0
    commands = shell_commands((clone / "README.md").read_text())
    assert "make demo" in commands
    failed = []
    for command in commands:
        if command in NOT_RUN:
            print(f"not run: {command} ({NOT_RUN[command]})")
            continue
        done = subprocess.run(["bash", "-c", command], cwd=clone, env=env, capture_output=True,
                              text=True, timeout=1800)
        if done.returncode != 0:
            tail = " ".join((done.stderr or done.stdout).split())[-300:]
            failed.append(f"{command!r} -> exit {done.returncode}: {tail}")
    assert not failed, "README commands that fail in a plain clone:\n" + "\n".join(failed)


@pytest.mark.long
def test_every_path_readme_names_exists_in_the_clone(clone_after_demo):
    clone, _, _ = clone_after_demo
    readme = (clone / "README.md").read_text()
    top = {p.name for p in clone.iterdir()}
    missing = [p for p in named_paths(readme, top) if not exists(clone, p)]
    assert not missing, f"README names paths a plain clone does not have: {missing}"
