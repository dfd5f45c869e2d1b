"""Markdown tables of the FMU interfaces, for fmu_src/README.md.

``python -m fmubuild.docs`` prints them; a test checks that fmu_src/README.md holds
exactly these tables, so the documentation cannot drift from the FMUs.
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


if __name__ == "__main__":
    print(all_tables())
