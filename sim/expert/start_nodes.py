"""GA-RF on routes that start where the UAVs are: one start node per UAV.

A mid-flight re-plan has ``M`` targets left and ``Q`` UAVs at positions ``p_q``; route
``q`` flies ``p_q -> its targets -> depot`` and the objective is GA-RF's (eq. 1:
``wa * max_q L_q + wb * sum_q L_q``, the min-max completion breaking ties on the total)
on an asymmetric leg-cost matrix. GA-RF's kernels (:mod:`hgm.sim.expert.localsearch`,
:mod:`hgm.sim.expert.offspring`) search closed tours ``depot -> ... -> depot``; the
mid-flight problem becomes one of those by adding one node per UAV, its *start* ``s_q``
(node ``M + 1 + q``; node 0 the depot, target ``k`` node ``k + 1``):

    D'[0, s_q] = 0,   D'[s_q, j] = c(p_q, j),   D'[i, s_q] = BIG (i != 0),
    D'[0, k] = BIG    (a route must leave the depot through a start node),

so a plan that flies no ``BIG`` leg has exactly one start node, first, on each of its
``Q`` routes (``use_all_uavs``: no route is empty) and costs what the mid-flight plan
costs; the route holding ``s_q`` is UAV ``q``'s. ``BIG`` exceeds the cost of any plan
flying no such leg, so GA-RF's crossover and mutation (which reorder nodes freely) make
children its local search repairs or its selection drops. The repulsion penalty is off
(its straight-leg timing assumes take-off from the depot).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hgm.errors import InputError
from hgm.sim.expert.config import GARFConfig
from hgm.sim.expert.construction import tsp_tour
from hgm.sim.expert.garf import _evolve, _Population, _Problem, _select
from hgm.sim.expert.localsearch import local_search, route_length

__all__ = ["StartPlan", "improve_from_starts", "plan_cost", "solve_from_starts",
           "start_node_matrix"]

StartPlan = list[list[int]]  #: per UAV, its targets (0-based, 0..M-1) in flying order

#: A generation's time in local searches of a start plan per child (a child's split tour is
#: further from a local optimum than a warm start): the time limit keeps that much room.
GENERATION_MARGIN = 2.0


def start_node_matrix(legs: np.ndarray, uavs: int) -> np.ndarray:
    """The extended cost matrix ``D'`` (1 + M + Q, 1 + M + Q) (module docstring) from
    ``legs`` (1 + M + Q, 1 + M): the leg costs from the depot, the targets and the Q
    start positions (rows) to the depot and the targets (columns), finite, >= 0."""
    legs = np.asarray(legs, dtype=np.float64)
    n = legs.shape[0]
    m = n - 1 - uavs
    if uavs < 1 or m < 0 or legs.shape != (n, m + 1):
        raise InputError(f"start-node legs must be (1 + M + Q, 1 + M) with Q >= 1, got {legs.shape}"
                         f" for Q = {uavs}")
    if not np.all(np.isfinite(legs)) or np.any(legs < 0):
        raise InputError("start-node leg costs must be finite and non-negative")
    big = (m + uavs + 2) * max(float(legs.max(initial=0.0)), 1.0)
    D = np.full((n, n), big)
    D[:, : m + 1] = legs
    D[0, 1: m + 1] = big
    D[0, m + 1:] = 0.0
    np.fill_diagonal(D, 0.0)
    return np.ascontiguousarray(D)


class _StartProblem(_Problem):
    """GA-RF's problem on a start-node matrix (no mission, no repulsion penalty)."""

    def __init__(self, D: np.ndarray, pts: np.ndarray, uavs: int, config: GARFConfig) -> None:
        self.config = config
        self.D, self.forbidden = D, False
        self.times = np.zeros((0, 0))
        self.pts = np.ascontiguousarray(pts, dtype=np.float64)
        self.Q, self.N = uavs, D.shape[0] - 1
        self.wa, self.wb = (0.0, 1.0) if config.objective == "total" else (1.0, 0.0)
        if config.objective == "mixed":
            self.wa, self.wb = 1.0 - config.mix_weight, config.mix_weight
        self.allow_empty = False
        self.dt = 1.0
        self.penalised = False
        self.weight = 0.0

    def arrays(self, plans: Sequence[StartPlan]) -> tuple[np.ndarray, ...]:
        """Plans as the kernels hold them, improved by the local search."""
        m = self.N - self.Q
        B = len(plans)
        R = np.zeros((B, self.Q, self.N), dtype=np.int64)
        cnt = np.zeros((B, self.Q), dtype=np.int64)
        L = np.zeros((B, self.Q))
        for b, plan in enumerate(plans):
            for q, r in enumerate(plan):
                R[b, q, 0] = m + 1 + q
                R[b, q, 1: len(r) + 1] = np.asarray(r, dtype=np.int64) + 1
                cnt[b, q] = len(r) + 1
            local_search(R[b], cnt[b], L[b], self.D, self.wa, self.wb, False)
        return R, cnt, L, np.zeros(B)

    def plan(self, pop: _Population, i: int) -> StartPlan:
        """Individual ``i`` as per-UAV target lists (the route holding ``s_q`` is UAV q's)."""
        m = self.N - self.Q
        out: StartPlan = [[] for _ in range(self.Q)]
        for r in range(self.Q):
            nodes = pop.R[i, r, : pop.cnt[i, r]]
            starts = np.flatnonzero(nodes > m)
            if starts.size != 1 or starts[0] != 0:
                raise RuntimeError("start-node search ended on a plan without one start per route "
                                   "(an internal invariant: the start prices make such plans dear)")
            out[int(nodes[0]) - m - 1] = [int(x) - 1 for x in nodes[1:]]
        return out


