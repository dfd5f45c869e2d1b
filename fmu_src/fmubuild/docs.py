"""Markdown tables of the FMU interfaces, for fmu_src/README.md.

``python -m fmubuild.docs`` prints them; ``python -m fmubuild.docs --write`` puts
them in place of the tables fmu_src/README.md holds (the k-th table is the k-th
interface of :func:`mastsway.interfaces.all_interfaces`); a test checks that
fmu_src/README.md holds exactly these tables, so the documentation cannot drift
from the FMUs.
"""

from __future__ import annotations

from mastsway.interfaces import FmuInterface, all_interfaces


def _start(value) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, int):
        return str(value)
    return f"{value:.6g}"


def variable_table(interface: FmuInterface) -> str:
    """One Markdown table: name, causality, type, unit, start, meaning."""
    lines = [
        "| name | causality | type | unit | start | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for v in interface.variables:
        unit = v.unit if v.type == "Real" else "-"
        lines.append(f"| `{v.name}` | {v.causality} | {v.type} | {unit} | {_start(v.start)} "
                     f"| {v.description} |")
    return "\n".join(lines)


def all_tables() -> str:
    """Every FMU's table under a heading with its model identifier."""
    parts = []
    for name, interface in all_interfaces().items():
        parts.append(f"#### `{name}.fmu`\n\n{interface.description}.\n\n{variable_table(interface)}")
    return "\n\n".join(parts)


def write_readme(path) -> int:
    """Replace the variable tables of the README at ``path``, in order; how many."""
    from pathlib import Path

    path = Path(path)
    tables = [variable_table(i) for i in all_interfaces().values()]
    lines, out, i = path.read_text().split("\n"), [], 0
    while i < len(lines):
        if lines[i].startswith("| name | causality"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            if not tables:
                raise SystemExit(f"{path}: more variable tables than FMUs")
            out.append(tables.pop(0))
            i = j
        else:
            out.append(lines[i])
            i += 1
    if tables:
        raise SystemExit(f"{path}: {len(tables)} FMU(s) without a variable table")
    path.write_text("\n".join(out))
    return len(all_interfaces())


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["--write"]:
        from pathlib import Path

        readme = Path(__file__).resolve().parent.parent / "README.md"
        print(f"wrote {write_readme(readme)} tables into {readme}")
    else:
        print(all_tables())
