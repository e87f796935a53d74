"""The motion word chosen by expected free energy (inference/control/motion_choice.py):
hand-built encounters, the monotonicity of G, the per-word collision prediction against
its oracle, the loop's bookkeeping and bad preferences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.control.collision import collision_risk
from hgm.inference.control.guarded_motion import GuardConfig, run_guarded
from hgm.inference.control.motion_choice import (
    ATTRACTIVE,
    REPULSIVE,
    MotionChoice,
    WordPreference,
    choose_word,
    choose_word_by_threshold,
    expected_free_energy,
    time_lost,
    word_velocities,
)
from hgm.inference.estimation.estimator import Estimate
from hgm.sim.mission import Mission
from hgm.sim.motion import MotionConfig

HORIZON = 5.0


def _pair(p0: tuple[float, float], v0: tuple[float, float], g0: tuple[float, float],
          p1: tuple[float, float], v1: tuple[float, float], g1: tuple[float, float],
          sd: float = 2.0, vsd: float = 0.5) -> tuple[Mission, Estimate, np.ndarray]:
    """Two UAVs far from the depot with Gaussian estimates (sd m, vsd m/s per axis)."""
    m = Mission(depot=np.array([50.0, 50.0]), targets=np.array([g0, g1], float), uavs=2)
    mean = np.array([[*p0, *v0], [*p1, *v1]], float)
    cov = np.tile(np.diag([sd**2, sd**2, vsd**2, vsd**2]), (2, 1, 1))
    return m, Estimate(mean, cov, 0.0), np.array([g0, g1], float)


def _choose(m: Mission, est: Estimate, goals: np.ndarray,
            pref: WordPreference | None = None) -> MotionChoice:
    """The loop's choice for every UAV flying (no goal relief, the default word gains)."""
    fly = np.ones(m.uavs, bool)
    vel, _ = word_velocities(est, goals, m, MotionConfig(dt=0.25), fly, None, 0.3, 0.0)
    return choose_word(est, m, 0.0, goals, vel, pref or WordPreference(), HORIZON, fly)


def test_head_on_inside_d0_both_choose_the_repulsive_word() -> None:
    """Two UAVs 40 m apart (inside d0 = 50 m) flying at each other at 20 m/s: each one's
    repulsive word predicts a lower conflict probability at a small time cost, so both
    fly it, and the chosen G is the smaller of the two words'."""
    m, est, goals = _pair((400, 500), (20, 0), (900, 500), (440, 501), (-20, 0), (100, 500))
    ch = _choose(m, est, goals)
    assert ch.repulsive.all()
    assert np.all(ch.conflict[REPULSIVE] < ch.conflict[ATTRACTIVE] - 0.05)
    np.testing.assert_array_equal(ch.chosen_free_energy, ch.free_energy.min(axis=0))


def test_crossing_encounter_chooses_the_repulsive_word() -> None:
    """Perpendicular legs 25 m from their crossing point: the UAV that can give way
    (its repulsive word brakes it and predicts a conflict probability near 0) flies the
    repulsive word; its G is lower than the attractive word's by more than 1 nat."""
    m, est, goals = _pair((475, 500), (20, 0), (900, 500), (500, 475), (0, 20), (500, 900))
    ch = _choose(m, est, goals)
    assert ch.repulsive.any()
    i = int(np.flatnonzero(ch.repulsive)[0])
    assert ch.conflict[REPULSIVE, i] < 0.05 < 0.5 < ch.conflict[ATTRACTIVE, i]
    assert ch.free_energy[REPULSIVE, i] < ch.free_energy[ATTRACTIVE, i] - 1.0


def test_separated_uavs_keep_the_attractive_word() -> None:
    """Parallel legs 400 m apart: both words command the same velocity, no conflict is
    predicted, G ties and the tie goes to the attractive word."""
    m, est, goals = _pair((400, 300), (20, 0), (900, 300), (400, 700), (20, 0), (900, 700))
    ch = _choose(m, est, goals)
    assert not ch.repulsive.any()
    np.testing.assert_array_equal(ch.free_energy[REPULSIVE], ch.free_energy[ATTRACTIVE])
    assert np.all(ch.conflict < 1e-6)


def test_far_head_on_ties_to_the_attractive_word() -> None:
    """100 m apart (outside d0) head-on: the conflict is predicted, but the two words
    command the same velocity (no repulsion yet, attraction saturated at v_max), so the
    outcomes tie and the attractive word is kept."""
    m, est, goals = _pair((400, 500), (20, 0), (900, 500), (500, 501), (-20, 0), (100, 500))
    ch = _choose(m, est, goals)
    assert np.all(ch.conflict[ATTRACTIVE] > 0.9)
    assert not ch.repulsive.any()


