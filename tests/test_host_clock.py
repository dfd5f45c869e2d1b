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
2 ms with the same inputs, and its outputs compared sample for sample; the
SwayObserver, whose ages are learnt from the host's times (resolved to 1 ns),
at 0.5 and 1 ms (it refuses 2 ms with its 1 kHz sensors).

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


def _grid(function):
    """An input that is a function of the step's start on the k h grid (the same numbers
    in both runs)."""
    return lambda k, grid, host, previous: function(grid)


#: model -> (parameters, inputs as functions of (step index, grid time, host time, the
#: host time of the step before), outputs compared exactly, outputs that are continuous
#: functions of the host's time with the largest rate they change at: compared to the
#: host time's rounding times that rate)
CASES = {
    "Accelerometer": (
        {"fault": 2, "fault_time": 11.6215},  # a bias step, judged by the sample clock
        {"true_acceleration": _grid(lambda t: 0.5 * math.sin(2 * math.pi * 1.1 * t))},
        ["measured_acceleration", "samples"],
        [("sample_time", 1.0)],
    ),
    "WheelEncoder": (
        {"fault": 1, "fault_time": 40.0},
        {"true_position": _grid(lambda t: 0.25 * t + 0.01 * math.sin(3.0 * t))},
        ["measured_position", "measured_velocity", "signal_valid", "samples"],
        [("sample_time", 1.0)],
    ),
    "InputShaper": (
        {"shaper_type": 2, "tuning_source": 0, "frequency": 0.5812, "damping_ratio": 0.0239},
        {"command_acceleration": _grid(_seed_command)},
        ["shaped_acceleration"],
        [],
    ),
    "Operator": (
        {"manoeuvre_source": 1,  # a table with a switch off any step grid, and the seed's
         "manoeuvre_table": "0,0.5;2,0;5.49,-0.5;7.49,0;11.6215,0.3;13.0003,0"},
        {},
        ["drive_acceleration", "drive_force"],
        [("reference_velocity", 0.5)],  # m/s per s: the table's largest acceleration
    ),
    "SwayObserver": (
        # the ages learnt from sample times the host gives: those of the step before,
        # as the sensors report them under the shipped order
        {"sample_age_source": 1},
        {"measured_acceleration": _grid(lambda t: 0.3 * math.sin(2 * math.pi * 1.1 * t)),
         "encoder_position": _grid(lambda t: 0.25 * t),
         "encoder_valid": _grid(lambda t: 1.0),
         "feedforward_acceleration": _grid(_seed_command),
         "delivered_acceleration": _grid(_seed_command),
         "accelerometer_sample_time": lambda k, grid, host, previous: previous,
         "encoder_sample_time": lambda k, grid, host, previous: previous,
         "accelerometer_samples": lambda k, grid, host, previous: float(k),
         "encoder_samples": lambda k, grid, host, previous: float(k)},
        ["state_feedback_acceleration", "deflection_estimate", "bias_estimate"],
        [("state_feedback_time", 1.0)],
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
        t, previous = 0.0, 0.0
        for k in range(n):
            grid = k * step
            host = t if by_addition else grid
            if names:
                c.set_reals(in_refs, [inputs[name](k, grid, host, previous) for name in names])
            c.step(host, step)
            rows[k] = c.get_reals(out_refs)
            previous = host
            t += step
        return rows
    finally:
        c.close()


#: (model, step): every FMU at every step but the SwayObserver at 2 ms, which its 1 kHz
#: sensors cannot serve (refused: tests/test_coupling.py)
PAIRS = [(m, h) for m in sorted(CASES) for h in STEPS if not (m == "SwayObserver" and h > 1e-3)]


@pytest.mark.parametrize("stop", sizes(15.0, 60.0, "s"))
@pytest.mark.parametrize("model,step", PAIRS, ids=lambda x: f"{x * 1e3:g}ms"
                         if isinstance(x, float) else x)
def test_a_host_keeping_time_by_addition_gets_the_same_samples(fmu_paths, model, step, stop):
    parameters, inputs, exact, rounded = CASES[model]
    outputs = exact + [name for name, _ in rounded]
    grid = _run(fmu_paths[model], parameters, inputs, outputs, step, stop, by_addition=False)
    added = _run(fmu_paths[model], parameters, inputs, outputs, step, stop, by_addition=True)
    same = grid[:, : len(exact)] == added[:, : len(exact)]
    differ = np.flatnonzero(~np.all(same, axis=1))
    assert differ.size == 0, (
        f"{model}: {differ.size} of {len(grid)} steps differ, the first ending at "
        f"{(differ[0] + 1) * step:.6f} s"
    )
    drift = _drift(step, round(stop / step))
    for j, (name, rate) in enumerate(rounded, start=len(exact)):
        # a continuous function of the host's time: the two times' difference only
        worst = np.max(np.abs(grid[:, j] - added[:, j]))
        assert worst <= rate * drift + 1e-15 * np.max(np.abs(grid[:, j])), (name, worst, drift)
    assert np.ptp(grid[:, : len(exact)], axis=0).max() > 0  # the outputs move


def _drift(step: float, n: int) -> float:
    """Largest |t - k h| of a host keeping time as t += h over n steps."""
    t, worst = 0.0, 0.0
    for k in range(n + 1):
        worst = max(worst, abs(t - k * step))
        t += step
    return worst


def test_the_two_host_clocks_do_differ(fmu_paths):
    # the premise: t += h is not k h (else the test above proves nothing)
    t, worst = 0.0, 0.0
    for k in range(60_000):
        worst = max(worst, abs(t - k * 1e-3))
        t += 1e-3
    assert 1e-13 < worst < 1e-9
