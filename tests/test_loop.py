"""The one closed loop (inference/control/loop.py, world.py): the regression against the
recorded run_guarded outputs, the truth / belief split, hidden obstacles, the wind latent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hgm.inference.control.loop as loop
from hgm.errors import InputError
from hgm.inference.control import world
from hgm.inference.control.guarded_motion import (
    GuardConfig,
    GuardedFlight,
    run_guarded,
    sector_routes,
)
from hgm.inference.estimation.estimator import EstimatorConfig, wind_transition
from hgm.sim.metrics import check_routes
from hgm.sim.mission import Mission, random_mission
from hgm.sim.site import Site

REFERENCE = Path(__file__).parent / "data" / "guarded_reference.npz"


def _uniform_site(u: float, v: float, hidden: np.ndarray | None = None,
                  gust_sd: float = 0.0) -> Site:
    """A 1000 x 1000 m site with a uniform wind (u, v) and optional hidden circles."""
    x = np.arange(25.0, 1000.0, 50.0)
    return Site(x, x, np.full((x.size, x.size), u), np.full((x.size, x.size), v), gust_sd, 8.0,
                np.zeros((0, 3)) if hidden is None else hidden)


@pytest.fixture(scope="module")
def recorded() -> dict[int, GuardedFlight]:
    """The three reference scenarios flown again (8 UAVs, 16 targets, 10 static + 5
    dynamic obstacles, 150 s cap), by seed."""
    ref = np.load(REFERENCE)
    out = {}
    for seed in (1, 2, 3):
        m = random_mission(int(ref[f"s{seed}_mission_seed"]), n_targets=16, uavs=8,
                           n_static_obstacles=10, n_dynamic_obstacles=5)
        out[seed] = run_guarded(m, sector_routes(m), GuardConfig(max_time=150.0), seed=seed)
    return out


#: Recorded samples (every 5th step) compared: the first 8.75 s, launches included,
#: before the first take-off the launch gate holds for another UAV in these scenarios.
COMPARED_SAMPLES = 8


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_run_guarded_reproduces_the_recorded_flights(recorded: dict[int, GuardedFlight],
                                                     seed: int) -> None:
    """On a calm site the loop flies the three flights recorded before the one-loop
    refactor (tests/data/record_guarded_reference.py, commit cb9d754): positions and
    estimated positions within 0.05 m over the first 8.75 s, and every target reached
    and every UAV landed as recorded over the whole flight.

    Not array-equal, and not beyond 8.75 s: the recording machine's last bits are not
    every machine's (on another CPU the same code drifts 6e-7 m by step 10, 1-2 cm by
    step 20, where it stays on these flights), and from about 9 s on the take-off gate
    for the other UAVs (added after the recording) delays launches."""
    ref = np.load(REFERENCE)
    p = f"s{seed}_"
    f = recorded[seed]
    n = COMPARED_SAMPLES
    np.testing.assert_array_equal(f.t[: 5 * n], ref[p + "t"][: 5 * n])
    np.testing.assert_allclose(f.pos[:, ::5][:, :n], ref[p + "pos"][:, :n], rtol=0, atol=0.05)
    np.testing.assert_allclose(f.est[:, ::5, :2][:, :n], ref[p + "est"][:, :n], rtol=0, atol=0.05)
    np.testing.assert_array_equal(f.reached, ref[p + "reached"])
    assert np.isfinite(f.done).all() and np.isfinite(ref[p + "done"]).all()
    assert f.failures == int(ref[p + "failures"]) == 0


def test_take_off_waits_for_flying_uavs_near_the_depot() -> None:
    """The depot is clear of the flying UAVs when none is within the clearance now or on
    its estimated course over the look-ahead; UAVs on the ground do not count."""
    from hgm.inference.estimation.estimator import Estimate

    depot = np.array([500.0, 500.0])

    def est(pos: list[list[float]], vel: list[list[float]]) -> Estimate:
        return Estimate(np.hstack([np.asarray(pos), np.asarray(vel)]),
                        np.tile(np.eye(4), (len(pos), 1, 1)), 0.0)

    clear = loop._depot_clear_of_uavs
    flying = np.array([True, True])
    far = est([[600.0, 500.0], [500.0, 700.0]], [[0.0, 20.0], [20.0, 0.0]])
    assert clear(far, flying, depot, 30.0, 1.5)
    inside = est([[520.0, 500.0], [500.0, 700.0]], [[20.0, 0.0], [0.0, 0.0]])
    assert not clear(inside, flying, depot, 30.0, 1.5)
    assert clear(inside, np.array([False, True]), depot, 30.0, 1.5)  # on the ground
    # 50 m out, flying over the depot at 20 m/s: there within 1.5 s, not within 1 s
    passing = est([[450.0, 505.0], [500.0, 700.0]], [[20.0, 0.0], [0.0, 0.0]])
    assert not clear(passing, flying, depot, 30.0, 1.5)
    assert clear(passing, flying, depot, 30.0, 1.0)
    # flying away: the closest approach is now
    leaving = est([[540.0, 500.0], [500.0, 700.0]], [[20.0, 0.0], [0.0, 0.0]])
    assert clear(leaving, flying, depot, 30.0, 5.0)


def test_a_take_off_held_for_a_uav_is_bounded_by_launch_hold() -> None:
    """UAV 0 stalled (at rest) 5 m from the depot: UAV 1's due take-off waits, counted as a
    hold, for launch_hold seconds and then goes on the obstacles' clearance alone; with
    launch_hold = 0 it does not wait."""
    from hgm.inference.estimation.estimator import Estimate

    m = random_mission(5, n_targets=4, uavs=2)
    for hold, waits in ((10.0, True), (0.0, False)):
        state = loop.init(m, [[0, 1], [2, 3]], GuardConfig(launch_hold=hold), 0)
        c = state.course
        first, second = int(c.order[0]), int(c.order[1])
        launched = np.zeros(2, bool)
        launched[first] = True
        mean = np.zeros((2, 4))
        mean[:, :2] = m.depot
        mean[first, :2] += [5.0, 0.0]
        belief = state.belief._replace(est=Estimate(mean, np.tile(np.eye(4), (2, 1, 1)), 0.0))
        progress = state.progress._replace(launched=launched, last_launch=0.0)
        t = c.mcfg.launch_interval
        progress, held = loop._launch(progress, belief, c, t)
        assert held == waits and bool(progress.launched[second]) == (not waits)
        if waits:
            progress, held = loop._launch(progress, belief, c, t + hold - c.cfg.dt)
            assert held and not progress.launched[second]
            progress, held = loop._launch(progress, belief, c, t + hold)
            assert not held and progress.launched[second] and np.isnan(progress.held_since)


class _Poison:
    """A stand-in for the truth: any use raises."""

    def __getattr__(self, name: str) -> None:
        raise AssertionError(f"the controller read the truth ({name})")

    def __getitem__(self, key: object) -> None:
        raise AssertionError("the controller indexed the truth")


def _gusty_state(seed: int = 0, steps: int = 40) -> loop.LoopState:
    """A 3-UAV mission in a windy, gusty site with a hidden obstacle, ``steps`` steps in."""
    m = random_mission(5, n_targets=6, uavs=3, n_static_obstacles=2)
    site = _uniform_site(4.0, -2.0, np.array([[150.0, 150.0, 25.0]]), gust_sd=1.0)
    routes = check_routes(m, sector_routes(m))
    state = loop.init(m, routes, GuardConfig(estimator=EstimatorConfig(wind_sigma=1.5)), seed,
                      site=site)
    for _ in range(steps):
        state = loop.step(state)
    return state


@pytest.mark.parametrize("steps", [12, 40])
def test_the_controller_never_reads_the_truth(monkeypatch: pytest.MonkeyPatch, steps: int) -> None:
    """With LoopState.truth replaced by an object that raises on any use, a step still
    runs when only the truth side (sense, score, act) is handed the real truth, and it
    gives the same belief and command as the unpoisoned step from an identical state; at
    step 12 a take-off is due with a UAV in the air (the launch gate on the estimates)."""
    if steps == 12:
        s = _gusty_state(steps=steps)
        c = s.course
        assert not s.progress.launched.all() and (s.progress.launched & ~s.progress.landed).any()
        assert s.t + c.cfg.dt >= s.progress.last_launch + c.mcfg.launch_interval - 1e-9
    plain = loop.step(_gusty_state(steps=steps))
    state = _gusty_state(steps=steps)
    real = state.truth
    poisoned = state._replace(truth=_Poison())
    for name in ("sense", "score", "act"):
        fn = getattr(world, name)

        def wrapped(truth: object, *a: object, _fn=fn) -> object:  # noqa: ANN001
            assert isinstance(truth, _Poison | world.Truth)
            return _fn(real if isinstance(truth, _Poison) else truth, *a)
        monkeypatch.setattr(loop, name, wrapped)
    new = loop.step(poisoned)
    np.testing.assert_array_equal(new.belief.est.mean, plain.belief.est.mean)
    np.testing.assert_array_equal(new.belief.v_applied, plain.belief.v_applied)
    np.testing.assert_array_equal(new.truth.pos, plain.truth.pos)


def test_observations_carry_no_truth_but_the_oracle_mode() -> None:
    """The controller's inputs (Belief, Observation) hold no Site; in mode smoothed the
    observation has no oracle state and its GNSS fixes differ from the true positions."""
    state = _gusty_state()
    flying = state.progress.launched & ~state.progress.landed
    _, obs = world.sense(state.truth, flying, state.course.cfg.sensor, 150.0, False, 10.0)
    assert obs.oracle is None
    assert not any(isinstance(v, Site) for v in (*obs, *state.belief))
    assert np.all(np.abs(obs.meas.z - state.truth.pos)[flying] > 0)


def test_hidden_obstacle_known_only_once_within_sensing_range() -> None:
    """A hidden circle on a UAV's leg enters the controller's obstacle map at the first
    step some flying UAV's true position is within sensing range of it, never before, and
    the UAV then keeps d_min from it."""
    m = Mission(depot=np.array([100.0, 100.0]), targets=np.array([[900.0, 900.0]]), uavs=1)
    hidden = np.array([[500.0, 500.0, 30.0]])
    site = _uniform_site(0.0, 0.0, hidden)
    state = loop.init(m, [[0]], GuardConfig(), 0, site=site)
    rng_range = state.course.mcfg.sensing_range
    known_at, pos = [], []
    while state.info is None or not state.info.finished:
        before = state.truth.pos[0].copy()
        state = loop.step(state)
        pos.append(before)
        known_at.append(len(state.belief.known.static_obstacles))
        if state.k > 2000:
            break
    gap = np.linalg.norm(np.asarray(pos) - hidden[0, :2], axis=1) - hidden[0, 2]
    first = int(np.argmax(np.asarray(known_at) > 0))
    assert known_at[first] == 1 and not any(known_at[:first])
    assert gap[first] <= rng_range < gap[first - 1]
    assert gap.min() >= m.d_min
    assert state.reached.all() and state.counts.hidden_sensed == 1


def test_wind_latent_tracks_a_uniform_wind() -> None:
    """In a uniform 6 m/s wind without gusts the smoother's latent wind (estimated ground
    minus air velocity), once airborne 30 s, is unbiased within 0.3 m/s (mean) and within
    1 m/s in the median step (it follows 2 m GNSS noise), and the position RMSE is below
    a fifth of the still-air model's (which lags the drift) on the same flight seed."""
    m = Mission(depot=np.array([100.0, 500.0]), targets=np.array([[900.0, 520.0], [900.0, 900.0]]),
                uavs=1)
    site = _uniform_site(0.0, 6.0)
    rmse = {}
    for ws in (0.0, 1.5):
        cfg = GuardConfig(estimator=EstimatorConfig(wind_sigma=ws), max_time=60.0)
        state = loop.init(m, [[0, 1]], cfg, 3, site=site)
        err, wind = [], []
        for _ in range(240):
            truth = state.truth
            state = loop.step(state)
            if state.k > 130:  # airborne for > 30 s
                err.append(state.belief.est.pos[0] - truth.pos[0])
                wind.append(state.belief.wind[0] - [0.0, 6.0])
        rmse[ws] = float(np.sqrt(np.mean(np.sum(np.square(err), axis=1))))
        if ws > 0:
            assert np.linalg.norm(np.mean(wind, axis=0)) < 0.3
            assert np.median(np.linalg.norm(wind, axis=1)) < 1.0
    assert rmse[1.5] < rmse[0.0] / 5


