"""Summary table and figures of a study (:mod:`cosim.studies.study`, rows of
:func:`cosim.studies.sweep.run_cases`).

Residual: free-vibration amplitude at release + 2 s in % of the braking
deflection a / w_n^2; settling: s from release into the 5 % band for good
(``inf``: not by the end of the run); :mod:`cosim.metrics` defines both.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RESIDUAL = "residual_percent_of_braking"
SETTLING = "settling_time"
#: Input columns that are not swept axes.
_FIXED = {"case_id", "variant", "plant", "point", "error", "wall_time", "worker"}


def _ok(rows):
    return [r for r in rows if not r.get("error")]


def _has(row, key) -> bool:
    value = row.get(key)
    return value is not None and not math.isnan(value)


def describe(row: dict, swept: tuple[str, ...] = ()) -> str:
    """Where a case is: the point (h in, load lb, or its Table A2 name) and its swept values."""
    from mastsway.units import kg_to_lb, m_to_in

    where = row["point"] or (
        f"h {m_to_in(row['fork_height']):.0f} in, {kg_to_lb(row['payload_mass']):.0f} lb"
    )
    parts = [where] + [f"{k} {_value(row[k])}" for k in swept if row.get(k) is not None]
    return ", ".join(parts)


def _value(value) -> str:
    """A swept value: text as it is, a whole number in full (a noise seed), else 4 digits."""
    if isinstance(value, str):
        return value
    if float(value).is_integer() and abs(value) < 2**53:
        return str(int(value))
    return format(value, ".4g")


def _fmt(value, digits=3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if math.isinf(value):
        return "> run"
    return f"{value:.{digits}g}"


def _groups(rows):
    out: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        out.setdefault((r["variant"], r["plant"]), []).append(r)
    return out


def _finite(values):
    return [v for v in values if v is not None and not math.isnan(v)]


def summary_table(rows: list[dict], swept: tuple[str, ...] = ()) -> str:
    """Per variant and plant: cases, errors, residual and settling (worst, 95 %, median)."""
    lines = [
        "residual: % of a/w^2 at release + 2 s; settling: s from release into 5% of "
        "a/w^2 ('> run': not settled by the end)",
        f"{'variant':<22} {'plant':<15} {'cases':>6} {'errors':>6} "
        f"{'residual worst':>14} {'95%':>8} {'median':>8} "
        f"{'settling worst':>14} {'95%':>6} {'median':>6} {'unsettled':>9}",
    ]
    for (variant, plant), mine in _groups(rows).items():
        ok = _ok(mine)
        res = _finite([r.get(RESIDUAL) for r in ok])
        st = _finite([r.get(SETTLING) for r in ok])

        def q(values, p):
            if not values:
                return None
            ordered = sorted(values)
            position = (len(ordered) - 1) * p / 100.0
            if math.isinf(ordered[math.ceil(position)]):
                return math.inf  # at or past a case not settled (numpy would give nan)
            return float(np.percentile(ordered, p))

        lines.append(
            f"{variant:<22} {plant:<15} {len(mine):>6} {len(mine) - len(ok):>6} "
            f"{_fmt(max(res, default=None)):>14} {_fmt(q(res, 95)):>8} {_fmt(q(res, 50)):>8} "
            f"{_fmt(max(st, default=None)):>14} {_fmt(q(st, 95)):>6} {_fmt(q(st, 50)):>6} "
            f"{sum(math.isinf(v) for v in st):>9}"
        )
    return "\n".join(lines)


def worst_cases(rows: list[dict], swept: tuple[str, ...] = (), count: int = 5) -> str:
    """The ``count`` worst cases by residual and by settling, named; then the errors."""
    ok = _ok(rows)
    lines = []
    for key, label, unit in ((RESIDUAL, "residual", "% of a/w^2"), (SETTLING, "settling", "s")):
        ranked = sorted((r for r in ok if _has(r, key)), key=lambda r: r[key], reverse=True)[:count]
        lines.append(f"worst {label} ({unit}):")
        lines += [
            f"  {_fmt(r[key]):>7}  {r['variant']} ({r['plant']}) at {describe(r, swept)}"
            for r in ranked
        ]
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines.append(
            f"{len(failed)} case(s) failed; first: {describe(failed[0], swept)}: "
            f"{failed[0]['error']}"
        )
    return "\n".join(lines)


def axes_of(rows: list[dict], swept: tuple[str, ...]) -> list[str]:
    """The axes that vary over the rows: fork height, load, then the swept keys."""
    out = []
    for key in ("fork_height", "payload_mass") + tuple(swept):
        values = {r.get(key) for r in rows if r.get(key) is not None}
        if len(values) > 1:
            out.append(key)
    return out


def _axis(key: str):
    """(label, scale) for plotting an axis in the units engineers read."""
    from mastsway.units import kg_to_lb, m_to_in

    if key in ("fork_height", "design_fork_height"):
        return key.replace("_", " ") + " [in]", m_to_in(1.0)
    if key in ("payload_mass", "design_payload"):
        return ("design load" if key.startswith("design") else "load") + " [lb]", kg_to_lb(1.0)
    if key == "drive_lag":
        return "drive lag [ms]", 1e3
    if key.endswith("frequency_error"):
        return f"{key} [%]", 100.0
    if key.endswith("time_constant"):
        return f"{key} [ms]", 1e3
    return key, 1.0


def plot_axes(rows: list[dict], swept: tuple[str, ...], path: Path, title: str) -> Path | None:
    """Residual (log) and settling of every case against every axis that varies.

    One column per axis, every variant in its own colour; the worst case of
    each metric ringed in red; cases that did not settle drawn as crosses at
    the top of the settling panel. None (no figure) unless both metrics are
    there (kept, and runs long enough for them).
    """
    from ..plotting import new_figure, save

    ok = [r for r in _ok(rows) if _has(r, RESIDUAL) and _has(r, SETTLING)]
    if not ok:
        return None
    axes_keys = axes_of(ok, swept) or ["fork_height"]
    n = len(axes_keys)
    fig, axes = new_figure(2, n, size=(3.4 * n + 0.6, 5.6), squeeze=False, sharey="row")
    groups = _groups(ok)
    finite_st = _finite([r.get(SETTLING) for r in ok if not math.isinf(r.get(SETTLING) or 0)])
    top = 1.1 * max(finite_st, default=1.0)
    worst = {
        key: max((r for r in ok if r.get(key) is not None), key=lambda r: r[key], default=None)
        for key in (RESIDUAL, SETTLING)
    }
    for j, key in enumerate(axes_keys):
        label, scale = _axis(key)
        unsettled_labelled = False
        # a text axis (the manoeuvre): its values in order, as positions
        categories = sorted({str(r[key]) for r in ok if isinstance(r.get(key), str)})
        if categories:
            axes[1, j].set_xticks(range(len(categories)), categories, rotation=30)
        for i, (group, rows_of_group) in enumerate(groups.items()):
            color = f"C{i % 10}"
            name = group[0] if group[1] == "LumpedPlant" else f"{group[0]} ({group[1]})"
            mine = [r for r in rows_of_group if r.get(key) is not None]  # a key it runs with
            if not mine:
                continue
            x = np.array(
                [categories.index(str(r[key])) if categories else scale * r[key] for r in mine]
            )
            res = np.array([max(r[RESIDUAL], 1e-5) for r in mine])
            st = np.array([r[SETTLING] for r in mine], dtype=float)
            size = 12 if len(ok) > 200 else 22
            axes[0, j].scatter(
                x, res, s=size, color=color, alpha=0.6, lw=0, label=name if j == 0 else None
            )
            settled = np.isfinite(st)
            axes[1, j].scatter(x[settled], st[settled], s=size, color=color, alpha=0.6, lw=0)
            if (~settled).any():
                axes[1, j].scatter(
                    x[~settled],
                    np.full((~settled).sum(), top),
                    marker="x",
                    s=size * 1.5,
                    color=color,
                    label=None if j or unsettled_labelled else "not settled",
                )
                unsettled_labelled = True
        for row_i, mkey in enumerate((RESIDUAL, SETTLING)):
            w = worst[mkey]
            if w is not None and w.get(key) is not None:
                y = max(w[mkey], 1e-5) if mkey == RESIDUAL else min(w[mkey], top)
                wx = categories.index(str(w[key])) if categories else scale * w[key]
                axes[row_i, j].scatter(
                    [wx],
                    [y],
                    s=120,
                    facecolors="none",
                    edgecolors="red",
                    lw=1.4,
                    label="worst" if j == 0 else None,
                )
        axes[1, j].set_xlabel(label)
    axes[0, 0].set_yscale("log")
    axes[0, 0].set_ylabel("residual at release + 2 s\n[% of a/w²]")
    axes[1, 0].set_ylabel("settling time into 5% of a/w² [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    if (~np.isfinite([r[SETTLING] for r in ok])).any():
        axes[1, 0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    return save(fig, path)


def plot_point_map(rows: list[dict], path: Path, title: str) -> Path | None:
    """Residual of every case over fork height x load, one panel per variant and plant.

    None (no figure) if no case has a residual.
    """
    import matplotlib.colors as mcolors

    from mastsway.units import kg_to_lb, m_to_in

    from ..plotting import new_figure, save

    ok = [r for r in _ok(rows) if _has(r, RESIDUAL)]
    if not ok:
        return None
    groups = _groups(ok)
    cols = min(3, len(groups))
    nrows = math.ceil(len(groups) / cols)
    fig, axes = new_figure(
        nrows,
        cols,
        size=(max(4.4 * cols + 1.2, 7.5), 3.6 * nrows + 0.6),
        squeeze=False,
        sharex=True,
        sharey=True,
    )
    values = [max(r[RESIDUAL], 1e-5) for r in ok]
    norm = mcolors.LogNorm(vmin=min(values), vmax=max(*values, 1.0001 * min(values)))
    flat = axes.ravel()
    for ax, ((variant, plant), group) in zip(flat, groups.items()):
        mine = sorted(group, key=lambda r: r[RESIDUAL])  # the worst at a point on top
        x = [kg_to_lb(r["payload_mass"]) for r in mine]
        y = [m_to_in(r["fork_height"]) for r in mine]
        v = [max(r[RESIDUAL], 1e-5) for r in mine]
        scatter = ax.scatter(x, y, c=v, norm=norm, cmap="viridis", s=14 if len(mine) > 200 else 40)
        w = int(np.argmax(v))
        ax.scatter([x[w]], [y[w]], s=150, facecolors="none", edgecolors="red", lw=1.4)
        ax.annotate(
            f"worst {v[w]:.3g}%",
            (x[w], y[w]),
            xytext=(-8 if x[w] > 1500 else 8, -12 if y[w] > 270 else 8),
            textcoords="offset points",
            fontsize=7,
            color="red",
            ha="right" if x[w] > 1500 else "left",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        )
        ax.set_title(variant if plant == "LumpedPlant" else f"{variant} ({plant})", fontsize=9)
        ax.set_xlim(-150, 3150)
        ax.set_ylim(172, 368)
    for ax in flat[len(groups) :]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("fork height [in]")
    for ax in axes[-1, :]:
        ax.set_xlabel("load [lb]")
    fig.colorbar(
        scatter, ax=flat.tolist(), label="residual at release + 2 s [% of a/w²]", shrink=0.85
    )
    fig.suptitle(title)
    return save(fig, path)


def study_text(study, result, out: Path, limit: int | None = None) -> str:
    """What ``cosim sweep`` prints of a finished study (:func:`cosim.studies.sweep.run_study`)
    and the figures it draws into ``out``: how many cases ran where, the summary, the
    worst cases and the files written."""
    sample = (
        ""
        if limit is None or limit >= len(study.cases)
        else f" (the first {len(result.rows)} of {len(study.cases)}: --limit)"
    )
    lines = [
        f"study {study.name}{sample}: {len(result.rows)} cases ({result.ran} run now on "
        f"{result.workers} worker(s), {result.reused} already in {out}), "
        f"{result.wall_time:.1f} s, step {study.step_size:g} s, stop {study.stop_time:g} s"
    ]
    lines += [f"note: {note}" for note in study.notes]
    lines.append(summary_table(result.rows, study.swept))
    lines.append(worst_cases(result.rows, study.swept))
    title = f"{study.name}: {len(result.rows)} cases (python -m cosim sweep)"
    paths = [
        out / "results.parquet",
        plot_axes(result.rows, study.swept, out / "axes.png", title),
        plot_point_map(result.rows, out / "points.png", title),
    ]
    lines.append("wrote " + ", ".join(str(p) for p in paths if p is not None))
    return "\n".join(lines)
