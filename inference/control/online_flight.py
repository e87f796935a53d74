"""Learning in flight: monitor hook -> online site update -> surprise -> replan (issue 13, item 2).

:class:`OnlineFlight` is the monitor (:class:`hgm.sim.flight_monitor.FlightMonitor`) of a
flight in a site. Every ``every`` seconds it receives what the UAVs' logs hold since the
last call (noisy GNSS fixes, commanded air velocities, targets visited; never the truth,
nor the autopilot's truth-derived wind estimate) and

0. **estimates the wind from the fixes**: :class:`~hgm.inference.control.fix_wind.FixWind`
   runs the site fit's GTSAM wind smoother (:mod:`hgm.wind_smoother`) on the last
   ``window_s`` s of each airborne UAV's fixes and air velocities; each interval's wind
   (those at least ``settle_s`` after the UAV's take-off) is used once, with the
   smoother's marginal variance;
1. **learns**: these winds update the site posterior by the conjugate updates of
   :mod:`hgm.site_online` (the wind of the day ``m`` and the residuals of the cells
   flown through); a wind's error against the day's cell wind is its marginal variance
   plus ``estimate_sd^2`` (the gust and what the cells do not resolve) per component,
   correlated over ``correlation_s``, so a sample every ``dt`` s counts with variance
   ``(var_j + estimate_sd^2) * 2 correlation_s / dt`` (the variance of a long mean of such
   samples is then right);
2. **is surprised**: the same winds fall in speed letters (:mod:`hgm.site_surprise`, along
   the smoothed ground track) that are compared with the letter rows of the belief the
   current plan was made under; per UAV and leg the surprise is ``KL(observed ||
   predicted)`` in nats, and the flight's surprise is their mean over the legs with at
   least ``min_obs`` winds;
3. **replans**: above ``threshold`` (and at least ``cooldown_s`` after the previous
   replan, at most ``max_replans`` times) the remaining mission of every UAV is
   re-planned from the mid-flight positions (the last fixes) by
   ``hgm.inference.planning.replan.replan_remaining`` on the world model with its site
   level replaced by the online one; the new routes go back to the flight when their
   objective (the longest remaining route, or the total when the planner prefers only
   distance; s on predicted leg times, m in still air) is below ``(1 - min_gain)`` times
   the current routes' objective priced on the same start-node problem
   (:func:`current_objective`: every alive UAV's leg home included). Either way the
   surprise is measured from then on against the updated belief.

``learn=False`` keeps the model frozen (it still replans on surprise, on the frozen
belief: the bench's "replan, no learning" arm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.inference.control.fix_wind import FixWind, FixWindConfig
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.planner import PlannerConfig
from hgm.inference.planning.replan import replan_problem, replan_remaining, start_plan
from hgm.sim.expert.start_nodes import plan_cost
from hgm.sim.flight_monitor import FlightMonitor, InFlight
from hgm.sim.mission import Mission
from hgm.site_level import SiteLevel
from hgm.site_online import DailyPrior, OnlineSite
from hgm.site_surprise import leg_surprise, observed_letters


@dataclass(frozen=True)
class OnlineConfig:
    """Settings of :class:`OnlineFlight` (module docstring): monitor period ``every`` (s),
    surprise ``threshold`` (nats per leg), ``estimate_sd`` (m/s) and ``correlation_s`` (s)
    of a smoothed wind's error beyond its marginal variance (gusts, unresolved cells),
    ``settle_s`` (s) after take-off before winds count, ``min_obs`` winds per leg,
    ``cooldown_s`` between replans, ``max_replans``, ``min_gain``: a replan is flown only
    if it lowers the current routes' objective (module docstring) by this fraction; the
    ``daily`` prior of the wind of the day (a model-side default, never the site's truth),
    the replan's time ``budget_s`` and planner settings, ``learn`` (False: a frozen model
    that still replans on surprise), ``gnss_sigma`` (m) of the fixes, the ``wind``
    smoother window."""

    every: float = 10.0
    threshold: float = 0.5
    estimate_sd: float = 1.0
    correlation_s: float = 20.0
    settle_s: float = 10.0
    min_obs: int = 5
    cooldown_s: float = 20.0
    max_replans: int = 3
    min_gain: float = 0.01
    daily: DailyPrior = field(default_factory=DailyPrior)
    budget_s: float = 2.0
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    learn: bool = True
    gnss_sigma: float = 3.0
    wind: FixWindConfig = field(default_factory=FixWindConfig)

    def __post_init__(self) -> None:
        for name in ("every", "threshold", "estimate_sd", "correlation_s", "budget_s",
                     "gnss_sigma"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"online config {name!r} must be a positive number, got {v!r}")
        if self.wind.window_s < self.every + self.wind.lag_s:
            raise InputError(f"online config: the wind window ({self.wind.window_s} s) must span "
                             f"the monitor period plus the lag ({self.every} + {self.wind.lag_s} s)")
        for name in ("settle_s", "cooldown_s", "min_gain"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InputError(f"online config {name!r} must be a non-negative number, got {v!r}")
        for name in ("min_obs", "max_replans"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InputError(f"online config {name!r} must be an integer >= 0, got {v!r}")


class Check(NamedTuple):
    """One monitor call: time (s), smoothed winds absorbed, surprise (nats per leg, NaN when no
    leg had enough estimates), whether it replanned and whether the new routes were flown
    (``min_gain``), the posterior mean of ``m``."""

    t: float
    n_obs: int
    surprise: float
    replanned: bool
    rerouted: bool
    multiplier: complex


class OnlineFlight:
    """The monitor of one flight (module docstring); ``checks`` records every call."""

    def __init__(self, mission: Mission, wm: PlannerModel, config: OnlineConfig | None = None,
                 seed: int = 0, replan: Any = None) -> None:
        site = wm.site
        if not isinstance(site, SiteLevel):
            raise InputError("learning in flight needs a world model with a fitted site level")
        self.mission, self.wm, self.config, self.seed = mission, wm, config or OnlineConfig(), seed
        self.replan = replan
        self.online = OnlineSite.start(site, self.config.daily)
        self.rows = site.letter_rows()  # the belief the current plan was made under
        q = mission.uavs
        self.takeoff = np.full(q, np.nan)
        self.fixwind = FixWind(q, self.config.gnss_sigma, float(mission.v_max), self.config.wind)
        self.legs: list[list[np.ndarray]] = [[] for _ in range(q)]  # (3, n) per call
        self.leg_of = np.zeros(q, dtype=int)
        self.last_replan = -np.inf
        self.checks: list[Check] = []

    def monitor(self) -> FlightMonitor:
        """The :class:`FlightMonitor` that calls this object every ``config.every`` s."""
        return FlightMonitor(self, self.config.every, self.config.gnss_sigma, seed=self.seed)

    def _winds(self, s: InFlight) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The smoothed winds now due from every UAV's fixes (:class:`FixWind`), at least
        ``settle_s`` after its take-off: points (n, 2), winds (n, 2), variances (n,); the
        letters of each UAV's winds are appended to its current leg."""
        first = np.where(s.airborne.any(1), s.t[np.argmax(s.airborne, axis=1)], np.nan)
        self.takeoff = np.where(np.isnan(self.takeoff), first, self.takeoff)
        grid, v = self.online.base.grid, self.online.base.airspeed
        pts, winds, var = [np.zeros((0, 2))], [np.zeros((0, 2))], [np.zeros(0)]
        for u in range(len(s.airborne)):
            if len(s.visited[u]) != self.leg_of[u]:  # a new leg began
                self.leg_of[u], self.legs[u] = len(s.visited[u]), []
            on = s.airborne[u]
            if not on.any():
                continue
            w = self.fixwind.add(u, s.t[on], s.gnss[u, on], s.air_mean[u, on])
            ok = w.t >= self.takeoff[u] + self.config.settle_s
            if ok.any():
                c, h, k = observed_letters(grid, v, w.points[ok], w.track[ok], w.wind[ok])
                self.legs[u].append(np.stack([c, h, k]))
                pts.append(w.points[ok])
                winds.append(w.wind[ok])
                var.append(w.variance[ok])
        return np.concatenate(pts), np.concatenate(winds), np.concatenate(var)

    def __call__(self, s: InFlight) -> list[list[int]] | None:
        cfg = self.config
        pts, winds, var = self._winds(s)
        dt = float(np.median(np.diff(s.t))) if s.t.size > 1 else cfg.every
        if cfg.learn and len(pts):
            scale = 2.0 * cfg.correlation_s / dt
            self.online = self.online.update(pts, winds, (var + cfg.estimate_sd ** 2) * scale)
        surprise = self._surprise()
        now = float(s.t[-1])
        go = (surprise > cfg.threshold and now - self.last_replan >= cfg.cooldown_s
              and sum(c.replanned for c in self.checks) < cfg.max_replans
              and any(len(r) for r in s.remaining))
        routes = self._replan(s) if go else None
        self.checks.append(Check(now, len(pts), surprise, go, routes is not None,
                                 self.online.multiplier()[0]))
        return routes

    def _surprise(self) -> float:
        vals = []
        for parts in self.legs:
            if parts:
                obs = np.concatenate(parts, axis=1)
                if obs.shape[1] >= max(self.config.min_obs, 1):
                    vals.append(leg_surprise(self.rows, obs[0], obs[1], obs[2]))
        return float(np.mean(vals)) if vals else math.nan

    def _replan(self, s: InFlight) -> list[list[int]] | None:
        level = self.online.level() if self.config.learn else self.wm.site
        wm = replace(self.wm, site=level)  # type: ignore[type-var]
        positions = s.gnss[:, -1, :]
        alive = ~np.asarray(s.landed, dtype=bool)
        fn = self.replan or replan_remaining
        current = [list(r) for r in s.remaining]
        out = fn(self.mission, wm, positions, current, alive, self.config.planner,
                 self.seed + len(self.checks), self.config.budget_s)
        self.last_replan = float(s.t[-1])
        if self.config.learn:
            self.rows = level.letter_rows()  # type: ignore[union-attr]
        self.legs = [[] for _ in self.legs]
        now = current_objective(self.mission, wm, positions, current, alive, self.config.planner)
        if out.predicted_completion > (1.0 - self.config.min_gain) * now:
            return None
        return [[int(x) for x in r] for r in out.routes]


def current_objective(mission: Mission, wm: PlannerModel, positions: np.ndarray,
                      routes: list[list[int]], alive: np.ndarray, planner: PlannerConfig
                      ) -> float:
    """The objective :func:`replan_remaining` minimises, of the current ``routes``, on the
    same start-node problem (same leg prices, s or m as ``planner.use_site``): the longest
    route from each alive UAV's position through its remaining targets to the depot (a UAV
    with none flying straight home counts), or their total when only distance is preferred."""
    prob = replan_problem(mission, wm, positions, routes, alive, planner.use_site)
    cost = plan_cost(prob.D, start_plan(prob, routes))
    total = planner.weights.time <= 0 and planner.weights.distance > 0
    return float(cost.sum() if total else cost.max())
