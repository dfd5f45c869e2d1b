"""Building the master's C step loop (``step_loop.c``) when the package is installed.

The step loop is compiled once, by the package's install (``pip install``,
``pip install -e``; ``make build`` runs that install), never when a run starts:
:mod:`cosim.step_loop` only loads what this module wrote and checked. The
compiler is Zig's C compiler from the ``ziglang`` package, which the build
takes from PyPI like any other build requirement (``pyproject.toml``'s
``[build-system]``), so a machine without a C compiler gets the loop too.

Two files are written into the package folder, beside ``step_loop.c``:

``_step_loop.so``
    The library (glibc 2.17 or newer, x86-64 Linux; no libpython needed).
``_step_loop.json``
    What the loader checks before it loads the library: the SHA-256 and size
    of the library as written, and the SHA-256 of the source it was built
    from (a source edited since is a stale build, refused, not run).

Both are written under fresh temporary names and renamed into place, so a
library is whole or absent. This module uses the standard library only: the
build runs it before numpy or any of the package's dependencies exist
(``setup.py`` loads it by path).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "step_loop.c"
LIBRARY_NAME = "_step_loop.so"
RECORD_NAME = "_step_loop.json"
#: Format of the record (bumped if its fields change).
RECORD_VERSION = 1
#: The oldest glibc the library runs with (manylinux2014's, as the FMUs' runtime).
GLIBC_BASELINE = "2.17"


def sha256_file(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def compiler_command() -> list[str]:
    """The command that runs Zig's C compiler for the glibc baseline.

    ``-P``: the folder the build runs in is not put on ``sys.path``, so a
    ``ziglang.py`` lying there cannot stand in for the compiler.
    """
    if importlib.util.find_spec("ziglang") is None:
        raise RuntimeError(
            "the ziglang package (Zig's C compiler) is not installed: it is a build "
            "requirement of mastsway (pip installs it with the package)"
        )
    return [
        sys.executable,
        "-P",
        "-m",
        "ziglang",
        "cc",
        "-target",
        f"x86_64-linux-gnu.{GLIBC_BASELINE}",
    ]


def _write_whole(target: Path, write) -> None:
    """Call ``write(handle)`` on a fresh exclusive temporary file, then rename it to ``target``."""
    fd, partial = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(partial, 0o644)
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)


def build(folder: str | Path = HERE, source: str | Path = SOURCE) -> Path:
    """Compile ``source`` into ``folder/_step_loop.so`` and record it; the library's path.

    Raises
    ------
    RuntimeError
        When the compiler is missing or the source does not compile (its
        message ends the install with the compiler's words).
    """
    folder, source = Path(folder), Path(source)
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / LIBRARY_NAME
    fd, partial = tempfile.mkstemp(prefix=f".{LIBRARY_NAME}.", suffix=".part", dir=folder)
    os.close(fd)
    try:
        command = [
            *compiler_command(),
            "-O2",
            "-std=c11",
            "-ffp-contract=off",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-shared",
            "-fPIC",
            "-fvisibility=hidden",
            str(source),
            "-o",
            partial,
        ]
        done = subprocess.run(
            command, check=False, capture_output=True, text=True, timeout=600, cwd=folder
        )
        if done.returncode != 0:
            words = " ".join(done.stderr.split())[:600]
            raise RuntimeError(f"compiling {source.name} failed: {words}")
        data = Path(partial).read_bytes()
        _write_whole(library, lambda handle: handle.write(data))
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    record = {
        "version": RECORD_VERSION,
        "library": LIBRARY_NAME,
        "sha256": sha256_file(library),
        "size": library.stat().st_size,
        "source_sha256": sha256_file(source),
    }
    text = json.dumps(record, indent=1).encode()
    _write_whole(folder / RECORD_NAME, lambda handle: handle.write(text))
    return library


def main(argv: list[str] | None = None) -> int:
    """``python -m cosim.step_loop_build [FOLDER]``: build into FOLDER (default: the package)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m cosim.step_loop_build",
        description="Build the master's C step loop (the install does it: pip install).",
    )
    parser.add_argument(
        "folder", nargs="?", type=Path, default=HERE, help="where to write it (default: cosim/)"
    )
    args = parser.parse_args(argv)
    try:
        path = build(args.folder)
    except (RuntimeError, OSError, subprocess.SubprocessError) as error:
        print(f"cosim.step_loop_build: {error}", file=sys.stderr)
        return 1
    print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
