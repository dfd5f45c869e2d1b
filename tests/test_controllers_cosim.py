"""Every variant, co-simulated through the fmpy master, against the monolithic
linear model of the same closed loop.

Reference: cosim.analysis.linear_variant assembles the closed loop in
continuous time from the physics functions (limits inactive) and solves it
exactly with python-control. The co-simulation differs from it only by how
the signals exchanged at communication points are reconstructed within a
step. The issue's bounds: 0.1% of the peak deflection at h = 1 ms and 1% at
10 ms.

- Default master (first-order hold of continuous signals into FMUs that can
  interpolate inputs): second order in h.
- Plain Gauss-Seidel (zero-order hold, as libcosim and ecos run it): first
  order in h; the bounds hold for every variant except the active proof mass,
  whose deflection feedback makes the coupling stiff (measured and printed,
  not bounded).
- Shapers: the reference shapes the manoeuvre with the continuous-time
  impulses; the FMU puts them on the communication grid (mastsway.shaper
  .on_grid), which moves the response by O(h^2).
"""

import math

import numpy as np
import pytest

from cosim.analysis import linear_variant
from cosim.variants import run_variant, variant_names

from tiers import sizes

CASES = [("open_loop", {}), ("dashpot", {}), ("dashpot", {"controller.lag_time_constant": 0.08}),
         ("pma_passive", {}), ("pma_active", {}),
         ("dashpot", {"plant.drive_mode": 0}), ("pma_active", {"plant.drive_mode": 0}),
         ("dashpot_scheduled", {}), ("pma_passive_scheduled", {}), ("pma_active_scheduled", {}),
         ("shaper_zv", {}), ("shaper_zvd", {}), ("shaper_ei", {}), ("shaper_dashpot", {}),
         # force mode: the best gain is higher; a wider limit keeps the loop linear
         ("dashpot_scheduled", {"plant.drive_mode": 0, "controller.drive_mode": 0,
                                "controller.acceleration_limit": 5.0})]
BOUNDS = {1e-3: 1e-3, 1e-2: 1e-2}
#: make test: 10 s (the whole manoeuvre, braking ends at 7.49 s, and 2.5 s of free sway);
#: make test-long: 30 s, as the demo runs (the error of the free sway's phase grows with time)
STOPS = sizes(10, 30, "s")


def relative_error(build_dir, variant, overrides, step, stop, extrapolate=True):
    run = run_variant(variant, step, stop, build_dir, overrides,
                      input_extrapolation=extrapolate)
    reference = linear_variant(variant, overrides).response(run.result.time)
    error = np.max(np.abs(run.result["plant.deflection"] - reference))
    return error / np.max(np.abs(reference)), run


#: Variants with sensors: their loop holds seeded noise and a time-varying Kalman filter,
#: no linear monolithic model; tests/test_onboard.py checks them noise-free against the
#: shaped command through the drive, solved exactly (reach_lqg: tests/test_reach_lqg.py,
#: its filter's model against the co-simulated loop to rounding).
WITH_SENSORS = {"observer_lqg", "observer_dashpot", "reach_lqg", "reach_absorber"}


def test_every_shipped_variant_is_covered():
    assert {v for v, _ in CASES} == set(variant_names()) - WITH_SENSORS


@pytest.mark.parametrize("stop", STOPS)
@pytest.mark.parametrize("variant,overrides", CASES, ids=lambda x: str(x))
def test_cosimulation_matches_monolithic_model(build_dir, variant, overrides, stop):
    errors = {}
    for step, bound in BOUNDS.items():
        errors[step], run = relative_error(build_dir, variant, overrides, step, stop)
        assert errors[step] <= bound, f"h = {step:g} s: error {errors[step]:.2e} of the peak"
        # Limits really inactive in these runs (the comparison is with the linear model).
        if "stroke" in run.metrics.as_dict() and run.metrics.peak_stroke is not None:
            assert run.metrics.peak_stroke < 0.25
    if variant != "open_loop":
        order = math.log10(errors[1e-2] / errors[1e-3])
        print(f"{variant} {overrides}: errors {errors[1e-3]:.2e} / {errors[1e-2]:.2e}, "
              f"order {order:.2f}")
        if variant in ("shaper_zv", "shaper_zvd", "shaper_ei"):
            # no feedback: the only difference is the impulses put on the grid (not all
            # a linear split between grid points), O((w h)^2) but not smooth in h
            assert errors[1e-3] < 1e-5 and errors[1e-2] < 1e-4
        else:
            assert order > 1.6  # second order, up to rounding
    else:
        # No exchanged feedback: the ZOH of the piecewise-constant command is exact.
        assert max(errors.values()) < 1e-10


@pytest.mark.parametrize("stop", STOPS)
@pytest.mark.parametrize("variant,overrides", [c for c in CASES if c[0] != "open_loop"],
                         ids=lambda x: str(x))
def test_plain_gauss_seidel_is_first_order(build_dir, variant, overrides, stop):
    errors = {step: relative_error(build_dir, variant, overrides, step, stop,
                                   extrapolate=False)[0]
              for step in BOUNDS}
    order = math.log10(errors[1e-2] / errors[1e-3])
    print(f"plain GS {variant} {overrides}: errors {errors[1e-3]:.2e} / {errors[1e-2]:.2e}, "
          f"order {order:.2f}")
    assert order > 0.8
    if not variant.startswith("pma_active"):
        assert all(errors[step] <= bound for step, bound in BOUNDS.items())
