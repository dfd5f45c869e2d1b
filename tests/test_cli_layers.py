"""The command line only parses and dispatches; the work is in the layers below it.

``cosim/__main__.py`` turns the command line into arguments and calls one
function of the core (``cosim.api``, ``cosim.engines``, ``cosim.identify``), the
studies (``cosim.studies``) or the reports (``cosim.reports``) per command, and
prints what it returns. These tests read its source: no handler runs an FMU,
opens or writes a file, draws a figure or computes a metric itself, and no
layer below imports the command line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

COSIM = Path(__file__).resolve().parents[1] / "cosim"
CLI = COSIM / "__main__.py"

#: Names whose use is work, not parsing: running a variant, an archive or a study's
#: cases, writing results, drawing, the linear models, the metrics.
WORK = {
    "run_variant",
    "run_ssp",
    "run_cases",
    "simulate",
    "write_run",
    "write_csv",
    "atomic_paths",
    "atomic_file",
    "output_lock",
    "claim_run_folder",
    "linear_variant",
    "compute_metrics",
    "open",
    "savefig",
}


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def test_the_command_line_does_no_work_itself():
    used = {
        node.id if isinstance(node, ast.Name) else node.attr
        for node in ast.walk(_tree(CLI))
        if isinstance(node, (ast.Name, ast.Attribute))
    }
    imported = {
        alias.asname or alias.name
        for node in ast.walk(_tree(CLI))
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert not (used | imported) & WORK, sorted((used | imported) & WORK)
    plotting = sorted(n for n in used | imported if n.startswith("plot_"))
    assert not plotting, plotting


def test_the_command_line_imports_no_numerics_or_plotting():
    modules = set()
    for node in ast.walk(_tree(CLI)):
        if isinstance(node, ast.Import):
            modules |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            modules.add((node.module or "").split(".")[0])
    assert not modules & {"numpy", "scipy", "matplotlib", "control", "fmpy", "dask"}, modules


def test_each_handler_is_short():
    # parsing leftovers (options that go together) and one call: at most 40 lines
    handlers = {
        node.name: node.end_lineno - node.lineno + 1
        for node in _tree(CLI).body
        if isinstance(node, ast.FunctionDef) and node.name.startswith("_")
    }
    from cosim.__main__ import COMMANDS

    long = {f.__name__: handlers[f.__name__] for f in COMMANDS.values()
            if handlers[f.__name__] > 40}
    assert not long, long


@pytest.mark.parametrize(
    "module", sorted(p for p in COSIM.rglob("*.py") if p != CLI), ids=lambda p: p.name
)
def test_no_layer_below_imports_the_command_line(module):
    for node in ast.walk(_tree(module)):
        if isinstance(node, ast.ImportFrom):
            name = ("." * node.level) + (node.module or "")
            assert not name.endswith("__main__") and name != "cosim.__main__", (module, name)
