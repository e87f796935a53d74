"""Closed-loop flight with estimation in the loop: potential field plus GTSAM smoothing.

The controller never sees the true states. Each control step (``dt``):

1. the :class:`~hgm.inference.estimation.sensing.Sensor` measures the true positions (noise,
   dropouts, latency);
2. the estimator turns measurements and the last applied command into an estimate
   (mode ``"smoothed"``: :class:`~hgm.inference.estimation.smoother.FactorGraphSmoother`;
   ``"raw"``: the last measurement, dead-reckoned with the command through dropouts,
   i.e. the potential field alone; ``"truth"``: the true state, an oracle);
3. goals switch on the *estimated* positions (acceptance radius of
   :class:`~hgm.sim.motion.MotionConfig`);
4. the potential-field command is one :func:`hgm.sim.motion.step` from the estimate
   (gradient flow of eq. 3 with the eq. 2 limits);
5. in mode ``"smoothed"`` each UAV's motion word is chosen on the predicted conflicts
   (:mod:`hgm.inference.control.motion_choice`, paper eq. 9; ``word_rule``: by default
   the repulsive word while the conflict probability exceeds ``risk_threshold``, or by
   expected free energy with preference ``word_preference``): the repulsive word has weaker
   attraction in the potential field and stronger repulsion factors; the
   smoother's prediction step
   (:meth:`~hgm.inference.estimation.smoother.FactorGraphSmoother.plan`) corrects the command
   jointly for the swarm; on a GTSAM failure the potential-field command is used;
6. the command is clipped to the hard limits (speed ``v_max``, heading change
   ``phi_max dt``) and, in mode ``"smoothed"``, passed through a safety filter
   (:func:`hgm.inference.control.safety_filter.safety_filter`: the first admissible
   command, flown as air velocity plus the estimated wind, whose next positions keep
   ``d_min`` plus three standard deviations of their predicted error from obstacles and
   UAVs);
7. it is applied to the true UAVs with actuation noise and wind, the same model the
   estimators assume (:mod:`hgm.inference.estimation.estimator`).

Two local-minimum remedies act in every mode: near its goal a UAV feels the repulsion
of fixed obstacles and other UAVs scaled down (``goal_relief``), and a UAV that stops
making progress gets a detour path (:mod:`hgm.inference.control.detour`).

A target counts as reached when the controller switches past it while the true
position is within ``acceptance_radius + reach_slack``.

:func:`sector_routes` is the simple allocation used when no GA-RF plan is given.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError
from hgm.inference.control.collision import obstacle_tracks
from hgm.inference.control.detour import fixed_circles
from hgm.inference.control.motion_choice import WordPreference
from hgm.inference.estimation.estimator import EstimatorConfig
from hgm.inference.estimation.sensing import SensorConfig
from hgm.inference.estimation.smoother import FactorGraphSmoother, PlanConfig
from hgm.sim.metrics import check_routes, log_dimensionless_jerk, separations
from hgm.sim.mission import Mission

if TYPE_CHECKING:
    from hgm.inference.control.world import Site
from hgm.sim.motion import MotionConfig
from hgm.sim.potential import obstacle_potential, uav_potential

log = logging.getLogger(__name__)

MODES = ("smoothed", "raw", "truth")


#: How the loop chooses a UAV's motion word (:class:`GuardConfig` ``word_rule``).
WORD_RULES = ("threshold", "efe")


@dataclass(frozen=True)
class GuardConfig:
    """Settings of the closed loop (module docstring).

    ``dt`` control step (s); ``mode`` one of :data:`MODES`; ``use_plan``: the smoother's
    prediction step corrects the command (else the smoother only estimates);
    ``risk_horizon`` (s): the horizon of the predicted conflicts; ``word_rule``: how a
    UAV's motion word is chosen (:data:`WORD_RULES`): ``"threshold"`` (the default), the
    repulsive word while the conflict probability predicted at the estimated velocity
    exceeds ``risk_threshold``; ``"efe"``, by expected free energy over the conflicts
    predicted under each word with the preference ``word_preference`` (nats,
    :class:`~hgm.inference.control.motion_choice.WordPreference`; opt-in: over the 200
    acceptance scenarios it let two UAVs 0.1 and 0.5 m inside an obstacle's ``d_min``
    that the threshold rule kept clear, and with the raised repulsion now in its
    prediction a third 0.25 m inside: docs/methods/estimation-and-control.md);
    ``risk_gain``
    (repulsion multiplier of the plan's factors) and ``attraction_scale`` (multiplier of
    the potential field's attraction) of the repulsive word; ``reach_slack`` (m);
    ``depot_zone`` (m): radius around the depot inside which the smoother adds no
    UAV-UAV repulsion (take-off and landing; the potential field's zone is ``d0``);
    ``launch_clearance`` (m): a UAV takes off (longest planned tour first,
    :func:`hgm.sim.motion.launch_order`; ``motion.launch_interval``
    apart) only while every obstacle keeps this clearance from the depot over the next
    ``risk_horizon`` seconds, and every flying UAV over the time the UAV needs to fly
    that far (on its estimated position and velocity), this wait bounded by
    ``launch_hold`` (s; 0: the UAVs are not waited for); ``goal_relief``: the potential field's repulsion
    (obstacles and UAVs) is scaled by ``min(1, (rho / d0)^2)`` with ``rho`` the distance
    to the goal (the classical fix of goals non-reachable with obstacles nearby, Ge and
    Cui 2000; it also lets two UAVs serve targets closer than ``d0`` apart); a UAV that has
    not come ``stall_progress`` m closer to its goal for ``stall_time`` s gets a detour
    path (:func:`hgm.inference.control.detour.detour_path`) whose waypoints it follows,
    switching within ``waypoint_radius`` m. ``safety_filter``: a command whose next
    positions (air velocity plus the estimated wind) would come closer than ``d_min +
    margin_sigmas * sd`` (``sd`` the standard deviation of the predicted position, the
    estimate's position and velocity covariance propagated; 3 sigmas: the check runs at
    every flying UAV-step, near a million over the 200 acceptance scenarios, and at 2
    sigmas, 2.3 % one-sided per check, seed 131 came 0.65 m inside ``d_min``; it changed
    288 commands there at 2 sigmas, 1157 at 3) to an obstacle or another
    UAV is replaced by the first admissible alternative (slower, turned by up to the
    heading-rate limit, holding position, full airspeed), see
    :func:`hgm.inference.control.safety_filter.safety_filter`; ``escape_horizon`` (s, 0: off): near
    a dynamic obstacle the filter also keeps a way out for that long
    (:mod:`hgm.inference.control.escape`).
    ``motion.dt`` is replaced by ``dt``.
    """

    dt: float = 0.25
    mode: str = "smoothed"
    use_plan: bool = True
    sensor: SensorConfig = field(default_factory=SensorConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    risk_horizon: float = 5.0
    word_rule: str = "threshold"
    risk_threshold: float = 0.01
    word_preference: WordPreference = field(default_factory=WordPreference)
    risk_gain: float = 5.0
    attraction_scale: float = 0.3
    reach_slack: float = 5.0
    depot_zone: float = 20.0
    launch_clearance: float = 30.0
    launch_hold: float = 30.0
    goal_relief: bool = True
    stall_time: float = 20.0
    stall_progress: float = 5.0
    waypoint_radius: float = 20.0
    safety_filter: bool = True
    margin_sigmas: float = 3.0
    escape_horizon: float = 4.0
    max_time: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"guard mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        check_fields(self, "guard", "positive", ("dt", "risk_horizon", "risk_gain", "depot_zone",
                                                 "launch_clearance", "stall_time",
                                                 "stall_progress", "waypoint_radius"))
        if not (isinstance(self.attraction_scale, int | float) and 0 < self.attraction_scale <= 1):
            raise InputError(f"guard attraction_scale must be in (0, 1], got "
                             f"{self.attraction_scale!r}")
        if self.word_rule not in WORD_RULES:
            raise InputError(f"guard word_rule must be one of {', '.join(WORD_RULES)}, got "
                             f"{self.word_rule!r}")
        if not (isinstance(self.risk_threshold, int | float) and 0 < self.risk_threshold < 1):
            raise InputError(f"guard risk_threshold must be in (0, 1), got {self.risk_threshold!r}")
        if not isinstance(self.word_preference, WordPreference):
            raise InputError(f"guard word_preference must be a WordPreference, got "
                             f"{type(self.word_preference).__name__}")
        if not (isinstance(self.margin_sigmas, int | float) and 0 <= self.margin_sigmas < 100):
            raise InputError(f"guard margin_sigmas must be in [0, 100), got {self.margin_sigmas!r}")
        if not (isinstance(self.escape_horizon, int | float) and math.isfinite(self.escape_horizon)
                and self.escape_horizon >= 0):
            raise InputError(f"guard escape_horizon must be a finite number >= 0, got "
                             f"{self.escape_horizon!r}")
        if not (isinstance(self.reach_slack, int | float) and self.reach_slack >= 0):
            raise InputError(f"guard reach_slack must be non-negative, got {self.reach_slack!r}")
        if not (isinstance(self.launch_hold, int | float) and math.isfinite(self.launch_hold)
                and self.launch_hold >= 0):
            raise InputError(f"guard launch_hold must be a finite number >= 0, got {self.launch_hold!r}")
        if self.max_time is not None and not (self.max_time > 0 and math.isfinite(self.max_time)):
            raise InputError(f"guard max_time must be positive or None, got {self.max_time!r}")
        if not math.isclose(self.sensor.sigma, self.estimator.sigma_meas):
            raise InputError(
                f"sensor sigma ({self.sensor.sigma}) and estimator sigma_meas "
                f"({self.estimator.sigma_meas}) differ; set both"
            )


@dataclass(frozen=True)
class GuardedFlight:
    """A closed-loop flight. Per control step ``t`` (T,): true ``pos``, ``vel``
    (Q, T, 2); measurements ``meas`` (Q, T, 2) filed under the step they were taken at
    (NaN: dropped or never arrived); estimates
    ``est`` (Q, T, 4) and position standard deviations ``est_sd`` (Q, T);
    ``pred`` (Q, T, 2): the position predicted for the step from the previous one
    (NaN where no plan); ``risk`` (Q, T): predicted conflict probability;
    ``step_seconds`` / ``estimator_seconds`` (T,): wall time of the whole step and of
    the estimator (update + plan); ``done`` (Q,) landing times (NaN: not landed);
    ``reached`` (N,) and ``arrival`` (N,); ``failures``: GTSAM failures caught
    (each fell back to the potential-field command); ``factors`` (T,) repulsion
    factors in the graph; ``risk`` is the chosen motion word's predicted conflict
    probability. ``extra`` of :func:`run_guarded`: ``airborne`` (Q, T), ``detours``,
    ``filtered``, ``layers`` (the loop's counts), ``sensed``, ``free_energy`` (Q, T): G
    of the chosen motion word (nats), ``repulsive`` (Q, T): the words in force, and
    ``smoothed`` (Q, T, 2): the fixed-lag smoothed positions (NaN where none; all NaN
    outside mode smoothed) with their lag ``smoothed_lag`` (steps; None)."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    meas: np.ndarray
    est: np.ndarray
    est_sd: np.ndarray
    pred: np.ndarray
    risk: np.ndarray
    step_seconds: np.ndarray
    estimator_seconds: np.ndarray
    done: np.ndarray
    reached: np.ndarray
    arrival: np.ndarray
    failures: int
    factors: np.ndarray
    mode: str = "smoothed"
    extra: dict[str, Any] = field(default_factory=dict)

    def position_rmse(self) -> float:
        """RMSE of the estimated positions of airborne UAVs (m, Euclidean)."""
        e = self.est[..., :2] - self.pos
        fly = self.airborne
        return float(np.sqrt(np.mean(np.sum(e[fly] ** 2, axis=-1))))

    def smoothed_rmse(self) -> float:
        """RMSE (m) of the fixed-lag smoothed positions (``extra["smoothed"]``: each step's
        positions given the measurements of the ``extra["smoothed_lag"]`` steps after it,
        :meth:`~hgm.inference.estimation.smoother.FactorGraphSmoother.smoothed`) of airborne
        UAVs, over the steps that have one; NaN without (modes other than smoothed)."""
        sm = self.extra.get("smoothed")
        if sm is None:
            return float("nan")
        e = sm - self.pos
        ok = self.airborne & ~np.isnan(e[..., 0])
        if not np.any(ok):
            return float("nan")
        return float(np.sqrt(np.mean(np.sum(e[ok] ** 2, axis=-1))))

    def measurement_rmse(self) -> float:
        """RMSE of the measurements against the truth when they were taken (m); NaN if
        none arrived."""
        e = self.meas - self.pos
        ok = self.airborne & ~np.isnan(e[..., 0])
        if not np.any(ok):
            return float("nan")
        return float(np.sqrt(np.mean(np.sum(e[ok] ** 2, axis=-1))))

    @property
    def airborne(self) -> np.ndarray:
        """(Q, T) mask of samples at which a UAV was flying."""
        return self.extra["airborne"]


def check_scenario(mission: Mission) -> None:
    """Reject a mission the closed loop cannot fly safely: a dynamic obstacle that ends
    its course (and stays there, a static obstacle from then on) closer than ``d0`` to a
    target or to the depot. That is the clearance :func:`hgm.sim.mission.random_mission`
    keeps for static obstacles; closer, a target can only be reached by coming near
    ``d_min`` of the obstacle. Other overlaps are rejected by
    :class:`hgm.sim.mission.Mission`."""
    for i, o in enumerate(mission.dynamic_obstacles):
        end = np.asarray(o.waypoints[-1][1:], dtype=float)
        if np.linalg.norm(end - mission.depot) <= o.radius + mission.d0:
            raise InputError(f"dynamic obstacle {i} parks on the depot")
        inside = np.flatnonzero(np.linalg.norm(mission.targets - end, axis=1)
                                <= o.radius + mission.d0)
        if inside.size:
            raise InputError(f"dynamic obstacle {i} parks on target {int(inside[0])}")


def sector_routes(mission: Mission) -> list[list[int]]:
    """A simple allocation: targets sorted by bearing from the depot, cut into ``Q``
    contiguous sectors of equal count, each visited in nearest-neighbour order."""
    rel = mission.targets - mission.depot
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]), kind="stable")
    routes = []
    for chunk in np.array_split(order, mission.uavs):
        left = [int(i) for i in chunk]
        here = mission.depot
        route: list[int] = []
        while left:
            j = min(left, key=lambda i: float(np.linalg.norm(mission.targets[i] - here)))
            route.append(j)
            left.remove(j)
            here = mission.targets[j]
        routes.append(route)
    return routes