def test_wind_transition_propagates_a_constant_wind_exactly() -> None:
    """Noise-free, x_k = F x_{k-1} + G (u_k - u_{k-1}) keeps v - u equal to a constant wind
    and moves p by dt (u_k + w), for any sequence of air velocities u."""
    dt, w = 0.25, np.array([3.0, -1.0])
    f, g, q = wind_transition(dt, EstimatorConfig(wind_sigma=1.0))
    rng = np.random.default_rng(0)
    u_prev = rng.normal(size=2)
    x = np.concatenate([[10.0, 20.0], u_prev + w])
    p = x[:2].copy()
    for _ in range(20):
        u = rng.normal(0, 5, 2)
        x = f @ x + g @ (u - u_prev)
        p = p + dt * (u + w)
        u_prev = u
        np.testing.assert_allclose(x[2:] - u, w, atol=1e-12)
        np.testing.assert_allclose(x[:2], p, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(q) > 0)


def test_layer_counts_agree_with_the_recorded_flight(recorded: dict[int, GuardedFlight]) -> None:
    """The repulsive-word count equals the airborne samples whose recorded risk exceeds the
    default threshold rule's bar (an independent record of the word); switches into the
    word are at most that; detours and filtered commands are the ones the flight reports."""
    f = recorded[2]
    layers = f.extra["layers"]
    bar = GuardConfig().risk_threshold
    assert layers["repulsive_steps"] == int(np.sum((f.risk > bar) & f.airborne))
    assert layers["repulsive_steps"] == int(np.sum(f.extra["repulsive"] & f.airborne))
    assert 0 < layers["word_switches"] <= layers["repulsive_steps"]
    assert layers["detours"] == f.extra["detours"] and layers["filtered"] == f.extra["filtered"]
    assert layers["escapes"] <= layers["filtered"]


