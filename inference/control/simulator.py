"""Online active inference in the loop (``hgm simulate``): fly, sense, be surprised, revise.

The swarm starts from the hierarchical plan (:func:`hgm.inference.planning.planner.plan`)
and flies through the one closed loop (:func:`hgm.inference.control.loop.init` /
:func:`~hgm.inference.control.loop.step`): the truth side (the scenario's site: wind,
gusts, hidden obstacles) moves the UAVs and is measured; the controller acts on the
estimates (scenario ``estimator``: ``"none"`` flies on the GNSS fixes, dead-reckoned
through dropouts, as ``run_guarded``'s mode ``"raw"``; ``"kalman"`` on a Kalman filter
with the safety filter; ``"gtsam"`` on the fixed-lag smoother with its plan and the
safety filter). This module is the loop's *decide stage* (``step(state, decide=...)``),
on the belief only. Inference is distributed as in the paper:

- **motion level (eq. 9), per UAV, on its own beliefs**: every ``decide_every``
  seconds each UAV predicts the threat of its next seconds from its obstacle map
  (the mission's, plus the hidden and appeared ones sensed) and the estimated positions of
  the others (with an estimator, also its collision prediction,
  :mod:`hgm.inference.control.collision`), and chooses its motion word. A repulsive word
  is put in force in the loop (:class:`~hgm.inference.control.loop.Progress` ``words``:
  weaker attraction, stronger repulsion factors in the smoother's plan);
- **route level (eq. 8), per UAV**: a UAV given a new city inserts it into its own
  remaining route;
- **mission level (eq. 6), across UAVs**: a new city goes to the UAV whose own
  score is the minimum;
- **a lost UAV**: its remaining targets and the others' are re-planned over the alive
  UAVs from their believed positions by the planner's search
  (:func:`~hgm.inference.planning.replan.replan_remaining`: GA-RF's local search and
  variation on the start-node problem, warm-started from the insertion hand-out, within
  50 ms); :func:`hand_out` (eqs. 6 + 8, one city at a time) remains as the baseline.

Events come from the scenario (:mod:`hgm.sim.scenario`). New targets and lost UAVs reach
the decide stage at their time. An obstacle event is the truth's: the obstacle exists
from its event time (the evaluator measures it from then) but enters the UAVs' map only
when one of them senses it within the sensing range, as the site's hidden obstacles
(:func:`hgm.inference.control.world.sense`); its log entry records ``sensed_at`` (s, None:
never sensed). The *surprise* of an event is the abnormality increase the swarm must
accept to absorb it (eq. 6 + eq. 8 for a new target or a lost UAV); for an obstacle the
motion level's abnormality spikes once it is sensed, until the UAVs switch words. The
per-step abnormality of each level is recorded: mission (the current division's
phrase), route (the remaining route words), motion (the words in force, scored with the
current threat beliefs).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError
from hgm.inference.control import loop
from hgm.inference.control.guarded_motion import GuardConfig
from hgm.inference.estimation.estimator import EstimatorConfig
from hgm.inference.planning.division import (
    LegCost,
    lengths_without,
    mission_score,
    new_city_uav,
)
from hgm.inference.planning.leg_table import new_city_pricing
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.motion_words import choose_motion_words
from hgm.inference.planning.ordering import insertion_position
from hgm.inference.planning.planner import Plan, PlannerConfig, mission_scale, plan, tables_for
from hgm.inference.planning.replan import replan_remaining
from hgm.inference.planning.scoring import LevelTables, Weights
from hgm.inference.planning.site_outcomes import DEFAULT_SAMPLES, leg_pricing, predict_leg_times
from hgm.letters import MissionGeometry
from hgm.sim.metrics import check_routes, separations, trajectory_metrics
from hgm.sim.mission import Mission, StaticObstacle
from hgm.sim.motion import MotionConfig
from hgm.sim.routes import assignment_from_routes, pad_routes
from hgm.sim.scenario import Scenario


@dataclass(frozen=True)
class SimConfig:
    """Loop settings: seconds between motion decisions, repulsive gain of a repulsive
    word (the smoother plan's repulsion multiplier, ``GuardConfig.risk_gain``), sensing
    range (in ``d0``), launch interval, acceptance radius."""

    decide_every: float = 1.0
    repulsive_gain: float = 2.0
    sensing_range: float = 4.0
    launch_interval: float = 3.0
    acceptance_radius: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self, "simulation", "positive",
                     ("decide_every", "repulsive_gain", "sensing_range", "acceptance_radius"))
        check_fields(self, "simulation", "non-negative", ("launch_interval",))


@dataclass
class SimResult:
    """What a run produced (arrays over recorded samples ``T``)."""

    t: np.ndarray
    pos: np.ndarray  #: (Q, T, 2) true positions
    est: np.ndarray | None  #: (Q, T, 2) estimated positions (the controller's belief)
    airborne: np.ndarray  #: (Q, T) bool
    repulsive: np.ndarray  #: (Q, T) bool: a repulsive motion word in force
    abnormality: dict[str, np.ndarray]  #: level -> (T,)
    surprise: np.ndarray  #: (T,) abnormality increase absorbed at events
    events: list[dict[str, Any]]
    routes_initial: list[list[int]]
    routes: list[list[int]]
    mission: Mission  #: the final mission (with new targets and obstacles)
    done: np.ndarray  #: (Q,) landing time (NaN: not landed / lost)
    arrival: np.ndarray  #: (N_final,) arrival time per target (NaN: never)
    plan_timing: dict[str, float] = field(default_factory=dict)
    layers: dict[str, int] = field(default_factory=dict)  #: how often each layer acted
    hidden: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  #: the site's
    wind_sigma: float = 0.0  #: the estimator's wind latent flown (0: still-air model)

    def metrics(self) -> dict[str, Any]:
        """Trajectory metrics plus targets reached, events and replanning times.

        Separations and collisions (:meth:`separations`) count only what was in the air
        when it was; distances, completion time and smoothness are those of
        :func:`~hgm.sim.metrics.trajectory_metrics` (a lost UAV ends when it is lost)."""
        done = np.where(np.isfinite(self.done), self.done, self.t[-1])
        for e in self.events:
            if e["kind"] == "uav_lost":
                done[e["uav"]] = e["time"]
        m = trajectory_metrics(self.mission, self.t, self.pos, done)
        min_sep, min_clear, pair_coll, obs_coll = self.separations()
        m.update(min_separation=float(min_sep) if np.isfinite(min_sep) else None,
                 min_obstacle_clearance=float(min_clear) if np.isfinite(min_clear) else None,
                 collisions=pair_coll + obs_coll, uav_collisions=pair_coll,
                 obstacle_collisions=obs_coll)
        m["targets"] = int(self.mission.n_targets)
        m["targets_reached"] = int(np.isfinite(self.arrival).sum())
        m["all_reached"] = bool(np.isfinite(self.arrival).all())
        m["events"] = self.events
        rt = [e["replan_seconds"] for e in self.events if "replan_seconds" in e]
        m["replan_seconds_max"] = max(rt) if rt else None
        m["plan_timing_seconds"] = self.plan_timing
        m["abnormality_mean"] = {k: float(np.mean(v)) for k, v in self.abnormality.items()}
        m["abnormality_max"] = {k: float(np.max(v)) for k, v in self.abnormality.items()}
        m["repulsive_fraction"] = float(self.repulsive[self.airborne].mean()) \
            if self.airborne.any() else 0.0
        m["layers"] = self.layers
        m["wind_sigma"] = self.wind_sigma
        return m

    def separations(self) -> tuple[float, float, int, int]:
        """:func:`hgm.sim.metrics.separations` of the run, restricted to what existed: a UAV
        only on its airborne samples (not on the ground before launch or after landing,
        not once lost), an obstacle that appeared by an event only from its event time.

        Minimum UAV-UAV separation, minimum obstacle clearance (to the boundary), and the
        numbers of UAV pairs and of UAV-obstacle pairs that ever come below ``d_min``; as
        there, pairs with either UAV within ``d0`` of the depot are skipped; ``inf`` where
        there is nothing to measure."""
        m, t = self.mission, self.t
        air = np.asarray(self.airborne, bool).copy()
        appeared = []
        for e in self.events:
            if e["kind"] == "uav_lost":
                air[e["uav"], t >= e["time"] - 1e-9] = False
            elif e["kind"] == "obstacle":
                appeared.append(float(e["time"]))
        # the simulator appends event obstacles to the static ones, in event order
        n_static = len(m.static_obstacles)
        since = np.array([0.0] * (n_static - len(appeared)) + appeared
                         + [0.0] * (len(self.hidden) + len(m.dynamic_obstacles)))
        if len(self.hidden):
            m = m.replace(static_obstacles=(*m.static_obstacles, *(
                StaticObstacle(center=(float(x), float(y)), radius=float(r))
                for x, y, r in self.hidden)))
        return separations(m, t, self.pos, present=air, obstacle_since=since)


def _estimator(kind: str, config: EstimatorConfig) -> Any:
    """The loop's estimator for the scenario's ``estimator`` with the noise model
    ``config`` (its wind latent included; None: GNSS fixes only)."""
    if kind == "kalman":
        from hgm.inference.estimation.ekf import KalmanFilter

        return KalmanFilter(config)
    if kind == "gtsam":
        from hgm.inference.estimation.smoother import FactorGraphSmoother

        return FactorGraphSmoother(config)
    return None


def guard_config(scn: Scenario, config: SimConfig) -> GuardConfig:
    """The loop's settings for a scenario: its ``dt`` and horizon; mode ``"raw"`` (GNSS
    fixes, dead reckoning) for estimator ``"none"``, else ``"smoothed"`` (the smoother's
    plan only with ``"gtsam"``); the estimators' noise model with the scenario's wind
    latent (:attr:`~hgm.sim.scenario.Scenario.latent_wind_sigma`: on by default in a site
    with wind); the simulation's acceptance radius, launch interval and sensing range; a
    repulsive word's gain."""
    d0 = scn.mission.d0
    motion = MotionConfig(dt=scn.dt, acceptance_radius=config.acceptance_radius,
                          launch_interval=config.launch_interval,
                          sensing_range=config.sensing_range * d0)
    return GuardConfig(dt=scn.dt, mode="raw" if scn.estimator == "none" else "smoothed",
                       use_plan=scn.estimator == "gtsam", motion=motion,
                       risk_gain=max(config.repulsive_gain, 1.0), max_time=scn.horizon,
                       estimator=EstimatorConfig(wind_sigma=scn.latent_wind_sigma))