def run_guarded(mission: Mission, routes: Sequence[Sequence[int]],
                config: GuardConfig | None = None, seed: int = 0,
                smoother: FactorGraphSmoother | None = None,
                site: Site | None = None) -> GuardedFlight:
    """Fly ``routes`` on ``mission`` in closed loop (module docstring), in ``site`` (None:
    still air); seeded. A thin driver over :func:`hgm.inference.control.loop.init` /
    :func:`~hgm.inference.control.loop.step` that records every step."""
    from hgm.inference.control.loop import init, step
    from hgm.inference.control.world import check_site

    cfg = config or GuardConfig()
    checked = check_routes(mission, list(routes))
    check_scenario(mission)
    check_site(site, mission)
    state = init(mission, checked, cfg, seed, site=site, smoother=smoother)
    dt, q = cfg.dt, mission.uavs
    horizon = cfg.max_time if cfg.max_time is not None \
        else state.course.mcfg.horizon(mission, checked)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "pos", "vel", "meas", "est", "sd",
                                                        "pred", "risk", "air", "fac",
                                                        "g", "rep")}
    step_s, est_s = [], []
    # the fixed-lag smoothed positions (window - 1 steps back), by step index; not timed
    sm0 = state.belief.smoother  # the same estimator object for the whole flight
    smoother_in_use = sm0 if isinstance(sm0, FactorGraphSmoother) and cfg.mode == "smoothed" \
        else None
    lag = None if smoother_in_use is None else smoother_in_use.config.window - 1
    lagged: dict[int, np.ndarray] = {}
    for _ in range(int(math.ceil(horizon / dt)) + 1):
        t0 = time.perf_counter()
        pred, before = state.belief.pred_next, state.truth
        state = step(state)
        step_s.append(time.perf_counter() - t0)
        info, est = state.info, state.belief.est
        assert info is not None
        rec["t"].append(np.asarray(state.t))
        rec["pos"].append(before.pos)
        rec["vel"].append(before.vel)
        rec["meas"].append(np.full((q, 2), np.nan))
        j = int(round(info.meas.t_meas / dt))
        if 0 <= j < len(rec["meas"]):
            rec["meas"][j] = info.meas.z.copy()
        rec["est"].append(est.mean.copy())
        rec["sd"].append(np.sqrt((est.cov[:, 0, 0] + est.cov[:, 1, 1]) / 2))
        rec["pred"].append(pred)
        rec["risk"].append(info.risk)
        rec["air"].append(info.flying)
        rec["fac"].append(np.asarray(info.factors))
        rec["g"].append(np.zeros(q) if info.free_energy is None else info.free_energy)
        rec["rep"].append(np.zeros(q, bool) if info.repulsive is None else info.repulsive)
        est_s.append(info.estimator_seconds)
        if smoother_in_use is not None and lag is not None:
            got = smoother_in_use.smoothed(lag)
            if got is not None:
                lagged[int(round(got[0] / dt))] = got[1]
        if info.finished:
            break
    sm = state.belief.smoother
    counts = state.counts._replace(failures=sm.failures if sm is not None else 0)
    st = lambda key: np.stack(rec[key], axis=1)  # noqa: E731
    smoothed = np.full((q, len(rec["t"]), 2), np.nan)
    for j, p in lagged.items():
        if 0 <= j < smoothed.shape[1]:
            smoothed[:, j] = p
    return GuardedFlight(
        t=np.asarray(rec["t"]), pos=st("pos"), vel=st("vel"), meas=st("meas"),
        est=st("est"), est_sd=st("sd"), pred=st("pred"), risk=st("risk"),
        step_seconds=np.asarray(step_s), estimator_seconds=np.asarray(est_s),
        done=state.progress.done, reached=state.reached, arrival=state.arrival,
        failures=counts.failures, factors=np.asarray(rec["fac"]), mode=cfg.mode,
        extra={"airborne": st("air"), "detours": counts.detours, "filtered": counts.filtered,
               "layers": counts._asdict(), "sensed": state.belief.sensed,
               "free_energy": st("g"), "repulsive": st("rep"), "smoothed": smoothed,
               "smoothed_lag": lag},
    )


