"""Sway metrics (cosim.metrics) on signals with known answers.

References: closed forms of a damped free vibration
x = A e^{-sigma t} cos(w_d t + phi) (amplitude A e^{-sigma t} at any phase),
of an exponential decay B e^{-t/T} (it enters the band b at T ln(B/b)), and
for a damped sinusoid the last crossing of |x| = b found by root bracketing
on the formula (scipy.optimize.brentq), independent of the sampled record.
Tolerances: 1e-12 relative where the metric evaluates the formula at a grid
point; one sample step (1 ms) where it reads a crossing off the record.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cosim.metrics import (RESIDUAL_DELAY, SETTLING_BAND, SwayReference, compute_metrics,
                           free_vibration_amplitude, settling_time)

W, ZETA = 2 * math.pi * 0.8, 0.04
SIGMA, WD = ZETA * W, W * math.sqrt(1 - ZETA**2)
A_BRAKE = 0.5
REF = SwayReference(release_time=7.49, sway_frequency=W, sway_damping_ratio=ZETA,
                    braking_deflection=A_BRAKE / W**2, braking_acceleration=A_BRAKE,
                    control_mass=2000.0)
T = np.arange(0, 40001) * 1e-3  # 40 s at 1 ms, release and release + 2 s on the grid


def damped(amplitude, phase, start=REF.release_time):
    """Free vibration from ``start`` on (zero before), and its rate."""
    s = np.maximum(T - start, 0.0)
    env = amplitude * np.exp(-SIGMA * s)
    x = np.where(T >= start, env * np.cos(WD * s + phase), 0.0)
    v = np.where(T >= start, -env * (SIGMA * np.cos(WD * s + phase)
                                     + WD * np.sin(WD * s + phase)), 0.0)
    return x, v


@pytest.mark.parametrize("phase", [0.0, 0.3, 1.2, math.pi / 2, 2.9, -2.0])
def test_residual_is_the_envelope_whatever_the_phase(phase):
    amplitude = 0.01
    x, v = damped(amplitude, phase)
    m = compute_metrics(T, x, v, REF)
    expected = amplitude * math.exp(-SIGMA * RESIDUAL_DELAY)
    assert m.residual_amplitude == pytest.approx(expected, rel=1e-12)
    assert m.residual_percent_of_braking == pytest.approx(
        100 * expected / REF.braking_deflection, rel=1e-12)


def test_without_the_damping_term_the_phase_would_matter():
    # Why the sigma x term is there: sqrt(x^2 + (x'/w_d)^2) alone varies with the phase.
    k = int(round(REF.evaluation_time / 1e-3))
    plain, exact = [], []
    for phase in np.linspace(0.0, math.pi, 9):
        x, v = damped(0.01, phase)
        plain.append(math.hypot(x[k], v[k] / WD))
        exact.append(free_vibration_amplitude(x[k], v[k], W, ZETA))
    assert max(plain) / min(plain) > 1.02
    assert max(exact) / min(exact) == pytest.approx(1.0, abs=1e-12)


def test_residual_about_the_static_deflection_of_the_command():
    # A command still applied at t_r: the mast vibrates about -a/w^2.
    x, v = damped(0.002, 0.4)
    command = np.full_like(T, 0.3)
    m = compute_metrics(T, x - 0.3 / W**2, v, REF, command=command)
    assert m.residual_amplitude == pytest.approx(0.002 * math.exp(-SIGMA * 2.0), rel=1e-12)


def test_settling_of_an_exponential_decay():
    tau, start = 0.4, 3.0
    y = np.where(T >= REF.release_time, start * REF.braking_deflection
                 * np.exp(-(T - REF.release_time) / tau), 0.0)
    expected = tau * math.log(start / SETTLING_BAND)
    got = settling_time(T, y, REF.release_time, REF.band)
    assert abs(got - expected) <= 1e-3


def test_settling_of_a_damped_sinusoid():
    amplitude = REF.braking_deflection
    x, v = damped(amplitude, 0.0)
    band = REF.band

    def excess(s):
        return abs(amplitude * math.exp(-SIGMA * s) * math.cos(WD * s)) - band

    # last peak above the band: peaks of |x| lie near s = k pi / w_d
    k = max(k for k in range(200) if excess(k * math.pi / WD) > 0)
    crossing = brentq(excess, k * math.pi / WD, (k + 0.5) * math.pi / WD, xtol=1e-14)
    m = compute_metrics(T, x, v, REF)
    assert abs(m.settling_time - crossing) <= 1e-3
    # the band is fixed by the operating point, not by the run's peak
    m_big = compute_metrics(T, 3 * x, 3 * v, REF)
    assert m_big.settling_time > m.settling_time


def test_never_settled_and_stopped_early():
    x, v = damped(REF.braking_deflection, 0.0)
    undamped_ref = SwayReference(7.49, W, 0.0, REF.braking_deflection, A_BRAKE, 2000.0)
    s = np.maximum(T - 7.49, 0.0)
    y = np.where(T >= 7.49, REF.braking_deflection * np.cos(W * s), 0.0)
    assert math.isinf(compute_metrics(T, y, np.gradient(y, T), undamped_ref).settling_time)
    short = T <= 8.0
    m = compute_metrics(T[short], x[short], v[short], REF)
    assert m.residual_amplitude is None and m.residual_percent_of_braking is None


def test_other_figures():
    x, v = damped(0.01, 0.0)
    force = np.where(T < 3.0, 800.0, -300.0)
    command = np.where(T < 7.49, 0.5, 0.0)
    shaped = np.where(T < 7.49, 0.5, np.where(T < 8.0, 0.25, 0.0))
    m = compute_metrics(T, x, v, REF, corrective_force=force, controller_force=force,
                        stroke=0.5 * x, command=command, shaped_command=shaped)
    assert m.peak_corrective_acceleration == pytest.approx(800.0 / 2000.0)
    assert m.peak_controller_force == 800.0
    assert m.peak_stroke == pytest.approx(0.005)
    assert m.command_end_delay == pytest.approx(0.51)
    assert m.peak_command_change == pytest.approx(0.25)
    assert m.max_deflection_after_release == pytest.approx(0.01)
    assert m.peak_deflection == pytest.approx(0.01)


def test_bad_records_are_refused():
    x, v = damped(0.01, 0.0)
    with pytest.raises(ValueError, match="one length"):
        compute_metrics(T[:-1], x, v, REF)
    x[5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        compute_metrics(T, x, v, REF)
