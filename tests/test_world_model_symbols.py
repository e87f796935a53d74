"""Symbolizer: route/mission symbols on hand-made cases and the invariances they claim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgm.letters import city_letters, geometry
from hgm.symbolizer import (
    Symbolizer,
    SymbolizerConfig,
    mission_features,
    route_symbols,
    subset_span,
)


def _sym(config: SymbolizerConfig | None = None) -> Symbolizer:
    c = config or SymbolizerConfig()
    return Symbolizer(c, np.linspace(0.8, 1.2, c.share_bins - 1),
                      np.linspace(0.6, 1.0, c.span_bins - 1),
                      np.linspace(0.9, 1.1, c.radial_bins - 1),
                      np.zeros(4), np.ones(4), np.arange(c.k_motion * 4.0).reshape(-1, 4))


def _geom(depot, targets, q):
    t = np.asarray(targets, float)[None]
    return geometry(np.asarray(depot, float)[None], t, np.ones(t.shape[:2], bool),
                    np.array([q]), 20.0, 1.0, 50.0)


def test_route_symbols_hand_made_example():
    """Depot (0,0), targets (10,0),(20,0),(20,10) visited in order: ahead/out, ahead/out, left/out."""
    c = SymbolizerConfig()
    t = np.array([[[10.0, 0.0], [20.0, 0.0], [20.0, 10.0]]])
    sym, rem = route_symbols(np.zeros((1, 2)), t, np.array([[0, 1, 2]]), c.turn_edges, c.rank_bins)
    assert sym.tolist() == [[(0 * 5 + 2) * 2 + 1, (0 * 5 + 2) * 2 + 1, (0 * 5 + 4) * 2 + 1]]
    assert rem.tolist() == [[3, 2, 1]]
    # visiting the far city first: rank 1 among the remaining, then back inward (radial 0)
    sym, _ = route_symbols(np.zeros((1, 2)), t, np.array([[1, 0, 2]]), c.turn_edges, c.rank_bins)
    assert sym[0, 0] == (1 * 5 + 2) * 2 + 1
    assert sym[0, 1] % 2 == 0 and sym[0, 1] // 10 == 0  # inward, nearest


def test_subset_span_wraps_around():
    """The span is the smallest covering arc, also across the -pi/pi cut; 0 for one city."""
    ang = np.array([[0.1, 0.3, 0.2], [-3.1, 3.1, 0.0]])
    mem = np.array([[True, True, True], [True, True, False]])
    np.testing.assert_allclose(subset_span(ang, mem), [0.2, 2 * math.pi - 6.2], atol=1e-9)
    assert subset_span(np.array([1.0, 2.0]), np.array([True, False])) == 0.0
    assert np.isnan(subset_span(np.array([1.0, 2.0]), np.array([False, False])))


def _random_case(seed: int, n: int = 14, q: int = 3):
    rng = np.random.default_rng(seed)
    depot = rng.uniform(300, 700, 2)
    targets = rng.uniform(0, 1000, (n, 2))
    perm = rng.permutation(n)
    cuts = np.sort(rng.choice(np.arange(1, n), q - 1, replace=False))
    routes = [list(map(int, r)) for r in np.split(perm, cuts)]
    return depot, targets, routes


def _events(sym: Symbolizer, depot, targets, routes):
    g = _geom(depot, targets, len(routes))
    n = len(targets)
    assign = np.full((1, n), -1)
    for q, r in enumerate(routes):
        assign[0, r] = q
    f, empty = mission_features(g, np.array([0]), assign, len(routes))
    words = sym.mission_words(f, empty)[0]
    width = max(len(r) for r in routes)
    orders = np.full((len(routes), width), -1)
    for q, r in enumerate(routes):
        orders[q, : len(r)] = r
    ctx, s, ok = sym.route_events(g, np.zeros(len(routes), int), orders)
    return g, words, ctx, s, ok, f


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_encoding_invariant_to_relabelling_targets_and_uavs(seed):
    """Permuting target indices (and the UAV order) leaves mission words and route events unchanged."""
    sym = _sym()
    depot, targets, routes = _random_case(seed)
    _, w0, c0, s0, _, _ = _events(sym, depot, targets, routes)
    rng = np.random.default_rng(100 + seed)
    perm = rng.permutation(len(targets))  # new index of old target i is inv[i]
    inv = np.argsort(perm)
    routes2 = [[int(inv[i]) for i in r] for r in routes][::-1]
    _, w1, c1, s1, _, _ = _events(sym, depot, targets[perm], routes2)
    assert sorted(w0.tolist()) == sorted(w1.tolist())
    np.testing.assert_array_equal(c0[::-1], c1)
    np.testing.assert_array_equal(s0[::-1], s1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_encoding_invariant_to_rotation_translation_scaling(seed):
    """Rotating, translating and scaling the whole mission leaves every symbol and letter unchanged."""
    sym = _sym()
    c = sym.config
    depot, targets, routes = _random_case(seed)
    g0, w0, c0, s0, _, f0 = _events(sym, depot, targets, routes)
    th, scale, shift = 0.7 + seed, 2.5, np.array([1234.0, -77.0])
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    t2 = (targets - depot) @ rot.T * scale + depot + shift
    g1, w1, c1, s1, _, f1 = _events(sym, depot + shift, t2, routes)
    np.testing.assert_allclose(f0, f1, atol=1e-9)
    np.testing.assert_array_equal(w0, w1)
    np.testing.assert_array_equal(c0, c1)
    np.testing.assert_array_equal(s0, s1)
    np.testing.assert_array_equal(city_letters(g0, c.n_sectors, c.ring_edges),
                                  city_letters(g1, c.n_sectors, c.ring_edges))


def test_incremental_route_construction_matches_batch_encoding():
    """route_start / next_symbols / route_advance reproduce route_events step by step."""
    sym = _sym()
    depot, targets, routes = _random_case(5, n=12, q=2)
    g, _, ctx, s, ok, _ = _events(sym, depot, targets, routes)
    width = ctx.shape[1]
    for q, r in enumerate(routes):
        member = np.zeros((1, len(targets)), bool)
        member[0, r] = True
        st = sym.route_start(g, member)
        for i, city in enumerate(r):
            nxt = sym.next_symbols(g, st)
            assert (nxt[0] >= 0).sum() == len(r) - i
            assert sym.route_context_of(st)[0] == ctx[q, i]
            assert nxt[0, city] == s[q, i]
            st = sym.route_advance(g, st, np.array([city]), nxt[:, city])
        assert not ok[q, len(r):width].any()


def test_empty_subset_is_the_empty_word():
    """A UAV without targets emits the EMPTY mission word (last index)."""
    sym = _sym()
    g = _geom([0, 0], [[10, 0], [0, 10], [-10, 0]], 3)
    f, empty = mission_features(g, np.array([0]), np.array([[0, 0, 1]]), 3)
    words = sym.mission_words(f, empty)
    assert words[0, 2] == sym.config.k_mission - 1 and empty[0, 2]
    assert f[0, 0, 0] == pytest.approx(2.0)  # two of three targets with Q = 3: share 2


def test_config_rejects_bad_values():
    """SymbolizerConfig validates sizes and edges with a one-line InputError."""
    from hgm.errors import InputError

    with pytest.raises(InputError, match="share_bins"):
        SymbolizerConfig(share_bins=0)
    with pytest.raises(InputError, match="turn_edges"):
        SymbolizerConfig(turn_edges=(1.0, 0.5))
