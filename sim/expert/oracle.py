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

from hgm.sim.expert.garf import GARFConfig, GARFResult, solve
from hgm.sim.leg_times import leg_time_matrix
from hgm.sim.mission import Mission
from hgm.sim.site import Site, wind_at


def oracle_cost(mission: Mission, site: Site) -> np.ndarray:
    """True mean-wind leg times (s) between the mission's nodes (N+1, N+1), node 0 the
    depot, at airspeed ``v_max`` through ``site`` (pass the day's site for a day)."""
    return leg_time_matrix(lambda p: wind_at(site, p), mission.points, mission.v_max)


def solve_oracle(mission: Mission, site: Site, config: GARFConfig | None = None,
                 seed: int = 0) -> GARFResult:
    """GA-RF on :func:`oracle_cost`: lengths and objective of the result in seconds."""
    return solve(mission, config, seed=seed, cost=oracle_cost(mission, site))
