"""One closed loop on estimated states: pure ``init`` / ``step`` over a state tuple.

:func:`init` builds a :class:`LoopState`; :func:`step` returns the next one (blackjax
style: every piece of the flight is in the tuple; the driver,
:func:`hgm.inference.control.guarded_motion.run_guarded`, only records). The state is
split in two:

- :class:`Truth`: the true positions and velocities, the site (:class:`hgm.sim.site.Site`:
  bilinear wind field, an OU gust per UAV, hidden obstacles) and the sensors' random
  streams. The truth only moves the UAVs (:func:`act`) and is measured (:func:`sense`);
- :class:`Belief`: what the controller knows: the estimate (GTSAM fixed-lag smoother,
  :mod:`hgm.inference.estimation.smoother`), its obstacle map (the mission's obstacles
  plus the hidden and appeared ones sensed so far), its own air velocity (onboard, as an autopilot
  measures it) and its wind estimate (the smoother's latent: estimated ground velocity
  minus air velocity, :func:`hgm.inference.estimation.estimator.wind_transition`).

:func:`control` is the controller: it receives a :class:`Belief`, the controller's
:class:`Progress` and an :class:`Observation` (GNSS fixes, the onboard air velocity,
obstacles detected within ``MotionConfig.sensing_range``), never the truth. Per step
(the pipeline of the module docstring of :mod:`hgm.inference.control.guarded_motion`):
launch, estimate, switch goals on the estimates, stall watch and detour, the
potential-field command (eq. 3 with the eq. 2 limits) under the motion word chosen on
the predicted conflicts (eq. 9, :mod:`hgm.inference.control.motion_choice`: by default
the threshold rule, or by expected free energy with ``GuardConfig.word_rule = "efe"``),
the smoother's plan, the wind triangle on the estimated
wind (:func:`hgm.sim.motion.wind_triangle`), the hard limits on the air velocity and the
safety filter with its escape look-ahead as the last line.

Mutable members, documented: the GTSAM smoother (ISAM2 cannot be copied cheaply) and the
``numpy`` random generators are updated in place by :func:`step`; every array is new.
A state is therefore consumed by :func:`step` (do not step the same state twice).
:class:`Counts` reports how often each layer acted.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from hgm.inference.control.detour import detour_path, fixed_circles, waypoints_clear
from hgm.inference.control.guarded_motion import GuardConfig, _depot_clear, _goal_relief
from hgm.inference.control.limits import limit_command
from hgm.inference.control.motion_choice import (
    ATTRACTIVE,
    REPULSIVE,
    MotionChoice,
    choose_word,
    choose_word_by_threshold,
    word_velocities,
)
from hgm.inference.control.safety_filter import predicted_sd, safety_filter
from hgm.inference.control.world import (
    Observation,
    Site,
    Truth,
    act,
    init_truth,
    score,
    sense,
)
from hgm.inference.estimation.ekf import KalmanFilter
from hgm.inference.estimation.estimator import Estimate, prior_estimate
from hgm.inference.estimation.sensing import Measurement
from hgm.inference.estimation.smoother import FactorGraphSmoother
from hgm.sim.mission import Mission, StaticObstacle
from hgm.sim.motion import MotionConfig, launch_order, wind_triangle

#: A plan "corrects" a UAV's command when it moves it by more than this (m/s).
PLAN_TOL = 0.5


class Belief(NamedTuple):
    """The controller's knowledge: ``est``; ``smoother`` (None unless ``"smoothed"``);
    ``known`` (the mission with the obstacles known so far); ``air`` its air velocity,
    ``wind`` its wind estimate, ``v_applied`` the last command (air), ``pred_next`` the
    planned next positions (Q, 2); ``repulsive`` (Q,) words in force; ``sensed`` (M, 3)."""

    est: Estimate
    smoother: FactorGraphSmoother | KalmanFilter | None
    known: Mission
    air: np.ndarray
    wind: np.ndarray
    v_applied: np.ndarray
    pred_next: np.ndarray
    repulsive: np.ndarray
    sensed: np.ndarray


class Progress(NamedTuple):
    """The controller's mission bookkeeping: ``launched``, ``landed`` (Q,), ``leg`` (Q,),
    ``done`` landing times, stall watch ``best_d``, ``best_t``, ``detours`` (waypoints
    left per UAV), ``last_launch`` (s), ``held_since`` (s; NaN: no take-off held for the
    other UAVs, :func:`_launch`); ``words`` (Q,) bool: repulsive motion words a
    driver's decide stage put in force (eq. 9; None: none), on top of the collision
    prediction's."""

    launched: np.ndarray
    landed: np.ndarray
    leg: np.ndarray
    done: np.ndarray
    best_d: np.ndarray
    best_t: np.ndarray
    detours: tuple[tuple[np.ndarray, ...], ...]
    last_launch: float
    words: np.ndarray | None = None
    held_since: float = math.nan


