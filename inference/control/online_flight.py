"""Learning in flight: monitor hook -> online site update -> surprise -> replan (issue 13, item 2).

:class:`OnlineFlight` is the monitor (:class:`hgm.sim.flight_monitor.FlightMonitor`) of a
flight in a site. Every ``every`` seconds it receives what the UAVs' logs hold since the
last call (noisy GNSS fixes, commanded air velocities, onboard wind estimates, targets
visited; never the truth) and

1. **learns**: each airborne UAV's onboard wind estimates (those at least ``settle_s``
   after its take-off, when the estimate's low-pass has settled) update the site
   posterior by the conjugate updates of :mod:`hgm.site_online` (the wind of the day
   ``m`` and the residuals of the cells flown through); an estimate's error is taken as
   ``estimate_sd`` per component, correlated over ``correlation_s`` (gusts), so a sample
   every ``dt`` s counts with variance ``estimate_sd^2 * 2 correlation_s / dt`` (the
   variance of a long mean of such samples is then right);
2. **is surprised**: the same estimates fall in speed letters (:mod:`hgm.site_surprise`)
   that are compared with the letter rows of the belief the current plan was made under;
   per UAV and leg the surprise is ``KL(observed || predicted)`` in nats, and the
   flight's surprise is their mean over the legs with at least ``min_obs`` estimates;
3. **replans**: above ``threshold`` (and at least ``cooldown_s`` after the previous
   replan, at most ``max_replans`` times) the remaining mission of every UAV is
   re-planned from the mid-flight positions (the last fixes) by
   ``hgm.inference.planning.replan.replan_remaining`` on the world model with its site
   level replaced by the online one; when the new routes shorten the predicted
   completion (now plus the longest remaining route) by at least ``min_gain`` of it
   against the current routes under the same belief, they go back to the flight. Either way the surprise is
   measured from then on against the updated belief.

``learn=False`` keeps the model frozen (the surprise then keeps its reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.planner import PlannerConfig
from hgm.inference.planning.replan import replan_remaining
from hgm.inference.planning.site_outcomes import site_leg_cost
from hgm.sim.flight_monitor import FlightMonitor, InFlight
from hgm.sim.mission import Mission
from hgm.site_level import SiteLevel
from hgm.site_online import DailyPrior, OnlineSite
from hgm.site_surprise import leg_surprise, observed_letters


@dataclass(frozen=True)
class OnlineConfig:
    """Settings of :class:`OnlineFlight` (module docstring): monitor period ``every`` (s),
    surprise ``threshold`` (nats per leg), ``estimate_sd`` (m/s) and ``correlation_s`` (s)
    of the onboard estimate's error, ``settle_s`` (s) after take-off before estimates count,
    ``min_obs`` estimates per leg, ``cooldown_s`` between replans, ``max_replans``,
    ``min_gain``: a replan is flown only if it shortens the predicted completion (now plus
    the longest remaining route, priced by the updated belief) by this fraction; the
    ``daily`` prior of the wind of the day, the replan's time ``budget_s`` and planner
    settings, ``learn`` (False: a frozen model that still replans on surprise)."""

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

    def __post_init__(self) -> None:
        for name in ("every", "threshold", "estimate_sd", "correlation_s", "budget_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"online config {name!r} must be a positive number, got {v!r}")
        for name in ("settle_s", "cooldown_s", "min_gain"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InputError(f"online config {name!r} must be a non-negative number, got {v!r}")
        for name in ("min_obs", "max_replans"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InputError(f"online config {name!r} must be an integer >= 0, got {v!r}")


class Check(NamedTuple):
    """One monitor call: time (s), estimates absorbed, surprise (nats per leg, NaN when no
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
        self.legs: list[list[np.ndarray]] = [[] for _ in range(q)]  # (3, n) per call
        self.leg_of = np.zeros(q, dtype=int)
        self.last_replan = -np.inf
        self.checks: list[Check] = []

    def monitor(self) -> FlightMonitor:
        """The :class:`FlightMonitor` that calls this object every ``config.every`` s."""
        return FlightMonitor(self, self.config.every, seed=self.seed)

    def _usable(self, s: InFlight) -> np.ndarray:
        """(Q, n) samples that count: airborne, at least ``settle_s`` after take-off."""
        first = np.where(s.airborne.any(1), s.t[np.argmax(s.airborne, axis=1)], np.nan)
        self.takeoff = np.where(np.isnan(self.takeoff), first, self.takeoff)
        return s.airborne & (s.t[None, :] >= self.takeoff[:, None] + self.config.settle_s)

    def __call__(self, s: InFlight) -> list[list[int]] | None:
        use = self._usable(s)
        cfg, grid, v = self.config, self.online.base.grid, self.online.base.airspeed
        pts, winds = s.gnss[use], s.wind_estimate[use]
        for u in range(len(use)):
            if len(s.visited[u]) != self.leg_of[u]:  # a new leg began
                self.leg_of[u], self.legs[u] = len(s.visited[u]), []
            if use[u].any():
                est = s.wind_estimate[u, use[u]]
                c, h, k = observed_letters(grid, v, s.gnss[u, use[u]], s.air[u, use[u]] + est, est)
                self.legs[u].append(np.stack([c, h, k]))
        dt = float(np.median(np.diff(s.t))) if s.t.size > 1 else cfg.every
        if cfg.learn and len(pts):
            var = cfg.estimate_sd ** 2 * 2.0 * cfg.correlation_s / dt
            self.online = self.online.update(pts, winds, np.full(len(pts), var))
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
        now = remaining_completion(level, self.mission, positions, current)
        if out.predicted_completion > now - self.config.min_gain * (float(s.t[-1]) + now):
            return None
        return [[int(x) for x in r] for r in out.routes]


def remaining_completion(site: Any, mission: Mission, positions: np.ndarray,
                         routes: list[list[int]]) -> float:
    """The longest remaining route (s): from each UAV's position through its remaining
    targets to the depot, legs priced as the planner prices them (mean predicted time)."""
    cost = site_leg_cost(site, mission)
    longest = 0.0
    for u, r in enumerate(routes):
        if r:
            pts = np.vstack([positions[u], mission.targets[r], mission.depot])
            longest = max(longest, float(np.sum(cost(pts[:-1], pts[1:]))))
    return longest
