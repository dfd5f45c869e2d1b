"""``python -m cosim.studies.noise_floor_bound``: the residual the sensors' noise leaves, computed.

``observer_lqg``'s nominal residual (release + 2 s) is a random variable of the
accelerometer's noise: the feedback acts on the noisy estimate, the drive passes
that to the truck, and the mast sways. This command computes its law instead of
sampling it with co-simulations:

1. the stationary covariance of the true sway (y, y') under the loop, in the
   observer's own model (:func:`cosim.analysis.lqg_noise_covariance`: discrete
   Lyapunov equation of plant, drive, filter and reference together);
2. the residual amplitude A_r of :mod:`cosim.metrics` is then the length of a
   zero-mean Gaussian vector in the plane, whose covariance follows
   (:func:`cosim.analysis.residual_amplitude_covariance`), and
   P(A_r > target) one integral (:func:`cosim.analysis.amplitude_exceedance`).

Per Table A2 point it prints, for the seed and the harsh manoeuvres (their a/w^2),
the median and 95% quantile of A_r and P(A_r > 0.2% of a/w^2); then the chance
that 12 independent draws, one per point, all meet the target, for the shipped
design and for a grid of designs (effort weight x sway process noise, wider than
:mod:`cosim.studies.observer_tuning`'s). (The benchmark runs every point with the
same accelerometer seed: its 12 draws are one noise record through 12 plants,
correlated, not independent.) With
``--measured FOLDER`` (the output of ``python -m cosim sweep
cosim/studies/noise_floor.toml``) it sets the law beside the co-simulated runs:
per point the measured median and count above the target, and the computed ones.

What it leaves out: the deterministic part of the residual (what the loop leaves
without noise, 0.02% of a/w^2 at the seed default point), the accelerometer's
low-pass and rounding (the model takes the samples as delayed, the rounding as
negligible), the outlier test, and the limits of the drive (none is reached
nominally). Those are why the co-simulations are set beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from ..analysis import (
    amplitude_exceedance,
    amplitude_quantile,
    lqg_noise_covariance,
    residual_amplitude_covariance,
)
from ..fmu import CosimError

#: The nominal residual target, % of a/w^2 (issue 22).
TARGET = 0.2
MANOEUVRES = ("seed", "harsh")
#: The design grid: effort weights rho, s^2, and sway process-noise densities,
#: m/s^2/sqrt(Hz) (the shipped design: 0.02, 0.04).
EFFORT_WEIGHTS = (0.01, 0.02, 0.04, 0.08, 0.16)
SWAY_NOISES = (0.0025, 0.005, 0.01, 0.02, 0.04)


@dataclasses.dataclass(frozen=True)
class PointLaw:
    """The law of one point's nominal residual, in % of a/w^2 of ``manoeuvre``."""

    point: str
    manoeuvre: str
    sigma: float  #: standard deviation of y
    median: float
    q95: float
    exceedance: float  #: P(A_r > target)


def braking_acceleration(manoeuvre: str) -> float:
    """a of a/w^2: the largest |command| of the manoeuvre, m/s^2 (:mod:`cosim.metrics`)."""
    from ..scenarios import manoeuvre_spec

    steps = manoeuvre_spec(manoeuvre).command.steps()
    return float(np.max(np.abs(np.cumsum([da for _, da in steps]))))


def point_laws(
    point,
    step_size: float = 1e-3,
    design_parameters: dict | None = None,
    target: float = TARGET,
) -> list[PointLaw]:
    """The law at one :class:`mastsway.parameters.OperatingPoint`, each manoeuvre.

    The observer is designed for the point as ``observer_lqg`` designs it (its
    parameters at their defaults, ``design_parameters`` overriding them); the
    sensors' noise is the defaults' of ``Accelerometer`` and ``WheelEncoder``.
    """
    from mastsway.configure import (
        accelerometer_from_parameters,
        sway_observer_from_parameters,
        wheel_encoder_from_parameters,
    )

    given = {
        "fork_height": point.fork_height,
        "payload_mass": point.load,
        **(design_parameters or {}),
    }
    design = sway_observer_from_parameters(given)[0]
    accelerometer = accelerometer_from_parameters({})
    encoder = wheel_encoder_from_parameters({})
    cov = lqg_noise_covariance(
        design,
        step_size,
        accelerometer.noise_std,
        encoder.distance_per_count,
        accelerometer.bias_drift,
    )
    amplitude = residual_amplitude_covariance(cov, design.omega, design.zeta)
    laws = []
    for manoeuvre in MANOEUVRES:
        unit = braking_acceleration(manoeuvre) / design.omega**2 / 100.0  # m per %
        laws.append(
            PointLaw(
                point.name,
                manoeuvre,
                sigma=math.sqrt(cov[0, 0]) / unit,
                median=amplitude_quantile(amplitude, 0.5) / unit,
                q95=amplitude_quantile(amplitude, 0.95) / unit,
                exceedance=amplitude_exceedance(amplitude, target * unit),
            )
        )
    return laws


