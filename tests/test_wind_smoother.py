"""The flight log type and the GTSAM wind smoother against the truth and a dense oracle."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_logs import breezy, random_logs

from hgm.errors import InputError
from hgm.flight_log import FlightLog
from hgm.wind_smoother import SmootherConfig, dense_problem, smooth_wind


def _truth_at_midpoints(wind, track, times, t_mid):  # noqa: ANN001, ANN202
    p = np.column_stack([np.interp(t_mid, times, track[:, 0]), np.interp(t_mid, times, track[:, 1])])
    return wind(p)


def test_flight_log_rejects_bad_input():
    """Shapes, non-finite values, non-increasing times and non-positive sigma raise one InputError."""
    t = np.arange(4.0)
    ok = {"t": t, "gnss": np.zeros((4, 2)), "air_velocity": np.zeros((3, 2)), "gnss_sigma": 3.0,
          "airspeed": 20.0}
    FlightLog(**ok)
    bad = [{"gnss": np.zeros((3, 2))}, {"air_velocity": np.zeros((4, 2))},
           {"t": np.array([0.0, 1.0, 1.0, 2.0])}, {"gnss": np.full((4, 2), np.nan)},
           {"gnss_sigma": 0.0}, {"airspeed": -1.0}, {"t": np.zeros(1), "gnss": np.zeros((1, 2)),
                                                     "air_velocity": np.zeros((0, 2))}]
    for change in bad:
        with pytest.raises(InputError, match="flight log"):
            FlightLog(**{**ok, **change})


def test_smoother_matches_dense_least_squares():
    """On a tiny log the GTSAM mean and wind marginals equal numpy's dense least squares."""
    rng = np.random.default_rng(4)
    t = np.cumsum(np.concatenate([[0.0], rng.uniform(0.5, 1.5, 6)]))
    log = FlightLog(t=t, gnss=rng.normal(0, 50, (7, 2)), air_velocity=rng.normal(0, 20, (6, 2)),
                    gnss_sigma=3.0, airspeed=20.0)
    config = SmootherConfig(wind_walk_sd=0.3, motion_sd=0.7, first_wind_sd=10.0)
    res = smooth_wind(log, config)
    a, b = dense_problem(log, config)
    z = np.linalg.lstsq(a, b, rcond=None)[0]
    cov = np.linalg.inv(a.T @ a)
    n = log.n_fixes
    np.testing.assert_allclose(res.position, z[:2 * n].reshape(n, 2), atol=1e-7)
    np.testing.assert_allclose(res.wind, z[2 * n:].reshape(n - 1, 2), atol=1e-7)
    for i in range(n - 1):
        j = 2 * n + 2 * i
        np.testing.assert_allclose(res.wind_cov[i], cov[j:j + 2, j:j + 2], atol=1e-8)


def test_wind_rmse_along_path_at_default_gnss_noise():
    """Smoothed wind along flown paths in a breezy field (5 m/s + swirl) has RMSE <= 1 m/s (3 m GNSS)."""
    wind = breezy()
    logs, tracks, times = random_logs(wind, 12, seed=11)
    errs = []
    for log, tr, tt in zip(logs, tracks, times, strict=True):
        res = smooth_wind(log, covariances=False)
        errs.append(res.wind - _truth_at_midpoints(wind, tr, tt, res.t_mid))
    e = np.concatenate(errs)
    rmse = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    # measured 0.30 m/s (vector RMSE) with the default config; the target is 1 m/s
    assert rmse <= 1.0, rmse


def test_covariance_calibrated_when_the_model_holds():
    """On logs drawn from the smoother's own random-walk model, mean z^2 of the wind errors is 2 +- 0.25."""
    rng = np.random.default_rng(5)
    config = SmootherConfig()
    z2 = []
    for _ in range(40):
        n = 120
        t = np.arange(n, dtype=float)
        w = np.cumsum(rng.normal(0, config.wind_walk_sd, (n - 1, 2)), axis=0) + rng.normal(0, 5, 2)
        air = rng.normal(0, 1, (n - 1, 2)) + np.array([15.0, 5.0])
        x = np.vstack([np.zeros(2), np.cumsum(air + w + rng.normal(0, config.motion_sd, (n - 1, 2)),
                                              axis=0)])
        log = FlightLog(t=t, gnss=x + rng.normal(0, 3.0, x.shape), air_velocity=air, gnss_sigma=3.0,
                        airspeed=20.0)
        res = smooth_wind(log, config)
        e = res.wind - w
        z2.append(np.einsum("ti,tij,tj->t", e, np.linalg.inv(res.wind_cov), e))
    # 40 x 119 strongly autocorrelated terms: the Monte Carlo sd of the mean is about 0.1
    assert abs(np.mean(np.concatenate(z2)) - 2.0) < 0.25


def test_covariance_conservative_on_the_analytic_field():
    """In the analytic breezy field (not a random walk) mean z^2 stays within a factor 2.5 of 2."""
    wind = breezy()
    logs, tracks, times = random_logs(wind, 12, seed=12)
    z2 = []
    for log, tr, tt in zip(logs, tracks, times, strict=True):
        res = smooth_wind(log)
        e = res.wind - _truth_at_midpoints(wind, tr, tt, res.t_mid)
        z2.append(np.einsum("ti,tij,tj->t", e, np.linalg.inv(res.wind_cov), e))
    m = float(np.mean(np.concatenate(z2)))
    # measured about 1.1-1.2 with the default walk sd 0.2 m/s/sqrt(s) (a little conservative)
    assert 0.8 < m < 5.0, m
