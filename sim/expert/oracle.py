"""The oracle expert: GA-RF on the true leg times through a site's wind (benchmarks only).

The blind expert (the paper's) plans on straight-line distances, as in still air. The
oracle reads the site's truth, which nothing that plans may do: its cost matrix is the
wind-triangle flight time of every ordered pair of nodes through the site's field
(:func:`hgm.sim.leg_times.leg_time_matrix`, asymmetric, ``+inf`` for a leg that cannot
be flown), and GA-RF minimises the longest tour *in seconds*. It is the upper anchor of
the benchmarks (`hgm expert --site`, `hgm demos --expert oracle`), never a planner.
"""

from __future__ import annotations

import numpy as np

from hgm.sim.expert.garf import GARFConfig, GARFResult, improve_plans, refinement_config, solve
from hgm.sim.leg_times import leg_time_matrix
from hgm.sim.metrics import route_costs
from hgm.sim.mission import Mission
from hgm.sim.seeds import child_seeds
from hgm.sim.site import Site, wind_at


def oracle_cost(mission: Mission, site: Site) -> np.ndarray:
    """True mean-wind leg times (s) between the mission's nodes (N+1, N+1), node 0 the
    depot, at airspeed ``v_max`` through ``site`` (pass the day's site for a day)."""
    return leg_time_matrix(lambda p: wind_at(site, p), mission.points, mission.v_max)


def solve_oracle(mission: Mission, site: Site, config: GARFConfig | None = None,
                 seed: int = 0) -> GARFResult:
    """GA-RF on :func:`oracle_cost`: lengths and objective of the result in seconds."""
    return solve(mission, config, seed=seed, cost=oracle_cost(mission, site))


def refined_oracle(mission: Mission, site: Site, candidates: int = 1, population: int = 12,
                   generations: int = 4, seed: int = 0) -> list[list[int]]:
    """The oracle given a planner's whole search on the true leg times: GA-RF from
    ``candidates`` seeds (child seeds of ``seed``) on :func:`oracle_cost`, its results
    refined into ``population`` distinct plans over ``generations`` rounds
    (:func:`~hgm.sim.expert.garf.refinement_config`, as the campaign refines its plans),
    and of the starts and the refined plans the one of least true completion (the longest
    tour in seconds; ties: GA-RF's fitness order). Routes as 0-based targets per UAV."""
    cost = oracle_cost(mission, site)
    *seeds, seed_refine = child_seeds(seed, candidates + 1)
    starts = [solve(mission, GARFConfig(), seed=s, cost=cost).routes for s in seeds]
    refined = [r for r, _ in improve_plans(mission, starts, refinement_config(population, generations),
                                           seed=seed_refine, cost=cost)]
    plans = refined + starts
    times = [float(np.max(route_costs(cost, routes))) for routes in plans]
    return [[int(x) for x in r] for r in plans[int(np.argmin(times))]]