class Counts(NamedTuple):
    """How often each layer acted (UAV-steps unless said): switches into a repulsive
    motion word, steps in one, plan corrections (> :data:`PLAN_TOL`), commands the
    safety filter changed, of which for the escape look-ahead, detours planned, obstacles
    sensed off the map (the site's hidden ones and those appeared by an event), GTSAM
    failures (total), steps a due take-off waited for the other UAVs (:func:`_launch`)."""

    word_switches: int = 0
    repulsive_steps: int = 0
    plan_corrections: int = 0
    filtered: int = 0
    escapes: int = 0
    detours: int = 0
    hidden_sensed: int = 0
    failures: int = 0
    launch_holds: int = 0


class Course(NamedTuple):
    """Static data of a flight: the ``mission`` as planned (its known obstacles),
    ``routes``, route ``lens``, the goal ``table`` (Q, L + 1, 2) (depot last), launch
    ``order``, ``cfg`` and the motion settings ``mcfg`` (``dt`` of ``cfg``)."""

    mission: Mission
    routes: tuple[tuple[int, ...], ...]
    lens: np.ndarray
    table: np.ndarray
    order: np.ndarray
    cfg: GuardConfig
    mcfg: MotionConfig


class Info(NamedTuple):
    """Diagnostics of the last step: the GNSS ``meas``, ``risk`` (Q,) the chosen motion
    word's predicted conflict probability, repulsion ``factors`` in the plan, ``flying``
    (Q,), seconds of the estimator (update + plan), ``finished`` (every UAV landed: no
    motion this step), ``free_energy`` (Q,) G of the chosen word (nats,
    :mod:`hgm.inference.control.motion_choice`) and ``repulsive`` (Q,) the words in force."""

    meas: Measurement
    risk: np.ndarray
    factors: int
    flying: np.ndarray
    estimator_seconds: float
    finished: bool
    free_energy: np.ndarray | None = None
    repulsive: np.ndarray | None = None


class LoopState(NamedTuple):
    """Step ``k`` at time ``t``: ``truth``, ``belief``, ``progress``, the evaluator's
    ``reached`` / ``arrival`` (N,) (scored on the truth), ``counts``, ``course`` and the
    last step's ``info`` (None before the first step)."""

    k: int
    t: float
    truth: Truth
    belief: Belief
    progress: Progress
    reached: np.ndarray
    arrival: np.ndarray
    counts: Counts
    course: Course
    info: Info | None


class Decision(NamedTuple):
    """What :func:`control` decided: the air-velocity command ``air`` (Q, 2), the legs
    ``passed`` as ``(uav, target)`` pairs, ``risk`` (the chosen word's predicted conflict
    probability), plan ``factors``, ``flying``, the counts of this step, the ``course``
    flown from now on (None: unchanged) and ``free_energy`` (Q,): G of the chosen word
    (nats; None without a smoother or under the threshold rule, which computes no G)."""

    air: np.ndarray
    passed: tuple[tuple[int, int], ...]
    risk: np.ndarray
    factors: int
    flying: np.ndarray
    estimator_seconds: float
    counts: Counts
    course: Course | None = None
    free_energy: np.ndarray | None = None


#: A driver's decide stage (:func:`step`'s ``decide``): ``(belief, progress, course, k, t)``
#: -> the new belief, progress and course (routes, targets, obstacle map, motion words). It
#: sees what the controller sees, never the truth.
Decide = Callable[[Belief, Progress, Course, int, float], tuple[Belief, Progress, Course]]


