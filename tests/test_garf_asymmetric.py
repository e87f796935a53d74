"""GA-RF on asymmetric leg-cost matrices: every move's delta against the route costs
recomputed from scratch, the split and the whole search against brute force on tiny
instances, the timed repulsion penalty, and bad matrices rejected."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.expert.construction import split, sweep_baseline
from hgm.sim.expert.garf import GARFConfig, improve_plans, solve
from hgm.sim.expert.localsearch import (
    _exchange,
    _flip,
    _insertion_delta,
    _intra,
    _prefix,
    _relocate,
    _removal_gain,
    _reversal_delta,
    _two_opt_star,
)
from hgm.sim.expert.repulsion_penalty import separation_penalty, timed_separation_penalty
from hgm.sim.metrics import route_costs, route_lengths
from hgm.sim.mission import Mission, random_mission

#: Absolute tolerance on costs of order 1e2-1e3 (float64 sums of at most 9 legs).
TOL = 1e-9
#: GA-RF with the repulsion term off, so the fitness is the objective alone.
TINY = GARFConfig(population=10, offspring=10, generations=15, sweep_starts=2,
                  repulsion_weight=0.0)


def wind_times(pts: np.ndarray, v: float, wind: np.ndarray) -> np.ndarray:
    """Leg flight times (s) between ``pts`` at airspeed ``v`` in a uniform ``wind`` (wind
    triangle: ground speed along the leg ``w.u + sqrt(v^2 - |w|^2 + (w.u)^2)``)."""
    d = pts[None, :, :] - pts[:, None, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    u = d / np.where(dist > 0, dist, 1.0)[..., None]
    wu = u @ wind
    ground = wu + np.sqrt(v * v - wind @ wind + wu * wu)
    return np.where(dist > 0, dist / ground, 0.0)


def random_cost(rng: np.random.Generator, n_targets: int, kind: str) -> np.ndarray:
    """A seeded asymmetric (N+1, N+1) cost: uniform entries in [1, 100] (no triangle
    inequality) or the flight times of a random mission in a random 8 m/s wind."""
    if kind == "uniform":
        C = rng.uniform(1.0, 100.0, (n_targets + 1, n_targets + 1))
    else:
        m = random_mission(int(rng.integers(1 << 30)), n_targets, 1)
        ang = rng.uniform(0, 2 * np.pi)
        C = wind_times(m.points, m.v_max, 8.0 * np.array([np.cos(ang), np.sin(ang)]))
    np.fill_diagonal(C, 0.0)
    assert not np.allclose(C, C.T)
    return C


def tour(C: np.ndarray, nodes) -> float:  # noqa: ANN001
    """Closed tour cost depot -> nodes -> depot, summed leg by leg (the oracle)."""
    seq = [0, *[int(x) for x in nodes], 0]
    return sum(float(C[a, b]) for a, b in itertools.pairwise(seq))


def better(ms1: float, s1: float, ms0: float, s0: float, wa: float, wb: float,
           eps: float) -> bool:
    """The local search's lexicographic comparison, with margin ``eps``."""
    p1, p0 = wa * ms1 + wb * s1, wa * ms0 + wb * s0
    if abs(p1 - p0) > eps:
        return p1 < p0
    return s1 < s0 - eps if wb == 0.0 else ms1 < ms0 - eps


KINDS = ["uniform", "wind"]


# ---------------------------------------------------------------- intra-route moves