def all_points_pass(laws: list[PointLaw]) -> float:
    """P(every point of ``laws`` meets the target in one run): the draws are independent."""
    return float(np.prod([1.0 - law.exceedance for law in laws]))


def _measured(folder: Path, target: float) -> dict[str, tuple[float, int, int]]:
    """Per point of a noise_floor sweep: (median %, runs above target, runs)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = folder / "results.parquet"
    if not path.is_file():
        raise CosimError(f"--measured {folder}: no results.parquet (run the noise_floor study)")
    try:
        table = pq.read_table(path).to_pydict()
    except (OSError, pa.ArrowException) as error:  # not a Parquet file, or unreadable
        text = " ".join(str(error).split())[:120]
        raise CosimError(f"--measured {folder}: results.parquet is not readable ({text})") from None
    if "point" not in table or "residual_percent_of_braking" not in table:
        raise CosimError(f"--measured {folder}: results.parquet has no point or residual column")
    by_point: dict[str, list[float]] = {}
    for p, r, err in zip(
        table["point"],
        table["residual_percent_of_braking"],
        table.get("error", [None] * len(table["point"])),
    ):
        if not err and r is not None:
            by_point.setdefault(p, []).append(float(r))
    return {
        p: (float(np.median(v)), sum(x > target for x in v), len(v)) for p, v in by_point.items()
    }


def main(argv: list[str] | None = None) -> int:
    from mastsway.schedule import table_a2_points

    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.noise_floor_bound",
        description="observer_lqg: the law of the nominal residual the sensors' noise leaves",
    )
    parser.add_argument("--step", type=float, default=1e-3, help="communication step, s")
    parser.add_argument(
        "--target", type=float, default=TARGET, help="target, %% of a/w^2 (default: %(default)s)"
    )
    parser.add_argument(
        "--measured", type=Path, help="a noise_floor sweep's --out folder, to compare with"
    )
    parser.add_argument("--no-grid", action="store_true", help="only the shipped design")
    args = parser.parse_args(argv)
    try:
        if not (0.0 < args.step <= 0.1) or not (0.0 < args.target < math.inf):
            raise CosimError(
                f"--step {args.step!r} / --target {args.target!r}: "
                "a step in (0, 0.1] s and a target > 0"
            )
        points = table_a2_points()
        laws = {p.name: point_laws(p, args.step, target=args.target) for p in points}
        print(
            f"observer_lqg, shipped design, step {args.step:g} s: residual at release + 2 s "
            f"from the sensors' noise, % of a/w^2 (median / 95% / P(> {args.target:g}%))"
        )
        print(f"{'point':20s} | " + " | ".join(f"{m:^22s}" for m in MANOEUVRES))
        for name, pair in laws.items():
            print(
                f"{name:20s} | "
                + " | ".join(
                    f"{law.median:6.3f} {law.q95:6.3f} {law.exceedance:7.1%}" for law in pair
                )
            )
        for j, m in enumerate(MANOEUVRES):
            one = [pair[j] for pair in laws.values()]
            print(
                f"{m}: {len(one)} independent draws, one per point, all meet "
                f"{args.target:g}% with probability {all_points_pass(one):.1%}; expected "
                f"points above: {sum(law.exceedance for law in one):.2f}"
            )
        if args.measured is not None:
            measured = _measured(args.measured, args.target)
            print(
                f"\nbeside the co-simulations in {args.measured} (seed manoeuvre): "
                "median % measured / computed, runs above the target measured / expected"
            )
            for name, (median, above, n) in sorted(measured.items()):
                if name not in laws:
                    continue
                law = laws[name][0]
                print(
                    f"{name:20s} {median:6.3f} / {law.median:6.3f}   "
                    f"{above} of {n} / {law.exceedance * n:4.1f}"
                )
        if not args.no_grid:
            print(
                "\ndesigns (effort weight rho s2, sway noise q m/s2/sqrt(Hz)), seed manoeuvre: "
                "worst point's P(> target), P(12 independent draws all meet it)"
            )
            for rho in EFFORT_WEIGHTS:
                for q in SWAY_NOISES:
                    over = {"effort_weight": rho, "sway_noise_psd": q * q}
                    seed = [point_laws(p, args.step, over, args.target)[0] for p in points]
                    worst = max(law.exceedance for law in seed)
                    print(
                        f"  rho {rho:5.2f}  q {q:6.4f}:  worst {worst:6.1%}  "
                        f"all 12 {all_points_pass(seed):6.1%}"
                    )
    except CosimError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
