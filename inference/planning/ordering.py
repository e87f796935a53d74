"""Route level: a UAV's visiting order (paper eq. 7) and a new city's insertion position (eq. 8).

Route words come from the world model's route encoder (``wm.route_events``: one
transition symbol per visited city, in a context of the UAV's mission word, the
remaining count and the previous symbol). Candidates are

- *proposed* by the learned operator: orders are built city by city, the next city
  drawn from the posterior predictive ``theta_s[ctx]`` over the symbols the
  remaining cities would emit (each symbol's mass shared among the cities that
  emit it), or taken greedily by the per-event score plus the leg's preference;
- *scored* by the route abnormality (:class:`~hgm.inference.planning.scoring.LevelTables`:
  risk + lambda * I summed over the word's events) plus the outcome preference
  (tour length), and the argmin is chosen (eq. 7);

and a new city is inserted at the position ``j*`` that minimises the same score
of the extended word (eq. 8), scanning every position in one batch.
Each chooser returns its choice together with the scores of all alternatives.
"""

from __future__ import annotations

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.choice import Choice, make_choice
from hgm.inference.planning.division import LegCost, path_costs
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.scoring import LevelScore, LevelTables, Weights, preference
from hgm.letters import MissionGeometry
from hgm.sim.mission import Mission
from hgm.sim.routes import pad_routes


