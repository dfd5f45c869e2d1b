"""Root-locus figure: smooth branches, constant-damping lines, equal axes, marked gains."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from ..plotting import new_figure, save


def adaptive_locus(
    loop: control.StateSpace,
    low: float = 1e-1,
    high: float = 1e6,
    max_step: float = 0.05,
    rounds: int = 12,
) -> tuple[np.ndarray, np.ndarray]:
    """(gains, loci) of python-control's ``root_locus_map`` with the gains refined
    (geometric midpoints) wherever a branch moves more than ``max_step`` times the
    largest open-loop pole magnitude between two gains, so that the branches are smooth
    near break-in and break-away points. Gain 0 (the open-loop poles) comes first."""
    gains = np.concatenate([[0.0], np.geomspace(low, high, 200)])
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(loop.A)))))
    for _ in range(rounds):
        loci = np.asarray(control.root_locus_map(loop, gains).loci)
        jump = np.max(np.abs(np.diff(loci, axis=0)), axis=1)
        coarse = np.flatnonzero(jump > max_step * scale)
        if coarse.size == 0 or len(gains) > 20000:
            break
        a, b = gains[coarse], gains[coarse + 1]
        mid = np.where(a > 0, np.sqrt(a * np.maximum(b, a)), 0.5 * b)
        gains = np.unique(np.concatenate([gains, mid]))
    return gains, loci


def _unstack(fig, labels, top: float) -> None:
    """Move each label down its ray until it overlaps none before it (the rays of small
    zeta leave the view close together)."""
    fig.canvas.draw()  # the constrained layout places the axes: positions are final
    renderer = fig.canvas.get_renderer()
    placed: list = []
    for label in labels:
        x0, y0 = label.xy
        box = label.get_window_extent(renderer)
        start = label.axes.transData.transform((x0, y0))
        for step in range(8):
            y = top * (1.0 - 0.08 * step)
            x = x0 * y / y0  # along the ray
            dx, dy = label.axes.transData.transform((x, y)) - start
            moved = box.translated(dx, dy)
            if not any(moved.overlaps(other) for other in placed):
                break
        label.xy = label.xyann = (x, y)  # xyann: where the text is drawn
        placed.append(moved)


def plot_root_locus(
    loop: control.StateSpace,
    closed_loop,
    path: str | Path,
    title: str,
    marked: dict[str, float],
    view_gain: float,
) -> Path:
    """Draw the locus of ``loop`` (u = -k y convention) and write ``path``.

    ``closed_loop(g)``: the closed-loop poles at gain g; ``marked``: label -> gain, each
    marked with its poles; the view holds every pole for gains up to ``view_gain``.
    """
    gains, loci = adaptive_locus(loop)
    fig, ax = new_figure(size=(7.5, 6.2))
    for branch in range(loci.shape[1]):
        ax.plot(
            loci[:, branch].real,
            loci[:, branch].imag,
            color="C0",
            lw=1.2,
            label="locus, gain 0 to ∞" if branch == 0 else None,
            zorder=2,
        )
    shown = loci[gains <= view_gain]
    points = [p for p in np.ravel(shown) if np.isfinite(p)]
    for g in marked.values():
        points.extend(closed_loop(g))
    re_lo = min(*(p.real for p in points), -1.0)
    re_hi = max(*(p.real for p in points), 0.0)
    im_hi = max(*(abs(p.imag) for p in points), 1.0)
    half = 0.55 * max(re_hi - re_lo, 2 * im_hi) * 1.1
    centre = 0.5 * (re_lo + re_hi)
    ax.set_xlim(centre - half, centre + half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal", adjustable="box")
    radius = 3 * half
    top = 0.97 * half  # each label left of where its ray leaves the view at the top
    labels = []
    for zeta in (0.1, 0.2, 0.4, 0.7):
        d = np.array([-zeta, np.sqrt(1 - zeta**2)]) * radius
        ax.plot([0, d[0]], [0, d[1]], color="0.6", lw=0.6, ls=":", zorder=1)
        ax.plot([0, d[0]], [0, -d[1]], color="0.6", lw=0.6, ls=":", zorder=1)
        x = -zeta / np.sqrt(1 - zeta**2) * top
        if centre - half < x < centre + half:
            labels.append(
                ax.annotate(
                    f"ζ = {zeta:g}", (x, top), fontsize=7, color="0.4", ha="right", va="top"
                )
            )
    ax.axvline(0.0, color="0.4", lw=0.8)
    poles = closed_loop(0.0)
    ax.plot(poles.real, poles.imag, "kx", ms=9, mew=1.6, label="open loop (g = 0)", zorder=5)
    # (marker, colour, text offset in points, alignment): the first label right of its
    # pole, the second left of it, each clear of the other and of its leader line
    styles = (
        ("o", "C3", (14, 10) if len(marked) > 1 else (12, -32), "left"),
        ("s", "C2", (-18, 22), "right"),
    )
    for (label, g), (marker, colour, offset, align) in zip(marked.items(), styles):
        cl = closed_loop(g)
        ax.plot(
            cl.real,
            cl.imag,
            marker,
            mfc="none",
            mec=colour,
            ms=10,
            mew=1.6,
            label=f"{label}: g = {g:.0f} N s/m",
            zorder=4,
        )
        sway = max((p for p in cl if p.imag > 1e-6), key=lambda p: -p.real / abs(p), default=None)
        if sway is not None:
            ax.annotate(
                f"{label}\nζ = {-sway.real / abs(sway):.3f}",
                (sway.real, sway.imag),
                xytext=offset,
                textcoords="offset points",
                fontsize=7.5,
                color=colour,
                ha=align,
                arrowprops={"arrowstyle": "-", "color": colour},
            )
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=7.5)
    _unstack(fig, labels, top)  # last: every other artist is in place
    return save(fig, path)