def _route_abnormality(wm: PlannerModel, g: MissionGeometry, routes: list[list[int]], ptr: list[int],
                       tab: LevelTables, lam: float) -> float:
    """Abnormality of the remaining parts of the route words."""
    if not any(routes):
        return 0.0
    ctx, sym, valid = wm.route_events(g, pad_routes(routes))
    valid = np.asarray(valid, bool).copy()
    for u, p in enumerate(ptr):
        valid[u, :p] = False
    return float(tab.score(ctx, sym, valid, lam).abnormality.sum())


@dataclass(eq=False)
class _Run:
    """The decide stage's bookkeeping (world model side, no truth), updated in place by
    :meth:`decide` and :func:`_record`; ``ptr`` mirrors the loop's ``Progress.leg``."""

    wm: PlannerModel
    tabs: dict[str, LevelTables]
    w: Weights
    config: SimConfig
    mission: Mission
    g: MissionGeometry
    routes: list[list[int]]
    events: list[Any]
    steps_per_decision: int
    ptr: list[int]
    lost: np.ndarray
    words: np.ndarray
    word_rep: np.ndarray
    word_abn: np.ndarray
    leg_syms: list[list[int]]
    estimator: str = "none"
    a_msn: float = 0.0
    a_rte: float = 0.0
    mot: float = 0.0
    word_steps: int = 0
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    node_costs: np.ndarray | None = None  #: leg_pricing's prices between the mission's nodes
    pricer: LegCost | None = None  #: leg_pricing's pricer (site level), built before take-off
    pending_surprise: float = 0.0
    log: list[dict[str, Any]] = field(default_factory=list)
    rec: dict[str, list[Any]] = field(default_factory=lambda: {
        k: [] for k in ("t", "pos", "est", "air", "rep", "msn", "rte", "mot", "surprise")})

    def mission_abnormality(self) -> float:
        """Abnormality of the current division's mission phrase."""
        a = assignment_from_routes(self.routes, self.mission.n_targets)
        return float(mission_score(self.wm, self.g, a[None], self.tabs["mission"],
                                   self.w.lam).abnormality[0])

    def route_abnormality(self) -> float:
        """Abnormality of the remaining parts of the route words."""
        return _route_abnormality(self.wm, self.g, self.routes, self.ptr, self.tabs["route"],
                                  self.w.lam)

    def decide(self, belief: loop.Belief, progress: loop.Progress, course: loop.Course, k: int,
               t: float) -> tuple[loop.Belief, loop.Progress, loop.Course]:
        """The loop's decide stage at step ``k`` (``t`` s), on the belief: the events due
        (:func:`_apply_event`), then every ``decide_every`` s the motion words (eq. 9,
        :func:`_decide_words`), put in force through ``progress.words``."""
        self.ptr = [int(v) for v in progress.leg]
        if self.events and self.events[0].time <= t + 1e-9:
            progress = progress._replace(launched=progress.launched.copy(),
                                         landed=progress.landed.copy(), done=progress.done.copy())
            known = belief.known
            while self.events and self.events[0].time <= t + 1e-9:
                known = _apply_event(self, self.events.pop(0), belief.est.pos, progress, known)
            course = loop.with_routes(course, self.routes, self.mission)
            belief = belief._replace(known=known)
            progress = _reset_changed_goals(progress, course, self.ptr)
        flying = progress.launched & ~progress.landed
        if k % self.steps_per_decision == 0:
            rows = np.arange(course.mission.uavs)
            old, new = _decide_words(self, t, belief, flying, course.table[rows, progress.leg])
            self.mot = float(np.where(flying, old, 0.0).sum())
            self.word_abn = np.where(flying, new, 0.0)
        else:
            self.mot = float(np.where(flying, self.word_abn, 0.0).sum())
        self.word_steps += int(np.sum(self.word_rep & flying))
        return belief, progress._replace(words=self.word_rep & flying), course