def test_bad_sites_and_wind_settings_are_one_line_errors() -> None:
    """A site that does not cover the mission area, a hidden obstacle covering a target and
    a negative wind_sigma are InputErrors."""
    m = random_mission(5, n_targets=6, uavs=2)
    small = Site(np.array([25.0, 75.0]), np.array([25.0, 75.0]), np.ones((2, 2)), np.ones((2, 2)))
    with pytest.raises(InputError, match="outside the site grid"):
        run_guarded(m, sector_routes(m), GuardConfig(max_time=5.0), site=small)
    on_target = _uniform_site(1.0, 0.0, np.array([[*m.targets[0], 5.0]]))
    with pytest.raises(InputError, match="covers target 0"):
        run_guarded(m, sector_routes(m), GuardConfig(max_time=5.0), site=on_target)
    with pytest.raises(InputError, match="wind_sigma"):
        EstimatorConfig(wind_sigma=-1.0)


def _kalman_bound(cfg: EstimatorConfig, dt: float) -> float:
    """Steady-state posterior position sd (per axis) of the wind model's Kalman filter
    with GNSS fixes every ``dt`` (the discrete algebraic Riccati equation)."""
    from scipy.linalg import solve_discrete_are

    f, _, q = wind_transition(dt, cfg)
    ax = [0, 2]
    prior = solve_discrete_are(f[np.ix_(ax, ax)].T, np.array([[1.0], [0.0]]), q[np.ix_(ax, ax)],
                               np.array([[cfg.sigma_meas**2]]))
    return float(np.sqrt(prior[0, 0] - prior[0, 0] ** 2 / (prior[0, 0] + cfg.sigma_meas**2)))


