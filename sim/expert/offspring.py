"""Offspring of GA-RF: crossover and mutation on giant tours, split, local search.

A chromosome is a solution's giant tour (its routes concatenated in polar order,
:func:`hgm.sim.expert.construction.giant_tour`) together with the split into ``Q`` routes,
so crossover and mutation act on allocation and visiting order at once:

1. order crossover (OX) of the two parents' giant tours;
2. mutation with probability ``mutation_rate``: a random segment reversal or
   1-3 random relocations in the giant tour;
3. the optimal split of the child tour (:func:`hgm.sim.expert.construction.split`);
4. the local improvement step (:func:`hgm.sim.expert.localsearch.local_search`).

:func:`make_children` does this for a whole batch in one compiled call, so a
generation is evaluated in batch. Randomness comes in as an array of uniform
numbers drawn by the caller's seeded generator, so a batch is a deterministic
function of its inputs. ``D`` is any leg-cost matrix (asymmetric allowed); the
crossover and mutation only reorder targets, the split and the local search cost
them (:mod:`hgm.sim.expert.localsearch`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hgm.sim.expert.construction import giant_tour, split
from hgm.sim.expert.localsearch import local_search, reverse_segment

#: Uniform random numbers one child consumes (columns of ``make_children``'s ``u``).
UNIFORMS = 19


@njit(cache=True)
def _ox(p1: np.ndarray, p2: np.ndarray, out: np.ndarray, used: np.ndarray,
        u: np.ndarray) -> None:
    """Order crossover: keep a random slice of ``p1``, fill the rest in ``p2``'s order
    (slice ends from the uniforms ``u[0], u[1]``)."""
    n = p1.shape[0]
    i = int(u[0] * n)
    j = int(u[1] * n)
    if i > j:
        i, j = j, i
    used[:] = False
    for t in range(i, j + 1):
        out[t] = p1[t]
        used[p1[t]] = True
    w = (j + 1) % n
    for s in range(n):
        g = p2[(j + 1 + s) % n]
        if not used[g]:
            out[w] = g
            used[g] = True
            w = (w + 1) % n


@njit(cache=True)
def _mutate(g: np.ndarray, u: np.ndarray) -> None:
    """Reverse a random segment or relocate 1-3 random targets (uniforms ``u[0..7]``)."""
    n = g.shape[0]
    if n < 3:
        return
    if u[0] < 0.5:
        i = int(u[1] * (n - 1))
        reverse_segment(g, i, min(n - 1, i + 1 + int(u[2] * max(1, n // 4))))
    else:
        for r in range(1 + int(u[1] * 3)):
            i = int(u[2 + 2 * r] * n)
            j = int(u[3 + 2 * r] * n)
            v = g[i]
            if i < j:
                for t in range(i, j):
                    g[t] = g[t + 1]
            else:
                for t in range(i, j, -1):
                    g[t] = g[t - 1]
            g[j] = v


@njit(cache=True)
def improve_giant(giant: np.ndarray, D: np.ndarray, wa: float, wb: float, allow_empty: bool,
                  R: np.ndarray, cnt: np.ndarray, L: np.ndarray) -> None:
    """Split ``giant`` into ``R.shape[0]`` routes and apply the local search (in place)."""
    split(giant, D, R.shape[0], wa, wb, allow_empty, R, cnt, L)
    local_search(R, cnt, L, D, wa, wb, allow_empty)


@njit(cache=True)
def make_children(popR: np.ndarray, popCnt: np.ndarray, parents: np.ndarray, D: np.ndarray,
                  pts: np.ndarray, wa: float, wb: float, allow_empty: bool,
                  mutation_rate: float, u: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One child per row of ``parents`` (B, 2) (indices into the population
    ``popR`` (P, Q, N), ``popCnt`` (P, Q)); a parent pair (i, i) gives a mutant of i.
    ``u`` (B, UNIFORMS) uniforms in [0, 1). Returns the children's ``R`` (B, Q, N),
    ``cnt`` (B, Q), ``L`` (B, Q)."""
    B = parents.shape[0]
    _, Q, N = popR.shape
    outR = np.zeros((B, Q, N), dtype=np.int64)
    outC = np.zeros((B, Q), dtype=np.int64)
    outL = np.zeros((B, Q))
    g1 = np.empty(N, dtype=np.int64)
    g2 = np.empty(N, dtype=np.int64)
    child = np.empty(N, dtype=np.int64)
    used = np.zeros(N + 1, dtype=np.bool_)
    for b in range(B):
        a, c = parents[b, 0], parents[b, 1]
        giant_tour(popR[a], popCnt[a], pts, g1)
        if a == c:
            child[:] = g1
            _mutate(child, u[b, 3:11])
            _mutate(child, u[b, 11:19])
        else:
            giant_tour(popR[c], popCnt[c], pts, g2)
            _ox(g1, g2, child, used, u[b])
            if u[b, 2] < mutation_rate:
                _mutate(child, u[b, 3:11])
        improve_giant(child, D, wa, wb, allow_empty, outR[b], outC[b], outL[b])
    return outR, outC, outL
