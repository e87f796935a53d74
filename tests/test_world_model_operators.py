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
    """E KL(theta || p) = KL(mean || p) + I(a) agrees with 200k Monte Carlo draws (2%)."""
    a = np.array([0.7, 2.0, 5.0, 1.3])
    p = np.array([0.1, 0.2, 0.3, 0.4])
    th = rng.dirichlet(a, size=200_000)
    mc = np.mean(np.sum(th * (np.log(th) - np.log(p)), axis=1))
    assert float(dirichlet.expected_kl(a, p)) == pytest.approx(mc, rel=0.02)


def test_mutual_information_matches_monte_carlo(rng):
    """I(a) = H(mean) - E H(theta) agrees with Monte Carlo (2%) and is ~ (K-1)/(2 a0) for large a0."""
    a = np.array([0.5, 1.5, 3.0])
    th = rng.dirichlet(a, size=200_000)
    m = a / a.sum()
    mc = -np.sum(m * np.log(m)) + np.mean(np.sum(th * np.log(th), axis=1))
    assert float(dirichlet.mutual_information(a)) == pytest.approx(mc, rel=0.02)
    big = np.array([300.0, 500.0, 200.0])
    assert float(dirichlet.mutual_information(big)) == pytest.approx(2 / (2 * 1000.0), rel=0.05)


def test_expected_entropy_matches_monte_carlo(rng):
    """E H(theta) = digamma(a0 + 1) - sum_k m_k digamma(a_k + 1) agrees with Monte Carlo (1%)."""
    a = np.array([1.2, 3.0, 0.8, 4.0])
    th = rng.dirichlet(a, size=200_000)
    mc = np.mean(-np.sum(th * np.log(th), axis=1))
    assert float(dirichlet.expected_entropy(a)) == pytest.approx(mc, rel=0.01)


def test_information_non_negative_and_falls_with_counts(rng):
    """I >= 0 for random rows and strictly decreases as counts are added in proportion."""
    for _ in range(50):
        a = rng.gamma(0.5, 2.0, size=6) + 1e-3
        assert float(dirichlet.mutual_information(a)) >= 0.0
    base = np.array([1.0, 2.0, 3.0, 4.0])
    vals = [float(dirichlet.mutual_information(base * s)) for s in (1, 10, 100, 1000)]
    assert all(x > y for x, y in zip(vals, vals[1:], strict=False))


def test_non_positive_concentration_is_an_input_error():
    """A zero concentration has no Dirichlet: one-line InputError."""
    with pytest.raises(InputError, match="positive"):
        dirichlet.mutual_information(np.array([[1.0, 0.0]]))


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