def _reset_changed_goals(progress: loop.Progress, course: loop.Course, ptr: list[int]
                         ) -> loop.Progress:
    """After an event: the stall watch and detours restart for every UAV (its goal may
    have changed)."""
    q = course.mission.uavs
    return progress._replace(best_d=np.full(q, np.inf), detours=tuple(() for _ in range(q)),
                             leg=np.asarray(ptr, dtype=int))


def simulate(scn: Scenario, wm: PlannerModel, planner: PlannerConfig | None = None,
             config: SimConfig | None = None,
             callback: Callable[[float, float], None] | None = None) -> SimResult:
    """Run the scenario (module docstring) through the one loop; ``callback(t, horizon)``
    after each recorded sample. Only this driver's recorder and the loop's truth side
    see the site; the decide stage and the controller see the belief."""
    from hgm.sim.seeds import child_seeds

    planner = planner or PlannerConfig(seed=scn.seed)
    config = config or SimConfig()
    run, p0 = _start(scn, wm, planner, config)
    routes_initial = [list(r) for r in run.routes]
    cfg = guard_config(scn, config)
    appear = [e for e in scn.events if e.kind == "obstacle"]  # the truth's, from their time
    # the third child: the planner (seed scn.seed) uses the first two of the same seed
    state = loop.init(scn.mission, check_routes(scn.mission, run.routes), cfg,
                      child_seeds(scn.seed, 3)[2], site=scn.site,
                      smoother=_estimator(scn.estimator, cfg.estimator),
                      appearing=np.array([[*e.position, e.radius, e.time] for e in appear],
                                         dtype=float).reshape(-1, 4))
    appeared: list[dict[str, Any]] = []  # their log entries, in event order
    for k in range(int(math.ceil(scn.horizon / scn.dt)) + 1):
        before = state.truth.pos  # the recorder's true positions at t
        while appear and appear[0].time <= k * scn.dt + 1e-9:
            appeared.append(_log_appearance(run, appear.pop(0)))
        state = loop.step(state, run.decide)
        info = state.info
        assert info is not None
        _note_sensed(appeared, state.belief.sensed, state.t)
        if k % scn.record_every == 0:
            _record(run, state, before, info.flying, k % (scn.record_every * 10) == 0)
            if callback is not None:
                callback(state.t, scn.horizon)
        if info.finished and not run.events and not appear:
            break
    return _result(run, state, routes_initial, p0, appeared)


