"""The safety filter checks what the UAV flies: air commands through the hard limits,
integrated at air velocity plus the estimated wind."""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import pytest
from experiment_scripts import load_script

import hgm.inference.control.loop as loop
from hgm.inference.control.collision import obstacle_tracks
from hgm.inference.control.detour import detour_path, fixed_circles, waypoints_clear
from hgm.inference.control.escape import escape_clearance, escape_paths, escape_velocities
from hgm.inference.control.guarded_motion import GuardConfig, flight_metrics, run_guarded
from hgm.inference.control.limits import limit_command
from hgm.inference.control.safety_filter import _escape_watch, predicted_sd, safety_filter
from hgm.inference.control.world import truth_mission
from hgm.inference.estimation.estimator import EstimatorConfig
from hgm.inference.estimation.sensing import SensorConfig
from hgm.sim.mission import DynamicObstacle, Mission, StaticObstacle

DT, STEPS = 0.25, 3


def _flown_clearance(mission: Mission, pos: np.ndarray, air: np.ndarray, wind: np.ndarray,
                     t_next: float, margin: float) -> float:
    """Clearance beyond ``d_min + margin`` of ``pos + j dt (air + wind)``, j = 1..STEPS,
    from the obstacles at ``t_next + (j - 1) dt``: the filter's test, written out."""
    tracks = obstacle_tracks(mission, t_next + DT * np.arange(STEPS))
    p = pos + DT * np.arange(1, STEPS + 1)[:, None] * (air + wind)
    d = np.linalg.norm(p[None] - tracks[:, :, :2], axis=-1) - tracks[:, :, 2]
    return float(d.min() - mission.d_min - margin)


def _fly_overtaken_in_a_headwind(frame: str, rel: tuple[float, float],
                                 goal_dir: tuple[float, float], margin: float = 2.0,
                                 n: int = 40) -> float:
    """Acceptance seed 63 from t = 15 s, distilled: a UAV asking for full airspeed toward
    ``goal_dir`` in a 13.6 m/s wind from the north-east (6-10 m/s over the ground), a
    dynamic obstacle (radius 16.8 m, 9 m/s) ``rel`` behind it, closing. Flown ``n``
    steps with the filter (escape look-ahead 4 s) deciding in ``frame``: "air" (the
    filter's commands are air velocities flown in the estimated wind) or "ground" (the
    old reasoning: the filter on ground velocities, the airspeed clipped afterwards).
    Returns the smallest clearance from the obstacle's edge (m)."""
    vel, pos0, t0 = np.array([8.7, 2.4]), np.array([500.0, 500.0]), 15.0
    centre = pos0 - np.asarray(rel)
    obstacle = DynamicObstacle(16.8, ((0.0, *(centre - t0 * vel)),
                                      (60.0, *(centre + (60.0 - t0) * vel))))
    m = Mission(depot=np.array([100.0, 100.0]), targets=np.array([[900.0, 900.0]]), uavs=1,
                dynamic_obstacles=(obstacle,))
    wind = np.array([[-11.0, -8.0]])
    pos, prev = pos0[None].copy(), np.array([[12.9, 15.3]])
    worst = np.inf
    for k in range(n):
        t = t0 + k * DT
        cmd = limit_command(m.v_max * np.array([goal_dir]), prev, m.v_max, m.phi_max * DT)
        args = (np.array([True]), m, t + DT, DT, np.full(1, margin), 0.0)
        if frame == "air":
            air, _, _ = safety_filter(pos, cmd, prev, *args, steps=STEPS, escape_steps=16,
                                      wind=wind)
            assert np.linalg.norm(air) <= m.v_max + 1e-9
        else:
            ground, _, _ = safety_filter(pos, cmd + wind, prev, *args, steps=STEPS,
                                         escape_steps=16)
            air = ground - wind
            air = air * min(1.0, m.v_max / float(np.linalg.norm(air)))
        pos, prev = pos + DT * (air + wind), air
        worst = min(worst, float(np.linalg.norm(pos[0] - obstacle.position(t + DT))
                                 - obstacle.radius))
    return worst


