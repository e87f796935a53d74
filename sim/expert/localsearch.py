"""Local search for the multi-UAV routing problem (paper eq. 1) in numba.

A solution is held as three arrays: ``R`` (Q, N) int64, route ``q`` being the node
ids ``R[q, :cnt[q]]`` (node 0 is the depot, target ``i`` is node ``i + 1``, as in
:meth:`Mission.distance_matrix`), ``cnt`` (Q,) and the closed tour lengths ``L`` (Q,).

The objective is ``wa * max(L) + wb * sum(L)`` (``wa = 1, wb = 0``: makespan, the
last UAV back at the depot; ``wa = 0, wb = 1``: total distance), compared
lexicographically with a secondary key (the sum for the makespan and the mixed
objective, the makespan for the total), so moves that shorten a route without
lengthening the longest one are still accepted and the search keeps moving on the
min-max plateau.

Neighbourhoods (first improvement, repeated to a local optimum):

- intra-route 2-opt and or-opt (segments of 1-3 targets, either orientation);
- inter-route relocate of a segment of 1-3 targets (either orientation) into
  any position of another route;
- inter-route cross-exchange of two segments of 1-2 targets (swap when both are 1);
- 2-opt* (tail exchange), in both orientations.

``allow_empty = False`` keeps every route non-empty (every UAV flies).

``D`` is any non-negative cost matrix with a zero diagonal, asymmetric allowed
(``D[i, j]`` is the cost of the leg i -> j: metres for the straight-line
distances, seconds for predicted leg times). Every move whose result flies a
segment backwards adds the exact change of that segment's cost, read from prefix
sums of the route's leg costs in both directions (``_prefix``) or summed over the
1-3 legs of a short segment, so every delta is exact on an asymmetric matrix and
O(1) for 2-opt. On a symmetric matrix those corrections are an exact ``0.0`` (the
two prefix sums are equal bit for bit), so the search takes the same steps as
with the symmetric formulas alone.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

#: Moves must improve the objective by more than this (metres) to count.
EPS = 1e-7


@njit(cache=True)
def route_length(route: np.ndarray, n: int, D: np.ndarray) -> float:
    """Closed tour length depot -> route[:n] -> depot."""
    if n == 0:
        return 0.0
    s = D[0, route[0]] + D[route[n - 1], 0]
    for k in range(n - 1):
        s += D[route[k], route[k + 1]]
    return s


@njit(cache=True)
def _better(ms1: float, s1: float, ms0: float, s0: float, wa: float, wb: float) -> bool:
    """Is (ms1, s1) better than (ms0, s0) under the lexicographic objective?"""
    p1 = wa * ms1 + wb * s1
    p0 = wa * ms0 + wb * s0
    if p1 < p0 - EPS:
        return True
    if p1 > p0 + EPS:
        return False
    if wb == 0.0:
        return s1 < s0 - EPS
    return ms1 < ms0 - EPS


@njit(cache=True)
def _max_excl(L: np.ndarray, a: int, b: int) -> float:
    m = 0.0
    for q in range(L.shape[0]):
        if q != a and q != b and L[q] > m:
            m = L[q]
    return m


@njit(cache=True)
def reverse_segment(seq: np.ndarray, lo: int, hi: int) -> None:
    """Reverse ``seq[lo..hi]`` in place (2-opt's move; GA-RF's reversal mutation)."""
    while lo < hi:
        t = seq[lo]
        seq[lo] = seq[hi]
        seq[hi] = t
        lo += 1
        hi -= 1


@njit(cache=True)
def _swap_segment(out, R, x, i, kx, nx, y, j, ky):  # noqa: ANN001, ANN202
    """Route ``x`` (``nx`` targets) with its segment ``R[x, i:i+kx]`` replaced by route
    ``y``'s segment ``R[y, j:j+ky]``, written into ``out``; returns its length."""
    w = 0
    for t in range(i):
        out[w] = R[x, t]
        w += 1
    for t in range(j, j + ky):
        out[w] = R[y, t]
        w += 1
    for t in range(i + kx, nx):
        out[w] = R[x, t]
        w += 1
    return w


@njit(cache=True)
def _asymmetric(D: np.ndarray) -> bool:
    """Does ``D`` differ from its transpose anywhere?"""
    n = D.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            if D[i, j] != D[j, i]:
                return True
    return False