def _log_appearance(run: _Run, ev: Any) -> dict[str, Any]:
    """The driver's log entry of an obstacle event at its time (the truth's: the decide
    stage is not told; the mission and route abnormality are unchanged by it)."""
    entry: dict[str, Any] = ev.to_json()
    entry.update(sensed_at=None, abnormality_before={"mission": run.a_msn, "route": run.a_rte},
                 abnormality_after={"mission": run.a_msn, "route": run.a_rte})
    run.log.append(entry)
    return entry


def _note_sensed(appeared: list[dict[str, Any]], sensed: np.ndarray, t: float) -> None:
    """Each appeared obstacle's first time on the belief's map (``sensed_at``)."""
    for e in appeared:
        if e["sensed_at"] is None and sensed.shape[0] and np.any(
                np.all(sensed == [*e["center"], e["radius"]], axis=1)):
            e["sensed_at"] = float(t)


def _result(run: _Run, state: loop.LoopState, routes_initial: list[list[int]], p0: Plan,
            appeared: list[dict[str, Any]]) -> SimResult:
    """The recorded run as a :class:`SimResult`, with the layer counts (the loop's count
    of obstacles sensed split into the site's hidden ones and the ``appeared`` ones).
    Its mission has the appeared obstacles after the static ones, in event order (what
    :meth:`SimResult.separations` measures from their event times)."""
    rec, sm = run.rec, state.belief.smoother
    layers = state.counts._replace(failures=int(getattr(sm, "failures", 0)))._asdict()
    n_event = sum(e["sensed_at"] is not None for e in appeared)
    layers.update(world_model_repulsive_steps=run.word_steps, events=len(run.log),
                  hidden_sensed=layers["hidden_sensed"] - n_event,
                  event_obstacles_sensed=n_event)
    mission = run.mission.replace(static_obstacles=(*run.mission.static_obstacles, *(
        StaticObstacle((float(e["center"][0]), float(e["center"][1])), float(e["radius"]))
        for e in appeared)))
    site = state.truth.site  # the evaluator measures clearances to the hidden obstacles too
    return SimResult(
        t=np.asarray(rec["t"]), pos=np.stack(rec["pos"], 1), est=np.stack(rec["est"], 1),
        airborne=np.stack(rec["air"], 1), repulsive=np.stack(rec["rep"], 1),
        abnormality={"mission": np.asarray(rec["msn"]), "route": np.asarray(rec["rte"]),
                     "motion": np.asarray(rec["mot"])},
        surprise=np.asarray(rec["surprise"]), events=run.log, routes_initial=routes_initial,
        routes=run.routes, mission=mission, done=state.progress.done.copy(),
        arrival=state.arrival.copy(), plan_timing=p0.timing, layers=layers,
        hidden=np.zeros((0, 3)) if site is None else site.hidden.copy(),
        wind_sigma=float(state.course.cfg.estimator.wind_sigma))


