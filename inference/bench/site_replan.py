"""A new target in a site: eqs. 6 + 8 on predicted leg times against a re-solve (issue 11).

A held-out mission is planned by the site-level planner; one new target appears at
t = 0 (uniform in the area) and is absorbed by eq. 6 (which UAV) and eq. 8 (where in its
route), both pricing legs with the site level's predicted times
(:func:`~hgm.inference.planning.site_outcomes.leg_pricing`). The reference is GA-RF
re-solving the N + 1 mission on the same predicted (mean) leg-time matrix. Both are
compared on the predicted completion (longest tour on that matrix), so the ratio measures
the insertion, not the model: ``absorbed / re-solve``. The absorb is timed after one warm
call (wall and CPU seconds).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.division import lengths_without, new_city_uav
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.ordering import insertion_position
from hgm.inference.planning.planner import PlannerConfig, mission_scale, plan, tables_for
from hgm.inference.planning.scoring import LevelTables, Weights
from hgm.inference.planning.site_outcomes import leg_pricing, predict_leg_times
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.metrics import route_costs
from hgm.sim.mission import Mission


def absorb(wm: PlannerModel, mission: Mission, routes: list[list[int]], city: int,
           w: Weights, tabs: dict[str, LevelTables]) -> tuple[list[list[int]], float, float]:
    """Eq. 6 then eq. 8 for ``city`` at t = 0 on the site level's leg prices (``tabs``: the
    model's per-event tables, built once per model): the new routes, wall and CPU seconds
    of the decision (the mission's geometry and the leg prices included)."""
    t0, c0 = time.perf_counter(), time.process_time()
    g = wm.geometry(mission)
    cost, scale = leg_pricing(wm, mission, mission_scale(mission))
    r = [list(x) for x in routes]
    c6 = new_city_uav(wm, g, mission, r, city, tables=tabs["mission"], weights=w, scale=scale,
                      leg_cost=cost)
    u = int(c6.chosen)
    others = np.delete(lengths_without(mission, r, None, None, cost), u)
    c8 = insertion_position(wm, g, mission, r[u], city, tables=tabs["route"], weights=w,
                            scale=scale, other_lengths=others, leg_cost=cost)
    r[u].insert(int(c8.chosen), city)
    return r, time.perf_counter() - t0, time.process_time() - c0


def site_replan_trial(mission: Mission, wm: PlannerModel, seed: int,
                      garf: GARFConfig | None = None) -> dict[str, Any]:
    """One trial (module docstring): the absorb's seconds and its predicted completion
    against GA-RF's re-solve on the predicted leg times of the N + 1 mission."""
    if wm.site is None:
        raise InputError("a new target in a site needs a model with a site level")
    routes = plan(mission, wm, PlannerConfig(seed=seed)).routes
    rng = np.random.default_rng(seed + 17)
    m2 = mission.replace(targets=np.vstack([mission.targets, rng.uniform([0, 0], mission.area)]))
    w = Weights()
    tabs = tables_for(wm, w.eps)
    absorb(wm, m2, routes, m2.n_targets - 1, w, tabs)  # warm the code paths
    r, seconds, cpu = absorb(wm, m2, routes, m2.n_targets - 1, w, tabs)
    mean = predict_leg_times(wm.site, m2).mean
    resolved = solve(m2, garf or GARFConfig(), seed=seed, cost=mean).routes
    got, ref = float(route_costs(mean, r).max()), float(route_costs(mean, resolved).max())
    return {"absorb_seconds": seconds, "absorb_cpu_seconds": cpu, "predicted_completion": got,
            "resolve_predicted_completion": ref, "ratio": got / ref}
