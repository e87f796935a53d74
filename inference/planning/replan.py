"""Re-planning the rest of a mission from mid-flight positions (a lost UAV, a surprise).

:func:`replan_remaining` takes the targets every UAV has still to visit, the UAVs'
current (estimated) positions and which of them are alive, and hands every remaining
target to exactly one alive UAV; each route starts at its UAV's position and ends at the
depot. Legs are priced as the planner prices them
(:func:`~hgm.inference.planning.site_outcomes.leg_pricing`: the site level's predicted
leg times when the model has one, else straight-line lengths), the objective is GA-RF's
(eq. 1: the min-max completion, ties broken on the total; the total when the weights
prefer only distance) on those prices, and the search is the planner's: GA-RF's local
search and variation on the start-node problem (:mod:`hgm.sim.expert.start_nodes`), warm
started from

- the insertion hand-out: the orphans (remaining targets of lost UAVs) inserted one by
  one, farthest from the depot first, where they raise the objective least (eqs. 6 + 8
  on the leg prices alone), the alive UAVs' remaining orders kept; and
- ruin and recreate: the same insertion in seeded random orders after a random share
  of the alive UAVs' targets has been taken out too (the population's diversity, also
  when no UAV is lost),

each improved by the local search, then GA-RF's generations until ``budget_s`` seconds
have passed since the call (the leg pricing included) or the generations stall. The
result is a deterministic function of the inputs and ``seed`` when the budget does not
cut the generations short.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.planner import PlannerConfig, mission_scale
from hgm.inference.planning.site_outcomes import leg_pricing
from hgm.sim.expert.config import GARFConfig
from hgm.sim.expert.start_nodes import (
    StartPlan,
    improve_from_starts,
    plan_cost,
    start_node_matrix,
)
from hgm.sim.mission import Mission

#: The re-plan's GA-RF: population, children per generation, most generations and the
#: generations without improvement that stop it (the budget stops it first at N = 50).
REPLAN_GA = GARFConfig(population=8, offspring=8, generations=200, stall_generations=15,
                       restart_generations=8, elite=1)


#: Share of the alive UAVs' remaining targets a ruin-and-recreate warm start takes out.
RUIN = 0.15


class Replan(NamedTuple):
    """A re-plan: one route per UAV (0-based targets, ``[]`` for a lost UAV), the
    objective of the chosen routes (s on predicted leg times, m in still air: the
    longest remaining route, or the total when only distance is preferred) and the
    wall time of the call (s)."""

    routes: list[list[int]]
    predicted_completion: float
    seconds: float


class ReplanProblem(NamedTuple):
    """The start-node problem of one re-plan: remaining targets (mission indices, node
    ``k + 1`` is ``targets[k]``), alive UAVs (node ``M + 1 + q`` is ``alive_ids[q]``'s
    start), the nodes' positions (1 + M + Q_alive, 2) and the extended cost matrix ``D``
    (:func:`hgm.sim.expert.start_nodes.start_node_matrix`)."""

    targets: np.ndarray
    alive_ids: np.ndarray
    pts: np.ndarray
    D: np.ndarray


def replan_remaining(mission: Mission, wm: PlannerModel, positions: np.ndarray,
                     remaining: Sequence[Sequence[int]], alive: np.ndarray,
                     config: PlannerConfig | None = None, seed: int = 0,
                     budget_s: float = 0.05, *, node_costs: np.ndarray | None = None
                     ) -> Replan:
    """Re-plan the remaining targets over the alive UAVs (module docstring).

    ``positions`` (Q, 2) the UAVs' current positions (the depot for one not yet
    launched), ``remaining`` each UAV's not-yet-visited targets in its current order,
    ``alive`` (Q,) bool. ``node_costs`` ((N+1, N+1), node 0 the depot, target ``i`` node
    ``i + 1``): the leg prices between the mission's nodes when the caller has them (the
    planner's mean predicted leg times), so that only the legs from the positions are
    priced here."""
    t0 = time.perf_counter()
    config = config or PlannerConfig()
    pos, rem, live = _check(mission, positions, remaining, alive, seed, budget_s)
    prob = _problem(mission, wm, config.use_site, pos, rem, live, node_costs)
    q = len(prob.alive_ids)
    objective = "makespan" if config.weights.time > 0 or config.weights.distance <= 0 else "total"
    ga = replace(REPLAN_GA, objective=objective, time_limit=float(budget_s))
    starts = _warm_starts(prob, rem, ga.population, np.random.default_rng(seed), objective)
    if prob.targets.size == 0:
        best: StartPlan = [[] for _ in range(q)]
    else:
        best = improve_from_starts(prob.D, prob.pts, q, starts, ga, seed=seed, t0=t0)[0][0]
    cost = plan_cost(prob.D, best)
    routes: list[list[int]] = [[] for _ in range(mission.uavs)]
    for k, u in enumerate(prob.alive_ids):
        routes[int(u)] = [int(prob.targets[j]) for j in best[k]]
    value = float(cost.max() if objective == "makespan" else cost.sum())
    return Replan(routes, value, time.perf_counter() - t0)


def _check(mission: Mission, positions: Any, remaining: Any, alive: Any, seed: Any,
           budget_s: Any) -> tuple[np.ndarray, list[list[int]], np.ndarray]:
    """The validated inputs (one-line InputError otherwise)."""
    q, n = mission.uavs, mission.n_targets
    try:
        pos = np.array(positions, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("replan positions must be an array of numbers") from None
    if pos.shape != (q, 2) or not np.all(np.isfinite(pos)):
        raise InputError(f"replan positions must be finite, shape ({q}, 2), got {pos.shape}")
    live = np.asarray(alive)
    if live.shape != (q,) or live.dtype != np.bool_:
        raise InputError(f"replan alive must be a ({q},) bool array")
    if not live.any():
        raise InputError("replan needs at least one alive UAV")
    if not isinstance(remaining, list | tuple) or len(remaining) != q:
        raise InputError(f"replan remaining must hold one target list per UAV ({q})")
    seen = np.zeros(n, dtype=int)
    rem: list[list[int]] = []
    for u, r in enumerate(remaining):
        if not isinstance(r, list | tuple | np.ndarray):
            raise InputError(f"replan remaining[{u}] must be a list of target indices")
        if any(isinstance(c, bool) or not isinstance(c, int | np.integer) or not 0 <= c < n
               for c in r):
            raise InputError(f"replan remaining[{u}] holds a target outside 0..{n - 1}")
        np.add.at(seen, np.asarray(r, dtype=np.int64), 1)
        rem.append([int(c) for c in r])
    if np.any(seen > 1):
        raise InputError(f"replan: target {int(np.flatnonzero(seen > 1)[0])} is in two routes "
                         f"(or twice in one)")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"replan seed must be an integer >= 0, got {seed!r}")
    if isinstance(budget_s, bool) or not isinstance(budget_s, int | float | np.number) or not (
            0 < budget_s < float("inf")):
        raise InputError(f"replan budget_s must be a positive number of seconds, got {budget_s!r}")
    return pos, rem, live


def replan_problem(mission: Mission, wm: PlannerModel, positions: np.ndarray,
                   remaining: Sequence[Sequence[int]], alive: np.ndarray, use_site: bool = True,
                   node_costs: np.ndarray | None = None) -> ReplanProblem:
    """The start-node problem :func:`replan_remaining` searches (validated inputs as there):
    what a re-solve from the same positions and a hand-out are measured on."""
    pos, rem, live = _check(mission, positions, remaining, alive, 0, 1.0)
    return _problem(mission, wm, use_site, pos, rem, live, node_costs)


def start_plan(prob: ReplanProblem, routes: Sequence[Sequence[int]]) -> StartPlan:
    """Per-UAV routes of the mission's targets (one per UAV, lost ones empty) as the
    start-node problem's plan (per alive UAV, indices into ``prob.targets``)."""
    index = {int(c): j for j, c in enumerate(prob.targets)}
    try:
        plan = [[index[int(c)] for c in routes[int(u)]] for u in prob.alive_ids]
    except KeyError as err:
        raise InputError(f"route holds target {err.args[0]}, not a remaining one") from None
    if sorted(j for r in plan for j in r) != list(range(prob.targets.size)):
        raise InputError("routes must visit every remaining target once, on alive UAVs")
    return plan