def _start(scn: Scenario, wm: PlannerModel, planner: PlannerConfig, config: SimConfig
           ) -> tuple[_Run, Plan]:
    """The initial plan (eqs. 5, 7, 9, 11) and the decide stage's state before take-off."""
    w = planner.weights
    tabs = tables_for(wm, w.eps)
    mission = scn.mission
    q = mission.uavs
    p0 = plan(mission, wm, planner)  # (mission, wm, config): experiments patch this call
    routes = [list(r) for r in p0.routes]
    g = wm.geometry(mission)
    decided = [e for e in scn.events if e.kind != "obstacle"]  # obstacles: sensed (simulate)
    run = _Run(wm, tabs, w, config, mission, g, routes, decided,
               max(1, int(round(config.decide_every / scn.dt))), ptr=[0] * q,
               lost=np.zeros(q, bool), words=np.full((q, 4), 0, dtype=np.int64),
               word_rep=np.zeros(q, bool), word_abn=np.zeros(q),
               leg_syms=_leg_symbols(wm, g, routes), estimator=scn.estimator, planner=planner)
    if any(e.kind == "uav_lost" for e in scn.events):
        from hgm.sim.expert.start_nodes import warm_up

        warm_up()  # the re-plan's kernels loaded before take-off, not on its clock
    if wm.site is not None and planner.use_site and any(
            e.kind in ("uav_lost", "new_target") for e in scn.events):
        # events price legs as leg_pricing does (its samples), node to node once, here
        run.node_costs = predict_leg_times(wm.site, mission, DEFAULT_SAMPLES).mean
        run.pricer, _ = leg_pricing(wm, mission, mission_scale(mission))
    run.a_msn = run.mission_abnormality()
    run.a_rte = run.route_abnormality()
    return run, p0


def _apply_event(run: _Run, ev: Any, est_pos: np.ndarray, progress: loop.Progress,
                 known: Mission) -> Mission:
    """One scenario event, decided on the believed positions ``est_pos``: a new target
    (eq. 6 + eq. 8) or a lost UAV (grounded; the remaining targets re-planned); obstacle
    events never come here (the truth's, sensed: module docstring). ``progress``'s
    ``launched`` / ``landed`` / ``done`` are updated in place (copies made by the
    caller). Logs the event with its surprise and the mission and route abnormality
    before and after; returns the obstacle map."""
    wm, tabs, w = run.wm, run.tabs, run.w
    entry: dict[str, Any] = ev.to_json()
    t0 = time.perf_counter()
    pos = _believed_positions(est_pos, progress, run.mission.depot)
    if ev.kind == "new_target":
        run.mission = run.mission.replace(targets=np.vstack([run.mission.targets, [ev.position]]))
        known = known.replace(targets=run.mission.targets)
        run.g = wm.geometry(run.mission)
        pricing, run.node_costs = new_city_pricing(wm, run.mission, pos, run.node_costs,
                                                   _heads(run.routes, run.ptr),
                                                   run.planner.use_site, run.pricer)
        entry["encode_seconds"] = time.perf_counter() - t0  # the new city's symbols and prices
        city = run.mission.n_targets - 1
        inc = _absorb(wm, run.g, run.mission, run.routes, run.ptr, city, ~run.lost, pos, tabs, w,
                      entry, pricing)
        _relaunch(entry["uav"], progress)
        run.pending_surprise += inc
    elif ev.kind == "uav_lost":
        u = int(ev.uav)
        run.lost[u] = True
        progress.launched[u], progress.landed[u], progress.done[u] = True, True, np.nan
        _replan_lost(run, entry, pos, progress)
    else:
        raise InputError(f"the decide stage takes new_target and uav_lost events, got {ev.kind!r}")
    if "decision_seconds" in entry:  # eqs. 6 + 8 (+ encoding the new city), or the re-plan
        entry["replan_seconds"] = entry["decision_seconds"] + entry.get("encode_seconds", 0.0)
    else:
        entry["replan_seconds"] = time.perf_counter() - t0
    _log_event(run, ev, entry)
    return known


