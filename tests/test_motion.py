"""Potential-field motion: dynamics limits, vectorisation, avoidance, flights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.metrics import separations
from hgm.sim.mission import DynamicObstacle, Mission, StaticObstacle, random_mission
from hgm.sim.motion import MotionConfig, SwarmState, fly, step
from hgm.sim.potential import EPS_DISTANCE, obstacle_potential, uav_potential


def sweep_routes(mission: Mission) -> list[list[int]]:
    """Angular-sector split of the targets, nearest-neighbour order in each sector."""
    rel = mission.targets - mission.depot
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))
    routes = []
    for part in np.array_split(order, mission.uavs):
        left, cur, route = [int(i) for i in part], mission.depot, []
        while left:
            j = min(left, key=lambda i: float(np.linalg.norm(mission.targets[i] - cur)))
            route.append(j)
            left.remove(j)
            cur = mission.targets[j]
        routes.append(route)
    return routes


def random_swarm(seed: int, q: int = 6):
    """A seeded mission with obstacles and a random swarm state around its centre."""
    rng = np.random.default_rng(seed)
    mission = random_mission(seed, n_targets=10, uavs=3, n_static_obstacles=3,
                             n_dynamic_obstacles=1)
    pos = rng.uniform(300, 700, size=(q, 2))
    pos[:2] = pos[2] + rng.uniform(-20, 20, size=(2, 2))  # some UAVs inside d0 of each other
    speed = rng.uniform(0, mission.v_max, size=q)
    speed[0] = 0.0  # one at rest
    head = rng.uniform(-np.pi, np.pi, size=q)
    vel = speed[:, None] * np.stack([np.cos(head), np.sin(head)], axis=1)
    goals = rng.uniform(0, 1000, size=(q, 2))
    active = rng.uniform(size=q) < 0.85
    active[:3] = True
    return mission, SwarmState(pos, vel, 3.7), goals, active


def reference_step(state, goals, mission, config, active):
    """Per-UAV loop reference of one step, written from the module docstring."""
    circles = mission.obstacle_circles(state.t)
    q = state.pos.shape[0]
    new_pos, new_vel = np.zeros((q, 2)), np.zeros((q, 2))
    u_att, u_rep = np.zeros(q), np.zeros(q)
    away = [bool(active[i]) and np.linalg.norm(state.pos[i] - mission.depot) >= mission.d0
            for i in range(q)]
    for i in range(q):
        x = state.pos[i]
        u_att[i] = 0.5 * mission.k_att * float(np.sum((x - goals[i]) ** 2))
        grad = mission.k_att * (x - goals[i])
        sources = [(state.pos[j], 0.0, True) for j in range(q)
                   if j != i and away[i] and away[j]]
        if active[i]:
            sources += [(c[:2], c[2], False) for c in circles]
        for centre, radius, is_uav in sources:
            dc = float(np.linalg.norm(x - centre))
            d = max(dc - radius, EPS_DISTANCE)
            s = max(0.0, 1.0 / d - 1.0 / mission.d0)
            u_rep[i] += 0.5 * mission.k_rep * s * s
            f = mission.k_rep * s / d**2
            e = (x - centre) / max(dc, EPS_DISTANCE)
            perp = np.array([-e[1], e[0]])
            side = 1.0 if is_uav or perp @ (goals[i] - x) >= 0 else -1.0
            grad = grad - f * e - config.tangential * f * side * perp
        v_cmd = -config.gain * grad
        if not active[i]:
            new_pos[i] = x
            continue
        h_cmd = math.atan2(v_cmd[1], v_cmd[0])
        if np.linalg.norm(state.vel[i]) > 0:
            h_old = math.atan2(state.vel[i, 1], state.vel[i, 0])
            dh = (h_cmd - h_old + math.pi) % (2 * math.pi) - math.pi
            lim = mission.phi_max * config.dt
            h_new = h_old + min(max(dh, -lim), lim)
        else:
            h_new = h_cmd
        u = np.array([math.cos(h_new), math.sin(h_new)])
        speed = min(max(float(v_cmd @ u), config.min_speed), mission.v_max)
        new_vel[i] = speed * u
        new_pos[i] = x + config.dt * new_vel[i]
    return new_pos, new_vel, u_att, u_rep


@pytest.mark.parametrize("seed", range(5))
def test_step_respects_speed_and_turn_rate_limits(seed):
    """Speed <= v_max and heading change <= phi_max*dt (1e-9 rad) for every moving UAV."""
    mission, state, goals, active = random_swarm(seed, q=8)
    config = MotionConfig()
    hit_turn = hit_speed = 0
    for _ in range(30):
        new, _, _ = step(state, goals, mission, config, active)
        speed = np.linalg.norm(new.vel, axis=1)
        assert np.all(speed <= mission.v_max * (1 + 1e-12))
        assert np.all(speed[~active] == 0.0) and np.all(new.pos[~active] == state.pos[~active])
        moving = active & (np.linalg.norm(state.vel, axis=1) > 0)
        cos = np.sum(new.vel[moving] * state.vel[moving], axis=1) / (
            speed[moving] * np.linalg.norm(state.vel[moving], axis=1))
        turn = np.arccos(np.clip(cos, -1, 1))
        assert np.all(turn <= mission.phi_max * config.dt + 1e-9)
        hit_turn += int(np.sum(np.isclose(turn, mission.phi_max * config.dt, atol=1e-9)))
        hit_speed += int(np.sum(np.isclose(speed, mission.v_max)))
        goals = np.roll(goals, 1, axis=0)  # keep the limits engaged
        state = new
    assert hit_turn > 0 and hit_speed > 0  # both limits were active at some point


@pytest.mark.parametrize("seed", range(5))
def test_vectorised_step_equals_per_uav_loop(seed):
    """One vectorised step equals the per-UAV loop reference (1e-9 relative)."""
    mission, state, goals, active = random_swarm(seed)
    config = MotionConfig()
    for _ in range(5):
        new, u_att, u_rep = step(state, goals, mission, config, active)
        ref_pos, ref_vel, ref_att, ref_rep = reference_step(state, goals, mission, config, active)
        np.testing.assert_allclose(new.pos, ref_pos, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(new.vel, ref_vel, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(u_att, ref_att, rtol=1e-12)
        np.testing.assert_allclose(u_rep, ref_rep, rtol=1e-9, atol=1e-9)
        assert new.t == pytest.approx(state.t + config.dt)
        state = new


def test_recorded_repulsion_is_eq3():
    """U_rep returned by step equals obstacle_potential + uav_potential (eq. 3) away from the depot."""
    mission, state, goals, _ = random_swarm(3)
    keep = np.linalg.norm(state.pos - mission.depot, axis=1) > mission.d0
    state = SwarmState(state.pos[keep], state.vel[keep], state.t)
    goals = goals[keep]
    active = np.ones(state.pos.shape[0], dtype=bool)
    _, _, u_rep = step(state, goals, mission, MotionConfig(), active)
    u_obs, _ = obstacle_potential(state.pos, mission.obstacle_circles(state.t), mission.d0,
                                  mission.k_rep)
    u_uav, _ = uav_potential(state.pos, mission.d0, mission.k_rep, active)
    np.testing.assert_allclose(u_rep, u_obs + u_uav, rtol=1e-12)
    assert np.any(u_uav > 0)


@pytest.mark.parametrize("angle", [math.pi, 0.75 * math.pi, 0.5 * math.pi])
def test_crossing_uavs_keep_d_min(angle):
    """Two UAVs crossing at full speed with goals 1400 m beyond the crossing keep >= d_min."""
    mission = Mission(depot=np.array([500.0, 10.0]), targets=np.array([[100.0, 500.0]]), uavs=1)
    far = 1400.0
    centre = np.array([500.0, 500.0])
    d = np.array([math.cos(angle), math.sin(angle)])
    pos = np.array([centre - [far, 0.0], centre - far * d])
    goals = np.array([centre + [far, 0.0], centre + far * d])
    state = SwarmState(pos, np.array([[mission.v_max, 0.0], mission.v_max * d]), 0.0)
    config = MotionConfig()
    dmin = np.inf
    for _ in range(int(2 * far / mission.v_max / config.dt) + 300):
        state, _, u_rep = step(state, goals, mission, config, np.array([True, True]))
        dmin = min(dmin, float(np.linalg.norm(state.pos[0] - state.pos[1])))
    assert mission.d_min <= dmin < mission.d0  # they met, and repulsion held them apart
    assert np.all(np.linalg.norm(state.pos - goals, axis=1) < config.acceptance_radius)


@pytest.mark.parametrize(("length", "radius"), [(300.0, 20.0), (800.0, 60.0)])
def test_obstacle_on_straight_line_is_avoided(length, radius):
    """An obstacle centred on the depot-target line is passed with clearance >= d_min."""
    depot = np.array([100.0, 500.0])
    centre = depot + [length / 2, 0.0]
    mission = Mission(depot=depot, targets=np.array([[100.0 + length, 500.0]]), uavs=1,
                      static_obstacles=(StaticObstacle((float(centre[0]), 500.0), radius),))
    flight = fly(mission, [[0]], MotionConfig(record_every=1))
    assert flight.completed
    clearance = np.linalg.norm(flight.pos[0] - centre, axis=1) - radius
    assert clearance.min() >= mission.d_min
    assert np.max(flight.u_rep) > 0  # the obstacle was felt


def test_every_target_reached_on_small_mission(small_mission):
    """All 12 targets are reached in route order, every UAV lands, no collision below d_min."""
    routes = sweep_routes(small_mission)
    flight = fly(small_mission, routes, MotionConfig(record_every=1))
    assert flight.completed and flight.n_unreached == 0
    for q, route in enumerate(routes):
        assert np.all(np.diff(flight.arrival[route]) > 0)
        assert flight.done[q] > flight.arrival[route[-1]]
        legs = flight.leg[q][flight.leg[q] >= 0]
        assert np.all(np.diff(legs) >= 0) and legs.max() == len(route)
    assert flight.t[-1] >= np.max(flight.done)
    _, _, pair_coll, obs_coll = separations(small_mission, flight.t, flight.pos)
    assert pair_coll == 0 and obs_coll == 0
    speed = np.linalg.norm(flight.vel, axis=-1)
    assert speed.max() <= small_mission.v_max * (1 + 1e-12)


def test_fly_with_obstacles_and_launch_stagger():
    """Take-offs are staggered by launch_interval, longest planned tour first, and dynamic
    obstacles are flown around."""
    from hgm.sim.metrics import route_lengths
    from hgm.sim.motion import launch_order

    mission = random_mission(11, n_targets=15, uavs=4, n_static_obstacles=4,
                             n_dynamic_obstacles=2)
    config = MotionConfig(launch_interval=5.0, record_every=1)
    routes = sweep_routes(mission)
    flight = fly(mission, routes, config)
    assert flight.completed
    first_airborne = np.array([flight.t[np.argmax(flight.leg[q] >= 0)] for q in range(4)])
    order = launch_order(mission, routes)
    assert list(order) != [0, 1, 2, 3]  # this mission tests the reordering itself
    assert np.all(np.diff(route_lengths(mission, routes)[order]) <= 0)
    np.testing.assert_allclose(first_airborne[order], 5.0 * np.arange(4), atol=1e-9)
    _, min_clear, _, obs_coll = separations(mission, flight.t, flight.pos)
    assert obs_coll == 0 and min_clear >= mission.d_min


def test_launch_order_puts_empty_routes_last_and_breaks_ties_by_index(small_mission):
    """Empty routes launch last; equal lengths keep the UAV-index order."""
    from hgm.sim.motion import launch_order, launch_times

    t = small_mission.n_targets
    routes = [[], [0], [], list(range(1, t))]
    order = launch_order(small_mission, routes)
    assert list(order[-2:]) == [0, 2] and order[0] == 3
    np.testing.assert_allclose(launch_times(small_mission, routes, 2.0)[order], [0, 2, 4, 6])
    same = [[0], [0]]
    assert list(launch_order(small_mission, same)) == [0, 1]
    assert list(launch_order(small_mission, routes, "index")) == [0, 1, 2, 3]
    with pytest.raises(InputError, match="launch_order"):
        MotionConfig(launch_order="random")


def test_fly_is_deterministic(small_mission):
    """Two flights of the same plan are identical array for array."""
    routes = sweep_routes(small_mission)
    a, b = fly(small_mission, routes), fly(small_mission, routes)
    for name in ("t", "pos", "vel", "u_att", "u_rep", "leg", "done", "reached", "arrival"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_time_cap_reports_unreached_targets(small_mission):
    """A 20 s cap stops the flight on the record grid and reports the unreached targets."""
    flight = fly(small_mission, sweep_routes(small_mission), MotionConfig(max_time=20.0))
    assert flight.t[-1] == pytest.approx(20.0)
    assert flight.n_unreached > 0 and not flight.completed
    assert np.all(np.isnan(flight.done)) and np.all(np.isnan(flight.arrival[~flight.reached]))


def test_dynamic_obstacle_position_used_at_state_time():
    """step repels from a dynamic obstacle where it is at state.t, not where it started."""
    obstacle = DynamicObstacle(10.0, ((0.0, 900.0, 900.0), (10.0, 520.0, 500.0)))
    mission = Mission(depot=np.array([100.0, 100.0]), targets=np.array([[800.0, 100.0]]),
                      uavs=1, dynamic_obstacles=(obstacle,))
    s0 = SwarmState(np.array([[500.0, 500.0]]), np.array([[0.0, 0.0]]), 0.0)
    s10 = s0._replace(t=10.0)
    active = np.array([True])
    goal = np.array([[500.0, 400.0]])
    _, _, far = step(s0, goal, mission, MotionConfig(), active)
    _, _, near = step(s10, goal, mission, MotionConfig(), active)
    assert far[0] == 0.0 and near[0] > 0.0


@pytest.mark.parametrize("bad", [{"dt": 0.0}, {"record_every": 0}, {"max_time": -1.0},
                                 {"tangential": -0.1}, {"acceptance_radius": float("nan")}])
def test_motion_config_rejects_bad_values(bad):
    """Invalid MotionConfig values raise InputError."""
    with pytest.raises(InputError):
        MotionConfig(**bad)


def test_extra_grad_adds_to_the_potential_gradient():
    """extra_grad = k_att (g - g2) with goals g moves the swarm exactly as goals g2 do
    (without obstacles, whose tangential guard takes its side from the goal)."""
    mission, state, goals, active = random_swarm(4)
    mission = mission.replace(static_obstacles=(), dynamic_obstacles=())
    other = np.roll(goals, 2, axis=0)
    extra = mission.k_att * (goals - other)
    a, _, _ = step(state, goals, mission, MotionConfig(), active, extra_grad=extra)
    b, _, _ = step(state, other, mission, MotionConfig(), active)
    np.testing.assert_allclose(a.pos, b.pos, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(a.vel, b.vel, rtol=1e-12, atol=1e-9)
    with pytest.raises(InputError, match="extra_grad"):
        step(state, goals, mission, MotionConfig(), active, extra_grad=np.zeros((2, 2)))


def _gap_mission(gap: float, target_x: float) -> Mission:
    """One UAV from (100, 500) to a target at (target_x, 500) through the ``gap`` m between
    two obstacles of radius 30 m centred on x = 400 (edges within 2 d0 of each other)."""
    r = 30.0
    obstacles = (StaticObstacle((400.0, 500.0 + gap / 2 + r), r),
                 StaticObstacle((400.0, 500.0 - gap / 2 - r), r))
    return Mission(depot=np.array([100.0, 500.0]), targets=np.array([[target_x, 500.0]]), uavs=1,
                   area=(1000.0, 1000.0), static_obstacles=obstacles)


def _clearance(flight, mission: Mission) -> float:
    return float(min(np.min(np.linalg.norm(flight.pos[0] - np.asarray(o.center), axis=1)) - o.radius
                     for o in mission.static_obstacles))


def test_stall_escape_flies_out_of_a_narrow_gap(monkeypatch):
    """A target 100 m beyond a 30 m gap between two obstacles: the field alone holds the UAV
    in front of the gap until the time cap (its control, the rule switched off); with the
    stall escape it reaches the target, lands, and keeps d_min from both obstacles."""
    import hgm.sim.motion as motion

    mission = _gap_mission(30.0, 500.0)
    escaped = fly(mission, [[0]])
    assert np.isfinite(escaped.done[0]) and escaped.reached[0]
    assert _clearance(escaped, mission) >= mission.d_min
    monkeypatch.setattr(motion, "STALL_SECONDS", float("inf"))
    held = fly(mission, [[0]])
    assert not np.isfinite(held.done[0]) and not held.reached[0]


def _escapes(monkeypatch) -> list[float]:
    """Record the times at which the stall escape is on for some UAV."""
    import hgm.sim.motion as motion

    on: list[float] = []
    update = motion._StallEscape.update

    def spy(self, z, goals, flying, t, radius):  # noqa: ANN001, ANN202
        out = update(self, z, goals, flying, t, radius)
        if out is not None:
            on.append(t)
        return out

    monkeypatch.setattr(motion._StallEscape, "update", spy)
    return on


def test_flight_without_a_stall_is_the_flight_without_the_rule(monkeypatch):
    """Through a 40 m gap the UAV never stalls: the escape is never on, and the flight is
    the same, sample for sample, with the rule switched off."""
    import hgm.sim.motion as motion

    on = _escapes(monkeypatch)
    mission = _gap_mission(40.0, 500.0)
    with_rule = fly(mission, [[0]])
    assert on == [] and np.isfinite(with_rule.done[0])
    monkeypatch.setattr(motion, "STALL_SECONDS", float("inf"))
    without = fly(mission, [[0]])
    np.testing.assert_array_equal(with_rule.pos, without.pos)
    np.testing.assert_array_equal(with_rule.done, without.done)


def test_a_new_route_from_a_monitor_is_a_new_goal_not_a_stall(monkeypatch):
    """A monitor swaps the UAV's two targets at 10 s (same leg index, a farther goal): the
    UAV flies freely to it, so the escape never comes on and the flight equals the one
    with the rule switched off (a stall measured against the old goal would)."""
    import hgm.sim.motion as motion
    from hgm.sim.flight_monitor import FlightMonitor

    mission = Mission(depot=np.array([100.0, 500.0]), targets=np.array([[400.0, 500.0], [900.0, 900.0]]),
                      uavs=1, area=(1000.0, 1000.0), static_obstacles=(StaticObstacle((575.0, 737.0), 30.0),))

    def swap(state):  # noqa: ANN001, ANN202
        return [[1, 0]] if state.remaining[0] == [0, 1] else None

    on = _escapes(monkeypatch)
    with_rule = fly(mission, [[0, 1]], monitor=FlightMonitor(swap, 10.0, gnss_sigma=0.0))
    assert on == [] and np.isfinite(with_rule.done[0])
    monkeypatch.setattr(motion, "STALL_SECONDS", float("inf"))
    without = fly(mission, [[0, 1]], monitor=FlightMonitor(swap, 10.0, gnss_sigma=0.0))
    np.testing.assert_array_equal(with_rule.pos, without.pos)
