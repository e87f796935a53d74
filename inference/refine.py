"""Local moves that lower the planner's score (DESIGN.md, "Where candidates come from").

The world model proposes divisions and orders; this module refines a proposal by
moves that lower the *same* score the planner ranks candidates by:

    J = time * L_max / scale + distance * L_sum / (Q * scale)
        + beta * (sum_edges E[i, j] + sum_cities G[q, c])

``L_q`` are the closed tour lengths, ``E`` (N+1, N+1) the route-level abnormality
of the transition ``i -> j`` (eq. 7: risk + lambda * I per event, node 0 = depot)
and ``G`` (Q, N+1) the mission-level abnormality of giving city ``c`` to UAV ``q``
(eq. 5). Moves: 2-opt and or-opt inside a route (eq. 7), relocation and exchange
of cities between routes, and tail exchange (2-opt*) between routes (eq. 5), then
an iterated local search that perturbs the longest routes and keeps improvements.
Everything runs in numba (``cache=True``); with a seed and an iteration budget the
result is deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from hgm.errors import InputError


@njit(cache=True)
def _cost(buf, m, q, d, e, g):  # pragma: no cover - numba
    """Length and abnormality of the tour depot -> buf[:m] -> depot of UAV q."""
    length = 0.0
    abn = 0.0
    prev = 0
    for t in range(m):
        c = buf[t]
        length += d[prev, c]
        abn += e[prev, c] + g[q, c]
        prev = c
    length += d[prev, 0]
    abn += e[prev, 0]
    return length, abn


@njit(cache=True)
def _obj_with(lens, abns, a, la, aa, b, lb, ab_, wt, wd, beta, scale):  # pragma: no cover
    """Objective with routes a and b (either may be -1: unchanged) replaced."""
    q = lens.shape[0]
    mx = 0.0
    sm = 0.0
    ab = 0.0
    for i in range(q):
        if i == a:
            li = la
            ai = aa
        elif i == b:
            li = lb
            ai = ab_
        else:
            li = lens[i]
            ai = abns[i]
        if li > mx:
            mx = li
        sm += li
        ab += ai
    return wt * mx / scale + wd * sm / (q * scale) + beta * ab


@njit(cache=True)
def _prefix(p, n, q, d, e, g, cl, cf, cb, cg):  # pragma: no cover - numba
    """Prefix sums along path p[q, 0..n+1] (depot at both ends): length, forward and
    backward edge abnormality, and per-UAV assignment cost of the cities."""
    m = n[q]
    nq = g.shape[0]
    cl[q, 0] = 0.0
    cf[q, 0] = 0.0
    cb[q, 0] = 0.0
    for u in range(nq):
        cg[q, u, 0] = 0.0
    for t in range(m + 1):
        x = p[q, t]
        y = p[q, t + 1]
        cl[q, t + 1] = cl[q, t] + d[x, y]
        cf[q, t + 1] = cf[q, t] + e[x, y]
        cb[q, t + 1] = cb[q, t] + e[y, x]
        for u in range(nq):
            cg[q, u, t + 1] = cg[q, u, t] + (g[u, y] if y != 0 else 0.0)


@njit(cache=True)
def _refresh_pair(p, n, a, b, d, e, g, cl, cf, cb, cg, lens, abns):  # pragma: no cover - numba
    """Recompute prefixes and totals of routes ``a`` and ``b`` after a move changed both."""
    _prefix(p, n, a, d, e, g, cl, cf, cb, cg)
    _prefix(p, n, b, d, e, g, cl, cf, cb, cg)
    lens[a], abns[a] = _totals(n, a, cl, cf, cg)
    lens[b], abns[b] = _totals(n, b, cl, cf, cg)


@njit(cache=True)
def _totals(n, q, cl, cf, cg):  # pragma: no cover - numba
    m = n[q]
    return cl[q, m + 1], cf[q, m + 1] + cg[q, q, m + 1]


@njit(cache=True)
def _intra(p, n, q, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd, beta, scale, buf):  # pragma: no cover
    """One improving 2-opt or or-opt move inside route q (O(1) deltas); True if made."""
    m = n[q]
    cur = _obj_with(lens, abns, -1, 0.0, 0.0, -1, 0.0, 0.0, wt, wd, beta, scale)
    L = lens[q]
    A = abns[q]
    # 2-opt: reverse path positions i..j (1 <= i < j <= m)
    for i in range(1, m):
        a0 = p[q, i - 1]
        a1 = p[q, i]
        for j in range(i + 1, m + 1):
            b0 = p[q, j]
            b1 = p[q, j + 1]
            ln = L - d[a0, a1] - d[b0, b1] + d[a0, b0] + d[a1, b1]
            an = (A - e[a0, a1] - e[b0, b1] + e[a0, b0] + e[a1, b1]
                  - (cf[q, j] - cf[q, i]) + (cb[q, j] - cb[q, i]))
            new = _obj_with(lens, abns, q, ln, an, -1, 0.0, 0.0, wt, wd, beta, scale)
            if new < cur - 1e-12:
                lo = i
                hi = j
                while lo < hi:
                    tmp = p[q, lo]
                    p[q, lo] = p[q, hi]
                    p[q, hi] = tmp
                    lo += 1
                    hi -= 1
                _prefix(p, n, q, d, e, g, cl, cf, cb, cg)
                lens[q], abns[q] = _totals(n, q, cl, cf, cg)
                return True
    # or-opt: segment positions i..i+s-1 moved between positions u, u+1 outside it
    for s in range(1, 4):
        if s >= m:
            break
        for i in range(1, m - s + 2):
            j = i + s - 1
            x0 = p[q, i - 1]
            x1 = p[q, i]
            y0 = p[q, j]
            y1 = p[q, j + 1]
            inner_f = cf[q, j] - cf[q, i]
            inner_b = cb[q, j] - cb[q, i]
            rem_l = L - d[x0, x1] - d[y0, y1] + d[x0, y1]
            rem_a = A - e[x0, x1] - e[y0, y1] + e[x0, y1]
            for u in range(0, m + 1):
                if i - 1 <= u <= j:
                    continue
                v0 = p[q, u]
                v1 = p[q, u + 1]
                for rev in range(2):
                    if rev == 0:
                        ln = rem_l - d[v0, v1] + d[v0, x1] + d[y0, v1]
                        an = rem_a - e[v0, v1] + e[v0, x1] + e[y0, v1]
                    else:
                        ln = rem_l - d[v0, v1] + d[v0, y0] + d[x1, v1]
                        an = rem_a - e[v0, v1] + e[v0, y0] + e[x1, v1] - inner_f + inner_b
                    new = _obj_with(lens, abns, q, ln, an, -1, 0.0, 0.0, wt, wd, beta, scale)
                    if new < cur - 1e-12:
                        # rebuild the path
                        k = 0
                        for t in range(m + 2):
                            if i <= t <= j:
                                continue
                            buf[k] = p[q, t]
                            k += 1
                            if t == u:
                                for w in range(s):
                                    buf[k] = p[q, (j - w) if rev else (i + w)]
                                    k += 1
                        for t in range(m + 2):
                            p[q, t] = buf[t]
                        _prefix(p, n, q, d, e, g, cl, cf, cb, cg)
                        lens[q], abns[q] = _totals(n, q, cl, cf, cg)
                        return True
    return False


@njit(cache=True)
def _inter(p, n, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd, beta, scale, buf):  # pragma: no cover
    """One improving move between routes (relocate, exchange, 2-opt*); returns the two
    changed routes, or (-1, -1) when no move improves."""
    nq = p.shape[0]
    cur = _obj_with(lens, abns, -1, 0.0, 0.0, -1, 0.0, 0.0, wt, wd, beta, scale)
    # relocate city at position i of route a between positions v, v+1 of route b
    for a in range(nq):
        ma = n[a]
        for i in range(1, ma + 1):
            x0 = p[a, i - 1]
            c = p[a, i]
            x1 = p[a, i + 1]
            la = lens[a] - d[x0, c] - d[c, x1] + d[x0, x1]
            aa = abns[a] - e[x0, c] - e[c, x1] + e[x0, x1] - g[a, c]
            for b in range(nq):
                if b == a:
                    continue
                for v in range(n[b] + 1):
                    v0 = p[b, v]
                    v1 = p[b, v + 1]
                    lb = lens[b] - d[v0, v1] + d[v0, c] + d[c, v1]
                    ab_ = abns[b] - e[v0, v1] + e[v0, c] + e[c, v1] + g[b, c]
                    new = _obj_with(lens, abns, a, la, aa, b, lb, ab_, wt, wd, beta, scale)
                    if new < cur - 1e-12:
                        for t in range(i, ma + 1):
                            p[a, t] = p[a, t + 1]
                        n[a] = ma - 1
                        for t in range(n[b] + 1, v, -1):
                            p[b, t + 1] = p[b, t]
                        p[b, v + 1] = c
                        n[b] += 1
                        _refresh_pair(p, n, a, b, d, e, g, cl, cf, cb, cg, lens, abns)
                        return a, b
    # exchange city at position i of a with city at position j of b
    for a in range(nq):
        for b in range(a + 1, nq):
            for i in range(1, n[a] + 1):
                x0 = p[a, i - 1]
                c = p[a, i]
                x1 = p[a, i + 1]
                for j in range(1, n[b] + 1):
                    y0 = p[b, j - 1]
                    f = p[b, j]
                    y1 = p[b, j + 1]
                    la = lens[a] - d[x0, c] - d[c, x1] + d[x0, f] + d[f, x1]
                    lb = lens[b] - d[y0, f] - d[f, y1] + d[y0, c] + d[c, y1]
                    aa = (abns[a] - e[x0, c] - e[c, x1] + e[x0, f] + e[f, x1]
                          - g[a, c] + g[a, f])
                    ab_ = (abns[b] - e[y0, f] - e[f, y1] + e[y0, c] + e[c, y1]
                           - g[b, f] + g[b, c])
                    new = _obj_with(lens, abns, a, la, aa, b, lb, ab_, wt, wd, beta, scale)
                    if new < cur - 1e-12:
                        p[a, i] = f
                        p[b, j] = c
                        _refresh_pair(p, n, a, b, d, e, g, cl, cf, cb, cg, lens, abns)
                        return a, b
    # 2-opt*: path a[0..i] + b[j+1..] and b[0..j] + a[i+1..]
    for a in range(nq):
        for b in range(a + 1, nq):
            ma = n[a]
            mb = n[b]
            for i in range(ma + 1):
                ai0 = p[a, i]
                ai1 = p[a, i + 1]
                for j in range(mb + 1):
                    if (i == 0 and j == 0) or (i == ma and j == mb):
                        continue
                    bj0 = p[b, j]
                    bj1 = p[b, j + 1]
                    la = cl[a, i] + d[ai0, bj1] + (lens[b] - cl[b, j + 1])
                    lb = cl[b, j] + d[bj0, ai1] + (lens[a] - cl[a, i + 1])
                    aa = (cf[a, i] + e[ai0, bj1] + (cf[b, mb + 1] - cf[b, j + 1])
                          + cg[a, a, i] + (cg[b, a, mb + 1] - cg[b, a, j]))
                    ab_ = (cf[b, j] + e[bj0, ai1] + (cf[a, ma + 1] - cf[a, i + 1])
                           + cg[b, b, j] + (cg[a, b, ma + 1] - cg[a, b, i]))
                    new = _obj_with(lens, abns, a, la, aa, b, lb, ab_, wt, wd, beta, scale)
                    if new < cur - 1e-12:
                        k = 0
                        for t in range(i + 1):
                            buf[k] = p[a, t]
                            k += 1
                        for t in range(j + 1, mb + 2):
                            buf[k] = p[b, t]
                            k += 1
                        k2 = k
                        for t in range(j + 1):
                            buf[k2] = p[b, t]
                            k2 += 1
                        for t in range(i + 1, ma + 2):
                            buf[k2] = p[a, t]
                            k2 += 1
                        for t in range(k):
                            p[a, t] = buf[t]
                        for t in range(k2 - k):
                            p[b, t] = buf[k + t]
                        n[a] = k - 2
                        n[b] = k2 - k - 2
                        _refresh_pair(p, n, a, b, d, e, g, cl, cf, cb, cg, lens, abns)
                        return a, b
    return -1, -1


@njit(cache=True)
def _local_search(p, n, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd, beta, scale, buf,
                  budget):  # pragma: no cover
    """Improving moves until a local optimum or until ``budget[0]`` moves are spent
    (``budget[0] < 0``: unlimited); every move made decrements ``budget[0]``."""
    nq = p.shape[0]
    for q in range(nq):
        while budget[0] != 0 and _intra(p, n, q, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd,
                                        beta, scale, buf):
            budget[0] -= 1
    while budget[0] != 0:
        a, b = _inter(p, n, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd, beta, scale, buf)
        if a < 0:
            break
        budget[0] -= 1
        for q in (a, b):
            while budget[0] != 0 and _intra(p, n, q, lens, abns, d, e, g, cl, cf, cb, cg, wt,
                                            wd, beta, scale, buf):
                budget[0] -= 1
    return _obj_with(lens, abns, -1, 0.0, 0.0, -1, 0.0, 0.0, wt, wd, beta, scale)


@njit(cache=True)
def _ils(p, n, d, e, g, wt, wd, beta, scale, iterations, seed, max_moves):  # pragma: no cover
    """Local search, then ``iterations`` rounds of perturb (move 2-4 cities, mostly
    from the longest route, to random positions) + local search, keeping the best.
    ``max_moves >= 0`` caps the improving moves of the whole call (-1: no cap)."""
    budget = np.full(1, max_moves, np.int64)
    np.random.seed(seed)  # noqa: NPY002 - numba supports the legacy API only
    nq = p.shape[0]
    cap = p.shape[1]
    cl = np.zeros((nq, cap))
    cf = np.zeros((nq, cap))
    cb = np.zeros((nq, cap))
    cg = np.zeros((nq, nq, cap))
    buf = np.empty(2 * cap + 4, np.int64)
    lens = np.empty(nq)
    abns = np.empty(nq)
    for q in range(nq):
        _prefix(p, n, q, d, e, g, cl, cf, cb, cg)
        lens[q], abns[q] = _totals(n, q, cl, cf, cg)
    best = _local_search(p, n, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd, beta, scale, buf,
                         budget)
    best_p = p.copy()
    best_n = n.copy()
    for _ in range(iterations):
        if budget[0] == 0:
            break
        p[:, :] = best_p
        n[:] = best_n
        longest = 0
        for q in range(nq):
            _prefix(p, n, q, d, e, g, cl, cf, cb, cg)
            lens[q], abns[q] = _totals(n, q, cl, cf, cg)
            if lens[q] > lens[longest]:
                longest = q
        moves = 2 + np.random.randint(3)  # noqa: NPY002 - numba supports the legacy API only
        for _m in range(moves):
            src = longest if np.random.random() < 0.7 else np.random.randint(nq)  # noqa: NPY002 - numba supports the legacy API only
            if n[src] == 0:
                continue
            i = 1 + np.random.randint(n[src])  # noqa: NPY002 - numba supports the legacy API only
            c = p[src, i]
            for t in range(i, n[src] + 1):
                p[src, t] = p[src, t + 1]
            n[src] -= 1
            # cheapest insertion into another route (random route when Q == 1)
            bdst = -1
            bv = 0
            bdelta = np.inf
            for dst in range(nq):
                if dst == src and nq > 1:
                    continue
                for v in range(n[dst] + 1):
                    a0 = p[dst, v]
                    a1 = p[dst, v + 1]
                    delta = d[a0, c] + d[c, a1] - d[a0, a1] + beta * (e[a0, c] + e[c, a1] - e[a0, a1])
                    delta *= 1.0 + 0.3 * np.random.random()  # noqa: NPY002 - numba supports the legacy API only
                    if delta < bdelta:
                        bdelta = delta
                        bdst = dst
                        bv = v
            for t in range(n[bdst] + 1, bv, -1):
                p[bdst, t + 1] = p[bdst, t]
            p[bdst, bv + 1] = c
            n[bdst] += 1
        for q in range(nq):
            _prefix(p, n, q, d, e, g, cl, cf, cb, cg)
            lens[q], abns[q] = _totals(n, q, cl, cf, cg)
        val = _local_search(p, n, lens, abns, d, e, g, cl, cf, cb, cg, wt, wd, beta, scale, buf,
                            budget)
        if val < best - 1e-12:
            best = val
            best_p[:, :] = p
            best_n[:] = n
    p[:, :] = best_p
    n[:] = best_n
    return best


def routes_to_arrays(routes: Sequence[Sequence[int]], n_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """0-based target routes -> paths (Q, N + 2) of nodes (node = target + 1) with the
    depot (node 0) at both ends and zero padding, and sizes (Q,)."""
    q = len(routes)
    r = np.zeros((q, n_targets + 2), np.int64)
    n = np.zeros(q, np.int64)
    for k, route in enumerate(routes):
        n[k] = len(route)
        r[k, 1 : len(route) + 1] = np.asarray(route, dtype=np.int64) + 1
    return r, n


def arrays_to_routes(r: np.ndarray, n: np.ndarray) -> list[list[int]]:
    """Inverse of :func:`routes_to_arrays`."""
    return [[int(c) - 1 for c in r[k, 1 : n[k] + 1]] for k in range(r.shape[0])]


def refine(dist: np.ndarray, edge_cost: np.ndarray, assign_cost: np.ndarray,
           routes: Sequence[Sequence[int]], *, time_w: float, distance_w: float, beta: float,
           scale: float, iterations: int = 0, seed: int = 0,
           max_moves: int | None = None) -> tuple[list[list[int]], float]:
    """Refine ``routes`` (0-based targets per UAV) by local search + ``iterations``
    rounds of ILS on the score ``J`` of the module docstring; return (routes, J).
    ``max_moves`` caps the improving moves of the whole call (None: to a local optimum).

    ``dist``/``edge_cost`` (N+1, N+1) over nodes (0 = depot), ``assign_cost`` (Q, N+1).
    """
    dist = np.ascontiguousarray(dist, dtype=np.float64)
    e = np.ascontiguousarray(edge_cost, dtype=np.float64)
    g = np.ascontiguousarray(assign_cost, dtype=np.float64)
    n_nodes = dist.shape[0]
    if dist.shape != (n_nodes, n_nodes) or e.shape != dist.shape:
        raise InputError("distance and edge-cost matrices must both be (N+1, N+1)")
    if g.shape != (len(routes), n_nodes):
        raise InputError(f"assignment costs must be (Q, N+1) = ({len(routes)}, {n_nodes})")
    if not scale > 0:
        raise InputError("refine: scale must be positive")
    if max_moves is not None and (isinstance(max_moves, bool) or int(max_moves) < 0):
        raise InputError(f"refine: max_moves must be None or an integer >= 0, got {max_moves!r}")
    r, n = routes_to_arrays(routes, n_nodes - 1)
    val = _ils(r, n, dist, e, g, float(time_w), float(distance_w), float(beta), float(scale),
               int(iterations), int(seed), -1 if max_moves is None else int(max_moves))
    return arrays_to_routes(r, n), float(val)


def score_routes(dist: np.ndarray, edge_cost: np.ndarray, assign_cost: np.ndarray,
                 routes: Sequence[Sequence[int]], *, time_w: float, distance_w: float,
                 beta: float, scale: float) -> float:
    """The score ``J`` of ``routes`` (same as :func:`refine` minimises)."""
    d = np.asarray(dist, float)
    e = np.asarray(edge_cost, float)
    g = np.asarray(assign_cost, float)
    lens = np.empty(len(routes))
    abns = np.empty(len(routes))
    for q, route in enumerate(routes):
        buf = np.asarray(route, dtype=np.int64) + 1
        lens[q], abns[q] = _cost(buf, len(route), q, d, e, g)
    return float(_obj_with(lens, abns, -1, 0.0, 0.0, -1, 0.0, 0.0, time_w, distance_w, beta, scale))