def init(mission: Mission, routes: list[list[int]], cfg: GuardConfig, seed: int,
         site: Site | None = None, smoother: FactorGraphSmoother | KalmanFilter | None = None,
         appearing: np.ndarray | None = None) -> LoopState:
    """Every UAV at the depot, at rest, before its launch; the estimator initialised.
    ``routes`` must be checked (:func:`hgm.sim.metrics.check_routes`); ``site`` None or
    calm: still air (:func:`hgm.inference.control.world.init_truth`, seeded);
    ``appearing`` (M, 4) ``[x, y, radius, t_from]``: obstacles of the truth from
    ``t_from`` s, on the belief's map once sensed, as hidden ones. In mode
    ``"smoothed"`` the estimator is ``smoother`` (default a new GTSAM smoother); a
    :class:`~hgm.inference.estimation.ekf.KalmanFilter` there estimates only (no plan)."""
    mcfg = replace(cfg.motion, dt=cfg.dt)
    q = mission.uavs
    lens = np.array([len(r) for r in routes])
    table = np.empty((q, int(lens.max()) + 1, 2))
    for i, r in enumerate(routes):
        table[i, : len(r)] = mission.targets[r]
        table[i, len(r):] = mission.depot
    truth = init_truth(mission.depot, q, site, seed, appearing)
    zero = np.zeros((q, 2))
    sm = None
    if cfg.mode == "smoothed":
        sm = smoother or FactorGraphSmoother(cfg.estimator, cfg.plan)
        est = sm.init(mission, mission.depot[None, :].repeat(q, 0), 0.0)  # known start: the depot
    else:
        est = prior_estimate(np.hstack([mission.depot[None, :].repeat(q, 0), zero]),
                             cfg.estimator, 0.0)
    course = Course(mission, tuple(tuple(r) for r in routes), lens, table,
                    launch_order(mission, routes, mcfg.launch_order), cfg, mcfg)
    belief = Belief(est, sm, mission, zero.copy(), zero.copy(), zero.copy(), np.full((q, 2), np.nan),
                    np.zeros(q, dtype=bool), np.zeros((0, 3)))
    landed = lens == 0
    progress = Progress(landed.copy(), landed, np.zeros(q, dtype=int),
                        np.where(landed, 0.0, np.nan), np.full(q, np.inf), np.zeros(q),
                        tuple(() for _ in range(q)), -math.inf)
    return LoopState(0, 0.0, truth, belief, progress, np.zeros(mission.n_targets, dtype=bool),
                     np.full(mission.n_targets, np.nan), Counts(), course, None)


def step(state: LoopState, decide: Decide | None = None) -> LoopState:
    """One control step (module docstring): sense the truth, :func:`control` on the
    belief (with the driver's ``decide`` stage, if any, after the estimate), score the
    legs passed on the truth, :func:`act` (unless every UAV landed). Only the truth side
    (:mod:`hgm.inference.control.world`) touches ``state.truth``."""
    c = state.course
    t = state.k * c.cfg.dt
    flying = state.progress.launched & ~state.progress.landed
    truth, obs = sense(state.truth, flying, c.cfg.sensor, c.mcfg.sensing_range,
                       c.cfg.mode == "truth", t)
    belief, progress, dec = control(state.belief, state.progress, obs, c, state.k, t, decide)
    c = dec.course or c
    grown = c.mission.n_targets - state.reached.size  # targets the decide stage added
    reached = np.concatenate([state.reached, np.zeros(grown, dtype=bool)])
    arrival = np.concatenate([state.arrival, np.full(grown, np.nan)])
    reached, arrival = score(truth, dec.passed, c.mission.targets,
                             c.mcfg.acceptance_radius + c.cfg.reach_slack, reached, arrival, t)
    finished = bool(progress.landed.all())
    if not finished:
        truth = act(truth, dec.air, dec.flying, c.cfg.estimator, c.cfg.dt)
        belief = belief._replace(v_applied=dec.air)
    info = Info(obs.meas, dec.risk, dec.factors, dec.flying, dec.estimator_seconds, finished,
                dec.free_energy, belief.repulsive)
    return LoopState(state.k + 1, t, truth, belief, progress, reached, arrival,
                     add_counts(state.counts, dec.counts), c, info)