def _problem(mission: Mission, wm: PlannerModel, use_site: bool, pos: np.ndarray,
             rem: list[list[int]], live: np.ndarray, node_costs: np.ndarray | None
             ) -> ReplanProblem:
    """The start-node problem: remaining targets, alive UAVs and the priced legs."""
    targets = np.asarray([c for r in rem for c in r], dtype=np.int64)
    ids = np.flatnonzero(live)
    pts = np.vstack([mission.depot[None], mission.targets[targets], pos[ids]])
    m = targets.size
    leg_cost, _ = leg_pricing(wm, mission, mission_scale(mission), use_site)
    rows = np.arange(1 + m + ids.size)
    if node_costs is None:  # every leg priced here
        a, b = (x.ravel() for x in np.meshgrid(rows, np.arange(m + 1), indexing="ij"))
    else:  # only the legs from the positions; the rest read from the mission's nodes
        nodes = np.concatenate([[0], targets + 1])
        c = np.asarray(node_costs, dtype=np.float64)
        if c.shape != (mission.n_targets + 1,) * 2:
            raise InputError(f"replan node_costs must be ({mission.n_targets + 1}, "
                             f"{mission.n_targets + 1}), got {c.shape}")
        a, b = (x.ravel() for x in np.meshgrid(rows[m + 1:], np.arange(m + 1), indexing="ij"))
    price = (np.linalg.norm(pts[b] - pts[a], axis=1) if leg_cost is None
             else np.asarray(leg_cost(pts[a], pts[b]), dtype=np.float64))
    legs = np.zeros((1 + m + ids.size, m + 1))
    if node_costs is not None:
        legs[: m + 1] = c[np.ix_(nodes, nodes)]
    legs[a, b] = np.where(a == b, 0.0, price)
    if not np.all(np.isfinite(legs)) or np.any(legs < 0):
        raise InputError("replan: the leg prices are not finite and non-negative")
    return ReplanProblem(targets, ids, pts, start_node_matrix(legs, ids.size))


