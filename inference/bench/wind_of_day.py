"""Wind of the day: online updating against a frozen model and a blind planner (issue 13).

Each held-out mission flies on one day (:func:`hgm.sim.site.wind_of_day`: the site's
field scaled by ``exp(daily_strength_sd xi_1)`` and rotated by ``daily_direction_sd_deg
xi_2``), drawn so that its strength differs from the mean by ``min_deviation`` or more
(:func:`day_of`). Five ways, same mission, same day, same gust seed (paired):

- ``frozen``: the world model's plan (:func:`~hgm.inference.planning.planner.plan`),
  flown as it is;
- ``online``: the same plan, flown with :class:`~hgm.inference.control.online_flight.OnlineFlight`
  as the monitor (the site posterior updated from the winds its GTSAM smoother reads off
  the UAVs' GNSS fixes and air velocities, surprise, replans of the remaining mission
  from the mid-flight positions);
- ``replan``: the same plan and monitor with ``learn=False``: surprise replans on the
  frozen belief, no learning (online / replan isolates what the learning adds);
- ``blind``: GA-RF in still air (the paper's expert, no site knowledge);
- ``oracle``: GA-RF on the day's true leg times from the start (reads the truth: the
  benchmark's anchor, what knowing the day before take-off would give), with at least the
  planned arm's search: GA-RF's own solve on the true leg times, then GA-RF's
  generations (:func:`~hgm.sim.expert.garf.improve_plans`, the same configuration) on the
  true leg times started from that plan, the planned arm's plan and the blind plan
  (:func:`oracle_routes`).

The truth (the day's site) only moves the UAVs; the planners and the monitor read the
world model, the mission and the UAVs' logs. The online prior of the day's multiplier is
the monitor's configuration (``OnlineConfig.daily``: the model-side default
:class:`~hgm.site_online.DailyPrior` or the bench's options), never the site's truth.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.inference.control.online_flight import OnlineConfig, OnlineFlight
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.planner import PlannerConfig, plan
from hgm.sim.expert.garf import GARFConfig, improve_plans, solve
from hgm.sim.expert.oracle import oracle_cost, solve_oracle
from hgm.sim.flown import flight_completion
from hgm.sim.mission import Mission
from hgm.sim.motion import MotionConfig, fly
from hgm.sim.site import Site, wind_of_day

#: Ways every mission is flown, in table order.
ARMS = ("online", "replan", "frozen", "blind", "oracle")
#: Day seeds tried per mission before giving up on a day far enough from the mean.
MAX_DAY_DRAWS = 1000


def day_multiplier(site: Site, day_seed: int) -> complex:
    """The day's true multiplier ``s e^{i theta}`` of :func:`wind_of_day` for ``day_seed``."""
    xi = np.random.default_rng(day_seed).standard_normal(2)
    return complex(math.exp(site.daily_strength_sd * xi[0])
                   * np.exp(1j * math.radians(site.daily_direction_sd_deg * xi[1])))


def day_of(site: Site, seed: int, number: int, min_deviation: float) -> tuple[int, complex]:
    """The first day seed of mission ``number`` (from ``SeedSequence([seed, number, j])``)
    whose strength ``s`` has ``|s - 1| >= min_deviation``, and its multiplier."""
    if site.daily_strength_sd <= 0:
        raise InputError("the site has no daily variation (daily_strength_sd = 0): set it "
                         "in the site file to fly days of different strength")
    for j in range(MAX_DAY_DRAWS):
        s = int(np.random.SeedSequence([seed, number, j]).generate_state(1)[0])
        m = day_multiplier(site, s)
        if abs(abs(m) - 1.0) >= min_deviation:
            return s, m
    raise InputError(f"no day within {MAX_DAY_DRAWS} draws differs from the mean strength by "
                     f"{min_deviation:g}")


def oracle_routes(mission: Mission, day: Site, starts: list[list[list[int]]],
                  garf: GARFConfig, seed: int) -> list[list[int]]:
    """The oracle's plan (module docstring): GA-RF's solve on the day's true leg times, then
    GA-RF's generations on them from that plan and ``starts``; the best (reads the truth)."""
    cost = oracle_cost(mission, day)
    own = solve_oracle(mission, day, garf, seed=seed).routes
    return improve_plans(mission, [own, *starts], garf, seed=seed, cost=cost)[0][0]


def wind_of_day_trial(mission: Mission, wm: PlannerModel, site: Site, day_seed: int, gust: int,
                      seed: int, online: OnlineConfig | None = None,
                      garf: GARFConfig | None = None, monitor_seed: int = 0) -> dict[str, Any]:
    """One mission on one day, flown five ways (module docstring): per arm the flown
    completion (s, None if a UAV never landed) and the planning / replanning seconds, plus
    the online monitor's replans, surprises and its final estimate of the multiplier.
    ``monitor_seed``: the GNSS noise of the monitors and their replans' seeds (the same
    for the two monitored arms: paired)."""
    day = wind_of_day(site, day_seed)
    cfg = online or OnlineConfig()
    garf = garf or GARFConfig()
    motion = MotionConfig()
    t0 = time.perf_counter()
    routes = plan(mission, wm, PlannerConfig(seed=seed)).routes
    t_plan = time.perf_counter() - t0
    frozen = fly(mission, routes, motion, site=day, seed=gust)
    monitor = OnlineFlight(mission, wm, cfg, seed=monitor_seed)
    t0 = time.perf_counter()
    flown = fly(mission, routes, motion, site=day, seed=gust, monitor=monitor.monitor())
    t_online = time.perf_counter() - t0
    no_learn = OnlineFlight(mission, wm, replace(cfg, learn=False), seed=monitor_seed)
    replanned = fly(mission, routes, motion, site=day, seed=gust, monitor=no_learn.monitor())
    t0 = time.perf_counter()
    blind_routes = solve(mission, garf, seed=seed).routes
    t_blind = time.perf_counter() - t0
    blind = fly(mission, blind_routes, motion, site=day, seed=gust)
    oracle = fly(mission, oracle_routes(mission, day, [routes, blind_routes], garf, seed),
                 motion, site=day, seed=gust)
    checks = monitor.checks
    first = next((c.surprise for c in checks if np.isfinite(c.surprise)), math.nan)
    m_true = day_multiplier(site, day_seed)
    return {"flown": {"online": flight_completion(mission, flown),
                      "replan": flight_completion(mission, replanned),
                      "frozen": flight_completion(mission, frozen),
                      "blind": flight_completion(mission, blind),
                      "oracle": flight_completion(mission, oracle)},
            "seconds": {"plan": t_plan, "online_flight": t_online, "blind_plan": t_blind},
            "replans": sum(c.replanned for c in checks),
            "rerouted": sum(c.rerouted for c in checks),
            "replans_no_learning": sum(c.replanned for c in no_learn.checks),
            "rerouted_no_learning": sum(c.rerouted for c in no_learn.checks),
            "first_surprise": first, "max_surprise": max(
                (c.surprise for c in checks if np.isfinite(c.surprise)), default=math.nan),
            "m_true": [m_true.real, m_true.imag],
            "m_learned": [checks[-1].multiplier.real, checks[-1].multiplier.imag] if checks
            else [1.0, 0.0]}