def _log_event(run: _Run, ev: Any, entry: dict[str, Any]) -> None:
    """The event's abnormality before / after (the re-plan's surprise for a lost UAV)."""
    run.leg_syms = _leg_symbols(run.wm, run.g, run.routes)
    new_msn = run.mission_abnormality()
    new_rte = run.route_abnormality()
    if ev.kind == "uav_lost":  # the re-plan's surprise: the abnormality it made the swarm accept
        entry["surprise"] = new_msn + new_rte - run.a_msn - run.a_rte
        run.pending_surprise += entry["surprise"]
    entry["abnormality_before"] = {"mission": run.a_msn, "route": run.a_rte}
    entry["abnormality_after"] = {"mission": new_msn, "route": new_rte}
    run.a_msn, run.a_rte = new_msn, new_rte
    run.log.append(entry)


def _believed_positions(est_pos: np.ndarray, progress: loop.Progress, depot: np.ndarray
                        ) -> np.ndarray:
    """(Q, 2) where the planner believes the UAVs are: the estimated positions, the depot
    for a UAV on the ground (not launched yet, or landed)."""
    ground = ~progress.launched | progress.landed
    return np.where(ground[:, None], depot[None], np.asarray(est_pos, float))


def _heads(routes: list[list[int]], ptr: list[int]) -> np.ndarray:
    """(Q,) each UAV's next node (target ``i`` is node ``i + 1``; 0: the depot)."""
    return np.array([r[p] + 1 if p < len(r) else 0 for r, p in zip(routes, ptr, strict=True)])


def _replan_lost(run: _Run, entry: dict[str, Any], positions: np.ndarray,
                 progress: loop.Progress) -> None:
    """A UAV was lost: every alive UAV's remaining targets and the lost ones' re-planned
    from the believed ``positions`` by the planner's search
    (:func:`~hgm.inference.planning.replan.replan_remaining`); the visited prefixes stay;
    a landed UAV given targets flies again. ``entry`` gets the orphans' new UAVs, the
    remaining routes chosen, their predicted completion and the re-plan's seconds."""
    from hgm.sim.seeds import child_seeds

    q = run.mission.uavs
    remaining = [run.routes[v][run.ptr[v]:] for v in range(q)]
    orphans = [c for v in range(q) if run.lost[v] for c in remaining[v]]
    res = replan_remaining(run.mission, run.wm, positions, remaining, ~run.lost,
                           run.planner, seed=child_seeds(run.planner.seed, 4)[3],
                           node_costs=run.node_costs)
    owner = {c: v for v, r in enumerate(res.routes) for c in r}
    for v in range(q):
        run.routes[v] = run.routes[v][:run.ptr[v]] + list(res.routes[v])
        if res.routes[v]:
            _relaunch(v, progress)
    entry["decision_seconds"] = res.seconds
    entry["reassigned"] = [[c, owner[c]] for c in orphans]
    entry["replanned_routes"] = [list(r) for r in res.routes]
    entry["predicted_completion"] = res.predicted_completion
    entry["decided_by"] = "replan_remaining (GA-RF search from the mid-flight positions)"


def _threats(run: _Run, t: float, airborne: np.ndarray, believed: np.ndarray,
             p_col: np.ndarray, known: Mission) -> tuple[np.ndarray, np.ndarray]:
    """Per UAV, on the beliefs (estimated positions, the obstacle map ``known``): the
    predicted probability of a threat (another UAV or an obstacle within the threat
    radius and the sensing range) and of a conflict (within ``d0``), at least ``p_col``."""
    q = known.uavs
    threat_r = run.wm.config.threat_radius * known.d0
    sense_r = run.config.sensing_range * known.d0
    p_thr, p_conf = np.zeros(q), np.zeros(q)
    circles = known.obstacle_circles(t)
    for u in np.flatnonzero(airborne).tolist():
        near = conf = 0.0
        others = [v for v in range(q) if v != u and airborne[v]]
        if others:
            d = np.linalg.norm(believed[others] - believed[u], axis=1)
            near, conf = float((d < threat_r).any()), float((d < known.d0).any())
        if circles.shape[0]:
            dc = np.linalg.norm(circles[:, :2] - believed[u], axis=1) - circles[:, 2]
            near = max(near, float(((dc < threat_r) & (dc < sense_r)).any()))
            conf = max(conf, float((dc < known.d0).any()))
        if np.linalg.norm(believed[u] - known.depot) < known.d0:
            near = conf = 0.0  # take-off / landing zone is sequenced, not a threat
        p_thr[u] = max(near, float(p_col[u]))
        p_conf[u] = max(conf, float(p_col[u]))
    return p_thr, p_conf


