"""GA-RF expert: validity, optimality on brute-forceable missions, determinism,
repulsion penalty, configuration checks."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from experiment_scripts import load_script
from hypothesis import given, settings
from hypothesis import strategies as st

from hgm.errors import InputError
from hgm.sim.expert.construction import split, sweep_baseline
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.expert.localsearch import local_search
from hgm.sim.expert.repulsion_penalty import separation_penalty
from hgm.sim.metrics import plan_metrics, route_lengths
from hgm.sim.mission import random_mission

FAST = GARFConfig(population=6, offspring=6, generations=4, sweep_starts=2)


def _tsp_lengths(D: np.ndarray) -> np.ndarray:
    """Held-Karp: optimal closed tour length from the depot through every subset of targets."""
    n = D.shape[0] - 1
    full = 1 << n
    dp = np.full((full, n), np.inf)
    for j in range(n):
        dp[1 << j, j] = D[0, j + 1]
    for mask in range(full):
        for j in range(n):
            if not mask >> j & 1 or not np.isfinite(dp[mask, j]):
                continue
            for k in range(n):
                if mask >> k & 1:
                    continue
                m2 = mask | 1 << k
                v = dp[mask, j] + D[j + 1, k + 1]
                if v < dp[m2, k]:
                    dp[m2, k] = v
    out = np.zeros(full)
    for mask in range(1, full):
        out[mask] = min(dp[mask, j] + D[j + 1, 0] for j in range(n) if mask >> j & 1)
    return out


def _brute_force(mission, objective: str) -> float:  # noqa: ANN001
    """Optimal makespan (or total) over every allocation with all UAVs flying."""
    D = mission.distance_matrix()
    tsp = _tsp_lengths(D)
    n, q = mission.n_targets, mission.uavs
    best = math.inf
    for assign in itertools.product(range(q), repeat=n):
        if len(set(assign)) < q:
            continue
        masks = [0] * q
        for i, a in enumerate(assign):
            masks[a] |= 1 << i
        lengths = [tsp[m] for m in masks]
        best = min(best, max(lengths) if objective == "makespan" else sum(lengths))
    return best


def _check_plan(mission, routes, all_fly: bool = True) -> None:  # noqa: ANN001
    assert len(routes) == mission.uavs
    flat = sorted(i for r in routes for i in r)
    assert flat == list(range(mission.n_targets))
    if all_fly:
        assert all(len(r) > 0 for r in routes)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 14), q=st.integers(1, 4),
       objective=st.sampled_from(["makespan", "total", "mixed"]), idle=st.booleans())
def test_every_target_visited_once_by_one_uav(seed: int, n: int, q: int, objective: str,
                                              idle: bool) -> None:
    """Any mission: Q routes, each target exactly once, every UAV flies unless idle is allowed,
    and the reported lengths equal a recomputation (1e-9 relative)."""
    q = min(q, n)
    m = random_mission(seed, n, q)
    cfg = GARFConfig(population=4, offspring=4, generations=2, sweep_starts=2,
                     objective=objective, use_all_uavs=not idle)
    r = solve(m, cfg, seed=seed)
    _check_plan(m, r.routes, all_fly=not idle)
    lengths = route_lengths(m, r.routes)
    assert r.makespan_length == pytest.approx(lengths.max(), rel=1e-9)
    assert r.total_length == pytest.approx(lengths.sum(), rel=1e-9)


@pytest.mark.parametrize("seed,n,q", [(1, 7, 2), (2, 8, 3), (3, 7, 3)])
def test_makespan_optimal_on_small_missions(seed: int, n: int, q: int) -> None:
    """GA-RF finds the brute-force optimal makespan (Held-Karp per allocation) to 1e-9."""
    m = random_mission(seed, n, q)
    r = solve(m, FAST, seed=0)
    assert r.makespan_length == pytest.approx(_brute_force(m, "makespan"), rel=1e-9)


def test_total_objective_optimal_on_small_mission() -> None:
    """With objective 'total' GA-RF finds the brute-force minimal total distance to 1e-9."""
    m = random_mission(4, 8, 2)
    r = solve(m, GARFConfig(population=6, offspring=6, generations=4, objective="total"))
    assert r.total_length == pytest.approx(_brute_force(m, "total"), rel=1e-9)


def test_split_is_optimal_for_makespan() -> None:
    """The split DP equals the best of all cut positions of a giant tour (brute force)."""
    m = random_mission(5, 9, 3)
    D = m.distance_matrix()
    giant = np.random.default_rng(0).permutation(9).astype(np.int64) + 1
    R = np.zeros((3, 9), dtype=np.int64)
    cnt = np.zeros(3, dtype=np.int64)
    L = np.zeros(3)
    split(giant, D, 3, 1.0, 0.0, False, R, cnt, L)
    best = math.inf
    for a, b in itertools.combinations(range(1, 9), 2):
        parts = [giant[:a], giant[a:b], giant[b:]]
        best = min(best, max(route_lengths(m, [list(p - 1) for p in parts])))
    assert L.max() == pytest.approx(best, rel=1e-12)
    assert sorted(np.concatenate([R[q, :cnt[q]] for q in range(3)])) == list(range(1, 10))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_local_search_keeps_targets_and_never_worsens(seed: int) -> None:
    """Local search from a random split: same target set, makespan not larger, lengths exact."""
    m = random_mission(seed, 25, 4)
    D = m.distance_matrix()
    giant = np.random.default_rng(seed).permutation(25).astype(np.int64) + 1
    R = np.zeros((4, 25), dtype=np.int64)
    cnt = np.zeros(4, dtype=np.int64)
    L = np.zeros(4)
    split(giant, D, 4, 1.0, 0.0, False, R, cnt, L)
    before = L.max()
    local_search(R, cnt, L, D, 1.0, 0.0, False)
    routes = [list(R[q, :cnt[q]] - 1) for q in range(4)]
    _check_plan(m, routes)
    assert L.max() <= before + 1e-9
    np.testing.assert_allclose(L, route_lengths(m, routes), rtol=1e-9)


def test_beats_sweep_baseline() -> None:
    """On a 40-target, 4-UAV mission GA-RF's makespan is at least 3 % below the sweep baseline."""
    m = random_mission(11, 40, 4)
    r = solve(m, GARFConfig(generations=20), seed=0)
    base = route_lengths(m, sweep_baseline(m)).max()
    assert r.makespan_length < 0.97 * base


