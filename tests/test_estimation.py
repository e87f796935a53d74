"""Tests of sensing, the three estimators and collision prediction (hgm.inference)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from scipy.stats import chi2

from hgm.errors import InputError
from hgm.inference.control.collision import collision_risk, collision_risk_mc
from hgm.inference.estimation.ekf import KalmanFilter
from hgm.inference.estimation.estimator import Estimate, EstimatorConfig, check_start, transition
from hgm.inference.estimation.particle_filter import ParticleFilter
from hgm.inference.estimation.sensing import Sensor, SensorConfig
from hgm.inference.estimation.smoother import FactorGraphSmoother, PlanConfig
from hgm.sim.mission import DynamicObstacle, Mission, StaticObstacle

Q, T, DT = 10, 120, 0.25


@pytest.fixture(scope="module")
def mission() -> Mission:
    """A 10-UAV mission whose obstacles lie away from the synthetic trajectories."""
    targets = np.random.default_rng(0).uniform(0, 1000, (Q, 2))
    return Mission(depot=np.array([500.0, 500.0]), targets=targets, uavs=Q)


def _synthetic(seed: int, commanded: bool, cfg: EstimatorConfig, latency: int = 0,
               dropout: float = 0.0) -> dict:
    """Trajectories drawn from the estimators' motion model, with their measurements."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(300, 700, (Q, 2))
    v = rng.normal(0, 5, (Q, 2))
    sensor = Sensor(SensorConfig(cfg.sigma_meas, dropout, latency), rng.spawn(1)[0])
    heading = rng.uniform(0, 2 * np.pi, Q)
    speed = rng.uniform(5, 20, Q)
    out: dict[str, list] = {"x": [np.hstack([p, v])], "u": [None], "z": [None], "tm": [None]}
    f, _, qc = transition(DT, cfg, commanded=False)
    for k in range(1, T + 1):
        if commanded:
            heading += 0.2 * np.sin(0.05 * k + np.arange(Q))
            u = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1)
            v = u + rng.normal(0, cfg.sigma_u, (Q, 2))
            p = p + DT * v + rng.normal(0, cfg.sigma_w * np.sqrt(DT), (Q, 2))
        else:
            x = np.hstack([p, v]) @ f.T + rng.normal(size=(Q, 4)) @ np.linalg.cholesky(qc).T
            p, v, u = x[:, :2], x[:, 2:], None
        meas = sensor.measure(p, k * DT)
        out["x"].append(np.hstack([p, v]))
        out["u"].append(u)
        out["z"].append(meas.z)
        out["tm"].append(meas.t_meas)
    return out


def _run(est, data: dict, mission: Mission) -> tuple[float, float, float, float]:  # noqa: ANN001
    """Position RMSE, raw-measurement RMSE, ANEES, and the fraction of steps whose
    swarm-averaged NEES lies inside the two-sided 99 % chi-square interval."""
    x = data["x"]
    est.init(mission, x[0][:, :2], 0.0, x[0][:, 2:])
    err, raw, nees = [], [], []
    for k in range(1, T + 1):
        r = est.update(data["z"][k], k * DT, command=data["u"][k], meas_time=data["tm"][k])
        d = r.mean - x[k]
        if k > 10:
            err.append(d[:, :2])
            raw.append(data["z"][k] - x[k][:, :2])
            nees.append(np.einsum("qi,qij,qj->q", d, np.linalg.inv(r.cov), d))
    e, z, n = np.array(err), np.array(raw), np.array(nees)
    lo, hi = chi2.ppf([0.005, 0.995], 4 * Q) / Q
    per_step = n.mean(axis=1)
    return (float(np.sqrt(np.mean(np.sum(e**2, -1)))),
            float(np.sqrt(np.nanmean(np.sum(z**2, -1)))), float(n.mean()),
            float(np.mean((per_step > lo) & (per_step < hi))))


ESTIMATORS = {
    "smoother": lambda cfg: FactorGraphSmoother(cfg),
    "kalman": lambda cfg: KalmanFilter(cfg),
    "particle": lambda cfg: ParticleFilter(cfg, n_particles=500, seed=0),
}


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
@pytest.mark.parametrize("commanded,latency,dropout", [(True, 0, 0.0), (True, 2, 0.2),
                                                        (False, 0, 0.0)])