_OVERTAKEN_RELS = [(34.1, 6.5), (30.0, 10.0), (38.0, 5.0)]
_OVERTAKEN_GOALS = [(0.5, 0.866), (0.0, 1.0), (0.7, 0.7)]


@pytest.mark.parametrize("rel", _OVERTAKEN_RELS)
@pytest.mark.parametrize("goal_dir", _OVERTAKEN_GOALS)
def test_overtaken_in_a_headwind_the_filter_keeps_d_min(rel: tuple[float, float],
                                                        goal_dir: tuple[float, float]) -> None:
    """Deciding on what the UAV can fly keeps ``d_min + margin`` (12 m, to 0.1 m: the
    wind is the estimate here, exactly)."""
    assert _fly_overtaken_in_a_headwind("air", rel, goal_dir) >= 12.0 - 0.1


def test_overtaken_in_a_headwind_deciding_over_the_ground_lets_the_obstacle_in() -> None:
    """The control: deciding over the ground, as before (the airspeed clipped afterwards),
    lets the obstacle come inside ``d_min`` (10 m) in most of the same cases: 6 of 9
    measured (9 of 9 before the filter took the widest way out when a command fails)."""
    inside = sum(_fly_overtaken_in_a_headwind("ground", rel, goal) < 10.0
                 for rel in _OVERTAKEN_RELS for goal in _OVERTAKEN_GOALS)
    assert inside >= 6


@pytest.mark.parametrize("seed", range(40))
def test_the_filter_never_makes_a_command_worse_and_keeps_the_limits(seed: int) -> None:
    """A UAV heading at a random static obstacle (its command failing the check in most
    cases), a random moving obstacle about, a random wind: the output is within the hard
    limits, its flown clearance (the check written out) is never below the command's, a
    changed command is strictly clearer, an unchanged one is the command itself. Where
    the escape look-ahead watches (odd seeds, a dynamic obstacle in reach) clearer means
    the worse of the flown clearance and the best escape's (both written out)."""
    _, before, after, changed, _ = _random_encounter(seed)
    wob_before, wob_after = _worse_of_both_clearances(seed)
    assert wob_after >= wob_before - 1e-9
    if changed:
        assert wob_after > wob_before
    if seed % 2 == 0:  # no look-ahead: the worse of both is the flown clearance
        assert (wob_before, wob_after) == (before, after)


@functools.cache
def _random_encounter(seed: int) -> tuple[np.ndarray, float, float, int, float]:
    """One random case of the property test: (output, clearance before, after, changed,
    the best clearance a command within the limits could reach)."""
    m, pos, wind, prev, air, margin, t_next = _encounter(seed)
    out, changed, _ = safety_filter(pos, air, prev, np.array([True]), m, t_next, DT,
                                    np.full(1, margin), 0.0, steps=STEPS,
                                    escape_steps=_escape_steps(seed), wind=wind)
    assert np.linalg.norm(out[0]) <= m.v_max + 1e-9
    if np.linalg.norm(out[0]) > 1e-9:
        turn = abs(np.angle(complex(*out[0]) / complex(*prev[0])))
        assert turn <= m.phi_max * DT + 1e-9
    if not changed:
        np.testing.assert_array_equal(out, air)
    before = _flown_clearance(m, pos[0], air[0], wind[0], t_next, margin)
    after = _flown_clearance(m, pos[0], out[0], wind[0], t_next, margin)
    return out, before, after, changed, _best_within_limits(m, pos[0], prev[0], wind[0],
                                                             t_next, margin)


def _escape_steps(seed: int) -> int:
    """The escape look-ahead of a random encounter: 16 steps (4 s) on odd seeds, none on even."""
    return 16 if seed % 2 else 0