def test_same_seed_same_result() -> None:
    """Without a time limit two runs with one seed give identical routes and history."""
    m = random_mission(8, 20, 3)
    a = solve(m, GARFConfig(generations=6), seed=5)
    b = solve(m, GARFConfig(generations=6), seed=5)
    assert a.routes == b.routes
    np.testing.assert_array_equal(a.history, b.history)


def test_history_is_monotone_and_callback_sees_it() -> None:
    """The best cost never increases; the callback receives every generation's best."""
    m = random_mission(9, 30, 3)
    seen: list[tuple[int, float]] = []
    r = solve(m, GARFConfig(generations=8), seed=1, callback=lambda g, c: seen.append((g, c)))
    assert np.all(np.diff(r.history) <= 1e-9)
    assert [g for g, _ in seen] == list(range(1, 9)) and r.generations == 8
    assert [c for _, c in seen] == pytest.approx(list(r.history[1:]))
    assert r.cost == pytest.approx(r.history[-1])


def test_time_limit_stops_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a fake clock that jumps past the 0.3 s limit after generation 5, a run on a
    huge budget stops after exactly 5 generations and reports the fake clock's time."""
    import types

    from hgm.sim.expert import garf

    now = [100.0]
    monkeypatch.setattr(garf, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))

    def tick(generation: int, cost: float) -> None:
        if generation == 5:
            now[0] += 1.0

    m = random_mission(10, 30, 3)
    r = solve(m, GARFConfig(generations=10**6, time_limit=0.3), seed=0, callback=tick)
    assert r.generations == 5 and len(r.history) == 6
    assert r.seconds == pytest.approx(1.0, abs=1e-12)
    _check_plan(m, r.routes)