def test_estimators_beat_measurements_and_are_consistent(
        mission: Mission, name: str, commanded: bool, latency: int, dropout: float) -> None:
    """On trajectories drawn from the model, position RMSE is below the raw measurements'
    (below half with known commands), the ANEES of the 4-D state is within 4 +- 1.5 and
    at least 85 % of the steps lie inside the 99 % chi-square bounds of the swarm NEES."""
    cfg = EstimatorConfig()
    data = _synthetic(1, commanded, cfg, latency, dropout)
    rmse, raw, anees, frac = _run(ESTIMATORS[name](cfg), data, mission)
    assert rmse < (0.5 if commanded else 0.75) * raw
    assert 2.5 < anees < 5.5
    assert frac >= 0.85


def test_smoother_matches_kalman_filter(mission: Mission) -> None:
    """With only linear factors the smoother's filtered estimates equal the Kalman
    filter's (same model): means within 1e-6 m, covariances within 1e-6."""
    cfg = EstimatorConfig()
    data = _synthetic(2, True, cfg)
    sm, kf = FactorGraphSmoother(cfg), KalmanFilter(cfg)
    for e in (sm, kf):
        e.init(mission, data["x"][0][:, :2], 0.0, data["x"][0][:, 2:])
    for k in range(1, 30):
        a = sm.update(data["z"][k], k * DT, command=data["u"][k])
        b = kf.update(data["z"][k], k * DT, command=data["u"][k])
        np.testing.assert_allclose(a.mean, b.mean, atol=1e-6)
        np.testing.assert_allclose(a.cov, b.cov, atol=1e-6)


def test_smoother_lagged_estimate(mission: Mission) -> None:
    """smoothed(0) is the filtered estimate just returned; smoothed(lag) is the state of
    ``lag`` steps back (its time) and, on trajectories drawn from the model, closer to the
    truth than the filtered estimates were (RMSE at most 0.9 x theirs over 110 steps);
    beyond the window there is none; a negative lag is refused."""
    cfg = EstimatorConfig()
    data = _synthetic(5, True, cfg)
    sm = FactorGraphSmoother(cfg)
    sm.init(mission, data["x"][0][:, :2], 0.0, data["x"][0][:, 2:])
    lag = cfg.window - 1
    assert sm.smoothed(0) is None  # no update yet
    filt, lagged = [], []
    for k in range(1, T + 1):
        r = sm.update(data["z"][k], k * DT, command=data["u"][k])
        t0, p0 = sm.smoothed(0)
        assert t0 == k * DT
        np.testing.assert_array_equal(p0, r.mean[:, :2])
        got = sm.smoothed(lag)
        assert (got is None) == (k < lag)
        if k > 10:
            filt.append(r.mean[:, :2] - data["x"][k][:, :2])
        if got is not None and k - lag > 10:
            assert got[0] == pytest.approx((k - lag) * DT)
            lagged.append(got[1] - data["x"][k - lag][:, :2])
    assert sm.smoothed(cfg.window) is None
    rmse = lambda e: float(np.sqrt(np.mean(np.sum(np.array(e) ** 2, -1))))  # noqa: E731
    assert rmse(lagged) <= 0.9 * rmse(filt), (rmse(lagged), rmse(filt))
    with pytest.raises(InputError, match="lag"):
        sm.smoothed(-1)


def test_smoother_matches_kalman_filter_in_the_wind_model(mission: Mission) -> None:
    """With the wind latent on (wind_sigma > 0, commands = air velocities) the Kalman
    filter's wind-model prediction gives the smoother's filtered estimates: means within
    1e-6 m, covariances within 1e-6; and it differs from the still-air filter's."""
    cfg = EstimatorConfig(wind_sigma=1.5)
    data = _synthetic(3, True, EstimatorConfig())
    sm, kf, still = FactorGraphSmoother(cfg), KalmanFilter(cfg), KalmanFilter(EstimatorConfig())
    for e in (sm, kf, still):
        e.init(mission, data["x"][0][:, :2], 0.0, data["x"][0][:, 2:])
    for k in range(1, 30):
        a = sm.update(data["z"][k], k * DT, command=data["u"][k])
        b = kf.update(data["z"][k], k * DT, command=data["u"][k])
        c = still.update(data["z"][k], k * DT, command=data["u"][k])
        np.testing.assert_allclose(a.mean, b.mean, atol=1e-6)
        np.testing.assert_allclose(a.cov, b.cov, atol=1e-6)
    assert np.abs(b.cov - c.cov).max() > 1e-3


