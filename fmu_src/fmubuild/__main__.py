"""Command line: ``python -m fmubuild [--out build] [--no-validate]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import build_all


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmubuild", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("build"), help="output folder")
    parser.add_argument("--no-validate", action="store_true",
                        help="skip fmpy's validation of the built FMUs")
    args = parser.parse_args(argv)
    paths = build_all(args.out)
    status = 0
    for path in paths:
        problems = []
        if not args.no_validate:
            from fmpy.validation import validate_fmu
            problems = validate_fmu(str(path))
        print(f"built {path}" + ("" if not problems else f": {len(problems)} problem(s)"))
        for problem in problems:
            print(f"  {problem}", file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