def _worse_of_both_clearances(seed: int) -> tuple[float, float]:
    """(before, after) of a random encounter: the worse of the flown clearance and, where
    the escape look-ahead watches the UAV, the best escape's clearance after one step with
    the command (:func:`escape_clearance` from the obstacles' known paths)."""
    m, pos, wind, _, air, margin, t_next = _encounter(seed)
    out = _random_encounter(seed)[0]
    steps = _escape_steps(seed)
    ahead = obstacle_tracks(m, t_next + DT * np.arange(0, steps + 1))
    watched = steps > 0 and bool(_escape_watch(pos, np.array([True]), m,
                                               ahead[len(m.static_obstacles):], DT,
                                               np.full(1, margin), wind)[0])
    res = []
    for cmd in (air[0], out[0]):
        c = _flown_clearance(m, pos[0], cmd, wind[0], t_next, margin)
        if watched:
            c = min(c, float(escape_clearance((pos[0] + DT * (cmd + wind[0]))[None], cmd[None],
                                              ahead[:, 1:], m.v_max, m.phi_max, DT, m.d_min,
                                              margin, wind[0])[0]))
        res.append(c)
    return res[0], res[1]


def _encounter(seed: int) -> tuple[Mission, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                   float, float]:
    """A random encounter's (mission, position (1, 2), wind (1, 2), air velocity flown
    (1, 2), the command (1, 2), margin, t_next): a UAV flying at a random static obstacle
    it is 1-10 m beyond ``d_min`` of, a random moving obstacle about, a random wind."""
    rng = np.random.default_rng(seed)
    static = tuple(StaticObstacle((float(x), float(y)), float(r)) for x, y, r in
                   zip(rng.uniform(400, 600, 3), rng.uniform(400, 600, 3), rng.uniform(10, 30, 3),
                       strict=True))
    c0 = rng.uniform(380, 620, 2)
    v_obs = rng.normal(0, 6, 2)
    dynamic = (DynamicObstacle(float(rng.uniform(10, 25)),
                               ((0.0, *(c0 - 20 * v_obs)), (40.0, *(c0 + 20 * v_obs)))),)
    m = Mission(depot=np.array([50.0, 50.0]), targets=np.array([[950.0, 950.0]]), uavs=1,
                static_obstacles=static, dynamic_obstacles=dynamic)
    target = static[0]
    bearing = rng.uniform(0, 2 * np.pi)
    away = np.array([np.cos(bearing), np.sin(bearing)])
    pos = (np.asarray(target.center) + (target.radius + m.d_min + rng.uniform(1, 10)) * away)[None]
    wind = rng.normal(0, 5, (1, 2))
    prev = -rng.uniform(8, m.v_max) * away[None] - wind  # flying at the obstacle
    air = limit_command(prev.copy(), prev, m.v_max, m.phi_max * DT)
    margin = float(rng.uniform(0, 4))
    return m, pos, wind, prev, air, margin, 20.25


def _best_within_limits(m: Mission, pos: np.ndarray, prev: np.ndarray, wind: np.ndarray,
                        t_next: float, margin: float) -> float:
    """The best flown clearance over a dense grid of the commands the limits allow
    (heading within +-phi_max dt of ``prev``, 21 headings, airspeed 0..v_max in 0.5 m/s)."""
    h0 = np.arctan2(prev[1], prev[0])
    best = -np.inf
    for h in h0 + np.linspace(-1, 1, 21) * m.phi_max * DT:
        for s in np.arange(0.0, m.v_max + 1e-9, 0.5):
            air = s * np.array([np.cos(h), np.sin(h)])
            best = max(best, _flown_clearance(m, pos, air, wind, t_next, margin))
    return best


def test_the_filter_finds_an_admissible_command_where_the_limits_allow_one() -> None:
    """Over the 40 cases every command fails the check; where a dense search over the
    commands the limits allow (21 headings, 0.5 m/s steps) finds an admissible one, so do
    the filter's candidates, whose last ones are a coarser grid over the same set (5
    headings, 5 airspeeds; 25 of 25 cases; with the discrete set before it alone, 0.5 x
    and 0.25 x the speed, turns, hovering, 22 of 25). Where none is admissible the filter
    may pick anything clearer than the command."""
    cases = [_random_encounter(seed) for seed in range(40)]
    failing = [c for c in cases if c[1] < 0]
    assert len(failing) >= 30
    possible = [c for c in failing if c[4] >= 0]
    fixed = sum(c[2] >= 0 for c in possible)
    assert len(possible) >= 15 and fixed == len(possible), (fixed, len(possible))