@njit(cache=True)
def _prefix(seq: np.ndarray, m: int, D: np.ndarray, pre: np.ndarray, start: int) -> None:
    """Leg-cost prefix sums of ``seq[:m]`` in both directions, from index ``start + 1`` on:
    ``pre[0, k] = sum_{t<k} D[seq[t], seq[t+1]]`` (forward) and
    ``pre[1, k] = sum_{t<k} D[seq[t+1], seq[t]]`` (the same legs flown backwards)."""
    if start == 0:
        pre[0, 0] = 0.0
        pre[1, 0] = 0.0
    for k in range(start + 1, m):
        pre[0, k] = pre[0, k - 1] + D[seq[k - 1], seq[k]]
        pre[1, k] = pre[1, k - 1] + D[seq[k], seq[k - 1]]


@njit(cache=True)
def _flip(seq: np.ndarray, lo: int, k: int, D: np.ndarray) -> float:
    """Cost change of flying the ``k`` nodes ``seq[lo:lo+k]`` backwards (their inner legs)."""
    fw = 0.0
    rv = 0.0
    for t in range(lo, lo + k - 1):
        fw += D[seq[t], seq[t + 1]]
        rv += D[seq[t + 1], seq[t]]
    return rv - fw


@njit(cache=True)
def _reversal_delta(D: np.ndarray, a: int, b: int, c: int, d: int, dab: float, fw: float,
                    rv: float) -> float:
    """Cost change of reversing ``seq[i+1..j]`` (2-opt; ``a, b = seq[i], seq[i+1]``,
    ``c, d = seq[j], seq[j+1]``, ``dab = D[a, b]``), exact on any cost matrix: the two new
    legs minus the two old ones plus the segment's backward cost ``rv`` minus its forward
    cost ``fw`` (from the prefix sums of :func:`_prefix`: ``fw = pre[0, j] - pre[0, i+1]``,
    ``rv = pre[1, j] - pre[1, i+1]``)."""
    return D[a, c] + D[b, d] - dab - D[c, d] + (rv - fw)


@njit(cache=True)
def _removal_gain(seq: np.ndarray, D: np.ndarray, i: int, k: int) -> float:
    """Cost saved by cutting ``seq[i..i+k-1]`` out and joining its neighbours."""
    p = seq[i - 1]
    nx = seq[i + k]
    return D[p, seq[i]] + D[seq[i + k - 1], nx] - D[p, nx]


@njit(cache=True)
def _insertion_delta(D: np.ndarray, x: int, y: int, dxy: float, f: int, last: int,
                     gain: float) -> float:
    """Cost change of moving the segment ``f .. last`` (cut out with saving ``gain``, from
    :func:`_removal_gain`) between ``x`` and ``y`` (``dxy = D[x, y]``) in its own
    orientation (or-opt). Backwards it is this with ``f`` and ``last`` swapped plus the
    segment's :func:`_flip`."""
    return D[x, f] + D[last, y] - dxy - gain


@njit(cache=True)
def _two_opt_pass(seq: np.ndarray, m: int, D: np.ndarray, pre: np.ndarray,
                  asym: bool) -> bool:
    """One sweep of 2-opt over ``seq[:m]`` (reverse ``seq[i+1..j]``, whose inner legs change
    direction), applying every improving reversal; did it apply one?"""
    improved = False
    if asym:
        _prefix(seq, m, D, pre, 0)
    for i in range(0, m - 3):
        a = seq[i]
        b = seq[i + 1]
        dab = D[a, b]
        f0 = pre[0, i + 1] if asym else 0.0
        r0 = pre[1, i + 1] if asym else 0.0
        for j in range(i + 2, m - 1):
            c = seq[j]
            d = seq[j + 1]
            if asym:
                delta = _reversal_delta(D, a, b, c, d, dab, pre[0, j] - f0, pre[1, j] - r0)
            else:  # the same with rv - fw == 0.0
                delta = D[a, c] + D[b, d] - dab - D[c, d]
            if delta < -EPS:
                reverse_segment(seq, i + 1, j)
                improved = True
                b = seq[i + 1]
                dab = D[a, b]
                if asym:
                    _prefix(seq, m, D, pre, i)
                    f0 = pre[0, i + 1]
                    r0 = pre[1, i + 1]
    return improved