def _config(config: GARFConfig) -> GARFConfig:
    if not config.use_all_uavs:
        raise InputError("the start-node search needs use_all_uavs (every UAV has a route)")
    return config


def improve_from_starts(D: np.ndarray, pts: np.ndarray, uavs: int, starts: Sequence[StartPlan],
                        config: GARFConfig, seed: int = 0, t0: float | None = None
                        ) -> list[tuple[StartPlan, float]]:
    """GA-RF's variation from given plans on the start-node matrix ``D`` (from
    :func:`start_node_matrix`; ``pts`` (1 + M + Q, 2) the nodes' positions, for the
    giant-tour encoding): the starts improved by the local search form the population,
    ``config.generations`` generations follow (``config.time_limit`` counted from ``t0``,
    default now; no generation starts that would end past it, its length estimated from
    the starts' local searches, :data:`GENERATION_MARGIN`). The final population as
    ``(plan, objective)``, best first."""
    if not starts:
        raise InputError("the start-node search needs at least one start plan")
    prob = _StartProblem(D, pts, uavs, _config(config))
    t0 = time.perf_counter() if t0 is None else t0
    t1 = time.perf_counter()
    pop = _select(*prob.arrays(starts), prob.wa, prob.wb, 0.0, config.population)
    if config.time_limit is not None:  # stop before a generation that would overrun it
        per_child = (time.perf_counter() - t1) / len(starts)
        limit = config.time_limit - GENERATION_MARGIN * config.offspring * per_child
        prob.config = replace(config, time_limit=max(limit, 1e-9))
    pop, _, _ = _evolve(prob, pop, np.random.default_rng(seed), t0)
    return [(prob.plan(pop, i), float(pop.fit[i])) for i in range(pop.fit.size)]


def solve_from_starts(D: np.ndarray, pts: np.ndarray, uavs: int, config: GARFConfig,
                      seed: int = 0) -> tuple[StartPlan, float]:
    """GA-RF from its own initial population on the start-node matrix (a re-solve that
    knows nothing of the current plan): polar sweeps of the nodes around the depot, the
    2-opt tour both ways and random giant tours, each split and locally searched, then
    ``config.generations`` generations. The best ``(plan, objective)``."""
    prob = _StartProblem(D, pts, uavs, _config(config))
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    d = prob.pts[1:] - prob.pts[0]
    ang = np.arctan2(d[:, 1], d[:, 0])
    first = np.unique(np.linspace(0, prob.N - 1, min(config.sweep_starts, prob.N)).astype(int))
    giants = [np.argsort(np.mod(ang - a + 1e-9, 2 * np.pi), kind="stable").astype(np.int64) + 1
              for a in np.sort(ang)[first]]
    tour = tsp_tour(D)
    giants += [tour, tour[::-1].copy()]
    giants += prob.random_giants(max(0, config.population - len(giants)), rng)
    pop = _select(*prob.from_giants(giants), prob.wa, prob.wb, 0.0, config.population)
    pop, _, _ = _evolve(prob, pop, rng, t0)
    return prob.plan(pop, 0), float(pop.fit[0])


def plan_cost(D: np.ndarray, plan: StartPlan) -> np.ndarray:
    """(Q,) cost of each UAV's route ``s_q -> targets -> depot`` on the start-node matrix."""
    q = len(plan)
    m = D.shape[0] - 1 - q
    out = np.zeros(q)
    for u, r in enumerate(plan):
        nodes = np.asarray([m + 1 + u, *[int(x) + 1 for x in r]], dtype=np.int64)
        out[u] = route_length(nodes, nodes.size, D)
    return out


def warm_up() -> None:
    """Load every compiled kernel the start-node search calls (split, local search,
    crossover, the 2-opt tour) on a 3-target, 2-UAV problem, so that a caller on a clock
    (a re-plan in flight) does not pay numba's loading on its first call (about 40 ms)."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.5], [0.2, 0.1]])
    legs = np.linalg.norm(pts[:, None] - pts[None, :4], axis=-1)
    D = start_node_matrix(legs, 2)
    config = GARFConfig(population=2, offspring=2, generations=2, restart_generations=1,
                        elite=1, sweep_starts=1)
    improve_from_starts(D, pts, 2, [[[0, 1], [2]]], config)
    solve_from_starts(D, pts, 2, config)
