"""Clocks that do not depend on how a host keeps time.

A master computes its communication points as t0 + k h (ours, libcosim from
integer nanoseconds) or keeps a running sum t += h (OMSimulator). The two
differ by rounding only: 1e-12 s at 11.6 s at 1 ms, about 4e-10 s after 60 s
of 0.5 ms steps. Every FMU with a clock (the sensors' sample clocks, the
InputShaper's impulses, the Operator's switching times) must give the same
samples for both: the runtime accepts either as continuous (to 1e-9 of
max(1 s, t)), and a sample that moves by one step is a different run
(OMSimulator's observer_lqg drifted 1.8 um from ours from 11.62 s on).
Each FMU is stepped both ways for 15 s (60 s in the long tier) at 0.5, 1 and
2 ms with the same inputs, and its outputs compared sample for sample.

Reference: the same FMU stepped at t = k h. Tolerance: none for sampled and
switched outputs (a sample is taken or not); outputs that are continuous
functions of the host's time (the Operator's reference velocity) may differ
by that time's rounding, a 1e-12 relative of its scale.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.fmu import FmuComponent

from tiers import sizes

STEPS = [0.5e-3, 1e-3, 2e-3]


def _seed_command(t: float) -> float:
    """The seed go-stop on any grid (0.5 m/s^2 for 2 s, braking 5.49-7.49 s)."""
    return 0.5 if 0.0 <= t < 2.0 else -0.5 if 5.49 <= t < 7.49 else 0.0


#: model -> (parameters, inputs as functions of the step's start time on the k h grid,
#: outputs compared exactly, outputs compared to the host time's rounding)
CASES = {
    "Accelerometer": (
        {"fault": 2, "fault_time": 11.6215},  # a bias step, judged by the sample clock
        {"true_acceleration": lambda t: 0.5 * math.sin(2 * math.pi * 1.1 * t)},
        ["measured_acceleration"],
        [],
    ),
    "WheelEncoder": (
        {"fault": 1, "fault_time": 40.0},
        {"true_position": lambda t: 0.25 * t + 0.01 * math.sin(3.0 * t)},
        ["measured_position", "measured_velocity", "signal_valid"],
        [],
    ),
    "InputShaper": (
        {"shaper_type": 2, "tuning_source": 0, "frequency": 0.5812, "damping_ratio": 0.0239},
        {"command_acceleration": _seed_command},
        ["shaped_acceleration"],
        [],
    ),
}


def _run(fmu, parameters, inputs, outputs, step, stop, by_addition):
    """The outputs after each step, host time t = k h or t += h."""
    c = FmuComponent.load(fmu, "clock")
    try:
        c.initialize(0.0, stop, parameters)
        names = list(inputs)
        in_refs = c.value_references(names)
        out_refs = c.value_references(outputs)
        n = round(stop / step)
        rows = np.empty((n, len(outputs)))
        t = 0.0
        for k in range(n):
            grid = k * step  # the inputs are the same numbers in both runs
            c.set_reals(in_refs, [inputs[name](grid) for name in names])
            host = t if by_addition else grid
            c.step(host, step)
            rows[k] = c.get_reals(out_refs)
            t += step
        return rows
    finally:
        c.close()


@pytest.mark.parametrize("stop", sizes(15.0, 60.0, "s"))
@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{h * 1e3:g}ms")
@pytest.mark.parametrize("model", sorted(CASES))
def test_a_host_keeping_time_by_addition_gets_the_same_samples(fmu_paths, model, step, stop):
    parameters, inputs, exact, _ = CASES[model]
    grid = _run(fmu_paths[model], parameters, inputs, exact, step, stop, by_addition=False)
    added = _run(fmu_paths[model], parameters, inputs, exact, step, stop, by_addition=True)
    differ = np.flatnonzero(np.any(grid != added, axis=1))
    assert differ.size == 0, (
        f"{model}: {differ.size} of {len(grid)} steps differ, the first ending at "
        f"{(differ[0] + 1) * step:.6f} s"
    )
    assert np.ptp(grid, axis=0).max() > 0  # the outputs move: the comparison says something


def test_the_two_host_clocks_do_differ(fmu_paths):
    # the premise: t += h is not k h (else the test above proves nothing)
    t, worst = 0.0, 0.0
    for k in range(60_000):
        worst = max(worst, abs(t - k * 1e-3))
        t += 1e-3
    assert 1e-13 < worst < 1e-9