@njit(cache=True)
def _or_opt_pass(seq: np.ndarray, n: int, D: np.ndarray, asym: bool) -> bool:
    """One sweep of or-opt over the route ``seq[:n+2]`` (move ``seq[i..i+k-1]``, k = 1-3,
    to its best place between ``seq[j]`` and ``seq[j+1]``, either orientation); did it
    apply a move?"""
    improved = False
    m = n + 2
    for k in range(1, 4):
        if k >= n:
            break
        i = 1
        while i + k - 1 <= n:
            f = seq[i]
            last = seq[i + k - 1]
            gain = _removal_gain(seq, D, i, k)
            flip = _flip(seq, i, k, D) if asym else 0.0
            best = -EPS
            bj = -1
            brev = False
            for j in range(0, m - 1):
                if j >= i - 1 and j <= i + k - 1:
                    continue
                x = seq[j]
                y = seq[j + 1]
                dxy = D[x, y]
                d1 = _insertion_delta(D, x, y, dxy, f, last, gain)
                if d1 < best:
                    best = d1
                    bj = j
                    brev = False
                d2 = _insertion_delta(D, x, y, dxy, last, f, gain)
                if asym:
                    d2 += flip
                if d2 < best:
                    best = d2
                    bj = j
                    brev = True
            if bj >= 0:
                seg = seq[i:i + k].copy()
                if brev:
                    seg = seg[::-1].copy()
                if bj < i:
                    # shift seq[bj+1 .. i-1] right by k
                    for t in range(i - 1, bj, -1):
                        seq[t + k] = seq[t]
                    for t in range(k):
                        seq[bj + 1 + t] = seg[t]
                else:
                    # shift seq[i+k .. bj] left by k
                    for t in range(i + k, bj + 1):
                        seq[t - k] = seq[t]
                    for t in range(k):
                        seq[bj - k + 1 + t] = seg[t]
                improved = True
            else:
                i += 1
    return improved


@njit(cache=True)
def _intra(route: np.ndarray, n: int, D: np.ndarray, seq: np.ndarray, pre: np.ndarray,
           asym: bool) -> float:
    """2-opt and or-opt on one route to a local optimum (in place); return its length.
    ``seq`` (n + 2,) and ``pre`` (2, n + 2) are work buffers; ``asym`` (``_asymmetric(D)``)
    adds the reversed segments' corrections, which are exactly 0.0 on a symmetric ``D``
    (skipping them there only saves time)."""
    if n < 2:
        return route_length(route, n, D)
    seq[0] = 0
    for k in range(n):
        seq[k + 1] = route[k]
    seq[n + 1] = 0
    improved = True
    while improved:
        improved = _two_opt_pass(seq, n + 2, D, pre, asym)
        improved = _or_opt_pass(seq, n, D, asym) or improved
    for k in range(n):
        route[k] = seq[k + 1]
    return route_length(route, n, D)


@njit(cache=True)
def _node(R: np.ndarray, q: int, pos: int, n: int) -> int:
    """Node at position ``pos`` of route q, the depot (0) outside 0..n-1."""
    if pos < 0 or pos >= n:
        return 0
    return R[q, pos]


