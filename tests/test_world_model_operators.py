"""World model closed forms (hgm.operators, hgm.generative) against Monte Carlo and numpyro."""

from __future__ import annotations

import numpy as np
import pytest

from hgm import operators as ops


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def _mc(a: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.dirichlet(a, size=n)


def test_expected_kl_from_dirichlet_matches_monte_carlo(rng):
    """E KL(theta || p) = KL(mean || p) + I(a) agrees with 200k Monte Carlo draws (2%)."""
    a = np.array([0.7, 2.0, 5.0, 1.3])
    p = np.array([0.1, 0.2, 0.3, 0.4])
    th = _mc(a, 200_000, rng)
    mc = np.mean(np.sum(th * (np.log(th) - np.log(p)), axis=1))
    assert float(ops.expected_kl_from_dirichlet(a, p)) == pytest.approx(mc, rel=0.02)


def test_mutual_information_matches_monte_carlo(rng):
    """I(a) = H(mean) - E H(theta) agrees with Monte Carlo (2%) and is ~ (K-1)/(2 a0) for large a0."""
    a = np.array([0.5, 1.5, 3.0])
    th = _mc(a, 200_000, rng)
    m = a / a.sum()
    mc = -np.sum(m * np.log(m)) + np.mean(np.sum(th * np.log(th), axis=1))
    assert float(ops.mutual_information(a)) == pytest.approx(mc, rel=0.02)
    big = np.array([300.0, 500.0, 200.0])
    assert float(ops.mutual_information(big)) == pytest.approx(2 / (2 * 1000.0), rel=0.05)


def test_expected_kl_to_dirichlet_and_expected_log_match_monte_carlo(rng):
    """E KL(q || theta) and E log theta_k = digamma(a_k) - digamma(a0) match Monte Carlo (1%)."""
    a = np.array([1.2, 3.0, 0.8, 4.0])
    q = np.array([0.25, 0.25, 0.4, 0.1])
    th = _mc(a, 200_000, rng)
    mc = np.mean(np.sum(q * (np.log(q) - np.log(th)), axis=1))
    assert float(ops.expected_kl_to_dirichlet(q, a)) == pytest.approx(mc, rel=0.01)
    np.testing.assert_allclose(np.asarray(ops.expected_log_prob(a)), np.log(th).mean(0), rtol=0.01)


def test_kl_dirichlet_matches_monte_carlo(rng):
    """KL(Dir(a) || Dir(b)) agrees with a Monte Carlo log-density ratio (3%)."""
    from scipy.stats import dirichlet

    a = np.array([2.0, 3.0, 1.5])
    b = np.array([1.0, 1.0, 1.0])
    th = _mc(a, 100_000, rng)
    mc = np.mean(dirichlet.logpdf(th.T, a) - dirichlet.logpdf(th.T, b))
    assert float(ops.kl_dirichlet(a, b)) == pytest.approx(mc, rel=0.03)


def test_information_non_negative_and_falls_with_counts(rng):
    """I >= 0 for random rows and strictly decreases as counts are added in proportion."""
    for _ in range(50):
        a = rng.gamma(0.5, 2.0, size=6) + 1e-3
        assert float(ops.mutual_information(a)) >= 0.0
    base = np.array([1.0, 2.0, 3.0, 4.0])
    vals = [float(ops.mutual_information(base * s)) for s in (1, 10, 100, 1000)]
    assert all(x > y for x, y in zip(vals, vals[1:], strict=False))


def test_score_switches_sign_of_information():
    """score(risk, I, lam) is risk + lam * I: +1 abnormality, -1 free energy, 0 plug-in."""
    assert float(ops.score(2.0, 0.5, 1)) == 2.5
    assert float(ops.score(2.0, 0.5, -1)) == 1.5
    assert float(ops.score(2.0, 0.5, 0)) == 2.0


def test_dirichlet_multinomial_loglik_matches_numpyro(rng):
    """Our DM log-likelihood equals numpyro's DirichletMultinomial up to the constant coefficient."""
    import numpyro.distributions as dist

    counts = rng.integers(0, 6, size=(7, 4)).astype(float)
    counts[counts.sum(1) == 0, 0] = 1

    def ref(a: np.ndarray) -> float:
        return float(sum(dist.DirichletMultinomial(a, total_count=r.sum()).log_prob(r)
                         for r in counts))

    a1, a2 = np.array([0.5, 1.0, 2.0, 0.7]), np.array([3.0, 1.0, 0.2, 5.0])
    d_ours = float(ops.dirichlet_multinomial_loglik(counts, a1) -
                   ops.dirichlet_multinomial_loglik(counts, a2))
    assert d_ours == pytest.approx(ref(a1) - ref(a2), rel=1e-4, abs=1e-3)


def test_sufficient_statistics_likelihood_equals_dense(rng):
    """The grouped sufficient-statistics likelihood equals the dense per-row sum (float64)."""
    import jax

    from hgm.generative import level_stats, stats_loglik

    counts = rng.poisson(1.0, size=(12, 5)).astype(float)
    group = np.arange(12) % 3
    st = level_stats(counts, group)
    alpha = 3.7
    a = alpha * st.base[group]
    with jax.enable_x64(True):
        dense = sum(float(ops.dirichlet_multinomial_loglik(counts[i:i + 1], a[i]))
                    for i in range(12) if counts[i].sum() > 0)
        ours = float(stats_loglik(st, alpha))
    assert ours == pytest.approx(dense, rel=1e-9)


def test_count_matrix_counts_events():
    """count_matrix tallies (context, symbol) pairs into a (C, K) tensor."""
    n = ops.count_matrix(np.array([0, 0, 2, 2, 2]), np.array([1, 1, 0, 3, 3]), 3, 4)
    expected = np.zeros((3, 4))
    expected[0, 1] = 2
    expected[2, 0] = 1
    expected[2, 3] = 2
    np.testing.assert_array_equal(n, expected)