def _decide_words(run: _Run, t: float, belief: loop.Belief, airborne: np.ndarray,
                  goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Beliefs (the obstacle map, the estimate and, with an estimator, its collision
    prediction) and eq. 9 for every UAV: the words in force are re-scored with the new
    beliefs (the prediction error) and replaced. Returns both abnormalities (Q,)."""
    wm, w, known = run.wm, run.w, belief.known
    q = known.uavs
    believed = np.asarray(belief.est.pos, float)
    p_col = np.zeros(q)
    if run.estimator != "none":
        from hgm.inference.control.collision import collision_risk

        risk = collision_risk(belief.est, known, t, horizon=10.0, active=airborne)
        p_col = np.nan_to_num(np.asarray(risk.probability, float))
    p_thr, p_conf = _threats(run, t, airborne, believed, p_col, known)
    k_rte = wm.config.k_route
    legs = np.array([run.leg_syms[u][run.ptr[u]] if run.ptr[u] < len(run.routes[u]) else k_rte
                     for u in range(q)])
    leg_time = np.linalg.norm(goals - believed, axis=1) / known.v_max
    # the word in force, scored with the new beliefs (the prediction error) ...
    old = _word_abnormality(wm, run.words, legs, p_thr, run.tabs["motion"], w.lam,
                            len(wm.levels["motion"].symbols))
    choices = choose_motion_words(wm, legs, p_thr, tables=run.tabs["motion"], weights=w,
                                  leg_time=leg_time, time_scale=mission_scale(known)
                                  / known.v_max, p_collision=p_conf)
    rep_letter = np.asarray(wm.letter_repulsive, bool)
    for u, c in enumerate(choices):
        run.words[u] = c.chosen
        run.word_rep[u] = bool(rep_letter[run.words[u]].mean() > 0.5)
    return old, np.array([c.abnormality[c.index] for c in choices])


def _record(run: _Run, state: loop.LoopState, true_pos: np.ndarray, airborne: np.ndarray,
            rescore_route: bool) -> None:
    """One recorded sample at ``state.t``: the true positions (evaluation only), the
    estimates, the words in force and the abnormality per level (the route level
    re-scored every tenth sample)."""
    rec = run.rec
    run.ptr = [int(v) for v in state.progress.leg]
    rec["t"].append(state.t)
    rec["pos"].append(np.asarray(true_pos, float).copy())
    rec["est"].append(np.asarray(state.belief.est.pos, float).copy())
    rec["air"].append(airborne.copy())
    rec["rep"].append(np.asarray(state.belief.repulsive, bool) & airborne)
    rec["msn"].append(run.a_msn)
    rec["rte"].append(run.route_abnormality() if rescore_route or not rec["rte"]
                      else rec["rte"][-1])
    rec["mot"].append(run.mot)
    rec["surprise"].append(run.pending_surprise)
    run.pending_surprise = 0.0


def _relaunch(u: int, progress: loop.Progress) -> None:
    """UAV ``u`` was just given a city (eq. 6): if it had landed, it flies again (no
    longer landed, no landing time) so that it serves the city, taking off again through
    the loop's launch gate (:func:`hgm.inference.control.loop._launch`: the launch
    interval, the depot clear of obstacles and of the other UAVs); ``progress``'s arrays
    are updated in place (copies)."""
    if progress.landed[u] and progress.launched[u]:
        progress.landed[u] = False
        progress.launched[u] = False
        progress.done[u] = np.nan


def _leg_symbols(wm: PlannerModel, g: MissionGeometry, routes: list[list[int]]) -> list[list[int]]:
    """Route transition symbol of each leg toward a target, per UAV."""
    if not any(routes):
        return [[] for _ in routes]
    _, sym, _ = wm.route_events(g, pad_routes(routes))
    return [[int(s) for s in sym[u, : len(r)]] for u, r in enumerate(routes)]


def _word_abnormality(wm: PlannerModel, words: np.ndarray, legs: np.ndarray, p_thr: np.ndarray,
                      tab: LevelTables, lam: float, k_mot: int) -> np.ndarray:
    """Expected abnormality (over the threat belief) of each UAV's word in force."""
    prev = np.concatenate([np.full((words.shape[0], 1), k_mot), words[:, :-1]], axis=1)
    lg = np.broadcast_to(legs[:, None], words.shape)
    valid = np.ones(words.shape, bool)
    a0 = tab.score(np.asarray(wm.motion_context(lg, np.zeros_like(lg), prev)), words, valid, lam)
    a1 = tab.score(np.asarray(wm.motion_context(lg, np.ones_like(lg), prev)), words, valid, lam)
    return (1 - p_thr) * a0.abnormality + p_thr * a1.abnormality