def test_sensor_seeded_dropouts_and_latency() -> None:
    """Same seed, same measurements; the dropout rate is near the configured one
    (binomial 4 sigma) and latency delays the measurement by whole steps."""
    pos = np.zeros((50, 2))
    a = Sensor(SensorConfig(1.0, 0.3, 0), 5)
    b = Sensor(SensorConfig(1.0, 0.3, 0), 5)
    za = np.array([a.measure(pos, k).z for k in range(40)])
    zb = np.array([b.measure(pos, k).z for k in range(40)])
    np.testing.assert_array_equal(za, zb)
    rate = np.mean(np.isnan(za[..., 0]))
    assert abs(rate - 0.3) < 4 * np.sqrt(0.3 * 0.7 / za[..., 0].size)
    late = Sensor(SensorConfig(1.0, 0.0, 2), 0)
    first = late.measure(pos, 0.0)
    assert np.all(np.isnan(first.z))
    late.measure(pos + 1, 1.0)
    m = late.measure(pos + 2, 2.0)
    assert m.t_meas == 0.0 and np.all(np.abs(m.z) < 6)


@pytest.mark.parametrize("make", [
    lambda: SensorConfig(sigma=0.0),
    lambda: SensorConfig(sigma=-1.0),
    lambda: SensorConfig(dropout=1.0),
    lambda: SensorConfig(latency=-1),
    lambda: EstimatorConfig(sigma_meas=0.0),
    lambda: EstimatorConfig(sigma_u=float("nan")),
    lambda: EstimatorConfig(window=0),
    lambda: PlanConfig(k_rep=-1.0),
    lambda: ParticleFilter(n_particles=1),
])
def test_bad_configs_raise_input_error(make) -> None:  # noqa: ANN001
    """Non-positive noise, impossible probabilities and limits: one-line InputError."""
    with pytest.raises(InputError) as err:
        make()
    assert "\n" not in str(err.value)


def test_bad_estimator_inputs(mission: Mission) -> None:
    """A start inside an obstacle, outside the area, wrong shapes, half-NaN rows and
    time going backwards are InputErrors naming the problem."""
    m = mission.replace(static_obstacles=(StaticObstacle((100.0, 100.0), 30.0),))
    start = np.full((Q, 2), 500.0)
    start[3] = [105.0, 95.0]
    with pytest.raises(InputError, match="UAV 3 lies inside obstacle 0"):
        check_start(m, start)
    start[3] = [-5.0, 10.0]
    with pytest.raises(InputError, match="outside the area"):
        check_start(m, start)
    kf = KalmanFilter()
    kf.init(mission, np.full((Q, 2), 500.0))
    with pytest.raises(InputError, match="shape"):
        kf.update(np.zeros((Q - 1, 2)), 1.0)
    half = np.zeros((Q, 2))
    half[0, 0] = np.nan
    with pytest.raises(InputError, match="half NaN"):
        kf.update(half, 1.0)
    with pytest.raises(InputError, match="after"):
        kf.update(np.zeros((Q, 2)), 0.0)


class _Failing:
    """Stands in for the GTSAM smoother and raises like an indeterminate system."""

    def __init__(self, inner) -> None:  # noqa: ANN001
        self.inner = inner
        self.armed = False

    def update(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        if self.armed:
            raise RuntimeError("Indeterminant linear system detected (forced)")
        return self.inner.update(*args, **kwargs)

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self.inner, name)


