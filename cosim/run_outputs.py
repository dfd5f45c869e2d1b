"""Where a ``cosim run`` writes, and what its files say about the run.

Every run writes into its own folder under ``--out``, named after what it ran
(:func:`run_folder_name`): the variant or the archive's stem, the variant SSD
and the parameter set if chosen, a plant other than the lumped one, and a
short hash of the ``--set`` overrides. Two runs of different configurations
therefore keep both results; the same configuration again is refused unless
``--force`` (:func:`claim_run_folder`). The CSV's first line and the figure's
title name the configuration (:func:`describe_run`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .fmu import CosimError
from .outputs import LOCK_NAME, safe_name


def overrides_hash(overrides: dict) -> str:
    """Six hex digits of SHA-1 over the sorted overrides ("" when there are none).

    >>> overrides_hash({})
    ''
    >>> overrides_hash({"a.b": 1, "c.d": 2.0}) == overrides_hash({"c.d": 2.0, "a.b": 1})
    True
    """
    if not overrides:
        return ""
    text = json.dumps(
        sorted((str(k), v if isinstance(v, str) else float(v)) for k, v in overrides.items())
    )
    return hashlib.sha1(text.encode()).hexdigest()[:6]


def run_folder_name(
    label: str,
    system: str | None = None,
    parameters: str | None = None,
    plant: str | None = None,
    overrides: dict | None = None,
) -> str:
    """``label[-system][-parameters][-plant]-[hash]``, safe as one folder name.

    >>> run_folder_name("dashpot_scheduled", parameters="h300in_load750lb")
    'dashpot_scheduled-h300in_load750lb'
    >>> run_folder_name("dashpot", overrides={"controller.gain": -5000})[:8]
    'dashpot-'
    """
    parts = [label, system, parameters, plant, overrides_hash(overrides or {})]
    return safe_name("-".join(p for p in parts if p))


def claim_run_folder(folder: Path, force: bool) -> Path:
    """Refuse (one line) a folder that already holds a result, unless ``force``.

    A result is a file under a final name; the temporary files a killed run
    left (:func:`cosim.outputs.remove_stale_parts`) are removed, not counted.
    """
    from .outputs import remove_stale_parts

    if folder.exists():
        if not folder.is_dir():
            raise CosimError(f"{folder}: exists and is not a folder")
        remove_stale_parts(folder)
        held = [p for p in folder.iterdir() if p.name != LOCK_NAME and not p.name.startswith(".")]
        if held and not force:
            raise CosimError(
                f"{folder}/ already holds a run of this configuration; "
                "--force replaces it (or choose another --out)"
            )
    return folder


def describe_run(
    label: str,
    parameters: str | None,
    overrides: dict,
    step: float | None,
    plant: str | None = None,
    kind: str = "variant",
    ran: str | None = None,
) -> str:
    """One line naming the configuration: version, variant, set, overrides, step, and
    what ran (``ran``: :func:`cosim.scenarios.what_ran`'s text, read back from the FMUs).

    >>> describe_run("dashpot", None, {"controller.gain": -5000}, 1e-3)[:25]
    'mastsway 0.1.0, variant d'
    """
    from mastsway import __version__

    shown = ", ".join(f"{k}={_value(v)}" for k, v in sorted(overrides.items())) or "none"
    text = f"mastsway {__version__}, {kind + ' ' if kind else ''}{label}"
    if parameters:
        text += f", set {parameters}"
    text += f", overrides {shown}, step {'the SSP' if step is None else f'{step:g} s'}"
    if plant and plant != "LumpedPlant":
        text += f", plant {plant}"
    if ran:
        text += f"; ran: {ran}"
    return text


def _value(value) -> str:
    if isinstance(value, str):
        return repr(value) if len(value) <= 30 else f"<text of {len(value)} characters>"
    return f"{value:g}"


def write_run(
    run, out: Path, manoeuvre, described: str | None = None, stops=None, figure: bool = True
):
    """``<out>/<name>.csv`` and, with ``figure``, ``.png`` of ``run``, renamed into
    place together (cosim.outputs); ``described`` (:func:`describe_run`) heads the
    CSV and the title.

    Without ``figure`` a figure an earlier run left under that name is removed, so
    that the folder never shows a figure of another run beside this CSV.

    Returns
    -------
    tuple of Path
        The CSV and the figure (None without ``figure``).
    """
    import dataclasses

    from .outputs import atomic_paths

    name = safe_name(run.name)
    csv_path, png_path = out / f"{name}.csv", out / f"{name}.png"
    if not figure:
        with atomic_paths(csv_path) as (csv_part,):
            run.result.write_csv(csv_part, comment=described)
        if png_path.is_symlink() or png_path.is_file():
            png_path.unlink()
        return csv_path, None
    with atomic_paths(csv_path, png_path) as (csv_part, png_part):
        run.result.write_csv(csv_part, comment=described)
        shown = dataclasses.replace(run, name=name[:60])  # a legend of 5000 characters collapses
        title = f"Mast deflection, {shown.name}"
        if described:
            import textwrap

            # what ran first (read back from the FMUs), wrapped to the figure's width
            asked, _, ran = described.partition("; ran: ")
            text = f"{ran} ({asked})" if ran else asked
            lines = textwrap.wrap(text, 120)
            title += "\n" + "\n".join(lines[:3]) + (" ..." if len(lines) > 3 else "")
        from .plotting import plot_deflection  # matplotlib only when a figure is drawn

        plot_deflection([shown], png_part, title=title, manoeuvre=manoeuvre, stops=stops)
    return csv_path, png_path