def control(belief: Belief, progress: Progress, obs: Observation, c: Course, k: int,
            t: float, decide: Decide | None = None) -> tuple[Belief, Progress, Decision]:
    """The controller, on the belief only (module docstring): launch, estimate, the
    driver's ``decide`` stage (events, routes, motion words), goal switching, stall
    watch, command. Returns the new belief, progress and decision (its counts are this
    step's; its ``course`` the one ``decide`` returned)."""
    progress, held = _launch(progress, belief, c, t)
    belief, n_new, t_est = _estimate(belief, obs, c, k, t)
    c0 = c
    if decide is not None:
        known = belief.known
        belief, progress, c = decide(belief, progress, c, k, t)
        if belief.known is not known and isinstance(belief.smoother, FactorGraphSmoother):
            belief.smoother.observe(belief.known)
    flying = progress.launched & ~progress.landed
    progress, goals, passed, flying = _switch_goals(belief, progress, c, t, flying)
    progress, goals, n_det = _stall_watch(belief, progress, c, t, flying, goals)
    air, choice, repulsive, n_fac, plan_pos, t_plan, acted = _command(
        belief, c, t, flying, goals, progress.words)
    q = c.mission.uavs
    risk = np.zeros(q) if choice is None else choice.chosen_conflict
    free_energy = (None if choice is None or c.cfg.word_rule == "threshold"
                   else choice.chosen_free_energy)
    counts = acted._replace(word_switches=int(np.sum(repulsive & ~belief.repulsive & flying)),
                            repulsive_steps=int(np.sum(repulsive & flying)),
                            detours=n_det, hidden_sensed=n_new, launch_holds=int(held))
    belief = belief._replace(pred_next=plan_pos, repulsive=repulsive)
    return belief, progress, Decision(air, passed, risk, n_fac, flying, t_est + t_plan, counts,
                                      None if c is c0 else c, free_energy)


def with_routes(c: Course, routes: list[list[int]], mission: Mission | None = None) -> Course:
    """``c`` flying ``routes`` (visited prefixes kept: :class:`Progress` ``leg`` stays an
    index into each route) on ``mission`` (default ``c.mission``; a new target is a new
    row of its targets); the goal table rebuilt, the launch order kept. For a decide stage."""
    mission = mission or c.mission
    lens = np.array([len(r) for r in routes])
    table = np.empty((mission.uavs, int(lens.max()) + 1, 2))
    for i, r in enumerate(routes):
        table[i, : len(r)] = mission.targets[r]
        table[i, len(r):] = mission.depot
    return c._replace(mission=mission, routes=tuple(tuple(r) for r in routes), lens=lens,
                      table=table)


def add_counts(a: Counts, b: Counts) -> Counts:
    """Field-wise sum of two :class:`Counts`."""
    return Counts(*(x + y for x, y in zip(a, b, strict=True)))


def _launch(progress: Progress, belief: Belief, c: Course, t: float) -> tuple[Progress, bool]:
    """The next UAV in launch order takes off when the interval has passed and the depot
    is clear of the known obstacles and of the other flying UAVs (on their estimates:
    :func:`_depot_clear_of_uavs`). The wait for the UAVs is bounded: after
    ``cfg.launch_hold`` s of it (a UAV stalled near the depot would otherwise ground the
    rest of the swarm) the UAV takes off on the obstacles' clearance alone. Returns the
    progress and whether a due take-off waited for the UAVs this step."""
    nxt = c.order[~progress.launched[c.order]]
    if not (nxt.size and t >= progress.last_launch + c.mcfg.launch_interval - 1e-9):
        return progress, False
    if not _depot_clear(belief.known, t, c.cfg.launch_clearance):
        # waiting for an obstacle does not count toward the bounded wait for the UAVs
        return progress._replace(held_since=math.nan), False
    flying = progress.launched & ~progress.landed
    held = progress.held_since if math.isfinite(progress.held_since) else t
    if not _depot_clear_of_uavs(belief.est, flying, belief.known.depot, c.cfg.launch_clearance,
                                c.cfg.launch_clearance / belief.known.v_max) \
            and t - held < c.cfg.launch_hold - 1e-9:
        return progress._replace(held_since=held), True
    launched = progress.launched.copy()
    launched[nxt[0]] = True
    return progress._replace(launched=launched, last_launch=t, held_since=math.nan), False


