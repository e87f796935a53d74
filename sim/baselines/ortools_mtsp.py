"""OR-Tools baseline for the min-max MTSP (paper eq. 1 with the completion-time objective).

Used only by the benchmarks: every UAV starts and ends at the depot, the objective
is the longest tour (a global span cost on distance) plus a small total-distance
term, solved by guided local search within a time limit. With ``cost=`` (an
(N+1, N+1) matrix, node 0 the depot, asymmetric allowed: the true leg times through
a site's wind, :func:`hgm.sim.expert.oracle.oracle_cost`) the same objective is in the
matrix's units, seconds, in place of metres. ``ortools`` is optional; :func:`available`
says whether it is installed.
"""

from __future__ import annotations

import importlib.util

import numpy as np

from hgm.errors import InputError
from hgm.sim.mission import Mission

#: Distances are scaled to integers for the solver.
_SCALE = 100.0


def available() -> bool:
    """True when ``ortools`` can be imported."""
    return importlib.util.find_spec("ortools") is not None


def integer_costs(mission: Mission, cost: np.ndarray | None = None) -> np.ndarray:
    """The solver's integer arc costs: ``cost`` (default the distance matrix) times
    :data:`_SCALE`, rounded; a leg that cannot be flown (``+inf``) gets a prohibitive cost
    (the largest finite cost times the number of nodes, so a tour avoids it if it can).
    One-line InputError for a matrix of the wrong shape, NaN or negative entries."""
    n = mission.n_targets + 1
    c = mission.distance_matrix() if cost is None else np.asarray(cost, dtype=np.float64)
    if c.shape != (n, n):
        raise InputError(f"OR-Tools cost matrix must be ({n}, {n}) for this mission, got {c.shape}")
    if np.isnan(c).any() or (c < 0).any():
        raise InputError("OR-Tools cost matrix must hold non-negative numbers (+inf: no leg)")
    finite = c[np.isfinite(c)]
    worst = float(finite.max(initial=0.0)) * n + 1.0
    return np.rint(np.where(np.isfinite(c), c, worst) * _SCALE).astype(np.int64)


def solve(mission: Mission, time_limit: float = 10.0, span_weight: int = 100,
          seed: int = 0, cost: np.ndarray | None = None) -> list[list[int]]:
    """Routes (0-based targets per UAV) from OR-Tools' routing solver in ``time_limit`` s.

    ``span_weight`` is the global span coefficient (min-max) relative to the total
    distance (coefficient 1). OR-Tools' search is not seeded; ``seed`` is accepted for
    a uniform interface and unused. ``cost``: the arc costs in place of the distances
    (:func:`integer_costs`).
    """
    if not available():
        raise InputError("ortools is not installed (pip install 'hgm[bench]')")
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    del seed
    d = integer_costs(mission, cost)
    n_nodes = d.shape[0]
    manager = pywrapcp.RoutingIndexManager(n_nodes, mission.uavs, 0)
    routing = pywrapcp.RoutingModel(manager)

    def arc(i: int, j: int) -> int:
        return int(d[manager.IndexToNode(i), manager.IndexToNode(j)])

    cb = routing.RegisterTransitCallback(arc)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    routing.AddDimension(cb, 0, int(d.sum()) + 1, True, "distance")
    routing.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(span_weight)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(time_limit * 1000))
    sol = routing.SolveWithParameters(params)
    if sol is None:
        raise InputError("OR-Tools found no solution")
    routes: list[list[int]] = []
    for v in range(mission.uavs):
        idx = routing.Start(v)
        r = []
        while not routing.IsEnd(idx):
            node = manager.IndexToNode(idx)
            if node != 0:
                r.append(node - 1)
            idx = sol.Value(routing.NextVar(idx))
        routes.append(r)
    return routes
