"""Closed-loop tests: potential field plus GTSAM smoothing on noisy measurements."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from experiment_scripts import load_script

from hgm.errors import InputError
from hgm.inference.control.guarded_motion import (
    GuardConfig,
    check_scenario,
    flight_metrics,
    run_guarded,
    sector_routes,
)
from hgm.inference.control.motion_choice import WordPreference
from hgm.inference.estimation.sensing import SensorConfig
from hgm.inference.estimation.smoother import FactorGraphSmoother
from hgm.sim.metrics import plan_metrics
from hgm.sim.mission import DynamicObstacle, Mission


@pytest.fixture(scope="module")
def head_on() -> tuple[Mission, list[list[int]]]:
    """Two UAVs that cross the same line in opposite directions, 3 m apart."""
    targets = np.array([[100.0, 500.0], [900.0, 500.0], [900.0, 503.0], [100.0, 503.0]])
    return Mission(depot=np.array([500.0, 50.0]), targets=targets, uavs=2), [[0, 1], [2, 3]]


@pytest.fixture(scope="module")
def head_on_flight(head_on):  # noqa: ANN001, ANN201
    m, routes = head_on
    return run_guarded(m, routes, GuardConfig(), seed=0)


def test_head_on_never_below_d_min(head_on, head_on_flight) -> None:  # noqa: ANN001
    """Straight legs would collide head-on; flown in closed loop on noisy measurements
    the two UAVs keep at least d_min apart and reach every target."""
    m, routes = head_on
    assert plan_metrics(m, routes)["uav_collisions"] >= 1
    met = flight_metrics(m, head_on_flight)
    assert met["uav_collisions"] == 0
    assert met["min_separation"] >= m.d_min
    assert met["targets_reached"] == m.n_targets and met["landed"] == 2


def test_closed_loop_rmse_below_half_the_noise(head_on_flight) -> None:  # noqa: ANN001
    """In the loop the smoother's position RMSE is at most half the measurement RMSE,
    and the smoothing step never failed."""
    assert head_on_flight.position_rmse() <= 0.5 * head_on_flight.measurement_rmse()
    assert head_on_flight.failures == 0


def test_the_loop_records_the_fixed_lag_smoothed_positions(head_on_flight) -> None:  # noqa: ANN001
    """The flight records the smoother's positions window - 1 steps back, filed under the
    step they belong to: none for the last steps, and closer to the truth than the
    filtered estimates (a step's misfiling would add about 2 m, the distance flown)."""
    f = head_on_flight
    lag = f.extra["smoothed_lag"]
    assert lag == GuardConfig().estimator.window - 1
    sm = f.extra["smoothed"]
    assert sm.shape == f.pos.shape and np.isnan(sm[:, -lag:]).all()
    assert np.isfinite(sm[:, lag:-lag]).all()
    assert f.smoothed_rmse() < f.position_rmse()


def test_dynamic_obstacle_crossing_is_avoided() -> None:
    """A dynamic obstacle that crosses the straight path exactly when the UAV passes is
    avoided (clearance >= d_min) and the target is still reached."""
    dyn = DynamicObstacle(20.0, ((0.0, 500.0, 700.0), (60.0, 500.0, 100.0)))
    m = Mission(depot=np.array([100.0, 500.0]), targets=np.array([[900.0, 500.0]]), uavs=1,
                dynamic_obstacles=(dyn,))
    assert plan_metrics(m, [[0]])["obstacle_collisions"] >= 1
    f = run_guarded(m, [[0]], GuardConfig(), seed=1)
    met = flight_metrics(m, f)
    assert met["obstacle_collisions"] == 0
    assert met["min_obstacle_clearance"] >= m.d_min
    assert met["targets_reached"] == 1 and met["landed"] == 1
    assert f.risk.max() > 0.01  # the collision prediction saw it coming


class _Flaky:
    """Wraps the GTSAM smoother; every ``period``-th update call raises RuntimeError."""

    def __init__(self, inner, period: int) -> None:  # noqa: ANN001
        self.inner, self.period, self.calls = inner, period, 0

    def update(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        self.calls += 1
        if self.calls % self.period == 0:
            raise RuntimeError("Indeterminant linear system detected (forced)")
        return self.inner.update(*args, **kwargs)

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self.inner, name)


class _FlakySmoother(FactorGraphSmoother):
    def _new_smoother(self):  # noqa: ANN202
        return _Flaky(super()._new_smoother(), period=37)


def test_forced_gtsam_failures_fall_back_and_never_crash(
        head_on, caplog: pytest.LogCaptureFixture) -> None:  # noqa: ANN001
    """GTSAM failures forced every 37th call are caught and logged; the flight completes
    on the potential-field fallback without a collision."""
    m, routes = head_on
    with caplog.at_level(logging.WARNING, logger="hgm.inference.estimation.smoother"):
        f = run_guarded(m, routes, GuardConfig(max_time=60.0), seed=0,
                        smoother=_FlakySmoother())
    assert f.failures >= 5
    assert caplog.text.count("failed at t=") == f.failures
    met = flight_metrics(m, f)
    assert met["uav_collisions"] == 0
    assert np.all(np.isfinite(f.est))


def test_latency_and_dropouts_in_the_loop(head_on) -> None:  # noqa: ANN001
    """With 20 % dropouts and one step of latency the loop still flies without collision
    and its estimates beat the raw measurements."""
    m, routes = head_on
    cfg = GuardConfig(sensor=SensorConfig(sigma=2.0, dropout=0.2, latency=1), max_time=70.0)
    f = run_guarded(m, routes, cfg, seed=3)
    met = flight_metrics(m, f)
    assert met["uav_collisions"] == 0
    e = np.linalg.norm(f.est[..., :2] - f.pos, axis=-1)[f.airborne]
    assert np.sqrt(np.mean(e**2)) < 2.0 * np.sqrt(2) * 0.5


def test_bad_loop_inputs() -> None:
    """Unknown modes, sensor/estimator noise mismatches, a bad word rule or threshold, a
    motion-word preference that does not disprefer conflicts and parked obstacles over a
    target are one-line InputErrors."""
    with pytest.raises(InputError, match="mode"):
        GuardConfig(mode="magic")
    with pytest.raises(InputError, match="differ"):
        GuardConfig(sensor=SensorConfig(sigma=3.0))
    with pytest.raises(InputError, match="risk_threshold"):
        GuardConfig(risk_threshold=1.5)
    with pytest.raises(InputError, match="word_rule"):
        GuardConfig(word_rule="magic")
    with pytest.raises(InputError, match="conflict_nats"):
        GuardConfig(word_preference=WordPreference(conflict_nats=0.5))
    with pytest.raises(InputError, match="escape_horizon"):
        GuardConfig(escape_horizon=float("nan"))
    dyn = DynamicObstacle(20.0, ((0.0, 500.0, 700.0), (60.0, 900.0, 505.0)))
    m = Mission(depot=np.array([100.0, 500.0]), targets=np.array([[900.0, 500.0]]), uavs=1,
                dynamic_obstacles=(dyn,))
    with pytest.raises(InputError, match="parks on target 0"):
        check_scenario(m)
    with pytest.raises(InputError, match="parks on target 0"):
        run_guarded(m, [[0]])


def test_sector_routes_cover_every_target(small_mission: Mission) -> None:
    """The simple allocation visits every target exactly once with one route per UAV."""
    routes = sector_routes(small_mission)
    assert len(routes) == small_mission.uavs
    assert sorted(i for r in routes for i in r) == list(range(small_mission.n_targets))


def test_bench_motion_smoke(capsys: pytest.CaptureFixture[str]) -> None:
    """The benchmark script runs end to end on a tiny case and prints both modes."""
    mod = load_script("bench_motion")
    assert mod.main(["--uavs", "2", "--scenarios", "1", "--targets", "4",
                     "--max-time", "15"]) == 0
    out = capsys.readouterr().out
    assert "smoothed" in out and "raw" in out


def test_escape_manoeuvres_respect_the_limits() -> None:
    """Every escape manoeuvre moves at most ``v_max dt`` per step and turns at most
    ``phi_max dt`` per step; a UAV at rest may leave in any direction."""
    from hgm.inference.control.escape import escape_paths, escape_velocities

    dt, v_max, phi = 0.25, 20.0, 1.0
    start = np.array([[0.0, 0.0], [10.0, 5.0]])
    vel = np.array([[20.0, 0.0], [0.0, 0.0]])
    paths = escape_paths(start, vel, v_max, phi, dt, steps=16)
    assert paths.shape[:3] == (2, paths.shape[1], 16) and paths.shape[1] > 10
    steps = np.diff(np.concatenate([np.broadcast_to(start[:, None, None], (2, paths.shape[1], 1, 2)),
                                    paths], axis=2), axis=2)
    speed = np.linalg.norm(steps, axis=-1)
    assert speed.max() <= v_max * dt + 1e-9
    moving = speed[0] > 1e-9
    heading = np.arctan2(steps[0, ..., 1], steps[0, ..., 0])
    first = heading[:, 0][moving[:, 0]]
    assert np.all(np.abs(first) <= phi * dt + 1e-9)  # from heading 0, one step of turn
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading, axis=1))))
    assert np.all(turn[moving[:, 1:] & moving[:, :-1]] <= phi * dt + 1e-9)
    rest_dirs = np.unique(np.round(np.arctan2(steps[1, :, 0, 1], steps[1, :, 0, 0]), 6))
    assert rest_dirs.size >= 16  # free heading at rest
    first = escape_velocities(start[0], vel[0], v_max, phi, dt)
    assert np.all(np.linalg.norm(first, axis=1) <= v_max + 1e-9)
    assert np.all(np.abs(np.arctan2(first[:, 1], first[:, 0])) <= phi * dt + 1e-9)


