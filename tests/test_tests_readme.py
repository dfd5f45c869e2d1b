"""tests/README.md's table of what each test file proves cannot fall behind.

Reference: the test files in ``tests/`` (``test_*.py``). Every one has exactly
one row (a row may name several files: their claims are one), no row appears
twice, and every file a row names exists.
"""

from __future__ import annotations

import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"


def table_rows(markdown: str) -> list[list[str]]:
    """The test files each row of the "What each file proves" table names, row by row.

    >>> table_rows("| test file | claim |\\n|---|---|\\n| `test_a.py`, `test_b.py` | x |\\n")
    [['test_a.py', 'test_b.py']]
    """
    rows = []
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 2 or cells[0] in ("test file", "") or \
                set(cells[0]) <= set("-: "):
            continue
        rows.append(re.findall(r"`(test_\w+\.py)`", cells[0]))
    return rows


def check(markdown: str, files: set[str]) -> list[str]:
    """What is wrong with the table against the test files (empty: nothing)."""
    rows = [r for r in table_rows(markdown) if r]
    problems = []
    named: dict[str, int] = {}
    for row in rows:
        for name in row:
            named[name] = named.get(name, 0) + 1
    problems += [f"{name}: no row in tests/README.md" for name in sorted(files - set(named))]
    problems += [f"{name}: in {n} rows of tests/README.md" for name, n in sorted(named.items())
                 if n > 1]
    problems += [f"{name}: named in tests/README.md but not a file in tests/"
                 for name in sorted(set(named) - files)]
    return problems


def test_every_test_file_has_exactly_one_row():
    files = {p.name for p in HERE.glob("test_*.py")}
    assert len(files) > 30
    problems = check(README.read_text(), files)
    assert not problems, "\n".join(problems)


def test_the_check_catches_a_missing_a_repeated_and_a_stale_row():
    table = ("| test file | claim |\n|---|---|\n| `test_a.py` | x |\n| `test_a.py` | x |\n"
             "| `test_gone.py` | y |\n")
    assert check(table, {"test_a.py", "test_new.py"}) == [
        "test_new.py: no row in tests/README.md", "test_a.py: in 2 rows of tests/README.md",
        "test_gone.py: named in tests/README.md but not a file in tests/"]