def tour_lengths(points: np.ndarray, depot: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """Closed tour length of each order (R, L) (target indices, -1 padded), (R,)."""
    orders = np.asarray(orders)
    ok = orders >= 0
    p = points[np.where(ok, orders, 0)]  # (R, L, 2)
    p = np.where(ok[..., None], p, np.nan)
    n = ok.sum(1)
    r = orders.shape[0]
    out = np.zeros(r)
    if orders.shape[1] == 0:
        return out
    first = p[:, 0]
    last = p[np.arange(r), np.maximum(n - 1, 0)]
    legs = np.sqrt(((p[:, 1:] - p[:, :-1]) ** 2).sum(-1))
    inner = np.where(ok[:, 1:], legs, 0.0).sum(1)
    ends = np.sqrt(((first - depot) ** 2).sum(-1)) + np.sqrt(((last - depot) ** 2).sum(-1))
    return np.where(n > 0, inner + ends, 0.0)


def route_score(wm: PlannerModel, g: MissionGeometry, orders: np.ndarray, tables: LevelTables,
                lam: float) -> LevelScore:
    """Route-level abnormality (risk, info, risk + lam * info) of each order (R, L)."""
    orders = np.asarray(orders, dtype=np.int64)
    if orders.shape[1] == 0:
        z = np.zeros(orders.shape[0])
        return LevelScore(z, z, z)
    ctx, sym, valid = wm.route_events(g, orders)
    return tables.score(ctx, sym, valid, lam)


def swarm_preference(lengths: np.ndarray, other_lengths: np.ndarray | None, scale: float,
                     weights: Weights) -> np.ndarray:
    """Preference of alternatives that change one UAV's tour to ``lengths`` (A,), the
    others keeping ``other_lengths`` (Q-1,)."""
    lengths = np.asarray(lengths, dtype=float)
    others = np.zeros(0) if other_lengths is None else np.asarray(other_lengths, dtype=float)
    full = np.concatenate([lengths[:, None], np.broadcast_to(others, (lengths.size, others.size))], 1)
    return preference(full, scale, weights)


def insertion_position(wm: PlannerModel, g: MissionGeometry, mission: Mission, order: list[int], city: int, *,
                       tables: LevelTables, weights: Weights, scale: float,
                       fixed_prefix: int = 0, other_lengths: np.ndarray | None = None,
                       start: np.ndarray | None = None, leg_cost: LegCost | None = None) -> Choice:
    """Eq. 8: insert ``city`` into ``order`` at the position ``j*`` minimising route
    abnormality + preference of the extended word; positions before ``fixed_prefix``
    (cities already visited) are not offered and their events are history.
    ``other_lengths`` are the other UAVs' (remaining) tour lengths, so the
    completion-time preference sees the swarm's makespan; ``start`` the UAV's current
    position (default: the depot, i.e. the whole tour is measured); ``leg_cost`` prices
    the legs (default: straight-line length, in the unit of ``scale``)."""
    order = [int(c) for c in order]
    if city in order:
        raise InputError(f"city {city} is already in the route")
    positions = list(range(fixed_prefix, len(order) + 1))
    if not positions:
        raise InputError("no insertion position left in the route")
    orders = np.array([order[:j] + [city] + order[j:] for j in positions], dtype=np.int64)
    ctx, sym, valid = wm.route_events(g, orders)
    valid = np.asarray(valid, dtype=bool).copy()
    valid[:, :fixed_prefix] = False  # events already flown are history, not choices
    score = tables.score(ctx, sym, valid, weights.lam)
    lengths = remaining_lengths(mission, orders, fixed_prefix, start, leg_cost)
    pref = swarm_preference(lengths, other_lengths, scale, weights)
    return make_choice(positions, score, pref, weights, orders=orders, lengths=lengths)


def remaining_lengths(mission: Mission, orders: np.ndarray, fixed_prefix: int,
                      start: np.ndarray | None, leg_cost: LegCost | None = None) -> np.ndarray:
    """Cost still to fly of each order (R, L): from ``start`` (or the last visited city,
    or the depot) through ``orders[:, fixed_prefix:]`` back to the depot; length, or
    ``leg_cost``'s unit (every leg priced in one call)."""
    orders = np.asarray(orders, dtype=np.int64)
    if start is None and fixed_prefix == 0 and leg_cost is None:
        return tour_lengths(mission.targets, mission.depot, orders)
    if start is None:
        start = mission.depot if fixed_prefix == 0 else mission.targets[orders[0, fixed_prefix - 1]]
    rest = orders[:, fixed_prefix:]
    pts = mission.targets
    seqs = [np.vstack([np.asarray(start)[None], pts[o[o >= 0]], mission.depot[None]]) for o in rest]
    return path_costs(seqs, leg_cost)


def choose_orders(wm: PlannerModel, g: MissionGeometry, mission: Mission, routes: list[list[int]], *,
                  tables: LevelTables, weights: Weights, scale: float, n_samples: int,
                  rng: np.random.Generator, cost: np.ndarray | None = None) -> list[Choice]:
    """Eq. 7 for every UAV at once: each UAV's candidates are its current order, the
    reverse, and ``n_samples`` orders sampled from the route operator (in one batch);
    each is scored by route abnormality + the swarm's preference, on tour lengths or,
    with ``cost`` ((N+1, N+1) predicted leg times, s), on tour times against the
    mission's time scale ``scale / v_max``."""
    from hgm.inference.planning.route_kernel import build_orders

    q = len(routes)
    n = mission.n_targets

    def tours(orders: np.ndarray) -> np.ndarray:
        if cost is None:
            return tour_lengths(mission.targets, mission.depot, orders)
        from hgm.inference.planning.site_outcomes import matrix_tour_costs

        return np.asarray(matrix_tour_costs(cost, orders))

    pref_scale = scale if cost is None else scale / mission.v_max
    lens = tours(pad_routes(routes))
    cand: list[list[list[int]]] = []
    for r in routes:
        cand.append([list(r), list(r)[::-1]] if r else [[]])
    if n_samples > 0:
        member = np.zeros((q, n), dtype=bool)
        for u, r in enumerate(routes):
            member[u, r] = True
        rows = np.repeat(np.arange(q), n_samples)
        rows = rows[member[rows].any(1)]
        if rows.size:
            orders, _, _ = build_orders(wm, g, member[rows], tables=tables, weights=weights,
                                        scale=scale, mode="sample", rng=rng)
            for u_row, o in zip(rows, orders, strict=True):
                cand[int(u_row)].append([int(c) for c in o if c >= 0])
    flat: list[list[int]] = []
    owner: list[int] = []
    for u in range(q):
        seen = set()
        for o in cand[u]:
            key = tuple(o)
            if key not in seen:
                seen.add(key)
                flat.append(o)
                owner.append(u)
    padded = pad_routes(flat)
    score = route_score(wm, g, padded, tables, weights.lam)
    lengths = tours(padded)
    own = np.asarray(owner)
    full = np.repeat(lens[None], len(flat), 0)
    full[np.arange(len(flat)), own] = lengths
    pref = preference(full, pref_scale, weights)
    out = []
    for u in range(q):
        sel = np.flatnonzero(own == u)
        sc = LevelScore(score.risk[sel], score.info[sel], score.abnormality[sel])
        out.append(make_choice([flat[i] for i in sel], sc, pref[sel], weights))
    return out

