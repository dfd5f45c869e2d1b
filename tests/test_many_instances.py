"""100 plant instances with different parameters in one process simulate
independently and correctly.

Each instance gets its own mast (natural frequency 0.3-3 Hz, damping ratio
0.005-0.3) and initial deflection, in acceleration mode with no input: the
clamped free decay, whose exact solution is

    y(t) = y0 e^{-zeta w t} (cos w_d t + zeta / sqrt(1 - zeta^2) sin w_d t).

All instances are stepped in turn, step by step, so any shared state between
them (one interpreter, one sys.modules, cached matrices) would show.
"""

import math

import numpy as np

from cosim.fmu import FmuComponent


def free_decay(y0, f, zeta, t):
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta**2)
    return y0 * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                         * np.sin(wd * t))


def test_hundred_instances_are_independent(fmu_paths):
    rng = np.random.default_rng(2026)
    n, h, steps = 100, 1e-2, 500
    frequencies = rng.uniform(0.3, 3.0, n)
    zetas = rng.uniform(0.005, 0.3, n)
    y0 = rng.uniform(-0.1, 0.1, n)
    plants = []
    try:
        for i in range(n):
            p = FmuComponent.load(fmu_paths["LumpedPlant"], f"plant{i}")
            p.initialize(0.0, None, {"drive_mode": 1, "natural_frequency": frequencies[i],
                                     "damping_ratio": zetas[i], "initial_deflection": y0[i]})
            plants.append(p)
        refs = [p.value_references(["deflection"]) for p in plants]
        y = np.empty((steps + 1, n))
        y[0] = [p.get_reals(r)[0] for p, r in zip(plants, refs)]
        for k in range(steps):
            for p in plants:
                p.do_step(k * h, h)
            y[k + 1] = [p.get_reals(r)[0] for p, r in zip(plants, refs)]
    finally:
        for p in plants:
            p.close()
    t = np.arange(steps + 1) * h
    for i in range(n):
        exact = free_decay(y0[i], frequencies[i], zetas[i], t)
        assert np.max(np.abs(y[:, i] - exact)) < 1e-12, f"instance {i}"
    assert len({round(f, 6) for f in frequencies}) == n