def _depot_clear_of_uavs(est: Estimate, flying: np.ndarray, depot: np.ndarray, clearance: float,
                         ahead: float) -> bool:
    """No flying UAV within ``clearance`` of the depot now or, at its estimated velocity,
    over the next ``ahead`` seconds (the caller's: the time a UAV taking off needs to fly
    ``clearance`` at full speed). A UAV taking off starts at rest on the depot, where the
    smoother adds no UAV-UAV repulsion (``depot_zone``): one passing over it, or landing,
    would meet it there. Positions and velocities are the estimates."""
    if not np.any(flying):
        return True
    p, v = est.pos[flying] - depot, est.vel[flying]
    # closest approach to the depot along p + v tau, tau in [0, ahead]
    vv = np.sum(v * v, axis=1)
    tau = np.clip(-np.sum(p * v, axis=1) / np.where(vv > 0, vv, 1.0), 0.0, ahead)
    return bool(np.min(np.linalg.norm(p + v * tau[:, None], axis=1)) >= clearance)


def _known_with(known: Mission, circles: np.ndarray, sensed: np.ndarray
                ) -> tuple[Mission, np.ndarray, int]:
    """The obstacle map with the detected ``circles`` not yet in ``sensed`` added as
    static obstacles; returns it, the sensed rows and how many were new."""
    new = [row for row in circles
           if not any(np.array_equal(row, s) for s in sensed)]
    if not new:
        return known, sensed, 0
    extra = tuple(StaticObstacle(center=(float(r[0]), float(r[1])), radius=float(r[2]))
                  for r in new)
    known = known.replace(static_obstacles=(*known.static_obstacles, *extra))
    return known, np.vstack([sensed, np.asarray(new)]), len(new)


def _estimate(belief: Belief, obs: Observation, c: Course, k: int, t: float
              ) -> tuple[Belief, int, float]:
    """The obstacle map updated with the detections, then the estimate at ``t`` from the
    GNSS fixes and the last command (per mode; in the wind model the command is the air
    velocity flown and the wind estimate is the smoother's ``v - air``). Returns the
    belief, the number of obstacles newly sensed and the estimator's seconds."""
    known, sensed, n_new = _known_with(belief.known, obs.obstacles, belief.sensed)
    sm, est = belief.smoother, belief.est
    if n_new and isinstance(sm, FactorGraphSmoother):
        sm.observe(known)
    wind_model = c.cfg.estimator.wind_sigma > 0
    te = time.perf_counter()
    if k > 0:
        meas = obs.meas
        if c.cfg.mode == "smoothed":
            assert sm is not None
            u = obs.air if wind_model else belief.v_applied
            est = sm.update(meas.z, t, command=u, meas_time=meas.t_meas)
        elif c.cfg.mode == "raw":
            dead = est.pos + c.cfg.dt * belief.v_applied
            have = ~np.isnan(meas.z[:, 0])
            p_hat = np.where(have[:, None], meas.z, dead)
            est = Estimate(np.hstack([p_hat, belief.v_applied]), est.cov, t)
        else:
            assert obs.oracle is not None
            est = Estimate(obs.oracle.copy(), est.cov, t)
    t_est = time.perf_counter() - te
    wind = belief.wind
    if wind_model and c.cfg.mode == "smoothed":
        moving = np.linalg.norm(obs.air, axis=1) > 0
        wind = np.where(moving[:, None], est.vel - obs.air, wind)
    return belief._replace(est=est, known=known, sensed=sensed, air=obs.air, wind=wind), \
        n_new, t_est


def _switch_goals(belief: Belief, progress: Progress, c: Course, t: float, flying: np.ndarray
                  ) -> tuple[Progress, np.ndarray, tuple[tuple[int, int], ...], np.ndarray]:
    """Goal switching on the estimated positions: legs passed (target ``(uav, target)``
    pairs, scored on the truth by :func:`step`), UAVs landed (no longer flying).
    Returns the progress, the goals (Q, 2), the legs passed and the flying mask."""
    acc = c.mcfg.acceptance_radius
    rows = np.arange(c.mission.uavs)
    leg, landed, done = progress.leg.copy(), progress.landed.copy(), progress.done.copy()
    best_d, best_t = progress.best_d.copy(), progress.best_t.copy()
    detours = list(progress.detours)
    flying = flying.copy()
    goals = c.table[rows, leg]
    near = flying & (np.linalg.norm(belief.est.pos - goals, axis=1) <= acc)
    passed = []
    for i in np.flatnonzero(near).tolist():
        if leg[i] < c.lens[i]:
            passed.append((i, c.routes[i][leg[i]]))
            leg[i] += 1
        else:
            landed[i], done[i], flying[i] = True, t, False
        best_d[i], best_t[i], detours[i] = np.inf, t, ()
    progress = progress._replace(leg=leg, landed=landed, done=done, best_d=best_d, best_t=best_t,
                                 detours=tuple(detours))
    return progress, c.table[rows, leg], tuple(passed), flying