@njit(cache=True)
def _relocate(R, cnt, L, D, wa, wb, allow_empty, buf, a, i):  # noqa: ANN001
    """Move the segment of 1-3 targets starting at position ``i`` of route ``a``
    (either orientation) to its best place in another route, if that improves.

    Returns the two changed routes' indices (their entries of ``L`` set to the new
    lengths the move's delta predicts) or (-1, -1)."""
    Q = R.shape[0]
    ms = L.max()
    sm = L.sum()
    na = cnt[a]
    for k in range(1, 4):
        if i + k > na or (not allow_empty and k == na):
            continue
        p = _node(R, a, i - 1, na)
        f = R[a, i]
        last = R[a, i + k - 1]
        nx = _node(R, a, i + k, na)
        inner = 0.0
        inner_r = 0.0  # the same legs flown backwards
        for t in range(i, i + k - 1):
            inner += D[R[a, t], R[a, t + 1]]
            inner_r += D[R[a, t + 1], R[a, t]]
        la_new = L[a] - D[p, f] - D[last, nx] - inner + D[p, nx]
        if na == k:
            la_new = 0.0
        best_ms = ms
        best_sm = sm
        best_lb = 0.0
        bb = -1
        bj = -1
        brev = False
        for b in range(Q):
            if b == a:
                continue
            nb = cnt[b]
            rest = _max_excl(L, a, b)
            for j in range(0, nb + 1):
                x = _node(R, b, j - 1, nb)
                y = _node(R, b, j, nb)
                dxy = D[x, y] if nb > 0 else 0.0
                for rev in range(2):
                    if rev == 0:
                        lb_new = L[b] - dxy + D[x, f] + inner + D[last, y]
                    else:
                        if k == 1:
                            continue
                        lb_new = L[b] - dxy + D[x, last] + inner_r + D[f, y]
                    m2 = max(rest, max(la_new, lb_new))
                    s2 = sm - L[a] - L[b] + la_new + lb_new
                    if _better(m2, s2, best_ms, best_sm, wa, wb):
                        best_ms = m2
                        best_sm = s2
                        best_lb = lb_new
                        bb = b
                        bj = j
                        brev = rev == 1
        if bb >= 0:
            nb = cnt[bb]
            for t in range(k):
                buf[t] = R[a, i + k - 1 - t] if brev else R[a, i + t]
            # open a gap at bj in route bb
            for t in range(nb - 1, bj - 1, -1):
                R[bb, t + k] = R[bb, t]
            for t in range(k):
                R[bb, bj + t] = buf[t]
            cnt[bb] = nb + k
            for t in range(i + k, na):
                R[a, t - k] = R[a, t]
            cnt[a] = na - k
            L[a] = la_new  # the lengths the move was chosen on (tests check them)
            L[bb] = best_lb
            return a, bb
    return -1, -1


@njit(cache=True)
def _exchange(R, cnt, L, D, wa, wb, buf, a, i):  # noqa: ANN001
    """Cross-exchange of the segment of 1-2 targets starting at position ``i`` of
    route ``a`` with a segment of 1-2 targets of another route (swap for 1-1).
    Both segments keep their orientation, so the deltas hold on any cost matrix.

    Applies the first improving move; returns the changed routes (their entries of ``L``
    set to the predicted new lengths) or (-1, -1)."""
    Q = R.shape[0]
    ms = L.max()
    sm = L.sum()
    na = cnt[a]
    for b in range(Q):
        if b == a:
            continue
        nb = cnt[b]
        rest = _max_excl(L, a, b)
        for k1 in range(1, 3):
            if i + k1 > na:
                continue
            pa = _node(R, a, i - 1, na)
            fa = R[a, i]
            la = R[a, i + k1 - 1]
            xa = _node(R, a, i + k1, na)
            ina = D[fa, la] if k1 == 2 else 0.0
            base_a = L[a] - D[pa, fa] - D[la, xa]
            for k2 in range(1, 3):
                for j in range(0, nb - k2 + 1):
                    pb = _node(R, b, j - 1, nb)
                    fb = R[b, j]
                    lb = R[b, j + k2 - 1]
                    xb = _node(R, b, j + k2, nb)
                    inb = D[fb, lb] if k2 == 2 else 0.0
                    la_new = base_a - ina + D[pa, fb] + inb + D[lb, xa]
                    lb_new = (L[b] - D[pb, fb] - D[lb, xb] - inb
                              + D[pb, fa] + ina + D[la, xb])
                    m2 = max(rest, max(la_new, lb_new))
                    s2 = sm - L[a] - L[b] + la_new + lb_new
                    if _better(m2, s2, ms, sm, wa, wb):
                        # rebuild both routes
                        w = _swap_segment(buf, R, a, i, k1, na, b, j, k2)
                        tmp = buf[R.shape[1]:]
                        w2 = _swap_segment(tmp, R, b, j, k2, nb, a, i, k1)
                        _write_pair(R, cnt, a, buf, w, b, tmp, w2)
                        L[a] = la_new  # the lengths the move was chosen on
                        L[b] = lb_new
                        return a, b
    return -1, -1