def test_in_still_air_the_filter_is_the_ground_frame_filter() -> None:
    """Without wind a failing command is first slowed (0.5 x), as the ground-frame filter
    did: in still air the two frames agree."""
    m = Mission(depot=np.array([50.0, 50.0]), targets=np.array([[950.0, 950.0]]), uavs=1,
                static_obstacles=(StaticObstacle((540.0, 500.0), 20.0),))
    pos, air = np.array([[500.0, 500.0]]), np.array([[15.0, 0.0]])
    # 20 m from the edge: 15 m/s over 0.75 s ends 8.75 m from it (1.25 m inside d_min);
    # 7.5 m/s ends 14.4 m from it and clears
    out, changed, _ = safety_filter(pos, air, air, np.array([True]), m, 0.25, DT,
                                    np.zeros(1), 0.0, steps=STEPS)
    assert changed == 1
    np.testing.assert_allclose(out, 0.5 * air)


def test_escape_manoeuvres_drift_with_the_wind_and_hovering_holds_position() -> None:
    """In a wind ``w`` every manoeuvre's ground track is its still-air track plus ``w t``,
    except hovering, which holds position (air ``-w``) once the heading-rate limit lets it;
    every manoeuvre's air velocities (ground step / dt - w) keep the hard limits from the
    UAV's air velocity on; the first steps are air velocities within the airspeed limit."""
    start, vel, w = np.array([[0.0, 0.0]]), np.array([[20.0, 0.0]]), np.array([-11.0, -8.0])
    calm = escape_paths(start, vel, 20.0, 1.0, DT, 8)
    windy = escape_paths(start, vel, 20.0, 1.0, DT, 8, w)
    drift = DT * np.arange(1, 9)[:, None] * w
    np.testing.assert_allclose(windy[0, :-1], calm[0, :-1] + drift[None], atol=1e-12)
    air = np.diff(np.concatenate([np.broadcast_to(start[:, None], (1, windy.shape[1], 1, 2)),
                                  windy], axis=2), axis=2)[0] / DT - w  # (E, S, 2)
    assert np.all(np.linalg.norm(air, axis=-1) <= 20.0 + 1e-9)
    seq = np.concatenate([np.broadcast_to(vel, (air.shape[0], 1, 2)), air], axis=1)
    for e in range(seq.shape[0]):
        for k in range(1, seq.shape[1]):
            a, b = seq[e, k - 1], seq[e, k]
            if np.linalg.norm(a) >= 0.5 and np.linalg.norm(b) > 1e-9:
                assert abs(np.angle(complex(*b) / complex(*a))) <= 1.0 * DT + 1e-9, (e, k)
    hover = windy[0, -1]  # turns 36 degrees at 14 per step, then holds
    np.testing.assert_allclose(hover[3:], np.broadcast_to(hover[2], (5, 2)), atol=1e-9)
    assert 0 < np.linalg.norm(hover[2]) < DT * np.linalg.norm(w) * 3
    upwind = escape_paths(start, -w[None] / np.linalg.norm(w) * 20.0, 20.0, 1.0, DT, 8, w)
    np.testing.assert_allclose(upwind[0, -1], np.zeros((8, 2)), atol=1e-12)  # holds at once
    downwind = escape_paths(start, w[None] / np.linalg.norm(w) * 15.0, 20.0, 1.0, DT, 8, w)
    np.testing.assert_allclose(downwind[0, -1], np.broadcast_to(DT * w, (8, 2)), atol=1e-9)
    first = escape_velocities(start[0], -w / np.linalg.norm(w) * 20.0, 20.0, 1.0, DT, w)
    assert np.all(np.linalg.norm(first, axis=1) <= 20.0 + 1e-9)
    assert any(np.allclose(f, -w) for f in first)
    strong = escape_paths(start, vel, 20.0, 1.0, DT, 4, np.array([-30.0, 0.0]))
    np.testing.assert_allclose(strong[0, -1, :, 0], -10.0 * DT * np.arange(1, 5))  # best effort