def _depot_clear(mission: Mission, t: float, clearance: float, ahead: float = 5.0) -> bool:
    """No obstacle within ``clearance`` of the depot over ``[t, t + ahead]``."""
    c = obstacle_tracks(mission, np.linspace(t, t + ahead, 6))
    if c.shape[0] == 0:
        return True
    return bool(np.min(np.linalg.norm(c[..., :2] - mission.depot, axis=-1) - c[..., 2])
                >= clearance)


def _goal_relief(pos: np.ndarray, goals: np.ndarray, mission: Mission, t: float,
                 on: bool, active: np.ndarray) -> np.ndarray | None:
    """Extra gradient that scales the repulsion (fixed obstacles and other UAVs, eq. 3)
    felt by a UAV by ``min(1, (rho/d0)^2)``, ``rho`` its distance to its goal, so that
    goals near obstacles or near other UAVs' goals stay reachable (the smoother's
    repulsion factors and the safety filter still keep ``d_min``). Moving obstacles
    keep their full repulsion."""
    if not on:
        return None
    grad = np.zeros_like(pos)
    circles = fixed_circles(mission, t)  # moving obstacles keep their full repulsion
    if circles.shape[0]:
        grad += obstacle_potential(pos, circles, mission.d0, mission.k_rep)[1]
    away = active & (np.linalg.norm(pos - mission.depot, axis=1) >= mission.d0)
    grad += uav_potential(pos, mission.d0, mission.k_rep, away)[1]
    rho = np.linalg.norm(pos - goals, axis=1)
    lam = np.minimum(1.0, (rho / mission.d0) ** 2)
    return -(1.0 - lam)[:, None] * grad