@njit(cache=True)
def _two_opt_star(R, cnt, L, D, wa, wb, allow_empty, buf, P, Pr):  # noqa: ANN001
    """Tail exchange between two routes, both orientations; first improving move (returns
    and ``L`` as in :func:`_exchange`).
    The second orientation flies a head and a tail backwards: their costs come from
    the backward prefix sums ``Pr``."""
    Q = R.shape[0]
    ms = L.max()
    sm = L.sum()
    # prefix lengths: P[q, i] = depot -> R[q, 0..i-1]; Pr[q, i] = R[q, i-1] -> .. -> depot
    for q in range(Q):
        P[q, 0] = 0.0
        Pr[q, 0] = 0.0
        n = cnt[q]
        for i in range(1, n + 1):
            prev = 0 if i == 1 else R[q, i - 2]
            P[q, i] = P[q, i - 1] + D[prev, R[q, i - 1]]
            Pr[q, i] = Pr[q, i - 1] + D[R[q, i - 1], prev]
    for a in range(Q):
        na = cnt[a]
        for b in range(a + 1, Q):
            nb = cnt[b]
            rest = _max_excl(L, a, b)
            for i in range(0, na + 1):
                ai1 = _node(R, a, i - 1, na)
                ai = _node(R, a, i, na)
                pa = P[a, i]
                sa = L[a] - pa - (D[ai1, ai] if na > 0 else 0.0)  # length from ai to end
                # the same tail flown backwards (depot -> R[a, na-1] -> .. -> ai)
                sa_r = sa
                if i < na:
                    last_a = R[a, na - 1]
                    sa_r = sa + (((Pr[a, na] - Pr[a, i + 1]) - (P[a, na] - P[a, i + 1]))
                                 + (D[0, last_a] - D[last_a, 0]))
                for j in range(0, nb + 1):
                    if (i == 0 and j == 0) or (i == na and j == nb):
                        continue
                    bj1 = _node(R, b, j - 1, nb)
                    bj = _node(R, b, j, nb)
                    pb = P[b, j]
                    sb = L[b] - pb - (D[bj1, bj] if nb > 0 else 0.0)
                    for var in range(2):
                        if var == 0:
                            # a[:i] + b[j:], b[:j] + a[i:]
                            n1 = i + nb - j
                            n2 = j + na - i
                            la_new = pa + D[ai1, bj] + sb if n1 > 0 else 0.0
                            lb_new = pb + D[bj1, ai] + sa if n2 > 0 else 0.0
                        else:
                            # a[:i] + rev(b[:j]), rev(a[i:]) + b[j:]
                            n1 = i + j
                            n2 = na - i + nb - j
                            la_new = pa + D[ai1, bj1] + Pr[b, j] if n1 > 0 else 0.0
                            lb_new = sa_r + D[ai, bj] + sb if n2 > 0 else 0.0
                        if not allow_empty and (n1 == 0 or n2 == 0):
                            continue
                        m2 = max(rest, max(la_new, lb_new))
                        s2 = sm - L[a] - L[b] + la_new + lb_new
                        if _better(m2, s2, ms, sm, wa, wb):
                            _tail_exchange(R, cnt, buf, a, b, i, j, var)
                            L[a] = la_new  # the lengths the move was chosen on
                            L[b] = lb_new
                            return a, b
    return -1, -1


@njit(cache=True)
def _tail_exchange(R, cnt, buf, a, b, i, j, var):  # noqa: ANN001
    """Apply a 2-opt* move: ``var`` 0 gives a[:i] + b[j:] and b[:j] + a[i:], ``var`` 1
    gives a[:i] + rev(b[:j]) and rev(a[i:]) + b[j:]."""
    na = cnt[a]
    nb = cnt[b]
    tmp = buf[R.shape[1]:]
    w = 0
    w2 = 0
    for t in range(i):
        buf[w] = R[a, t]
        w += 1
    if var == 0:
        for t in range(j, nb):
            buf[w] = R[b, t]
            w += 1
        for t in range(j):
            tmp[w2] = R[b, t]
            w2 += 1
        for t in range(i, na):
            tmp[w2] = R[a, t]
            w2 += 1
    else:
        for t in range(j - 1, -1, -1):
            buf[w] = R[b, t]
            w += 1
        for t in range(na - 1, i - 1, -1):
            tmp[w2] = R[a, t]
            w2 += 1
        for t in range(j, nb):
            tmp[w2] = R[b, t]
            w2 += 1
    _write_pair(R, cnt, a, buf, w, b, tmp, w2)