def test_penalty_agrees_with_plan_metrics() -> None:
    """The penalty kernel's minimum separation equals plan_metrics' min_separation (1e-9), and
    the penalty is positive exactly when that separation is below d_min."""
    m = random_mission(3, 16, 4, area=(150.0, 150.0), d_min=30.0, d0=40.0)
    rng = np.random.default_rng(0)
    D = m.distance_matrix()
    for _ in range(5):
        giant = rng.permutation(16).astype(np.int64) + 1
        R = np.zeros((4, 16), dtype=np.int64)
        cnt = np.zeros(4, dtype=np.int64)
        split(giant, D, 4, 1.0, 0.0, False, R, cnt, np.zeros(4))
        routes = [list(R[q, :cnt[q]] - 1) for q in range(4)]
        dt = min(1.0, m.d_min / (2 * m.v_max))
        pen, sep = separation_penalty(R, cnt, m.points, m.v_max, m.d_min, m.d0, dt)
        ref = plan_metrics(m, routes)["min_separation"]
        assert sep == pytest.approx(ref, rel=1e-9)
        assert (pen > 0) == (ref < m.d_min)


def test_repulsion_weight_lowers_the_penalty() -> None:
    """In a crowded mission the repulsion term cuts the separation penalty of the plan,
    and the plan's min_separation from plan_metrics is the one GA-RF reports."""
    m = random_mission(2, 24, 5, area=(260.0, 260.0), d_min=35.0, d0=45.0)
    free = solve(m, GARFConfig(generations=10, repulsion_weight=0.0), seed=0)
    safe = solve(m, GARFConfig(generations=10, repulsion_weight=1000.0), seed=0)
    assert free.penalty > 0
    assert safe.penalty < 0.5 * free.penalty
    assert plan_metrics(m, safe.routes)["min_separation"] == pytest.approx(safe.min_separation)


def test_objectives_trade_off() -> None:
    """The makespan objective gives the shorter longest tour, the total objective the
    shorter total; 'mixed' lies between them in both."""
    m = random_mission(12, 30, 4)
    cfg = GARFConfig(generations=10)
    ms = solve(m, cfg, seed=0)
    tot = solve(m, GARFConfig(generations=10, objective="total"), seed=0)
    mix = solve(m, GARFConfig(generations=10, objective="mixed", mix_weight=0.5), seed=0)
    assert ms.makespan_length <= tot.makespan_length + 1e-9
    assert tot.total_length <= ms.total_length + 1e-9
    assert ms.makespan_length - 1e-9 <= mix.makespan_length <= tot.makespan_length + 1e-9
    assert tot.total_length - 1e-9 <= mix.total_length <= ms.total_length + 1e-9


def test_idle_uavs_shorten_the_total() -> None:
    """Allowing idle UAVs never lengthens the minimal total distance."""
    m = random_mission(13, 20, 4)
    busy = solve(m, GARFConfig(generations=6, objective="total"), seed=0)
    idle = solve(m, GARFConfig(generations=6, objective="total", use_all_uavs=False), seed=0)
    assert idle.total_length <= busy.total_length + 1e-9


def test_demo_preset_is_deterministic() -> None:
    """The demonstration preset has no wall-clock limit and a fixed generation budget."""
    cfg = GARFConfig.demo_default()
    assert cfg.time_limit is None and cfg.generations > 0
    assert cfg.objective == "makespan" and cfg.use_all_uavs


@pytest.mark.parametrize("kw", [
    {"population": 1}, {"population": 2.5}, {"offspring": 0}, {"generations": -1},
    {"time_limit": -1.0}, {"time_limit": 0.0}, {"time_limit": float("nan")},
    {"objective": "fastest"}, {"mix_weight": 1.5}, {"mutation_rate": -0.1},
    {"repulsion_weight": -1.0}, {"repulsion_weight": float("inf")}, {"elite": 30},
    {"stall_generations": 0}, {"use_all_uavs": 1},
])
def test_impossible_parameters_rejected(kw: dict) -> None:
    """Each impossible GA parameter raises InputError with a one-line message."""
    with pytest.raises(InputError) as exc:
        GARFConfig(**kw)
    assert "\n" not in str(exc.value)


def test_bad_seed_and_mission_rejected() -> None:
    """A non-integer seed or a non-Mission raises InputError."""
    m = random_mission(0, 5, 2)
    with pytest.raises(InputError):
        solve(m, FAST, seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(InputError):
        solve({"targets": []}, FAST)  # type: ignore[arg-type]


def test_benchmark_script_smoke(capsys: pytest.CaptureFixture[str]) -> None:
    """experiments/bench_expert.py --quick runs end to end and prints both tables."""
    bench = load_script("bench_expert")
    assert bench.main(["--quick", "--missions", "1", "--ortools-seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "| 0 |" in out and "GA-RF / OR-Tools: completion time" in out