def test_free_energy_increases_with_the_conflict_probability() -> None:
    """For a fixed time lost G is strictly increasing in p on [0, 1] (preference
    conflict_nats > ln 2), with slope conflict_nats + ln(1 - exp(-conflict_nats)) and
    intercept -ln(1 - exp(-conflict_nats)) + time_nats * tau."""
    pref = WordPreference(conflict_nats=6.0, time_nats=0.5)
    p = np.linspace(0.0, 1.0, 101)
    for tau in (0.0, 1.7):
        g = expected_free_energy(p, np.full_like(p, tau), pref)
        assert np.all(np.diff(g) > 0)
        c0 = -math.log1p(-math.exp(-6.0))
        np.testing.assert_allclose(g, c0 + 0.5 * tau + p * (6.0 - c0), rtol=1e-12)


def test_free_energy_follows_the_predicted_conflicts_of_an_encounter() -> None:
    """Head-on passes 100 m apart with lateral offsets 0..40 m: the attractive word's G
    orders the offsets exactly as its predicted conflict probability does (time lost 0)."""
    gs, ps = [], []
    for off in np.linspace(0.0, 40.0, 9):
        m, est, goals = _pair((400, 500), (20, 0), (900, 500), (500, 500 + off), (-20, 0),
                              (100, 500 + off))
        ch = _choose(m, est, goals)
        assert np.all(ch.time_lost == 0)
        gs.append(ch.free_energy[ATTRACTIVE, 0])
        ps.append(ch.conflict[ATTRACTIVE, 0])
    order = np.argsort(ps)
    assert np.ptp(ps) > 0.5
    assert np.all(np.diff(np.asarray(gs)[order]) > 0)


def test_time_lost_of_a_word_by_hand() -> None:
    """Flying straight at v_max toward a far goal loses 0 s; at half speed H / 2; away
    from it 2 H; a goal 30 m ahead reached at any speed >= 30 / H loses 0."""
    pos = np.zeros((4, 2))
    goals = np.array([[500.0, 0.0], [500.0, 0.0], [500.0, 0.0], [30.0, 0.0]])
    vel = np.array([[20.0, 0.0], [10.0, 0.0], [-20.0, 0.0], [7.0, 0.0]])
    np.testing.assert_allclose(time_lost(pos, vel, goals, 5.0, 20.0), [0.0, 2.5, 10.0, 0.0])


def test_word_velocity_prediction_matches_an_estimate_flying_it() -> None:
    """collision_risk with velocity/others is, row for row, the closed form on an
    estimate whose mean velocities are the asked ones: UAV 0 at velocity[0] against UAV 1
    at others[1], and the default (None) is the estimate's own velocity, array-equal."""
    m, est, _ = _pair((400, 500), (20, 0), (900, 500), (470, 505), (-20, 0), (100, 500))
    v = np.array([[15.0, -5.0], [-18.0, 3.0]])
    w = np.array([[19.0, 1.0], [-10.0, 8.0]])
    mixed = collision_risk(est, m, 0.0, HORIZON, n_times=11, velocity=v, others=w)
    for i, j in ((0, 1), (1, 0)):
        mean = est.mean.copy()
        mean[i, 2:], mean[j, 2:] = v[i], w[j]
        ref = collision_risk(Estimate(mean, est.cov, 0.0), m, 0.0, HORIZON, n_times=11)
        assert mixed.pair_probability[i, j] == ref.pair_probability[i, j]
    own = collision_risk(est, m, 0.0, HORIZON, n_times=11, velocity=est.vel)
    np.testing.assert_array_equal(own.probability,
                                  collision_risk(est, m, 0.0, HORIZON, n_times=11).probability)


def test_loop_reports_the_chosen_word_and_its_free_energy() -> None:
    """A closed-loop head-on flight: the counted repulsive UAV-steps are the recorded
    words in force on airborne UAVs, the recorded G is finite and >= 0 while airborne,
    and no collision happens."""
    m = Mission(depot=np.array([500.0, 100.0]),
                targets=np.array([[200.0, 500.0], [800.0, 500.0]]), uavs=2)
    f = run_guarded(m, [[1], [0]], GuardConfig(max_time=120.0, word_rule="efe"), seed=3)
    rep, g, air = f.extra["repulsive"], f.extra["free_energy"], f.airborne
    assert f.extra["layers"]["repulsive_steps"] == int(np.sum(rep & air)) > 0
    assert np.all(np.isfinite(g[air])) and np.all(g[air] >= 0)
    assert f.reached.all()