@njit(cache=True)
def _write_pair(R, cnt, a, buf, w, b, tmp, w2):  # noqa: ANN001
    """Store the rebuilt routes ``a`` (``buf[:w]``) and ``b`` (``tmp[:w2]``)."""
    for t in range(w):
        R[a, t] = buf[t]
    for t in range(w2):
        R[b, t] = tmp[t]
    cnt[a] = w
    cnt[b] = w2


@njit(cache=True)
def _locate(R, cnt, q, rid, pos):  # noqa: ANN001
    for t in range(cnt[q]):
        rid[R[q, t]] = q
        pos[R[q, t]] = t


@njit(cache=True)
def _polish_pair(R, cnt, L, D, seq, pre, asym, rid, pos, a, b):  # noqa: ANN001
    """After an inter-route move on routes ``a`` and ``b``: 2-opt / or-opt both to a local
    optimum (their lengths into ``L``) and update the node -> (route, position) maps."""
    L[a] = _intra(R[a], cnt[a], D, seq, pre, asym)
    L[b] = _intra(R[b], cnt[b], D, seq, pre, asym)
    _locate(R, cnt, a, rid, pos)
    _locate(R, cnt, b, rid, pos)


@njit(cache=True)
def local_search(R: np.ndarray, cnt: np.ndarray, L: np.ndarray, D: np.ndarray,
                 wa: float, wb: float, allow_empty: bool, max_moves: int = 100000) -> int:
    """Improve the solution (R, cnt, L) in place to a local optimum of all
    neighbourhoods (module docstring); return the number of inter-route moves.

    Every pass tries, for each target in turn, relocating and exchanging the
    segments that start at it, then 2-opt* between all pairs of routes; changed
    routes are re-optimised by 2-opt/or-opt at once. Passes repeat until one
    applies no move."""
    Q, N = R.shape
    seq = np.empty(N + 2, dtype=R.dtype)
    buf = np.empty(2 * N, dtype=R.dtype)
    pre = np.empty((2, N + 2))
    asym = _asymmetric(D)
    P = np.empty((Q, N + 1))
    Pr = np.empty((Q, N + 1))
    rid = np.zeros(N + 1, dtype=np.int64)
    pos = np.zeros(N + 1, dtype=np.int64)
    for q in range(Q):
        L[q] = _intra(R[q], cnt[q], D, seq, pre, asym)
        _locate(R, cnt, q, rid, pos)
    moves = 0
    improved = True
    while improved and moves < max_moves:
        improved = False
        for u in range(1, N + 1):
            for kind in range(2):
                if kind == 0:
                    a, b = _relocate(R, cnt, L, D, wa, wb, allow_empty, buf, rid[u], pos[u])
                else:
                    a, b = _exchange(R, cnt, L, D, wa, wb, buf, rid[u], pos[u])
                if a >= 0:
                    moves += 1
                    improved = True
                    _polish_pair(R, cnt, L, D, seq, pre, asym, rid, pos, a, b)
        while moves < max_moves:
            a, b = _two_opt_star(R, cnt, L, D, wa, wb, allow_empty, buf, P, Pr)
            if a < 0:
                break
            moves += 1
            improved = True
            _polish_pair(R, cnt, L, D, seq, pre, asym, rid, pos, a, b)
    return moves


def route_arrays(routes: Sequence[Sequence[int]], n_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """Routes (0-based targets per UAV) as this module holds them: ``R`` (Q, N) node ids
    (target ``i`` is node ``i + 1``, zero padded) and ``cnt`` (Q,)."""
    R = np.zeros((len(routes), n_targets), dtype=np.int64)
    cnt = np.zeros(len(routes), dtype=np.int64)
    for q, r in enumerate(routes):
        cnt[q] = len(r)
        R[q, : len(r)] = np.asarray(r, dtype=np.int64) + 1
    return R, cnt


def route_lists(R: np.ndarray, cnt: np.ndarray) -> list[list[int]]:
    """Inverse of :func:`route_arrays`: 0-based targets per UAV."""
    return [[int(x) - 1 for x in R[q, : cnt[q]]] for q in range(R.shape[0])]