def flight_metrics(mission: Mission, flight: GuardedFlight) -> dict[str, Any]:
    """Metrics of a closed-loop flight on the *true* trajectories, airborne samples only
    (a UAV on the ground before take-off or after landing is not in the airspace).

    Separation convention of :mod:`hgm.sim.metrics`: UAV-UAV pairs with either UAV
    inside the depot zone (``d0``) are not counted. Path length and the median log
    dimensionless jerk (:func:`hgm.sim.metrics.log_dimensionless_jerk`) over each UAV's
    airborne interval; position RMSE of the estimates and of the measurements.
    """
    pos = flight.pos
    air = flight.airborne
    q = pos.shape[0]
    min_sep, min_clear, uav_coll, obs_coll = separations(mission, flight.t, pos, present=air)
    lengths = np.zeros(q)
    ldlj = []
    for i in range(q):
        idx = np.flatnonzero(air[i])
        if idx.size < 2:
            continue
        seg = pos[i, idx[0]: idx[-1] + 1]
        lengths[i] = float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1)))
        v = log_dimensionless_jerk(flight.t[idx[0]: idx[-1] + 1], seg)
        if np.isfinite(v):
            ldlj.append(v)
    est_ms = 1e3 * flight.estimator_seconds
    return {
        "uav_collisions": uav_coll,
        "obstacle_collisions": obs_coll,
        "collisions": uav_coll + obs_coll,
        "min_separation": float(min_sep),
        "min_obstacle_clearance": float(min_clear),
        "total_distance": float(lengths.sum()),
        "log_dimensionless_jerk": float(np.median(ldlj)) if ldlj else float("nan"),
        "targets_reached": int(flight.reached.sum()),
        "n_targets": int(flight.reached.size),
        "landed": int(np.sum(np.isfinite(flight.done))),
        "position_rmse": flight.position_rmse(),
        "smoothed_position_rmse": flight.smoothed_rmse(),
        "measurement_rmse": flight.measurement_rmse(),
        "estimator_ms_median": float(np.median(est_ms)),
        "estimator_ms_max": float(est_ms.max()),
        "failures": flight.failures,
    }
