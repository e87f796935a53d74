"""Flight in a site: wind-triangle guidance, reported limits, hidden obstacles, calm = still air."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.mission import DynamicObstacle, Mission, StaticObstacle, random_mission
from hgm.sim.motion import MotionConfig, _fly, fly, wind_triangle
from hgm.sim.site import Site, make_site

FIELDS = ("t", "pos", "vel", "u_att", "u_rep", "leg", "done", "reached", "arrival", "air",
          "air_mean", "wind_limited_s")


def uniform_site(u: float, v: float, gust_sd: float = 0.0, hidden=None) -> Site:
    """A 3 x 3 site of uniform wind (u, v) over [-1000, 3000]^2 m."""
    x = np.array([-1000.0, 1000.0, 3000.0])
    return Site(x, x, np.full((3, 3), u), np.full((3, 3), v), gust_sd=gust_sd,
                hidden=np.zeros((0, 3)) if hidden is None else np.asarray(hidden, dtype=float))


def sector_routes(mission: Mission) -> list[list[int]]:
    """Targets split by angle around the depot, sorted by angle within each UAV."""
    rel = mission.targets - mission.depot
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))
    return [[int(i) for i in part] for part in np.array_split(order, mission.uavs)]


def assert_same_flight(a, b) -> None:
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_calm_site_flies_exactly_as_still_air(seed):
    """A calm site, through the wind code path and through fly(), gives the still-air
    trajectories array-equal (missions with static and dynamic obstacles, 4 UAVs)."""
    m = random_mission(seed, n_targets=16, uavs=4, n_static_obstacles=3, n_dynamic_obstacles=2)
    routes = sector_routes(m)
    still = fly(m, routes)
    calm = make_site("calm", seed)
    assert_same_flight(still, fly(m, routes, site=calm, seed=seed))
    assert_same_flight(still, _fly(m, routes, MotionConfig(), calm, seed))  # wind path, zero wind
    assert np.array_equal(still.air, still.vel) and not still.wind_limited


def test_wind_triangle_closed_form():
    """Feasible asks are flown exactly (air + wind = asked ground velocity); infeasible
    ones cancel the cross wind at full airspeed; uncompensable winds are flagged."""
    v_des = np.array([20 + 0j, 5 + 0j, 20 + 0j, 20 + 0j, 20 + 0j])
    wind = np.array([3 + 4j, 0 - 6j, 0 + 12j, 0 + 25j, -22 + 0j])
    air, lim = wind_triangle(v_des, wind, 20.0)
    assert abs(air[1] + wind[1] - v_des[1]) < 1e-12  # |5 + 6j| <= 20: exact
    flown = 20.0 * air[2] / abs(air[2]) + wind[2]  # at full airspeed along the command
    assert abs(air[2]) == pytest.approx(abs(v_des[2] - wind[2]))  # over-asked as in still air
    assert flown.imag == pytest.approx(0.0) and flown.real == pytest.approx(16.0)  # 20^2 - 12^2
    assert lim.tolist() == [False, False, False, True, True]


def test_uniform_cross_wind_tracks_the_leg():
    """In a 8 m/s cross wind a UAV flies its leg: cross-track error at most the low-pass
    transient drift (wind x tau) plus 5 m, and once the estimate has settled (t > 5 tau)
    the ground velocity points at the goal within 0.3 m/s across."""
    m = Mission(targets=np.array([[900.0, 500.0]]), uavs=1, depot=np.array([100.0, 500.0]))
    cfg = MotionConfig(record_every=1)
    f = fly(m, [[0]], cfg, site=uniform_site(0.0, 8.0))
    out = f.leg[0] == 0
    cross = np.abs(f.pos[0, out, 1] - 500.0)
    assert cross.max() <= 8.0 * cfg.wind_time_constant + 5.0
    settled = out & (f.t > 5 * cfg.wind_time_constant) & (f.pos[0, :, 0] < 880)
    to_goal = np.array([900.0, 500.0]) - f.pos[0, settled]
    e = to_goal / np.linalg.norm(to_goal, axis=1, keepdims=True)
    across = f.vel[0, settled, 0] * e[:, 1] - f.vel[0, settled, 1] * e[:, 0]
    assert np.abs(across).max() < 0.3
    assert not f.wind_limited and f.completed


def test_tour_time_matches_wind_triangle():
    """A 4-target tour in a uniform 6 m/s wind takes the wind-triangle time (sum of L /
    (w.e + sqrt(v^2 - (w x e)^2)) over legs) within the still-air flight's own overhead
    over L / v, plus 1 %."""
    pts = np.array([[800.0, 200.0], [800.0, 800.0], [200.0, 800.0], [200.0, 200.0]])
    m = Mission(targets=pts, uavs=1, depot=np.array([500.0, 500.0]))
    w = 6.0 * np.array([math.cos(0.4), math.sin(0.4)])
    path = np.vstack([m.depot, pts, m.depot])
    legs = np.diff(path, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    e = legs / lengths[:, None]
    along, across = e @ w, e[:, 0] * w[1] - e[:, 1] * w[0]
    t_triangle = float(np.sum(lengths / (along + np.sqrt(m.v_max**2 - across**2))))
    t_still = float(np.sum(lengths) / m.v_max)
    still = fly(m, [[0, 1, 2, 3]]).done[0]
    windy = fly(m, [[0, 1, 2, 3]], site=uniform_site(*w)).done[0]
    overhead = still / t_still - 1.0
    assert 0 < overhead < 0.1
    assert windy / t_triangle - 1.0 == pytest.approx(overhead, abs=0.01)
    assert windy > still  # a round trip in wind is slower than in still air


def test_air_mean_closes_the_position_increments():
    """In a uniform wind without gusts pos[k+1] - pos[k] = record_dt (air_mean[k] + w)
    while airborne over the whole interval (the flight-log motion equation)."""
    m = random_mission(5, n_targets=8, uavs=2)
    w = np.array([4.0, -3.0])
    f = fly(m, sector_routes(m), site=uniform_site(*w))
    dp = np.diff(f.pos, axis=1)
    air = f.air_mean[:, :-1]
    # intervals airborne from start to end: a leg index >= 0 at both ends, not at landing
    ok = (f.leg[:, :-1] >= 0) & (f.leg[:, 1:] >= 0)
    assert ok.sum() > 50
    pred = f.t[1] * (air + w)
    assert np.max(np.abs(dp - pred)[ok]) < 1e-9


def test_uncompensable_wind_is_reported():
    """A 25 m/s cross wind (airspeed 20 m/s) is reported in wind_limited_s and the flag;
    a 22 m/s head wind too; a 10 m/s wind is not."""
    m = Mission(targets=np.array([[900.0, 500.0]]), uavs=1, depot=np.array([100.0, 500.0]))
    cfg = MotionConfig(max_time=60.0)
    cross = fly(m, [[0]], cfg, site=uniform_site(0.0, 25.0))
    head = fly(m, [[0]], cfg, site=uniform_site(-22.0, 0.0))
    fine = fly(m, [[0]], site=uniform_site(0.0, 10.0))
    assert cross.wind_limited and cross.wind_limited_s[0] > 30.0 and not cross.completed
    assert head.wind_limited and head.wind_limited_s[0] > 30.0
    assert not fine.wind_limited and fine.wind_limited_s[0] == 0.0 and fine.completed


def test_hidden_obstacle_repels_only_once_sensed():
    """A hidden obstacle 30 m from the first leg (within d0 = 50 m) is invisible with a
    20 m sensing range (flight equals still air, never sensed) and repels with 150 m
    (sensed, U_rep zero before, positive after, passes farther away)."""
    m = Mission(targets=np.array([[900.0, 100.0], [900.0, 900.0]]), uavs=1,
                depot=np.array([100.0, 100.0]))
    site = uniform_site(0.0, 0.0, hidden=[[500.0, 140.0, 10.0]])
    blind = fly(m, [[0, 1]], MotionConfig(sensing_range=20.0), site=site)
    assert_same_flight(blind, fly(m, [[0, 1]]))
    assert np.isnan(blind.hidden_sensed).all()
    seen = fly(m, [[0, 1]], MotionConfig(sensing_range=150.0), site=site)
    ts = seen.hidden_sensed[0]
    assert np.isfinite(ts)
    assert np.all(seen.u_rep[0, seen.t < ts] == 0) and seen.u_rep[0, seen.t > ts].max() > 0

    def clearance(f):
        return np.min(np.hypot(f.pos[0, :, 0] - 500.0, f.pos[0, :, 1] - 140.0))

    assert clearance(seen) > clearance(blind) + 1.0


def test_gusts_seeded():
    """Gusty flights are reproducible from the seed and differ between seeds."""
    m = random_mission(3, n_targets=6, uavs=2)
    site = uniform_site(2.0, 1.0, gust_sd=2.0)
    a = fly(m, sector_routes(m), site=site, seed=7)
    b = fly(m, sector_routes(m), site=site, seed=7)
    c = fly(m, sector_routes(m), site=site, seed=8)
    assert_same_flight(a, b)
    assert not np.array_equal(a.pos, c.pos)


def test_obstacles_and_wind_together_complete():
    """A breezy site with static and dynamic obstacles: every target reached, no wind limit."""
    m = Mission(depot=np.array([500.0, 500.0]),
                targets=np.array([[800.0, 800.0], [200.0, 700.0], [700.0, 200.0]]), uavs=2,
                static_obstacles=(StaticObstacle((650.0, 650.0), 40.0),),
                dynamic_obstacles=(DynamicObstacle(20.0, ((0.0, 300.0, 300.0),
                                                          (200.0, 700.0, 300.0))),))
    f = fly(m, [[0, 1], [2]], site=make_site("breezy", 4), seed=1)
    assert f.completed and not f.wind_limited


@pytest.mark.parametrize("key,value", [("wind_time_constant", 0.0), ("sensing_range", -1.0),
                                       ("wind_time_constant", math.nan)])
def test_motion_config_wind_fields_validated(key, value):
    """New MotionConfig fields reject impossible values with an InputError."""
    with pytest.raises(InputError, match=key):
        MotionConfig(**{key: value})


def test_hidden_obstacle_covering_a_target_is_refused():
    """fly refuses a site whose hidden obstacle covers a target (it could never be reached)."""
    m = Mission(targets=np.array([[900.0, 500.0]]), uavs=1, depot=np.array([100.0, 500.0]))
    with pytest.raises(InputError, match="covers target 0"):
        fly(m, [[0]], site=uniform_site(0.0, 0.0, hidden=[[905.0, 500.0, 20.0]]))


def test_hidden_obstacle_sensed_by_one_repels_all():
    """Sensing is shared: UAV 0 passes close to a hidden obstacle (sensing range 20 m)
    and senses it; UAV 1, behind it and without the obstacle passing farther than the
    sensing range (23 m), is then repelled (passes farther still); flying alone UAV 1
    never senses it and flies as if the obstacle were absent."""
    m = Mission(targets=np.array([[950.0, 100.0], [900.0, 240.0]]), uavs=2,
                depot=np.array([100.0, 100.0]))
    cfg = MotionConfig(sensing_range=20.0, record_every=1)
    hidden = uniform_site(0.0, 0.0, hidden=[[500.0, 125.0, 10.0]])
    empty = uniform_site(0.0, 0.0)
    both = fly(m, [[0], [1]], cfg, site=hidden)

    def clearance(f, q):
        return np.min(np.hypot(f.pos[q, :, 0] - 500.0, f.pos[q, :, 1] - 125.0)) - 10.0

    ts = both.hidden_sensed[0]
    assert np.isfinite(ts)
    closest_1 = both.t[np.argmin(np.hypot(both.pos[1, :, 0] - 500.0, both.pos[1, :, 1] - 125.0))]
    assert ts < closest_1
    free = fly(m, [[0], [1]], cfg, site=empty)
    assert clearance(both, 1) > clearance(free, 1) + 1.0
    assert clearance(free, 1) > cfg.sensing_range  # UAV 1 alone could not have sensed it
    m1 = Mission(targets=np.array([[900.0, 240.0]]), uavs=1, depot=np.array([100.0, 100.0]))
    alone = fly(m1, [[0]], cfg, site=uniform_site(0.0, 0.0, hidden=[[500.0, 125.0, 10.0]]))
    assert np.isnan(alone.hidden_sensed[0])
    assert_same_flight(alone, fly(m1, [[0]], cfg))