def test_position_error_in_gusts_matches_the_kalman_bound() -> None:
    """In OU gusts (3 m/s, 8 s) with wind_sigma set to their increments (3 sqrt(2 / 8)),
    the loop's per-axis position RMSE, UAVs airborne > 20 s, is within 20 % of the
    steady-state Kalman filter's posterior sd for that model (closed form, DARE): the
    smoother is as good as the optimal filter; it cannot beat that bound."""
    targets = np.array([[900.0, 150.0], [900.0, 500.0], [900.0, 850.0]])
    m = Mission(depot=np.array([100.0, 500.0]), targets=targets, uavs=3)
    site = _uniform_site(0.0, 0.0, gust_sd=3.0)
    est_cfg = EstimatorConfig(wind_sigma=3.0 * np.sqrt(2.0 / 8.0))
    cfg = GuardConfig(estimator=est_cfg, max_time=60.0)
    state = loop.init(m, [[0], [1], [2]], cfg, 11, site=site)
    err = []
    air_since = np.full(3, np.inf)
    for _ in range(240):
        truth = state.truth
        state = loop.step(state)
        fly = state.info.flying
        air_since = np.where(fly & ~np.isfinite(air_since), state.t, air_since)
        ok = fly & (state.t - air_since > 20.0)
        err.extend((state.belief.est.pos - truth.pos)[ok])
    rmse_axis = float(np.sqrt(np.mean(np.square(err))))
    bound = _kalman_bound(est_cfg, cfg.dt)
    assert len(err) > 300
    assert abs(rmse_axis / bound - 1.0) < 0.2, (rmse_axis, bound)