def test_escape_clearance_sees_a_closing_pocket() -> None:
    """In the open a UAV has a way out; ringed by obstacles closing in, it has none."""
    from hgm.inference.control.escape import escape_clearance

    s = 16
    t = np.arange(1, s + 1) * 0.25
    far = np.zeros((1, s, 3))
    far[0] = [500.0, 500.0, 20.0]
    ok = escape_clearance(np.zeros((1, 2)), np.array([[20.0, 0.0]]), far, 20.0, 1.0, 0.25,
                          10.0, 0.0)
    assert ok[0] > 0
    ring = []
    for a in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        rad = np.maximum(60.0 - 10.0 * t, 25.0)  # centres close in from 60 m to 25 m
        ring.append(np.column_stack([rad * np.cos(a), rad * np.sin(a), np.full(s, 15.0)]))
    trapped = escape_clearance(np.zeros((1, 2)), np.array([[20.0, 0.0]]), np.stack(ring),
                               20.0, 1.0, 0.25, 10.0, 0.0)
    assert trapped[0] < 0
    assert np.isinf(escape_clearance(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((0, s, 3)),
                                     20.0, 1.0, 0.25, 10.0, 0.0)[0])


def test_escape_look_ahead_avoids_the_pocket_a_dynamic_obstacle_closes() -> None:
    """Acceptance scenario 179 (10 UAVs, 25 targets, 10 static + 5 dynamic obstacles): a
    dynamic obstacle closes a pocket between two static ones (gap 14.5 m < 2 d_min) behind
    a UAV. Without the escape look-ahead the UAV is squeezed to 6.7 m of an obstacle
    (d_min 10 m); with it the UAV keeps d_min and every target is still reached (the
    default threshold word rule)."""
    from hgm.sim.mission import random_mission

    m = random_mission(179, n_targets=25, uavs=10, n_static_obstacles=10, n_dynamic_obstacles=5)
    check_scenario(m)
    routes = sector_routes(m)
    old = flight_metrics(m, run_guarded(m, routes, GuardConfig(escape_horizon=0.0), seed=179))
    new = flight_metrics(m, run_guarded(m, routes, GuardConfig(), seed=179))
    assert old["obstacle_collisions"] > 0 and old["min_obstacle_clearance"] < m.d_min
    assert new["obstacle_collisions"] == 0 and new["min_obstacle_clearance"] >= m.d_min
    assert new["uav_collisions"] == 0 and new["targets_reached"] == m.n_targets
