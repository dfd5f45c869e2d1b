"""The computed law of observer_lqg's noise floor (issue 22: a target not met, proved).

``cosim.analysis.lqg_noise_covariance`` solves a Lyapunov equation for the loop of
plant, drive, Kalman filter, reference and LQR; ``amplitude_exceedance`` integrates
the law of the residual amplitude. References and tolerances:

- the covariance against a direct simulation of the same loop with the observer the
  FMU runs (``mastsway.observer.ObserverState``: the time-varying filter, its outlier
  test, the feedback), a truth stepped by the design's exact discretisation, and
  seeded noise of the stated variances: within 25% (60 s of samples; batch means give
  a standard error of about 7% of the variance, so 25% is three and a half of them;
  200 s of samples gave 0.975 and 0.982 of the computed variances of y and y');
- the exceedance against the Rayleigh law 1 - exp(-r^2 / 2 s^2) for an isotropic
  covariance (1e-9: quadrature) and against 400 000 samples for an elongated one
  (0.003: the binomial standard error is 0.0007);
- the quantile is the exceedance's inverse (1e-8: the root finder's tolerance).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.analysis import (amplitude_exceedance, amplitude_quantile, lqg_noise_covariance,
                            residual_amplitude_covariance)
from cosim.studies import noise_floor_bound


def _shipped():
    from mastsway.configure import (accelerometer_from_parameters, sway_observer_from_parameters,
                                    wheel_encoder_from_parameters)

    design, stuck, _, bias_std, *_ = sway_observer_from_parameters({})
    accelerometer = accelerometer_from_parameters({})
    encoder = wheel_encoder_from_parameters({})
    return design, stuck, bias_std, accelerometer, encoder


def test_the_covariance_is_that_of_the_observer_the_fmu_runs():
    from mastsway.observer import ObserverState

    design, stuck, bias_std, accelerometer, encoder = _shipped()
    h = 1e-3
    sigma, d, drift = accelerometer.noise_std, encoder.distance_per_count, accelerometer.bias_drift
    cov = lqg_noise_covariance(design, h, sigma, d, drift)
    phi, gamma, *_ = design.discrete(h)
    rows, offset = design.delayed_measurement(h)
    observer = ObserverState(design, stuck, 0.0, bias_std**2)
    rng = np.random.default_rng(7)
    n, settle = 60_000, 6_000
    enc_noise = rng.uniform(-d / 2, d / 2, n + settle)  # the rounding: variance d^2 / 12
    acc_noise = rng.normal(0.0, sigma, n + settle)
    walk = rng.normal(0.0, drift * math.sqrt(h), n + settle)
    z = np.zeros(6)
    sway = np.empty((n, 2))
    for k in range(n + settle):
        u = observer.feedback
        m = rows @ z  # the samples as old as the design takes them
        observer.step(h, m[0] + enc_noise[k] - offset[0] * u, True,
                      m[1] + acc_noise[k] - offset[1] * u, 0.0, z[4])
        z = phi @ z + gamma * u
        z[5] += walk[k]
        if k >= settle:
            sway[k - settle] = z[2:4]
    measured = np.mean(sway**2, axis=0)
    assert measured == pytest.approx(np.diag(cov), rel=0.25)


def test_exceedance_is_rayleigh_for_an_isotropic_covariance():
    s = 2e-5
    for r in (1e-5, 3e-5, 8e-5):
        expected = math.exp(-r * r / (2 * s * s))
        assert amplitude_exceedance(np.diag([s * s, s * s]), r) == pytest.approx(expected, abs=1e-9)


def test_exceedance_and_quantile_of_an_elongated_covariance():
    cov = np.array([[4.0, 1.5], [1.5, 1.0]]) * 1e-10
    samples = np.random.default_rng(3).multivariate_normal([0.0, 0.0], cov, 400_000)
    length = np.hypot(samples[:, 0], samples[:, 1])
    for r in (1e-5, 2e-5, 4e-5):
        assert amplitude_exceedance(cov, r) == pytest.approx(np.mean(length > r), abs=0.003)
    for p in (0.5, 0.95):
        assert amplitude_exceedance(cov, amplitude_quantile(cov, p)) == pytest.approx(1 - p, abs=1e-8)


def test_the_amplitude_is_the_metric_s_for_a_free_decay():
    # cosim.metrics: A_r = sqrt(x^2 + ((x' + sigma x) / w_d)^2); a deterministic (x, x')
    # gives a degenerate "covariance" (x, x')(x, x')^T whose trace is A_r^2
    w, zeta, x, xd = 3.6, 0.024, 2e-5, -1e-4
    m = residual_amplitude_covariance(np.outer([x, xd], [x, xd]), w, zeta)
    wd = w * math.sqrt(1 - zeta**2)
    assert math.sqrt(np.trace(m)) == pytest.approx(math.hypot(x, (xd + zeta * w * x) / wd), rel=1e-12)


def test_the_command_prints_the_law_at_every_point(capsys):
    assert noise_floor_bound.main(["--no-grid"]) == 0
    out = capsys.readouterr().out
    from mastsway.schedule import table_a2_points

    for p in table_a2_points():
        assert p.name in out
    assert "seed: 12 independent draws, one per point, all meet 0.2% with probability" in out


def test_a_larger_effort_weight_lowers_the_noise_floor():
    # less feedback passes less of the accelerometer's noise into the sway
    from mastsway.schedule import table_a2_points

    point = table_a2_points()[0]
    low, high = (noise_floor_bound.point_laws(point, design_parameters={"effort_weight": rho})[0]
                 for rho in (0.01, 0.08))
    assert high.sigma < low.sigma and high.exceedance < low.exceedance


def test_bad_options_are_one_line(capsys, tmp_path):
    assert noise_floor_bound.main(["--step", "0", "--no-grid"]) == 2
    assert "--step 0.0" in capsys.readouterr().err
    assert noise_floor_bound.main(["--no-grid", "--measured", str(tmp_path)]) == 2
    assert "no results.parquet" in capsys.readouterr().err
    (tmp_path / "results.parquet").write_bytes(b"PAR1 not really")
    assert noise_floor_bound.main(["--no-grid", "--measured", str(tmp_path)]) == 2
    assert "results.parquet is not readable" in capsys.readouterr().err
