"""Fast construction of route words (eq. 7 proposals) in numba.

The same transition symbols as the world model's route encoder
(:meth:`hgm.symbolizer.Symbolizer.next_symbols` / ``route_events``: rank of the next
city's distance among the remaining ones, turn bin from the current heading,
outward flag; context = span bin, remaining-count bin, previous symbol), computed
city by city without numpy temporaries, so that dozens of candidate routes are
built in well under a millisecond. ``tests/test_planner.py`` checks that the
symbols and contexts emitted here equal the encoder's for the orders built.

Modes: greedy (next city = argmin of ``beta * cost[ctx, sym] + dist_w * leg /
scale``) or sampled from the posterior predictive of posterior sample ``s`` of
the route operator (a symbol's probability shared among the cities emitting it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hgm.errors import InputError
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.scoring import LevelTables, Weights
from hgm.letters import MissionGeometry


@njit(cache=True)
def _digitize(x, edges):  # pragma: no cover - numba
    k = 0
    for e in edges:
        if x >= e:
            k += 1
    return k


@njit(cache=True)
def _build(targets, depot, radius, members, span, heading0, cost, theta, sample_idx,
           greedy, beta, dist_w, scale, turn_edges, rank_bins, n_turn, rem_edges,
           n_rem_bins, k_route, seed, orders, ctx_out, sym_out):  # pragma: no cover - numba
    np.random.seed(seed)  # noqa: NPY002 - numba supports the legacy API only
    r_rows, n = members.shape
    k_sym = cost.shape[1]
    symbuf = np.empty(n, np.int64)
    dist = np.empty(n)
    score = np.empty(n)
    counts = np.zeros(k_sym)
    for r in range(r_rows):
        rem = members[r].copy()
        n_left = 0
        for j in range(n):
            if rem[j]:
                n_left += 1
        px = depot[0]
        py = depot[1]
        hx = heading0[r, 0]
        hy = heading0[r, 1]
        prev = k_route
        t = 0
        while n_left > 0:
            cur_r = np.sqrt((px - depot[0]) ** 2 + (py - depot[1]) ** 2)
            for j in range(n):
                if rem[j]:
                    dx = targets[j, 0] - px
                    dy = targets[j, 1] - py
                    dist[j] = np.sqrt(dx * dx + dy * dy)
            rb = _digitize(n_left, rem_edges)
            ctx = (span[r] * n_rem_bins + rb) * (k_route + 1) + prev
            for j in range(n):
                if not rem[j]:
                    continue
                rank = 0
                for k in range(n):
                    if rem[k] and dist[k] < dist[j]:
                        rank += 1
                if rank > rank_bins - 1:
                    rank = rank_bins - 1
                dx = targets[j, 0] - px
                dy = targets[j, 1] - py
                turn = np.arctan2(hx * dy - hy * dx, hx * dx + hy * dy)
                tb = _digitize(turn, turn_edges)
                out = 1 if radius[j] > cur_r + 1e-9 else 0
                symbuf[j] = (rank * n_turn + tb) * 2 + out
            best = -1
            if greedy:
                bval = np.inf
                for j in range(n):
                    if rem[j]:
                        v = beta * cost[ctx, symbuf[j]] + dist_w * dist[j] / scale
                        if v < bval:
                            bval = v
                            best = j
            else:
                for k in range(k_sym):
                    counts[k] = 0.0
                for j in range(n):
                    if rem[j]:
                        counts[symbuf[j]] += 1.0
                tot = 0.0
                for j in range(n):
                    if rem[j]:
                        score[j] = theta[sample_idx[r], ctx, symbuf[j]] / counts[symbuf[j]]
                        tot += score[j]
                u = np.random.random() * tot  # noqa: NPY002 - numba supports the legacy API only
                acc = 0.0
                for j in range(n):
                    if rem[j]:
                        acc += score[j]
                        best = j
                        if acc >= u and tot > 0:
                            break
            orders[r, t] = best
            ctx_out[r, t] = ctx
            sym_out[r, t] = symbuf[best]
            sx = targets[best, 0] - px
            sy = targets[best, 1] - py
            nrm = np.sqrt(sx * sx + sy * sy)
            if nrm > 1e-9:
                hx = sx / nrm
                hy = sy / nrm
            px = targets[best, 0]
            py = targets[best, 1]
            prev = symbuf[best]
            rem[best] = False
            n_left -= 1
            t += 1


def build_orders(wm: PlannerModel, g: MissionGeometry, members: np.ndarray, *, tables: LevelTables,
                 weights: Weights, scale: float, mode: str = "greedy", rng: np.random.Generator | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orders (R, L) (-1 padded) of subsets ``members`` (R, N), with the contexts and
    symbols (R, L) they emit (0 on padding). See the module docstring for the modes."""
    members = np.ascontiguousarray(members, dtype=np.bool_)
    r, n = members.shape
    length = int(members.sum(1).max()) if r else 0
    orders = np.full((r, max(length, 1)), -1, np.int64)
    ctx = np.zeros((r, max(length, 1)), np.int64)
    sym = np.zeros((r, max(length, 1)), np.int64)
    if r == 0 or length == 0:
        return orders, ctx, sym
    cfg = wm.config
    st = wm.route_start(g, members)
    level = wm.levels["route"]
    if mode == "greedy":
        theta = np.zeros((1, 1, 1), dtype=np.asarray(level.samples).dtype)
        idx: np.ndarray = np.zeros(r, np.int64)
        seed = 0
    elif mode == "sample":
        if rng is None:
            raise InputError("sampling orders needs a random generator")
        theta = np.asarray(level.samples)
        if theta.dtype not in (np.float32, np.float64):
            theta = theta.astype(np.float64)
        idx = np.asarray(rng.integers(0, theta.shape[0], size=r), dtype=np.int64)
        seed = int(rng.integers(0, 2**31 - 1))
    else:
        raise InputError(f"order mode must be 'greedy' or 'sample', got {mode!r}")
    _build(np.ascontiguousarray(g.targets[0], np.float64), np.asarray(g.depot[0], np.float64),
           np.ascontiguousarray(g.radius[0], np.float64), members,
           np.asarray(st.span, np.int64), np.ascontiguousarray(st.heading, np.float64),
           np.ascontiguousarray(tables.cost(weights.lam)), theta, idx, mode == "greedy",
           float(weights.beta), float(weights.distance), float(scale),
           np.asarray(cfg.turn_edges, np.float64), int(cfg.rank_bins), int(cfg.n_turn),
           np.asarray(cfg.remaining_edges, np.float64), int(cfg.n_remaining), int(cfg.k_route),
           seed, orders, ctx, sym)
    return orders, ctx, sym
