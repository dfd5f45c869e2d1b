"""``cosim analyze`` and ``cosim convergence``: the linear analysis of every variant, and
the co-simulation error against each variant's monolithic linear model.

The models are :mod:`cosim.analysis`'s (python-control); this module runs them,
draws the root loci and formats what the command line prints.
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["analysis_text", "analyze", "convergence_text"]


def analyze(out: Path, lag: float) -> dict:
    """Poles and sway damping of every variant's linear model, the added damping per
    metre of peak stroke where there is a stroke, the dashpot's best gain with a
    ``lag`` s drive lag and its root loci (two figures in ``out``)."""
    import numpy as np

    from mastsway.configure import plant_from_parameters

    from ..analysis import best_dashpot_gain, dashpot_root_locus, linear_variant
    from ..variants import variant_names

    report: dict = {"variants": {}}
    times = np.arange(0, 30001) * 1e-3
    open_zeta = linear_variant("open_loop").sway_damping()
    for name in variant_names():
        lv = linear_variant(name)
        poles = lv.poles()
        entry: dict = {
            "sway_damping_ratio": lv.sway_damping(),
            "linear_model": lv.note,
            "poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=abs)],
        }
        if "stroke" in lv.model.outputs:
            # Seed manoeuvre, limits inactive: added damping per metre of peak stroke.
            stroke = float(np.max(np.abs(lv.response(times, "stroke"))))
            entry["peak_stroke"] = stroke
            entry["added_damping_per_metre_of_stroke"] = (
                entry["sway_damping_ratio"] - open_zeta
            ) / stroke
        report["variants"][name] = entry
    mast, mode, _ = plant_from_parameters({})
    gain, zeta = best_dashpot_gain(mast, mode, lag)
    report["dashpot_best_gain"] = {
        "lag_time_constant": lag,
        "gain": gain,
        "sway_damping_ratio": zeta,
    }
    report["root_locus"] = [
        str(dashpot_root_locus(mast, mode, out / "root_locus.png")),
        str(dashpot_root_locus(mast, mode, out / "root_locus_lag.png", lag=lag)),
    ]
    return report


def analysis_text(report: dict) -> str:
    """What ``cosim analyze`` prints of :func:`analyze`'s report."""
    lines = []
    for name, entry in report["variants"].items():
        line = f"{name:<12} sway damping ratio {entry['sway_damping_ratio']:.4f}"
        if "peak_stroke" in entry:
            line += (
                f"; peak stroke {1e3 * entry['peak_stroke']:.1f} mm, added "
                f"damping {entry['added_damping_per_metre_of_stroke']:.3f} "
                "per metre of stroke"
            )
        if entry["linear_model"]:  # a sensor-based variant: the model is not its loop
            line += f" ({entry['linear_model']})"
        lines.append(line)
    best = report["dashpot_best_gain"]
    lines.append(
        f"dashpot with a {1e3 * best['lag_time_constant']:g} ms drive lag: best gain "
        f"{best['gain']:.0f} N s/m gives sway damping ratio "
        f"{best['sway_damping_ratio']:.3f}"
    )
    lines.append("wrote " + " and ".join(report["root_locus"]))
    return "\n".join(lines)


#: The variants ``cosim convergence`` checks, with their overrides.
CONVERGENCE_CASES: tuple[tuple[str, dict[str, float]], ...] = (
    ("open_loop", {}),
    ("dashpot", {}),
    ("dashpot", {"controller.lag_time_constant": 0.08}),
    ("pma_passive", {}),
    ("pma_active", {}),
)


def convergence_text(build: Path, stop: float) -> str:
    """Max |deflection error| / peak deflection of each case at 1 ms and 10 ms, with the
    first-order hold and plain Gauss-Seidel, and the measured order of convergence."""
    import numpy as np

    from ..analysis import linear_variant
    from ..variants import run_variant

    lines = [
        "max |deflection error| / peak deflection, seed manoeuvre, "
        f"{stop:g} s; order = log10(e(10 ms) / e(1 ms))",
        f"{'variant':<34} {'master':<22} {'h = 1 ms':>9} {'h = 10 ms':>10} {'order':>6}",
    ]
    for variant, overrides in CONVERGENCE_CASES:
        label = variant + ("" if not overrides else " (80 ms drive lag)")
        for ramp, master in ((True, "first-order hold"), (False, "plain Gauss-Seidel")):
            errors = []
            for h in (1e-3, 1e-2):
                run = run_variant(variant, h, stop, build, overrides, input_extrapolation=ramp)
                ref = linear_variant(variant, overrides).response(run.result.time)
                errors.append(
                    np.max(np.abs(run.result["plant.deflection"] - ref)) / np.max(np.abs(ref))
                )
            order = f"{math.log10(errors[1] / errors[0]):.2f}" if errors[0] > 1e-12 else "exact"
            lines.append(
                f"{label:<34} {master:<22} {errors[0]:>9.1e} {errors[1]:>10.1e} {order:>6}"
            )
    return "\n".join(lines)