@pytest.mark.parametrize("kind", KINDS)
def test_two_opt_delta_equals_recomputed_cost(kind: str) -> None:
    """Every 2-opt reversal's delta (prefix sums both ways) equals the change of the route
    cost recomputed from scratch, on random asymmetric matrices (1e-9 absolute)."""
    rng = np.random.default_rng(1)
    for _ in range(30):
        n = int(rng.integers(2, 8))
        C = random_cost(rng, n, kind)
        seq = np.concatenate([[0], rng.permutation(n) + 1, [0]]).astype(np.int64)
        m = n + 2
        pre = np.empty((2, m))
        _prefix(seq, m, C, pre, 0)
        base = tour(C, seq[1:-1])
        for i in range(m - 3):
            for j in range(i + 2, m - 1):
                new = seq.copy()
                new[i + 1:j + 1] = seq[i + 1:j + 1][::-1]
                delta = _reversal_delta(C, seq[i], seq[i + 1], seq[j], seq[j + 1],
                                        C[seq[i], seq[i + 1]], pre[0, j] - pre[0, i + 1],
                                        pre[1, j] - pre[1, i + 1])
                assert delta == pytest.approx(tour(C, new[1:-1]) - base, abs=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_or_opt_delta_equals_recomputed_cost(kind: str) -> None:
    """Every or-opt move (segments of 1-3, both orientations, every position) has the
    delta of the route cost recomputed from scratch (1e-9 absolute)."""
    rng = np.random.default_rng(2)
    for _ in range(30):
        n = int(rng.integers(2, 8))
        C = random_cost(rng, n, kind)
        seq = np.concatenate([[0], rng.permutation(n) + 1, [0]]).astype(np.int64)
        base = tour(C, seq[1:-1])
        for k in range(1, min(3, n - 1) + 1):
            for i in range(1, n - k + 2):
                gain = _removal_gain(seq, C, i, k)
                flip = _flip(seq, i, k, C)
                seg = list(seq[i:i + k])
                rest = list(seq[:i]) + list(seq[i + k:])
                for j in range(n + 1):
                    if i - 1 <= j <= i + k - 1:
                        continue
                    at = j + 1 if j < i else j + 1 - k
                    for rev in (False, True):
                        new = rest[:at] + (seg[::-1] if rev else seg) + rest[at:]
                        x, y, f, last = seq[j], seq[j + 1], seq[i], seq[i + k - 1]
                        if rev:
                            delta = _insertion_delta(C, x, y, C[x, y], last, f, gain) + flip
                        else:
                            delta = _insertion_delta(C, x, y, C[x, y], f, last, gain)
                        assert delta == pytest.approx(tour(C, new[1:-1]) - base, abs=TOL)


def _intra_neighbours(route: list[int]) -> list[list[int]]:
    """Every route one 2-opt reversal or one or-opt move (1-3, both ways) away."""
    out = []
    n = len(route)
    for i, j in itertools.combinations(range(n), 2):
        out.append(route[:i] + route[i:j + 1][::-1] + route[j + 1:])
    for k in range(1, 4):
        for i in range(n - k + 1):
            seg, rest = route[i:i + k], route[:i] + route[i + k:]
            for at in range(len(rest) + 1):
                out += [rest[:at] + seg + rest[at:], rest[:at] + seg[::-1] + rest[at:]]
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_intra_reaches_a_true_local_optimum(kind: str) -> None:
    """2-opt + or-opt on one route: its returned cost equals the recomputed one, it never
    worsens the start, and no 2-opt or or-opt move costed from scratch improves the result
    by more than 1e-6."""
    rng = np.random.default_rng(3)
    for _ in range(25):
        n = int(rng.integers(2, 8))
        C = random_cost(rng, n, kind)
        route = (rng.permutation(n) + 1).astype(np.int64)
        start = tour(C, route)
        got = _intra(route, n, C, np.empty(n + 2, dtype=np.int64), np.empty((2, n + 2)), True)
        assert sorted(route) == list(range(1, n + 1))
        assert got == pytest.approx(tour(C, route), abs=TOL)
        assert got <= start + TOL
        best = min(tour(C, r) for r in _intra_neighbours(list(route)))
        assert best >= got - 1e-6


def test_prefix_update_after_a_reversal_equals_a_full_recompute() -> None:
    """After reversing seq[i+1..j], recomputing the prefix sums from i (as 2-opt does) gives
    the full recomputation's forward and backward sums exactly."""
    rng = np.random.default_rng(11)
    C = random_cost(rng, 8, "uniform")
    for _ in range(20):
        seq = np.concatenate([[0], rng.permutation(8) + 1, [0]]).astype(np.int64)
        pre, ref = np.empty((2, 10)), np.empty((2, 10))
        _prefix(seq, 10, C, pre, 0)
        i = int(rng.integers(0, 7))
        j = int(rng.integers(i + 2, 9))
        seq[i + 1:j + 1] = seq[i + 1:j + 1][::-1].copy()
        _prefix(seq, 10, C, pre, i)
        _prefix(seq, 10, C, ref, 0)
        np.testing.assert_array_equal(pre, ref)
        assert pre[0, 9] == pytest.approx(tour(C, seq[1:-1]), abs=TOL)


def test_corrections_vanish_bitwise_on_a_symmetric_matrix() -> None:
    """On the (exactly symmetric) distance matrix the 2-opt delta equals the symmetric
    formula bit for bit, so cost=None searches exactly as before the asymmetric terms."""
    m = random_mission(4, 9, 2)
    D = m.distance_matrix()
    seq = np.concatenate([[0], np.random.default_rng(0).permutation(9) + 1, [0]])
    pre = np.empty((2, 11))
    _prefix(seq, 11, D, pre, 0)
    for i in range(8):
        for j in range(i + 2, 10):
            a, b, c, d = seq[i], seq[i + 1], seq[j], seq[j + 1]
            got = _reversal_delta(D, a, b, c, d, D[a, b], pre[0, j] - pre[0, i + 1],
                                  pre[1, j] - pre[1, i + 1])
            assert got == D[a, c] + D[b, d] - D[a, b] - D[c, d]


# ---------------------------------------------------------------- inter-route moves


def _state(rng: np.random.Generator, C: np.ndarray, Q: int, allow_empty: bool):  # noqa: ANN202
    """A random solution (R, cnt, L) with exact lengths on ``C``."""
    n = C.shape[0] - 1
    perm = rng.permutation(n) + 1
    lo = 0 if allow_empty else 1
    while True:
        cuts = np.sort(rng.integers(0, n + 1, Q - 1))
        sizes = np.diff(np.concatenate([[0], cuts, [n]]))
        if sizes.min() >= lo:
            break
    R = np.zeros((Q, n), dtype=np.int64)
    cnt = sizes.astype(np.int64)
    w = 0
    for q in range(Q):
        R[q, :cnt[q]] = perm[w:w + cnt[q]]
        w += cnt[q]
    L = np.array([tour(C, R[q, :cnt[q]]) for q in range(Q)])
    return R, cnt, L


def _routes(R: np.ndarray, cnt: np.ndarray) -> list[list[int]]:
    return [[int(x) for x in R[q, :cnt[q]]] for q in range(R.shape[0])]


def _relocations(routes, a, i, allow_empty):  # noqa: ANN001, ANN202
    """Every relocation of a 1-3 segment starting at position i of route a (both ways)."""
    ra = routes[a]
    for k in range(1, 4):
        if i + k > len(ra) or (not allow_empty and k == len(ra)):
            continue
        seg = ra[i:i + k]
        for b in range(len(routes)):
            if b == a:
                continue
            for j in range(len(routes[b]) + 1):
                for s in (seg, seg[::-1]):
                    new = [list(r) for r in routes]
                    new[a] = ra[:i] + ra[i + k:]
                    new[b] = routes[b][:j] + s + routes[b][j:]
                    yield new


def _exchanges(routes, a, i, allow_empty):  # noqa: ANN001, ANN202, ARG001
    """Every cross-exchange of a 1-2 segment at position i of route a with a 1-2 segment."""
    ra = routes[a]
    for b in range(len(routes)):
        if b == a:
            continue
        rb = routes[b]
        for k1 in (1, 2):
            if i + k1 > len(ra):
                continue
            for k2 in (1, 2):
                for j in range(len(rb) - k2 + 1):
                    new = [list(r) for r in routes]
                    new[a] = ra[:i] + rb[j:j + k2] + ra[i + k1:]
                    new[b] = rb[:j] + ra[i:i + k1] + rb[j + k2:]
                    yield new


def _tail_exchanges(routes, allow_empty):  # noqa: ANN001, ANN202
    """Every 2-opt* move between two routes, both orientations."""
    for a, b in itertools.combinations(range(len(routes)), 2):
        ra, rb = routes[a], routes[b]
        for i in range(len(ra) + 1):
            for j in range(len(rb) + 1):
                for na, nb in ((ra[:i] + rb[j:], rb[:j] + ra[i:]),
                               (ra[:i] + rb[:j][::-1], ra[i:][::-1] + rb[j:])):
                    if not allow_empty and (not na or not nb):
                        continue
                    new = [list(r) for r in routes]
                    new[a], new[b] = na, nb
                    yield new


def _check_kernel(kind: str, call: Callable, moves: Callable, seed: int) -> None:  # noqa: C901
    """Run one inter-route kernel on random asymmetric states: an applied move's predicted
    lengths equal the recomputed ones and improve the objective; no move means that no
    move of the neighbourhood, costed from scratch, improves by more than 1e-6."""
    rng = np.random.default_rng(seed)
    applied = idle = 0
    for trial in range(60):
        n = int(rng.integers(3, 8))
        Q = int(rng.integers(2, 4))
        allow_empty = bool(trial % 3 == 0)
        wa, wb = [(1.0, 0.0), (0.0, 1.0), (0.5, 0.5)][trial % 3]
        C = random_cost(rng, n, kind)
        R, cnt, L = _state(rng, C, Q, allow_empty)
        before = _routes(R, cnt)
        ms0, s0 = L.max(), L.sum()
        a, i = int(rng.integers(Q)), 0
        if cnt[a] > 0:
            i = int(rng.integers(cnt[a]))
        got = call(R, cnt, L, C, wa, wb, allow_empty, a, i)
        after = _routes(R, cnt)
        assert sorted(x for r in after for x in r) == list(range(1, n + 1))
        if got[0] >= 0:
            applied += 1
            for q in got:
                assert L[q] == pytest.approx(tour(C, after[q]), abs=TOL)
            true = [tour(C, r) for r in after]
            assert better(max(true), sum(true), ms0, s0, wa, wb, 0.0)
            assert allow_empty or min(len(r) for r in after) > 0
        else:
            idle += 1
            assert after == before
            for new in moves(before, a, i, allow_empty):
                cost = [tour(C, r) for r in new]
                assert not better(max(cost), sum(cost), ms0, s0, wa, wb, 1e-6)
    assert applied > 0 and idle > 0  # both branches were exercised


@pytest.mark.parametrize("kind", KINDS)
def test_relocate_deltas_and_completeness(kind: str) -> None:
    """Relocate (1-3 targets, either orientation): predicted lengths exact, and no improving
    relocation missed, against recomputation on random asymmetric matrices."""
    def call(R, cnt, L, C, wa, wb, allow_empty, a, i):  # noqa: ANN001, ANN202
        return _relocate(R, cnt, L, C, wa, wb, allow_empty, np.empty(2 * R.shape[1],
                                                                     dtype=np.int64), a, i)
    _check_kernel(kind, call, _relocations, 4)


@pytest.mark.parametrize("kind", KINDS)
def test_exchange_deltas_and_completeness(kind: str) -> None:
    """Cross-exchange (1-2 with 1-2 targets): predicted lengths exact, and no improving
    exchange missed, against recomputation on random asymmetric matrices."""
    def call(R, cnt, L, C, wa, wb, allow_empty, a, i):  # noqa: ANN001, ANN202, ARG001
        if cnt[a] == 0:
            return (-1, -1)
        return _exchange(R, cnt, L, C, wa, wb, np.empty(2 * R.shape[1], dtype=np.int64), a, i)

    def moves(routes, a, i, allow_empty):  # noqa: ANN001, ANN202
        return _exchanges(routes, a, i, allow_empty) if routes[a] else iter(())
    _check_kernel(kind, call, moves, 5)


@pytest.mark.parametrize("kind", KINDS)
def test_two_opt_star_deltas_and_completeness(kind: str) -> None:
    """2-opt* (tail exchange, both orientations, so heads and tails flown backwards):
    predicted lengths exact, and no improving tail exchange missed, on asymmetric matrices."""
    def call(R, cnt, L, C, wa, wb, allow_empty, a, i):  # noqa: ANN001, ANN202, ARG001
        Q, N = R.shape
        return _two_opt_star(R, cnt, L, C, wa, wb, allow_empty,
                             np.empty(2 * N, dtype=np.int64), np.empty((Q, N + 1)),
                             np.empty((Q, N + 1)))

    def moves(routes, a, i, allow_empty):  # noqa: ANN001, ANN202, ARG001
        return _tail_exchanges(routes, allow_empty)
    _check_kernel(kind, call, moves, 6)


# ---------------------------------------------------------------- split and GA-RF


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("objective", ["makespan", "total"])
@pytest.mark.parametrize("allow_empty", [False, True])
def test_split_is_optimal_on_asymmetric_costs(kind: str, objective: str,
                                              allow_empty: bool) -> None:
    """The split DP equals the best of all cuts of the giant tour (brute force) for the
    makespan and the total on asymmetric matrices (1e-9), with exact route lengths."""
    wa, wb = (1.0, 0.0) if objective == "makespan" else (0.0, 1.0)
    rng = np.random.default_rng(7)
    for _ in range(15):
        n = int(rng.integers(3, 8))
        Q = int(rng.integers(1, 4))
        C = random_cost(rng, n, kind)
        giant = (rng.permutation(n) + 1).astype(np.int64)
        R = np.zeros((Q, n), dtype=np.int64)
        cnt = np.zeros(Q, dtype=np.int64)
        L = np.zeros(Q)
        split(giant, C, Q, wa, wb, allow_empty, R, cnt, L)
        cuts = (itertools.combinations_with_replacement(range(n + 1), Q - 1) if allow_empty
                else itertools.combinations(range(1, n), Q - 1))
        best = math.inf
        for c in cuts:
            bounds = [0, *c, n]
            lengths = [tour(C, giant[s:e]) for s, e in itertools.pairwise(bounds)]
            best = min(best, wa * max(lengths) + wb * sum(lengths))
        assert wa * L.max() + wb * L.sum() == pytest.approx(best, abs=TOL)
        for q in range(Q):
            assert L[q] == pytest.approx(tour(C, R[q, :cnt[q]]), abs=TOL)
        assert allow_empty or cnt.min() > 0


def exhaustive(C: np.ndarray, Q: int, objective: str) -> float:
    """Optimal makespan (or total) over every allocation with all UAVs flying and every
    visiting order of every route (best order per target set by enumeration)."""
    n = C.shape[0] - 1
    best_order: dict[frozenset[int], float] = {}

    def route_best(s: frozenset[int]) -> float:
        if s not in best_order:
            best_order[s] = min(tour(C, p) for p in itertools.permutations(sorted(s)))
        return best_order[s]

    best = math.inf
    for assign in itertools.product(range(Q), repeat=n):
        if len(set(assign)) < Q:
            continue
        costs = [route_best(frozenset(i + 1 for i in range(n) if assign[i] == q))
                 for q in range(Q)]
        best = min(best, max(costs) if objective == "makespan" else sum(costs))
    return best


def _mission(seed: int, n: int, q: int) -> Mission:
    return random_mission(seed, n, q)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed,n,q", [(1, 5, 2), (2, 6, 2), (3, 6, 3), (4, 7, 2), (5, 7, 3)])
def test_garf_reaches_the_exhaustive_optimum(kind: str, seed: int, n: int, q: int) -> None:
    """GA-RF on an asymmetric cost reaches the exhaustive optimal makespan (all allocations,
    all orders) to 1e-9, and reports lengths equal to route_costs of its routes."""
    rng = np.random.default_rng(100 + seed)
    C = random_cost(rng, n, kind)
    m = _mission(seed, n, q)
    r = solve(m, TINY, seed=seed, cost=C)
    assert r.makespan_length == pytest.approx(exhaustive(C, q, "makespan"), abs=TOL)
    costs = route_costs(C, r.routes)
    assert r.makespan_length == pytest.approx(costs.max(), abs=TOL)
    assert r.total_length == pytest.approx(costs.sum(), abs=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_garf_total_objective_reaches_the_optimum(kind: str) -> None:
    """With objective 'total' GA-RF reaches the exhaustive minimal total cost (1e-9)."""
    rng = np.random.default_rng(9)
    C = random_cost(rng, 7, kind)
    cfg = GARFConfig(population=10, offspring=10, generations=15, objective="total",
                     repulsion_weight=0.0)
    r = solve(_mission(9, 7, 2), cfg, seed=0, cost=C)
    assert r.total_length == pytest.approx(exhaustive(C, 2, "total"), abs=TOL)


def test_cost_matrix_of_distances_is_the_default_search() -> None:
    """Passing the distance matrix as cost gives exactly the default run (routes, history)."""
    m = random_mission(8, 20, 3)
    a = solve(m, GARFConfig(generations=5), seed=2)
    b = solve(m, GARFConfig(generations=5), seed=2, cost=m.distance_matrix())
    assert a.routes == b.routes
    np.testing.assert_array_equal(a.history, b.history)


def test_asymmetric_cost_changes_the_plan_and_beats_the_blind_plan() -> None:
    """In a strong wind the plan made on the flight times is never slower (in those times)
    than the still-air plan, and strictly faster on this 20-target mission."""
    m = random_mission(21, 20, 3)
    C = wind_times(m.points, m.v_max, np.array([9.0, 3.0]))
    blind = solve(m, GARFConfig(generations=20), seed=0)
    aware = solve(m, GARFConfig(generations=20), seed=0, cost=C)
    assert aware.makespan_length < route_costs(C, blind.routes).max() - 1e-9


def test_improve_plans_and_sweep_baseline_use_the_cost() -> None:
    """improve_plans' fitness is the objective on the cost matrix (no repulsion), and the
    sweep baseline's routes are costed on it (both checked against route_costs)."""
    m = random_mission(22, 12, 3)
    C = random_cost(np.random.default_rng(22), 12, "wind")
    start = sweep_baseline(m, cost=C)
    cfg = GARFConfig(population=4, offspring=4, generations=3, repulsion_weight=0.0)
    out = improve_plans(m, [start], cfg, seed=0, cost=C)
    routes, fit = out[0]
    assert fit == pytest.approx(route_costs(C, routes).max(), abs=TOL)
    assert fit <= route_costs(C, start).max() + TOL


# ---------------------------------------------------------------- penalty, helpers, errors


def test_timed_penalty_matches_straight_line_timing() -> None:
    """Leg times dist / v_max give the straight-line penalty and separation; doubled leg
    times give the penalty at v_max / 2 (both to 1e-9 relative)."""
    m = random_mission(3, 16, 4, area=(150.0, 150.0), d_min=30.0, d0=40.0)
    rng = np.random.default_rng(0)
    D = m.distance_matrix()
    dt = min(1.0, m.d_min / (2 * m.v_max))
    seen = 0
    for _ in range(5):
        giant = (rng.permutation(16) + 1).astype(np.int64)
        R = np.zeros((4, 16), dtype=np.int64)
        cnt = np.zeros(4, dtype=np.int64)
        split(giant, D, 4, 1.0, 0.0, False, R, cnt, np.zeros(4))
        for scale in (1.0, 2.0):
            ref = separation_penalty(R, cnt, m.points, m.v_max / scale, m.d_min, m.d0, dt)
            got = timed_separation_penalty(R, cnt, m.points, scale * D / m.v_max, m.v_max,
                                           m.d_min, m.d0, dt)
            assert got == pytest.approx(ref, rel=1e-9)
            seen += ref[0] > 0
    assert seen > 0  # some plans do intrude, so the penalty values are compared, not zeros


def test_leg_times_reach_the_reported_separation() -> None:
    """With leg_times GA-RF reports the minimum separation of the timed kernel on its plan."""
    m = random_mission(2, 24, 5, area=(260.0, 260.0), d_min=35.0, d0=45.0)
    T = wind_times(m.points, m.v_max, np.array([6.0, -2.0]))
    r = solve(m, GARFConfig(generations=4), seed=0, cost=T, leg_times=T)
    from hgm.sim.expert.repulsion_penalty import plan_penalty
    pen, sep = plan_penalty(m, r.routes, leg_times=T)
    assert r.min_separation == pytest.approx(sep, rel=1e-12)
    assert r.penalty == pytest.approx(pen, rel=1e-12)


def test_route_costs_sum_the_legs_in_flight_order() -> None:
    """route_costs equals the leg-by-leg sum on an asymmetric matrix and route_lengths on
    the distance matrix (1e-9)."""
    rng = np.random.default_rng(5)
    C = random_cost(rng, 9, "uniform")
    routes = [[3, 0, 8], [], [1, 2, 4, 5, 6, 7]]
    got = route_costs(C, routes)
    assert got == pytest.approx([tour(C, np.array(r) + 1) if r else 0.0 for r in routes],
                                abs=TOL)
    m = random_mission(5, 9, 3)
    assert route_costs(m.distance_matrix(), routes) == pytest.approx(
        route_lengths(m, routes), rel=1e-9)
    with pytest.raises(InputError):
        route_costs(C, [[9]])


def _bad_matrices(n: int) -> list[object]:
    good = np.ones((n + 1, n + 1))
    np.fill_diagonal(good, 0.0)
    nan, neg, diag = good.copy(), good.copy(), good.copy()
    nan[1, 2] = np.nan
    neg[2, 1] = -1.0
    diag[1, 1] = 3.0
    return [np.ones((n, n)), nan, neg, diag, [["a"] * (n + 1)] * (n + 1), np.ones(n + 1)]


@pytest.mark.parametrize("which", ["cost", "leg_times"])
def test_bad_matrices_rejected(which: str) -> None:
    """A cost or leg-time matrix of the wrong shape, NaN, negative, with a non-zero
    diagonal or not numeric raises a one-line InputError; so do infinite leg times."""
    m = random_mission(0, 5, 2)
    bads = _bad_matrices(5)
    if which == "leg_times":
        inf = np.ones((6, 6)) - np.eye(6)
        inf[3, 4] = np.inf
        bads.append(inf)
    for bad in bads:
        with pytest.raises(InputError) as exc:
            solve(m, TINY, seed=0, **{which: bad})
        assert "\n" not in str(exc.value)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unflyable_legs_are_avoided_when_possible(seed: int) -> None:
    """With some +inf legs GA-RF still reaches the exhaustive optimum over plans that fly
    none of them (1e-9), and reports finite lengths."""
    rng = np.random.default_rng(300 + seed)
    C = random_cost(rng, 6, "wind")
    off = ~np.eye(7, dtype=bool)
    C[off & (rng.random((7, 7)) < 0.25)] = np.inf
    r = solve(_mission(seed, 6, 2), TINY, seed=seed, cost=C)
    best = exhaustive(C, 2, "makespan")
    assert np.isfinite(best)
    assert r.makespan_length == pytest.approx(best, abs=TOL)


def test_a_target_that_cannot_be_reached_gives_infinite_lengths() -> None:
    """If every leg into one target is +inf, the plan still visits every target once and
    reports infinite makespan and total (no silent finite stand-in)."""
    C = random_cost(np.random.default_rng(8), 5, "uniform")
    C[:, 3] = np.inf
    C[3, 3] = 0.0
    r = solve(_mission(8, 5, 2), TINY, seed=0, cost=C)
    assert sorted(i for q in r.routes for i in q) == list(range(5))
    assert math.isinf(r.makespan_length) and math.isinf(r.total_length)
