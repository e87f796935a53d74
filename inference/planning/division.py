"""Mission level: the division of the targets among the UAVs (paper eq. 5) and a new
city's UAV (eq. 6).

A division is an assignment (N,) of every target to a UAV; the world model's
mission encoder turns it into the mission phrase, one word per UAV
``(share, span, radial)`` or EMPTY (``wm.mission_events``).

Candidates are *proposed* from the learned operator: for each candidate a posterior
sample ``theta_s`` of the mission row ``p(W_msn | D)`` is drawn, one word per UAV is
drawn from it, and the words' shares (target counts) are laid out as contiguous
angular sectors around the depot from a random start bearing and in a random UAV
order. Each candidate is scored by the mission abnormality (risk + lambda * I over
its phrase) and, by the planner, by the outcome preference of the routes it leads to.

A new city ``c*`` (eq. 6) goes to the UAV whose own score of its subset with ``c*``
added is the smallest: each UAV scores its extended mission word against the
reference and the extra length of its cheapest insertion (what it can compute from
its own beliefs); the swarm takes the minimum.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.choice import Choice, make_choice
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.scoring import LevelScore, LevelTables, Weights, preference
from hgm.letters import MissionGeometry
from hgm.sim.mission import Mission
from hgm.sim.routes import assignment_from_routes


def mission_score(wm: PlannerModel, g: MissionGeometry, assignments: np.ndarray, tables: LevelTables,
                  lam: float) -> LevelScore:
    """Mission-level abnormality of assignments (B, N) (eq. 5's objective)."""
    ctx, sym, valid = wm.mission_events(g, np.asarray(assignments, dtype=np.int64))
    return tables.score(ctx, sym, valid, lam)


def _share_values(edges: np.ndarray, bins: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A share value drawn uniformly inside each share bin (outer bins extended by
    the width of their neighbour, never below 0)."""
    e = np.asarray(edges, dtype=float)
    if e.size == 0:
        lo_edges = np.array([0.0])
        hi_edges = np.array([2.0])
    else:
        width = np.diff(e).mean() if e.size > 1 else max(e[0], 0.5)
        lo_edges = np.concatenate([[max(e[0] - width, 0.0)], e])
        hi_edges = np.concatenate([e, [e[-1] + width]])
    lo = lo_edges[bins]
    hi = hi_edges[bins]
    return lo + (hi - lo) * rng.random(bins.shape)


def propose_divisions(wm: PlannerModel, g: MissionGeometry, mission: Mission, n: int,
                      rng: np.random.Generator, use_all_uavs: bool = True) -> np.ndarray:
    """``n`` assignments (n, N) sampled from the mission operator's posterior predictive
    (module docstring): words -> shares -> contiguous angular sectors."""
    if n < 1:
        raise InputError("at least one division must be proposed")
    level = wm.levels["mission"]
    cfg = wm.config
    q = mission.uavs
    n_t = mission.n_targets
    s = np.asarray(level.samples)
    theta = s[rng.integers(0, s.shape[0], size=n), g.mission_context]  # (n, K)
    theta = np.clip(theta, 0.0, None)
    theta /= theta.sum(1, keepdims=True)
    cum = np.cumsum(theta, 1)
    u = rng.random((n, q, 1))
    words = np.minimum((cum[:, None, :] < u).sum(-1), theta.shape[1] - 1)  # (n, Q)
    empty = words == cfg.k_mission - 1
    share_bin = np.where(empty, 0, words // (cfg.span_bins * cfg.radial_bins))
    share = _share_values(wm.share_edges, share_bin, rng)
    share = np.where(empty, 0.0, share)
    if use_all_uavs:
        share = np.where(empty, _share_values(wm.share_edges,
                                              np.zeros_like(share_bin), rng), share)
    share = np.maximum(share, 1e-6)
    counts = _largest_remainder(share / share.sum(1, keepdims=True) * n_t, use_all_uavs)
    angle = np.asarray(g.angle[0])
    out = np.empty((n, n_t), dtype=np.int64)
    for b in range(n):
        start = rng.uniform(-np.pi, np.pi)
        order = np.argsort((angle - start) % (2 * np.pi), kind="stable")
        perm = rng.permutation(q)
        bounds = np.concatenate([[0], np.cumsum(counts[b, perm])])
        for k, uav in enumerate(perm):
            out[b, order[bounds[k]:bounds[k + 1]]] = uav
    return out


def _largest_remainder(x: np.ndarray, at_least_one: bool) -> np.ndarray:
    """Integer counts (B, Q) summing to round(x.sum(1)) by largest remainders; with
    ``at_least_one`` every UAV gets a target when there are enough."""
    total = np.rint(x.sum(1)).astype(int)
    base = np.floor(x).astype(int)
    if at_least_one:
        base = np.maximum(base, 1)
    out = base.copy()
    for b in range(x.shape[0]):
        diff = total[b] - out[b].sum()
        frac = x[b] - np.floor(x[b])
        if diff > 0:
            for i in np.argsort(-frac, kind="stable")[:diff]:
                out[b, i] += 1
        while diff < 0:
            i = int(np.argmax(out[b]))
            out[b, i] -= 1
            diff += 1
    return out


def choose_division(wm: PlannerModel, g: MissionGeometry, assignments: np.ndarray, preference: np.ndarray, *,
                    tables: LevelTables, weights: Weights) -> Choice:
    """Eq. 5: the division minimising ``preference + beta * A_msn`` among ``assignments``."""
    assignments = np.asarray(assignments, dtype=np.int64)
    score = mission_score(wm, g, assignments, tables, weights.lam)
    return make_choice([a for a in assignments], score, preference, weights)


def new_city_uav(wm: PlannerModel, g: MissionGeometry, mission: Mission, routes: list[list[int]],
                 city: int, *, tables: LevelTables, weights: Weights, scale: float,
                 visited: list[int] | None = None, available: np.ndarray | None = None,
                 positions: np.ndarray | None = None, leg_cost: LegCost | None = None) -> Choice:
    """Eq. 6: which UAV serves the new city ``city`` (a target index of ``mission``).

    Each UAV ``q`` scores its own extended subset: mission abnormality of the phrase
    with ``c*`` in ``C_q`` plus the preference of its tour after the cheapest insertion
    of ``c*`` into its remaining route (``visited[q]`` cities already flown; from
    ``positions[q]`` when given, the UAV's current position). Unavailable UAVs
    (``available[q]`` False, e.g. lost) are not offered. The argmin over UAVs is chosen.
    ``leg_cost`` prices the legs (default: straight-line length, in the unit of
    ``scale``; with a site level, predicted leg times and a time scale).
    """
    q = len(routes)
    n = mission.n_targets
    if not 0 <= city < n:
        raise InputError(f"new city {city} is not a target of the mission")
    avail = np.ones(q, bool) if available is None else np.asarray(available, bool)
    if not avail.any():
        raise InputError("no UAV is available for the new city")
    visited = visited if visited is not None else [0] * q
    base = assignment_from_routes(routes, n)
    cands = np.repeat(base[None], q, 0)
    cands[np.arange(q), city] = np.arange(q)
    # phrases with the unassigned (-1) entries ignored by the encoder: give them to the
    # UAV that would get c* so that every target is counted once
    cands = np.where(cands < 0, np.arange(q)[:, None], cands)
    score = mission_score(wm, g, cands, tables, weights.lam)
    cost = leg_cost or straight_length
    paths = [_remaining_path(mission, routes[u], int(visited[u]),
                             None if positions is None else positions[u]) for u in range(q)]
    ins, legs = _insertion_costs(paths, mission.targets[city], cost)
    best_pos = np.zeros(q, dtype=np.int64)
    extra = np.zeros(q)
    lengths = np.zeros(q)
    for u in range(q):
        j = int(np.argmin(ins[u]))
        best_pos[u] = int(visited[u]) + j
        extra[u] = ins[u][j]
        lengths[u] = legs[u].sum() + ins[u][j]
    current = np.array([leg.sum() for leg in legs])
    current = np.where(avail, current, 0.0)
    full = np.repeat(current[None], q, 0)
    full[np.arange(q), np.arange(q)] = lengths
    pref = preference(full, scale, weights)
    pref = np.where(avail, pref, np.inf)
    return make_choice(list(range(q)), score, pref, weights, insertion=best_pos.tolist(),
                       extra_length=extra.tolist())


#: Prices straight legs ``p_from[i] -> p_to[i]`` (both (n, 2)) -> (n,).
LegCost = Callable[[np.ndarray, np.ndarray], np.ndarray]


def straight_length(p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
    """The default :data:`LegCost`: straight-line lengths (m)."""
    return np.linalg.norm(np.asarray(p_to, float) - np.asarray(p_from, float), axis=-1)


def path_costs(paths: list[np.ndarray], leg_cost: LegCost | None = None) -> np.ndarray:
    """(len(paths),) cost of flying each path (M_i, 2) point to point, every leg of every
    path priced in one ``leg_cost`` call (default: straight-line lengths)."""
    a = np.vstack([p[:-1] for p in paths])
    b = np.vstack([p[1:] for p in paths])
    priced = np.asarray((leg_cost or straight_length)(a, b), dtype=float)
    cut = np.cumsum([0] + [len(p) - 1 for p in paths])
    return np.array([priced[i:j].sum() for i, j in zip(cut[:-1], cut[1:], strict=True)])


def _insertion_costs(paths: list[np.ndarray], point: np.ndarray, cost: LegCost
                     ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per path (M_u, 2): the extra cost of visiting ``point`` between each pair of
    consecutive points, and the path's own legs; every leg priced in one ``cost`` call."""
    a = np.vstack([p[:-1] for p in paths])
    b = np.vstack([p[1:] for p in paths])
    here = np.broadcast_to(point, a.shape)
    priced = np.asarray(cost(np.vstack([a, a, here]), np.vstack([b, here, b])), dtype=float)
    n = len(a)
    legs, to_pt, from_pt = priced[:n], priced[n:2 * n], priced[2 * n:]
    cut = np.cumsum([0] + [len(p) - 1 for p in paths])
    return ([to_pt[i:j] + from_pt[i:j] - legs[i:j] for i, j in zip(cut[:-1], cut[1:], strict=True)],
            [legs[i:j] for i, j in zip(cut[:-1], cut[1:], strict=True)])


def lengths_without(mission: Mission, routes: list[list[int]], visited: list[int] | None,
                    positions: np.ndarray | None, leg_cost: LegCost | None = None) -> np.ndarray:
    """Remaining tour cost of each UAV (from its current position / last visited city):
    length, or ``leg_cost``'s unit."""
    q = len(routes)
    visited = visited if visited is not None else [0] * q
    paths = [_remaining_path(mission, routes[u], int(visited[u]),
                             None if positions is None else positions[u]) for u in range(q)]
    return path_costs(paths, leg_cost)


def _remaining_path(mission: Mission, route: list[int], start: int,
                    position: np.ndarray | None) -> np.ndarray:
    """Points still to fly: the current position (given, else the last visited city or the
    depot), the route's unvisited cities from ``start`` on, and the depot; shape (M, 2)."""
    pts = mission.targets
    r = [int(c) for c in route]
    cur = mission.depot if start == 0 else pts[r[start - 1]]
    if position is not None:
        cur = np.asarray(position)
    return np.asarray([cur, *[pts[c] for c in r[start:]], mission.depot])