def test_smoother_failure_is_caught_logged_and_recovers(mission: Mission,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    """A RuntimeError inside GTSAM is logged as one warning; plan returns None, update
    returns the prediction, and the smoother then works again from its last estimate."""
    cfg = EstimatorConfig()
    data = _synthetic(3, True, cfg)
    sm = FactorGraphSmoother(cfg)
    sm.init(mission, data["x"][0][:, :2], 0.0, data["x"][0][:, 2:])
    for k in range(1, 6):
        sm.update(data["z"][k], k * DT, command=data["u"][k])
    wrapper = _Failing(sm._smoother)
    sm._smoother = wrapper
    wrapper.armed = True
    with caplog.at_level(logging.WARNING, logger="hgm.inference.estimation.smoother"):
        assert sm.plan(data["u"][6], 6 * DT) is None
    assert sm.failures == 1 and "plan failed" in caplog.text
    # The restart replaced the failing object; arm a new one for the update.
    wrapper = _Failing(sm._smoother)
    sm._smoother = wrapper
    wrapper.armed = True
    est = sm.update(data["z"][6], 6 * DT, command=data["u"][6])
    assert sm.failures == 2 and np.all(np.isfinite(est.mean))
    for k in range(7, 20):
        est = sm.update(data["z"][k], k * DT, command=data["u"][k])
    assert np.sqrt(np.mean(np.sum((est.pos - data["x"][19][:, :2]) ** 2, -1))) < 2 * cfg.sigma_meas


def _two_uav_mission(**kw) -> Mission:  # noqa: ANN003
    return Mission(depot=np.array([0.0, 0.0]), targets=np.array([[900.0, 900.0], [800.0, 100.0]]),
                   uavs=2, **kw)


@pytest.mark.parametrize("offset,sv", [(0.0, 0.5), (8.0, 0.5), (12.0, 1.0), (5.0, 2.0)])
def test_pair_collision_probability_matches_monte_carlo(offset: float, sv: float) -> None:
    """Closed-form probability of a head-on pair coming below d_min within the horizon
    agrees with Monte Carlo (20000 samples) within 0.03."""
    m = _two_uav_mission()
    mean = np.array([[400.0, 500.0, 10.0, 0.0], [600.0, 500.0 + offset, -10.0, 0.0]])
    cov = np.stack([np.diag([4.0, 4.0, sv**2, sv**2])] * 2)
    est = Estimate(mean, cov, 0.0)
    risk = collision_risk(est, m, horizon=15.0, n_times=61)
    mc, _ = collision_risk_mc(est, m, horizon=15.0, n_samples=20000, seed=1)
    assert abs(risk.pair_probability[0, 1] - mc[0, 1]) < 0.03
    assert risk.pair_probability[0, 1] == risk.pair_probability[1, 0]
    assert risk.min_separation[0] == pytest.approx(offset, abs=1.0)


@pytest.mark.parametrize("lateral", [25.0, 32.0, 40.0])
def test_obstacle_collision_probability_matches_monte_carlo(lateral: float) -> None:
    """Closed-form probability of passing a static and a dynamic obstacle below d_min
    agrees with Monte Carlo within 0.03."""
    dyn = DynamicObstacle(15.0, ((0.0, 700.0, 400.0), (100.0, 700.0, 1400.0)))
    m = _two_uav_mission(static_obstacles=(StaticObstacle((300.0, 500.0), 20.0),),
                         dynamic_obstacles=(dyn,))
    mean = np.array([[200.0, 500.0 + lateral, 15.0, 0.0], [600.0, 500.0 + lateral, 15.0, 0.0]])
    cov = np.stack([np.diag([9.0, 9.0, 1.0, 1.0])] * 2)
    est = Estimate(mean, cov, 0.0)
    risk = collision_risk(est, m, horizon=12.0, n_times=97, exclude_depot=False)
    _, mc = collision_risk_mc(est, m, horizon=12.0, n_samples=20000, seed=2, exclude_depot=False)
    np.testing.assert_allclose(risk.obstacle_probability, mc, atol=0.03)
    assert risk.obstacle_probability.max() > 0.05


def test_collision_risk_masks_and_surprise() -> None:
    """Far-apart UAVs have ~zero risk; inactive UAVs and depot-zone pairs are not
    counted; surprise is -ln(1 - p)."""
    m = _two_uav_mission()
    mean = np.array([[400.0, 500.0, 10.0, 0.0], [600.0, 500.0, -10.0, 0.0]])
    cov = np.stack([np.diag([1.0, 1.0, 0.01, 0.01])] * 2)
    est = Estimate(mean, cov, 0.0)
    hot = collision_risk(est, m, horizon=15.0)
    assert hot.probability.min() > 0.99
    np.testing.assert_allclose(hot.surprise, -np.log1p(-np.minimum(hot.probability, 1 - 1e-12)))
    off = collision_risk(est, m, horizon=15.0, active=np.array([True, False]))
    assert off.probability.max() == 0.0
    far = Estimate(np.array([[100.0, 900.0, 0.0, 0.0], [900.0, 100.0, 0.0, 0.0]]), cov, 0.0)
    assert collision_risk(far, m, horizon=15.0).probability.max() < 1e-12
    depot = Estimate(np.array([[5.0, 5.0, 1.0, 0.0], [6.0, 5.0, -1.0, 0.0]]), cov, 0.0)
    assert collision_risk(depot, m, horizon=5.0).probability.max() == 0.0
    with pytest.raises(InputError, match="horizon"):
        collision_risk(est, m, horizon=0.0)