def _stall_watch(belief: Belief, progress: Progress, c: Course, t: float, flying: np.ndarray,
                 goals: np.ndarray) -> tuple[Progress, np.ndarray, int]:
    """No progress toward the goal (a detour's next waypoint while it has one) for
    ``stall_time`` -> a detour path on the known obstacles, whose next waypoint replaces
    the goal; planned again from where the UAV is when it stalls on a detour, or at once
    when an obstacle sensed since blocks it (a waypoint or leg within ``d_min / 2`` of it,
    :func:`~hgm.inference.control.detour.waypoints_clear`; a path is planned with at
    least ``d_min`` of inflation, so a fresh one passes: its grid legs cut corners by
    about a metre). A detour planned before a hidden obstacle was sensed could lead into
    it and hold the UAV at its edge for the rest of the flight (acceptance seed 13). A
    blocked detour with no path found is dropped. Returns the progress, the goals and
    the number of detours planned."""
    cfg, pos = c.cfg, belief.est.pos
    goals = goals.copy()
    best_d, best_t = progress.best_d.copy(), progress.best_t.copy()
    detours = [list(d) for d in progress.detours]
    aim = np.array([d[0] if d else g for d, g in zip(detours, goals, strict=True)]).reshape(-1, 2)
    dist = np.linalg.norm(pos - aim, axis=1)
    better = dist < best_d - cfg.stall_progress
    best_d[better] = dist[better]
    best_t[better | ~flying] = t
    n_det = 0
    stalled = flying & (t - best_t > cfg.stall_time)
    blocked = np.zeros_like(stalled)
    with_detour = [i for i in np.flatnonzero(flying).tolist() if detours[i]]
    circles = fixed_circles(belief.known, t) if with_detour else np.zeros((0, 3))
    for i in with_detour:
        blocked[i] = not waypoints_clear(circles, detours[i], 0.5 * belief.known.d_min)
    for i in np.flatnonzero(stalled | blocked).tolist():
        path = detour_path(belief.known, pos[i], goals[i], t=t)
        if path is not None:  # [goal]: in sight, the stale detour is dropped
            detours[i] = list(path[:-1])
            n_det += int(len(path) > 1)
        elif blocked[i]:
            detours[i] = []
        best_d[i], best_t[i] = np.inf, t
    for i in np.flatnonzero(flying).tolist():
        while detours[i] and np.linalg.norm(pos[i] - detours[i][0]) < cfg.waypoint_radius:
            detours[i].pop(0)
            best_d[i], best_t[i] = np.inf, t
        if detours[i]:
            goals[i] = detours[i][0]
    progress = progress._replace(best_d=best_d, best_t=best_t,
                                 detours=tuple(tuple(d) for d in detours))
    return progress, goals, n_det