def test_predicted_sd_grows_with_the_velocity_covariance() -> None:
    """Position sd ``sqrt((P_pp + 2 tau P_pv + tau^2 P_vv) / 2)`` per axis at tau = j dt,
    the cross term included."""
    cov = np.array([[1.0, 0.0, 0.5, 0.0], [0.0, 2.0, 0.0, -0.3],
                    [0.5, 0.0, 4.0, 0.0], [0.0, -0.3, 0.0, 3.0]])[None]
    tau = DT * np.arange(1, 4)
    sd = predicted_sd(cov, DT, 3)
    np.testing.assert_allclose(sd[0], np.sqrt((3.0 + 2 * tau * 0.2 + tau**2 * 7.0) / 2))


def test_detour_leaves_a_pocket_closer_than_the_inflation() -> None:
    """A UAV 22 m from the obstacles of a pocket (inflation 25 m) still gets a path out,
    one that keeps at least ``d_min`` of the obstacles (acceptance-like reference seed 2:
    three static obstacles, the gap between two of them 42 m)."""
    obstacles = (StaticObstacle((816.3, 630.8), 47.2), StaticObstacle((800.0, 498.2), 44.5),
                 StaticObstacle((721.6, 565.9), 57.5))
    m = Mission(depot=np.array([500.0, 500.0]), targets=np.array([[950.0, 950.0]]), uavs=1,
                static_obstacles=obstacles)
    start = np.array([822.9, 562.1])
    path = detour_path(m, start, m.depot)
    assert path is not None and np.allclose(path[-1], m.depot)
    pts = np.vstack([start, *path])
    seg = np.linspace(0, 1, 50)[:, None, None]
    dense = (pts[:-1][None] + seg * (pts[1:] - pts[:-1])[None]).reshape(-1, 2)
    for o in obstacles:
        assert np.min(np.linalg.norm(dense - np.asarray(o.center), axis=1)) - o.radius >= m.d_min


def test_waypoints_clear_finds_a_waypoint_or_leg_an_obstacle_blocks() -> None:
    """A detour's waypoints and the legs between them are checked against the circles:
    a waypoint inside one or a leg through one (inflated by the clearance) is blocked;
    waypoints around it are clear; no circles or no waypoints: clear."""
    circles = np.array([[500.0, 500.0, 30.0]])
    around = [np.array([450.0, 560.0]), np.array([560.0, 560.0])]
    assert waypoints_clear(circles, around, 10.0)
    assert not waypoints_clear(circles, around, 40.0)  # 450, 560 is 78 m from the centre
    assert not waypoints_clear(circles, [np.array([510.0, 520.0])], 10.0)
    assert not waypoints_clear(circles, [np.array([400.0, 500.0]), np.array([600.0, 500.0])],
                               10.0)
    assert waypoints_clear(np.zeros((0, 3)), around, 10.0) and waypoints_clear(circles, [], 10.0)


def test_a_detour_an_obstacle_sensed_since_blocks_is_planned_again() -> None:
    """A detour whose waypoint lies in an obstacle the controller knows now (a hidden one
    sensed after the detour was planned: acceptance seed 13 held a UAV at its edge for
    240 s) is replaced at once, without waiting for a stall, by one that keeps clear of
    it; a clear detour is kept until the UAV stalls on it, and is then planned again."""
    m = Mission(depot=np.array([100.0, 100.0]), targets=np.array([[900.0, 900.0]]), uavs=1,
                static_obstacles=(StaticObstacle((500.0, 500.0), 30.0),))
    state = loop.init(m, [[0]], GuardConfig(), 0)
    flying, goals = np.array([True]), m.targets[:1].copy()
    circles = fixed_circles(m, 0.0)
    blocked = (np.array([505.0, 500.0]),)
    progress = state.progress._replace(detours=(blocked,), best_t=np.array([0.0]))
    out, new_goals, n = loop._stall_watch(state.belief, progress, state.course, 1.0, flying,
                                          goals)
    assert n == 1 and out.detours[0] and waypoints_clear(circles, out.detours[0], m.d_min)
    np.testing.assert_allclose(new_goals[0], out.detours[0][0])
    clear = (np.array([100.0, 700.0]),)
    progress = state.progress._replace(detours=(clear,), best_t=np.array([0.0]),
                                       best_d=np.array([10.0]))
    kept, _, n = loop._stall_watch(state.belief, progress, state.course, 1.0, flying, goals)
    assert n == 0 and len(kept.detours[0]) == 1
    np.testing.assert_array_equal(kept.detours[0][0], clear[0])
    stalled, _, n = loop._stall_watch(state.belief, progress, state.course,
                                      1.0 + GuardConfig().stall_time, flying, goals)
    assert n == 1 and not np.allclose(stalled.detours[0][0], clear[0])