def test_bad_preferences_and_inputs_are_refused() -> None:
    """A conflict preferred at least as much as its absence (conflict_nats <= ln 2), a
    negative or NaN time cost, a non-preference in GuardConfig, probabilities outside
    [0, 1] and misshapen word velocities are one-line InputErrors."""
    for bad in (math.log(2.0), 0.1, float("nan"), float("inf")):
        with pytest.raises(InputError, match="conflict_nats"):
            WordPreference(conflict_nats=bad)
    for bad in (-1.0, float("nan")):
        with pytest.raises(InputError, match="time_nats"):
            WordPreference(time_nats=bad)
    with pytest.raises(InputError, match="word_preference"):
        GuardConfig(word_preference=0.01)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        expected_free_energy(np.array([1.2]), np.array([0.0]), WordPreference())
    m, est, goals = _pair((400, 300), (20, 0), (900, 300), (400, 700), (20, 0), (900, 700))
    with pytest.raises(InputError, match="word velocities"):
        choose_word(est, m, 0.0, goals, np.zeros((2, 3, 2)), WordPreference(), HORIZON,
                    np.ones(2, bool))


def test_decide_stage_words_force_the_repulsive_word() -> None:
    """A lone UAV in open air keeps the attractive word by G; a decide stage that puts
    the repulsive word in force (Progress.words, hgm simulate's eq. 9 model words) makes
    it fly the repulsive word, counted as one switch."""
    import hgm.inference.control.loop as loop

    m = Mission(depot=np.array([100.0, 500.0]), targets=np.array([[900.0, 500.0]]), uavs=1)
    state = loop.init(m, [[0]], GuardConfig(word_rule="efe"), 0)
    for _ in range(20):
        state = loop.step(state)
    assert state.info is not None and state.info.flying[0]
    assert not state.belief.repulsive[0]

    def force(belief, progress, course, k, t):  # noqa: ANN001, ANN202
        return belief, progress._replace(words=np.array([True])), course

    before = state.counts.word_switches
    state = loop.step(state, force)
    assert state.belief.repulsive[0]
    assert state.counts.word_switches == before + 1


def test_the_threshold_rule_switches_on_the_conflict_at_the_estimated_velocity() -> None:
    """The default rule: head-on UAVs 40 m apart (conflict probability near 1 at their
    estimated velocities) take the repulsive word, UAVs 600 m apart the attractive one; its
    probability is collision_risk's at the estimated velocity, and no G is claimed (NaN)."""
    m, est, _ = _pair((400, 500), (20, 0), (900, 500), (440, 501), (-20, 0), (100, 500))
    fly = np.ones(2, bool)
    ch = choose_word_by_threshold(est, m, 0.0, 0.01, HORIZON, fly)
    p = collision_risk(est, m, 0.0, HORIZON, n_times=11, active=fly).probability
    assert ch.repulsive.all() and np.allclose(ch.conflict[ATTRACTIVE], p)
    assert np.isnan(ch.free_energy).all() and np.isnan(ch.time_lost).all()
    m, est, _ = _pair((100, 500), (20, 0), (300, 500), (700, 500), (20, 0), (900, 500))
    assert not choose_word_by_threshold(est, m, 0.0, 0.01, HORIZON, fly).repulsive.any()


def test_the_repulsive_words_predicted_flight_carries_the_raised_repulsion() -> None:
    """With the plan's raised repulsion gain, the repulsive word's predicted velocity is the
    field step with k_rep raised as much (it pushes harder from the other UAV inside d0),
    while its command and the attractive word's are the gain-1 steps."""
    m, est, goals = _pair((400, 500), (20, 0), (900, 500), (440, 501), (-20, 0), (100, 500))
    fly = np.ones(2, bool)
    cfg = MotionConfig(dt=0.25)
    cmd1, pred1 = word_velocities(est, goals, m, cfg, fly, None, 0.3, 0.0)
    cmd5, pred5 = word_velocities(est, goals, m, cfg, fly, None, 0.3, 0.0, repulsion_gain=5.0)
    np.testing.assert_array_equal(cmd1, cmd5)
    np.testing.assert_array_equal(pred1, cmd1)
    np.testing.assert_array_equal(pred5[ATTRACTIVE], cmd1[ATTRACTIVE])
    raised, _ = word_velocities(est, goals, m.replace(k_rep=5.0 * m.k_rep), cfg, fly, None, 0.3, 0.0)
    np.testing.assert_allclose(pred5[REPULSIVE], raised[REPULSIVE])
    # UAV 0 flies +x at UAV 1: the raised repulsion slows its approach more
    assert pred5[REPULSIVE][0, 0] < cmd1[REPULSIVE][0, 0]