def _command(belief: Belief, c: Course, t: float, flying: np.ndarray, goals: np.ndarray,
             words: np.ndarray | None = None
             ) -> tuple[np.ndarray, MotionChoice | None, np.ndarray, int, np.ndarray, float,
                        Counts]:
    """The command from the estimate: potential field with the motion word chosen by
    expected free energy over the predicted conflicts (eq. 9,
    :mod:`hgm.inference.control.motion_choice`; with a smoother only) or put in force
    by a decide stage (``words``), the smoother's plan (if any), then :func:`_to_air`
    (wind triangle, limits, safety filter). Returns the air command, the choice (None
    without a smoother), the repulsive words (Q,), the plan's factor count, the planned
    next positions, the plan's seconds and the counts."""
    cfg, mcfg, known, est, sm = c.cfg, c.mcfg, belief.known, belief.est, belief.smoother
    dt, q = cfg.dt, known.uavs
    extra = _goal_relief(est.pos, goals, known, t, cfg.goal_relief, flying)
    gain_raised = (cfg.risk_gain if isinstance(sm, FactorGraphSmoother) and cfg.use_plan
                   and cfg.word_rule == "efe" else 1.0)  # only the EFE rule predicts it
    vel, predicted = word_velocities(est, goals, known, mcfg, flying, extra, cfg.attraction_scale,
                                     t, repulsion_gain=gain_raised)
    choice = None
    repulsive = np.zeros(q, dtype=bool)
    if sm is not None and cfg.word_rule == "threshold":
        choice = choose_word_by_threshold(est, known, t, cfg.risk_threshold, cfg.risk_horizon,
                                          flying)
    elif sm is not None:
        choice = choose_word(est, known, t, goals, predicted, cfg.word_preference,
                             cfg.risk_horizon, flying)
    if choice is not None:
        repulsive = choice.repulsive
    if words is not None:
        repulsive = repulsive | (words & flying)
    # The repulsive word: attraction scaled by attraction_scale (its field command),
    # repulsion gain raised in the plan below.
    u_pf = np.where(repulsive[:, None], vel[REPULSIVE], vel[ATTRACTIVE])
    n_fac, t_plan, n_corr = 0, 0.0, 0
    v_cmd = u_pf
    plan_pos = np.full((q, 2), np.nan)
    if isinstance(sm, FactorGraphSmoother) and cfg.use_plan:
        te = time.perf_counter()
        away = np.linalg.norm(est.pos - known.depot, axis=1) >= cfg.depot_zone
        gain = np.where(repulsive, cfg.risk_gain, 1.0)
        turn = np.linalg.norm(belief.v_applied, axis=1) >= mcfg.min_speed
        v_plan = sm.plan(u_pf, t + dt, active=flying, repel=flying & away, gain=gain, turn=turn)
        t_plan = time.perf_counter() - te
        n_fac = sum(sm.factor_counts.values())
        if v_plan is not None:
            v_cmd = np.where(flying[:, None], v_plan, 0.0)
            plan_pos = est.pos + dt * v_cmd
            n_corr = int(np.sum(flying & (np.linalg.norm(v_plan - u_pf, axis=1) > PLAN_TOL)))
    air, n_safe, n_esc = _to_air(belief, c, t, flying, v_cmd)
    return air, choice, repulsive, n_fac, plan_pos, t_plan, Counts(
        plan_corrections=n_corr, filtered=n_safe, escapes=n_esc)


def _to_air(belief: Belief, c: Course, t: float, flying: np.ndarray, v_ground: np.ndarray
            ) -> tuple[np.ndarray, int, int]:
    """The asked ground velocity as an air-velocity command: the wind triangle on the
    estimated wind (identity in still air), the hard limits on the air velocity from the
    UAV's own air velocity, and the safety filter on that air command flown in the
    estimated wind (:func:`hgm.inference.control.safety_filter.safety_filter`).
    Returns the command and the filter's and escape look-ahead's counts of changes."""
    cfg, known, est = c.cfg, belief.known, belief.est
    dt, v_max = cfg.dt, known.v_max
    wind_model = cfg.estimator.wind_sigma > 0 and cfg.mode == "smoothed"
    air = v_ground
    if wind_model:
        a, _ = wind_triangle(v_ground[:, 0] + 1j * v_ground[:, 1],
                             belief.wind[:, 0] + 1j * belief.wind[:, 1], v_max)
        air = np.stack([a.real, a.imag], axis=1)
    air = limit_command(air, belief.air, v_max, known.phi_max * dt)
    air[~flying] = 0.0
    n_safe = n_esc = 0
    if belief.smoother is not None and cfg.safety_filter:
        steps = 3
        wind = np.where(flying[:, None], belief.wind, 0.0) if wind_model else None
        margin = cfg.margin_sigmas * predicted_sd(est.cov, dt, steps)
        air, n_safe, n_esc = safety_filter(
            est.pos, air, belief.air, flying, known, t + dt, dt, margin, cfg.depot_zone,
            steps=steps, escape_steps=int(round(cfg.escape_horizon / dt)), wind=wind)
    return air, n_safe, n_esc


__all__ = ["Belief", "Counts", "Course", "Decide", "Decision", "Info", "LoopState", "Progress",
           "add_counts", "control", "init", "step", "with_routes"]
