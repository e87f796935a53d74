"""Dirichlet closed forms (hgm.dirichlet) and the fit's likelihood (hgm.generative) against
Monte Carlo and numpyro."""

from __future__ import annotations

import numpy as np
import pytest

from hgm import dirichlet
from hgm.errors import InputError


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def test_expected_kl_matches_monte_carlo(rng):
    """Eq. 4's direction: E KL(q || theta), theta ~ Dir(a), in closed form agrees with
    200k Monte Carlo draws (1 %), for a smoothed one-hot q and for a q with a zero."""
    a = np.array([0.7, 2.0, 5.0, 1.3])
    th = rng.dirichlet(a, size=200_000)
    for q in (np.array([0.85, 0.05, 0.05, 0.05]), np.array([0.0, 0.2, 0.3, 0.5])):
        mc = np.mean(dirichlet.kl(q[None], th))
        assert float(dirichlet.expected_kl(q, a)) == pytest.approx(mc, rel=0.01)


def test_expected_log_matches_monte_carlo(rng):
    """E log theta_k = digamma(a_k) - digamma(a0) agrees with Monte Carlo (absolute 0.01)."""
    a = np.array([0.5, 1.5, 3.0])
    th = rng.dirichlet(a, size=200_000)
    np.testing.assert_allclose(dirichlet.expected_log(a), np.log(th).mean(0), atol=0.01)


def test_split_sums_to_the_expected_kl(rng):
    """risk + info of expected_kl_split equals expected_kl (1e-12) and risk is the plug-in
    KL(q || mean), on random rows and words broadcast (C, K) x (K,)."""
    a = rng.gamma(0.8, 2.0, size=(7, 5)) + 1e-2
    q = rng.dirichlet(np.ones(5))
    risk, info = dirichlet.expected_kl_split(q, a)
    np.testing.assert_allclose(risk + info, dirichlet.expected_kl(q, a), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(risk, dirichlet.kl(q[None], dirichlet.mean(a)), rtol=1e-12)


def test_information_non_negative_and_falls_with_counts(rng):
    """info >= 0 for random rows and words, strictly decreases as counts are added in
    proportion, and approaches sum_k q_k (1 / (2 a_k) - 1 / (2 a0)) with many counts (2 %)."""
    for _ in range(50):
        a = rng.gamma(0.5, 2.0, size=6) + 1e-3
        q = rng.dirichlet(np.full(6, 0.5))
        assert float(dirichlet.expected_kl_split(q, a)[1]) >= 0.0
        assert np.all(dirichlet.log_gap(a) > 0.0)
    base = np.array([1.0, 2.0, 3.0, 4.0])
    q = np.array([0.7, 0.1, 0.1, 0.1])
    vals = [float(dirichlet.expected_kl_split(q, base * s)[1]) for s in (1, 10, 100, 1000)]
    assert all(x > y for x, y in zip(vals, vals[1:], strict=False))
    big = base * 1000.0
    approx = float(np.sum(q * (1 / (2 * big) - 1 / (2 * big.sum()))))
    assert vals[-1] == pytest.approx(approx, rel=0.02)


def test_non_positive_concentration_is_an_input_error():
    """A zero concentration has no Dirichlet: one-line InputError."""
    with pytest.raises(InputError, match="positive"):
        dirichlet.expected_kl(np.array([0.5, 0.5]), np.array([[1.0, 0.0]]))


def test_sufficient_statistics_likelihood_matches_numpyro(rng):
    """The fit's grouped sufficient-statistics likelihood equals the sum of numpyro's
    DirichletMultinomial log-probabilities over rows, up to the alpha-free multinomial
    coefficient (compared as a difference between two alphas, float64, 1e-9)."""
    import jax
    import numpyro.distributions as dist

    from hgm.generative import level_stats, stats_loglik

    counts = rng.poisson(1.0, size=(12, 5)).astype(float)
    group = np.arange(12) % 3
    st = level_stats(counts, group)

    def dense(alpha: float) -> float:
        a = alpha * st.base[group]
        return sum(float(dist.DirichletMultinomial(a[i], total_count=counts[i].sum())
                         .log_prob(counts[i])) for i in range(12) if counts[i].sum() > 0)

    with jax.enable_x64(True):
        ours = float(stats_loglik(st, 3.7)) - float(stats_loglik(st, 0.9))
        ref = dense(3.7) - dense(0.9)
    assert ours == pytest.approx(ref, rel=1e-9)


def test_count_matrix_counts_events():
    """count_matrix tallies (context, symbol) pairs into a (C, K) tensor."""
    n = dirichlet.count_matrix(np.array([0, 0, 2, 2, 2]), np.array([1, 1, 0, 3, 3]), 3, 4)
    expected = np.zeros((3, 4))
    expected[0, 1] = 2
    expected[2, 0] = 1
    expected[2, 3] = 2
    np.testing.assert_array_equal(n, expected)