def test_a_blocked_detour_without_a_new_path_is_dropped(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where no new path is found for a blocked detour, the detour is dropped (the UAV
    aims at its goal again and the stall watch takes over), not kept to be searched again
    at every step."""
    m = Mission(depot=np.array([100.0, 100.0]), targets=np.array([[900.0, 900.0]]), uavs=1,
                static_obstacles=(StaticObstacle((500.0, 500.0), 30.0),))
    state = loop.init(m, [[0]], GuardConfig(), 0)
    monkeypatch.setattr(loop, "detour_path", lambda *a, **k: None)
    progress = state.progress._replace(detours=((np.array([505.0, 500.0]),),),
                                       best_t=np.array([0.0]))
    out, goals, n = loop._stall_watch(state.belief, progress, state.course, 1.0,
                                      np.array([True]), m.targets[:1].copy())
    assert n == 0 and out.detours[0] == ()
    np.testing.assert_allclose(goals[0], m.targets[0])


def _first_viable_choice(v: np.ndarray, cand: np.ndarray, now: float, way_out: float,
                         cl: np.ndarray, viability: Callable[[np.ndarray], np.ndarray],
                         escape: bool) -> np.ndarray | None:
    """The filter's choice before the widest way out (the control of the test below): the
    first candidate passing both tests, else the admissible one whose escape comes closest,
    else the clearest on the short horizon alone."""
    if now >= 0 and way_out < 0:
        cand = np.vstack([v[None], cand])
        cl = np.concatenate([[now], cl])
        esc = viability(cand)
        ok = np.flatnonzero((cl >= 0) & (esc >= 0))
        safe = np.flatnonzero(cl >= 0)
        pick = int(ok[0]) if ok.size else int(safe[np.argmax(esc[safe])])
        return cand[pick] if pick > 0 else None
    ok = np.flatnonzero(cl >= 0)
    if ok.size and escape:
        esc = viability(cand[ok])
        good = ok[esc >= 0]
        ok = good if good.size else ok[[int(np.argmax(esc))]]
    pick = int(ok[0]) if ok.size else int(np.argmax(cl))
    return cand[pick] if cl[pick] > now else None


def test_between_two_closing_dynamic_obstacles_the_widest_way_out_keeps_d_min(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Acceptance seed 2081 (the benchmark's scenario and configuration: 10 UAVs, 25
    targets, 10 static + 5 dynamic obstacles, gusty site, GNSS 2 m): at t = 63-68 s a UAV
    is between two dynamic obstacles closing in. Taking the first (slowest) command with a
    way out, it held on barely viable commands until none was left and dashed out 2.4 m
    from one (d_min 10 m); taking the widest way out it keeps d_min (19.8 m measured) and
    every target is still reached."""
    import hgm.inference.control.safety_filter as sf

    bench = load_script("bench_motion")
    m, site, used, _ = bench.make_scenario(2081, 10, 25, "reject", "gusty")
    routes = bench.scenario_routes(m, "planner", used)
    cfg = GuardConfig(mode="smoothed", sensor=SensorConfig(sigma=2.0),
                      estimator=EstimatorConfig(sigma_meas=2.0, wind_sigma=1.5))
    truth = truth_mission(m, site)
    new = flight_metrics(truth, run_guarded(m, routes, cfg, seed=2081, site=site))
    monkeypatch.setattr(sf, "_choose", _first_viable_choice)
    old = flight_metrics(truth, run_guarded(m, routes, cfg, seed=2081, site=site))
    assert old["min_obstacle_clearance"] < m.d_min
    assert new["obstacle_collisions"] == 0 and new["min_obstacle_clearance"] >= m.d_min
    assert new["uav_collisions"] == 0 and new["targets_reached"] == m.n_targets