#: Orders in which :func:`hand_out` places a lost UAV's targets.
HAND_OUT_ORDERS = ("farthest", "route")


def hand_out(wm: PlannerModel, g: MissionGeometry, mission: Mission, routes: list[list[int]], ptr: list[int],
             cities: list[int], available: np.ndarray, positions: np.ndarray,
             tabs: dict[str, LevelTables], w: Weights, order: str = "farthest",
             pricing: tuple[LegCost | None, float] | None = None,
             ) -> tuple[float, list[list[int]], float]:
    """A lost UAV's ``cities`` handed out one by one, each by eq. 6 then eq. 8
    (:func:`_absorb`); ``routes`` is updated in place.

    ``order="farthest"`` (default) places the cities farthest from the depot first
    (farthest insertion: the hardest ones go while the other tours still have room);
    ``"route"`` keeps the lost UAV's order. ``pricing``: the legs' pricer and the
    preference's scale (default :func:`~hgm.inference.planning.site_outcomes.leg_pricing`;
    in flight :func:`~hgm.inference.planning.leg_table.new_city_pricing`). Returns the summed
    surprise, the ``[city, uav]`` pairs and the seconds spent deciding.
    """
    if order not in HAND_OUT_ORDERS:
        raise InputError(f"hand-out order must be one of {', '.join(HAND_OUT_ORDERS)}, got {order!r}")
    todo = [int(c) for c in cities]
    if order == "farthest":
        todo.sort(key=lambda c: -float(np.linalg.norm(mission.targets[c] - mission.depot)))
    inc, seconds = 0.0, 0.0
    given: list[list[int]] = []
    for city in todo:
        sub: dict[str, Any] = {}
        inc += _absorb(wm, g, mission, routes, ptr, city, available, positions, tabs, w, sub,
                       pricing)
        given.append([city, int(sub["uav"])])
        seconds += sub["decision_seconds"]
    return inc, given, seconds


def _absorb(wm: PlannerModel, g: MissionGeometry, mission: Mission, routes: list[list[int]],
            ptr: list[int], city: int, available: np.ndarray, positions: np.ndarray,
            tabs: dict[str, LevelTables], w: Weights, entry: dict[str, Any],
            pricing: tuple[LegCost | None, float] | None = None) -> float:
    """Eq. 6 then eq. 8 for one city; updates ``routes`` in place; returns the surprise
    (abnormality increase) and fills ``entry`` with the decision (``pricing`` as in
    :func:`hand_out`)."""
    leg_cost, scale = pricing or leg_pricing(wm, mission, mission_scale(mission))
    # the surprise's baseline (not part of the decision, so not timed)
    msn_before = _msn_without(wm, g, mission, routes, city, tabs, w)
    rte_all = {v: _route_abnormality(wm, g, [routes[v]], [ptr[v]], tabs["route"], w.lam)
               for v in range(len(routes)) if available[v]}
    t0 = time.perf_counter()
    c6 = new_city_uav(wm, g, mission, routes, city, tables=tabs["mission"], weights=w, scale=scale,
                      visited=ptr, available=available, positions=positions, leg_cost=leg_cost)
    u = int(c6.chosen)
    others = lengths_without(mission, routes, ptr, positions, leg_cost)
    others = np.where(available, others, 0.0)
    rte_before = rte_all[u]
    c8 = insertion_position(wm, g, mission, routes[u], city, tables=tabs["route"], weights=w,
                            scale=scale, fixed_prefix=ptr[u], other_lengths=np.delete(others, u),
                            start=positions[u] if ptr[u] > 0 or np.any(positions[u] != mission.depot)
                            else None, leg_cost=leg_cost)
    j = int(c8.chosen)
    routes[u].insert(j, city)
    entry["decision_seconds"] = entry.get("decision_seconds", 0.0) + time.perf_counter() - t0
    entry.update(uav=u, position_in_route=j,
                 eq6=c6.to_json(len(routes)), eq8=c8.to_json(4))
    inc = (float(c6.abnormality[c6.index]) - msn_before
           + float(c8.abnormality[c8.index]) - rte_before)
    entry["surprise"] = inc
    return inc


def _msn_without(wm: PlannerModel, g: MissionGeometry, mission: Mission, routes: list[list[int]], city: int,
                 tabs: dict[str, LevelTables], w: Weights) -> float:
    """Mission abnormality of the current division before ``city`` is absorbed (the city
    itself counted with nobody's subset: its UAV is the one with the fewest cities)."""
    a = assignment_from_routes(routes, mission.n_targets)
    a = np.where(a < 0, int(np.argmin([len(r) for r in routes])), a)
    del city
    return float(mission_score(wm, g, a[None], tabs["mission"], w.lam).abnormality[0])
