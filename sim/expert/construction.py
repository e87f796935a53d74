"""Initial solutions for the multi-UAV routing problem (paper eq. 1).

- :func:`split`: the optimal split of a giant tour (an order of all targets) into
  ``Q`` consecutive routes by dynamic programming, exact for the makespan
  (``wa = 1, wb = 0``: minimise the longest route) and for the total distance
  (``wa = 0, wb = 1``), a heuristic for a mix; ties are broken on the other term.
- :func:`sweep_order`: targets sorted by polar angle around the depot, starting at
  a given angle (the classical sweep).
- :func:`giant_tour`: a solution's routes concatenated, ordered by the polar angle
  of each route's centroid (the encoding that crossover acts on).
- :func:`nearest_neighbour_tour`: a greedy single tour from the depot.
- :func:`sweep_baseline`: the simple baseline of the benchmarks, sweep split at
  several start angles plus intra-route 2-opt/or-opt, best of all.

Node ids follow :mod:`hgm.sim.expert.localsearch` (depot 0, target ``i`` is node ``i + 1``).
``D`` is any leg-cost matrix (asymmetric allowed): the split sums each route's legs
in the order they are flown, so it stays exact; the sweep and the giant-tour order
use the positions only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hgm.sim.expert.localsearch import EPS, _asymmetric, _intra, route_length, route_lists
from hgm.sim.metrics import check_cost_matrix
from hgm.sim.mission import Mission


@njit(cache=True)
def split(giant: np.ndarray, D: np.ndarray, Q: int, wa: float, wb: float,
          allow_empty: bool, R: np.ndarray, cnt: np.ndarray, L: np.ndarray) -> None:
    """Cut ``giant`` (N node ids) into at most (or, with ``allow_empty = False``,
    exactly) ``Q`` routes minimising ``wa * max + wb * sum``; write them into
    ``R`` (Q, N), ``cnt`` (Q,), ``L`` (Q,)."""
    n = giant.shape[0]
    C = np.zeros(n)
    for k in range(1, n):
        C[k] = C[k - 1] + D[giant[k - 1], giant[k]]
    INF = 1e300
    M = np.full((Q + 1, n + 1), INF)
    S = np.full((Q + 1, n + 1), INF)
    arg = np.full((Q + 1, n + 1), -1, dtype=np.int64)
    M[0, 0] = 0.0
    S[0, 0] = 0.0
    for k in range(1, Q + 1):
        for j in range(k, n + 1):
            bv = INF
            bt = INF
            bi = -1
            for i in range(k - 1, j):
                if M[k - 1, i] >= INF:
                    continue
                seg = D[0, giant[i]] + C[j - 1] - C[i] + D[giant[j - 1], 0]
                m2 = max(M[k - 1, i], seg)
                s2 = S[k - 1, i] + seg
                v = wa * m2 + wb * s2
                t = s2 if wb == 0.0 else m2
                if v < bv - EPS or (v < bv + EPS and t < bt):
                    bv = v
                    bt = t
                    bi = i
                    M[k, j] = m2
                    S[k, j] = s2
            arg[k, j] = bi
    kbest = Q
    if allow_empty:
        bv = INF
        for k in range(1, Q + 1):
            if M[k, n] < INF:
                v = wa * M[k, n] + wb * S[k, n]
                if v < bv - EPS:
                    bv = v
                    kbest = k
    for q in range(Q):
        cnt[q] = 0
        L[q] = 0.0
    j = n
    for k in range(kbest, 0, -1):
        i = arg[k, j]
        q = k - 1
        for t in range(i, j):
            R[q, t - i] = giant[t]
        cnt[q] = j - i
        L[q] = route_length(R[q], j - i, D)
        j = i


@njit(cache=True)
def giant_tour(R: np.ndarray, cnt: np.ndarray, pts: np.ndarray, out: np.ndarray) -> None:
    """Concatenate the routes into ``out`` (N,), routes ordered by the polar angle
    of their centroid around the depot ``pts[0]``."""
    Q = R.shape[0]
    ang = np.full(Q, 10.0)
    for q in range(Q):
        if cnt[q] == 0:
            continue
        cx = 0.0
        cy = 0.0
        for t in range(cnt[q]):
            cx += pts[R[q, t], 0]
            cy += pts[R[q, t], 1]
        ang[q] = math.atan2(cy / cnt[q] - pts[0, 1], cx / cnt[q] - pts[0, 0])
    order = np.argsort(ang)
    w = 0
    for q in order:
        for t in range(cnt[q]):
            out[w] = R[q, t]
            w += 1


def sweep_order(mission: Mission, start_angle: float = 0.0) -> np.ndarray:
    """Node ids (1..N) by polar angle around the depot, starting at ``start_angle``."""
    d = mission.targets - mission.depot
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]) - start_angle, 2 * np.pi)
    radius = np.hypot(d[:, 0], d[:, 1])
    return (np.lexsort((radius, ang)) + 1).astype(np.int64)


@njit(cache=True)
def nearest_neighbour_tour(D: np.ndarray) -> np.ndarray:
    """A greedy tour from the depot over all targets: node ids (N,)."""
    n = D.shape[0] - 1
    used = np.zeros(n + 1, dtype=np.bool_)
    used[0] = True
    out = np.empty(n, dtype=np.int64)
    cur = 0
    for k in range(n):
        best = 1e300
        bi = -1
        for j in range(1, n + 1):
            if not used[j] and D[cur, j] < best:
                best = D[cur, j]
                bi = j
        out[k] = bi
        used[bi] = True
        cur = bi
    return out


@njit(cache=True)
def _optimise_tour(tour: np.ndarray, D: np.ndarray) -> np.ndarray:
    seq = np.empty(tour.shape[0] + 2, dtype=np.int64)
    pre = np.empty((2, tour.shape[0] + 2))
    t = tour.copy()
    _intra(t, t.shape[0], D, seq, pre, _asymmetric(D))
    return t


def tsp_tour(D: np.ndarray) -> np.ndarray:
    """Nearest-neighbour tour improved by 2-opt and or-opt: node ids (N,)."""
    return _optimise_tour(nearest_neighbour_tour(D), D)


@njit(cache=True)
def _polish(R: np.ndarray, cnt: np.ndarray, L: np.ndarray, D: np.ndarray) -> None:
    seq = np.empty(R.shape[1] + 2, dtype=np.int64)
    pre = np.empty((2, R.shape[1] + 2))
    asym = _asymmetric(D)
    for q in range(R.shape[0]):
        L[q] = _intra(R[q], cnt[q], D, seq, pre, asym)


def sweep_baseline(mission: Mission, starts: int | None = None,
                   objective: str = "makespan", cost: np.ndarray | None = None,
                   ) -> list[list[int]]:
    """Sweep split + intra-route 2-opt/or-opt, best over ``starts`` start angles
    (default: one per target); 0-based target indices per UAV. ``cost``: a leg-cost
    matrix ((N+1, N+1), asymmetric allowed) instead of the distances."""
    D = mission.distance_matrix() if cost is None else check_cost_matrix(mission, cost)
    Q, N = mission.uavs, mission.n_targets
    wa, wb = (0.0, 1.0) if objective == "total" else (1.0, 0.0)
    d = mission.targets - mission.depot
    base = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    if starts is None or starts >= N:
        angles = base - 1e-9
    else:
        angles = base[np.linspace(0, N - 1, starts).astype(int)] - 1e-9
    best: tuple[float, float] | None = None
    best_routes: list[list[int]] = []
    R = np.zeros((Q, N), dtype=np.int64)
    cnt = np.zeros(Q, dtype=np.int64)
    L = np.zeros(Q)
    for a in angles:
        split(sweep_order(mission, float(a)), D, Q, wa, wb, False, R, cnt, L)
        _polish(R, cnt, L, D)
        key = (wa * L.max() + wb * L.sum(), L.sum())
        if best is None or key < best:
            best = key
            best_routes = route_lists(R, cnt)
    return best_routes
