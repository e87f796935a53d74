"""Leg prices read from a table where the legs' ends are known points (an in-flight decision).

Eqs. 6 and 8 price legs through a :data:`~hgm.inference.planning.division.LegCost`
(``(p_from, p_to) -> prices``): with a site level every call runs its predictive fields
(about a millisecond each, whatever the number of legs). In flight the legs a decision
can price all end at known points: the mission's nodes (depot and targets) and the UAVs'
positions. :func:`table_leg_cost` prices every leg between them once, in one call of the
planner's pricer (the mission's node-to-node prices may come from the planner's own
matrix), and returns a ``LegCost`` that reads them back by the ends' exact coordinates,
pricing any other leg with the pricer itself.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.planner import mission_scale
from hgm.inference.planning.site_outcomes import leg_pricing
from hgm.sim.mission import Mission

LegCost = Callable[[np.ndarray, np.ndarray], np.ndarray]


def table_leg_cost(nodes: np.ndarray, starts: np.ndarray, price: LegCost,
                   node_costs: np.ndarray | None = None,
                   start_costs: np.ndarray | None = None) -> LegCost:
    """A ``LegCost`` for legs between ``nodes`` (K, 2) and from ``starts`` (P, 2) to the
    nodes, priced once by ``price`` unless given (``node_costs`` (K, K), ``start_costs``
    (P, K); NaN in a given block: priced when asked); legs between other points are
    priced by ``price`` when asked."""
    nodes = np.asarray(nodes, dtype=np.float64)
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    k, p = len(nodes), len(starts)
    pts = np.vstack([nodes, starts])
    table = np.full((k + p, k + p), np.nan)
    todo = np.zeros((k + p, k), bool)
    for given, lo, shape in ((node_costs, 0, (k, k)), (start_costs, k, (p, k))):
        if given is None:
            todo[lo:lo + shape[0]] = True
            continue
        c = np.asarray(given, dtype=np.float64)
        if c.shape != shape:
            raise InputError(f"leg prices must be {shape}, got {c.shape}")
        table[lo:lo + shape[0], :k] = c
    rows, cols = np.nonzero(todo)
    if rows.size:
        table[rows, cols] = np.asarray(price(pts[rows], pts[cols]), dtype=np.float64)
    np.fill_diagonal(table, 0.0)
    index: dict[tuple[float, float], int] = {}
    for i, q in enumerate(pts):
        index.setdefault((float(q[0]), float(q[1])), i)

    def cost(p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
        a = np.asarray(p_from, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(p_to, dtype=np.float64).reshape(-1, 2)
        i = np.array([index.get((float(x), float(y)), -1) for x, y in a], dtype=np.int64)
        j = np.array([index.get((float(x), float(y)), -1) for x, y in b], dtype=np.int64)
        out = np.where((i >= 0) & (j >= 0), table[i, j], np.nan)
        miss = np.flatnonzero(np.isnan(out))
        if miss.size:
            out[miss] = np.asarray(price(a[miss], b[miss]), dtype=np.float64)
        return out

    return cost


def new_city_pricing(wm: object, mission: Mission, positions: np.ndarray,
                     node_costs: np.ndarray | None, heads: np.ndarray, use_site: bool = True,
                     price: LegCost | None = None
                     ) -> tuple[tuple[LegCost | None, float], np.ndarray | None]:
    """What eqs. 6 and 8 price legs with in flight once ``mission``'s last target has
    appeared, with the preference's scale
    (:func:`~hgm.inference.planning.site_outcomes.leg_pricing`): straight lengths (None) in
    still air, else the site level's prices read from a table of every leg between the
    mission's nodes and from ``positions`` (:func:`table_leg_cost`). ``node_costs``: the
    node-to-node prices before the new target (None: none cached), returned grown by its
    row and column. ``heads`` (P,): each position's next node (0: the depot); the legs
    from a position that eqs. 6 + 8 price (to its next node, to the new city, home) are
    priced with the new row and column in one call of the site level, any other leg from
    a position when asked. ``price``: leg_pricing's pricer for this site level and
    airspeed when the caller built it before the event (the scale is then leg_pricing's,
    ``mission_scale / v_max``)."""
    if price is None:
        price, scale = leg_pricing(wm, mission, mission_scale(mission), use_site)
    else:
        scale = mission_scale(mission) / mission.v_max
    if price is None:
        return (None, scale), node_costs
    pts, pos = mission.points, np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    k = len(pts)
    if node_costs is None:
        return (table_leg_cost(pts, pos, price), scale), None
    c = np.asarray(node_costs, dtype=np.float64)
    if c.shape != (k - 1, k - 1):
        raise InputError(f"node leg prices must be ({k - 1}, {k - 1}), got {c.shape}")
    # one call of the pricer: the new city's row and column, and the starts' legs
    head = np.asarray(heads, dtype=np.int64).reshape(-1)
    if head.shape != (len(pos),) or np.any((head < 0) | (head >= k)):
        raise InputError(f"heads must be {len(pos)} node indices in 0..{k - 1}")
    ends = np.stack([head, np.full_like(head, k - 1), np.zeros_like(head)], 1)  # (P, 3)
    here = np.repeat(pts[-1:], k - 1, 0)
    legs = np.asarray(price(np.vstack([here, pts[:-1], np.repeat(pos, 3, 0)]),
                            np.vstack([pts[:-1], here, pts[ends.ravel()]])))
    grown = np.zeros((k, k))
    grown[: k - 1, : k - 1] = c
    grown[-1, : k - 1], grown[: k - 1, -1] = legs[: k - 1], legs[k - 1: 2 * k - 2]
    starts = np.full((len(pos), k), np.nan)
    starts[np.repeat(np.arange(len(pos)), 3), ends.ravel()] = legs[2 * k - 2:]
    return (table_leg_cost(pts, pos, price, grown, starts), scale), grown