def _warm_starts(prob: ReplanProblem, rem: list[list[int]], k: int, rng: np.random.Generator,
                 objective: str) -> list[StartPlan]:
    """The insertion hand-out (orphans farthest from the depot first) over the alive UAVs'
    current orders, and ``k - 1`` ruin-and-recreate variants: a seeded random
    :data:`RUIN` share of the alive UAVs' targets taken out too and everything
    re-inserted in a random order (node indices 0..M-1 of the start-node problem)."""
    index = {int(c): j for j, c in enumerate(prob.targets)}
    base: StartPlan = [[index[c] for c in rem[int(u)]] for u in prob.alive_ids]
    alive = set(int(u) for u in prob.alive_ids)
    orphans = [index[c] for u, r in enumerate(rem) if u not in alive for c in r]
    far = np.linalg.norm(prob.pts[1:1 + prob.targets.size] - prob.pts[0], axis=1)
    plans = [_insert_all(prob.D, base, sorted(orphans, key=lambda j: -far[j]), objective)]
    kept = [j for r in base for j in r]
    for _ in range(k - 1 if len(orphans) + len(kept) > 1 else 0):
        out = set(rng.choice(kept, size=int(round(RUIN * len(kept))), replace=False).tolist()
                  if kept else [])
        ruined = [[j for j in r if j not in out] for r in base]
        plans.append(_insert_all(prob.D, ruined, list(rng.permutation(orphans + sorted(out))),
                                 objective))
    return plans


def _insert_all(D: np.ndarray, base: StartPlan, orphans: Sequence[int], objective: str
                ) -> StartPlan:
    """Each orphan in turn at the (UAV, position) raising the objective least (the longest
    route, then the total; the total alone for ``"total"``)."""
    q = len(base)
    m = D.shape[0] - 1 - q
    plan = [list(r) for r in base]
    seqs = [np.asarray([m + 1 + u, *[x + 1 for x in r], 0], dtype=np.int64)
            for u, r in enumerate(plan)]
    cost = np.array([D[s[:-1], s[1:]].sum() for s in seqs])
    for j in orphans:
        v = int(j) + 1
        a = np.concatenate([s[:-1] for s in seqs])
        b = np.concatenate([s[1:] for s in seqs])
        cuts = np.cumsum([0] + [s.size - 1 for s in seqs])
        delta = D[a, v] + D[v, b] - D[a, b]
        dmin = np.minimum.reduceat(delta, cuts[:-1])
        top = np.argsort(cost)[::-1]
        rest = np.where(np.arange(q) == top[0], cost[top[1]] if q > 1 else 0.0, cost[top[0]])
        longest = np.maximum(rest, cost + dmin)
        total = cost.sum() + dmin
        u = int(np.lexsort((total, longest) if objective == "makespan" else (longest, total))[0])
        k = int(np.argmin(delta[cuts[u]:cuts[u + 1]]))
        plan[u].insert(k, int(j))
        seqs[u] = np.insert(seqs[u], k + 1, v)
        cost[u] += delta[cuts[u] + k]
    return plan
