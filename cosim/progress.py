"""Progress bars for the long commands: on a terminal only (stderr), quiet when piped."""

from __future__ import annotations

import sys


def progress(iterable, total: int | None = None, desc: str = ""):
    """``iterable`` wrapped in a tqdm bar on stderr when it is a terminal, else unchanged
    (logs and pipes stay clean)."""
    from tqdm import tqdm

    return tqdm(
        iterable, total=total, desc=desc, unit="run", leave=False, disable=not sys.stderr.isatty()
    )
