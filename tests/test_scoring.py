"""Abnormality scoring (paper eq. 4): closed forms against Monte Carlo, lambda, preference."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.dirichlet import kl, mutual_information
from hgm.errors import InputError
from hgm.inference.planning.scoring import Weights, event_tables, level_tables, preference, smooth


def _alpha(seed: int = 0, c: int = 5, k: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.gamma(1.0, 3.0, size=(c, k)) + 0.2


def _samples(alpha: np.ndarray, s: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.dirichlet(a, size=s) for a in alpha], 1)


def _event_tables_mc(samples: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo oracle of :func:`event_tables` from posterior samples (S, C, K): ``risk``
    from the sample mean, ``info`` as ``mean_s KL(theta_s || theta_bar)``."""
    tb = samples.mean(0)
    risk = kl(tb[:, None, :], smooth(np.eye(samples.shape[-1]), eps)[None, :, :])
    return risk, kl(samples, tb[None]).mean(0)


def test_mutual_information_matches_monte_carlo():
    """Closed-form I of Dir(alpha) equals mean_s KL(theta_s || mean) within 3 %."""
    alpha = _alpha()
    theta = _samples(alpha, 40000)
    mc = kl(theta, (alpha / alpha.sum(1, keepdims=True))[None]).mean(0)
    np.testing.assert_allclose(mutual_information(alpha), mc, rtol=0.03)


def test_mutual_information_shrinks_like_k_minus_one_over_two_alpha0():
    """With many counts I ~ (K - 1) / (2 alpha_0) (within 5 % at alpha_0 = 4000)."""
    alpha = np.full((1, 5), 800.0)
    i = mutual_information(alpha)[0]
    assert i == pytest.approx(4 / (2 * 4000.0), rel=0.05)


def test_expected_kl_splits_into_risk_plus_information():
    """mean_s KL(theta_s || p_k) = KL(mean || p_k) + I: closed form vs Monte Carlo (2 %)."""
    alpha = _alpha(3)
    theta = _samples(alpha, 30000)
    risk, info = event_tables(alpha, eps=0.05)
    k = alpha.shape[1]
    p = smooth(np.eye(k), 0.05)  # row j: the action's symbol j, smoothed
    mc = kl(theta[:, :, None, :], p[None, None]).mean(0)  # (C, K)
    np.testing.assert_allclose(risk + info[:, None], mc, rtol=0.02)
    r2, i2 = _event_tables_mc(theta, eps=0.05)
    np.testing.assert_allclose(r2, risk, rtol=0.02)
    np.testing.assert_allclose(i2, info, rtol=0.05)


def test_lambda_penalises_or_seeks_poorly_known_contexts():
    """Same mean, fewer counts: lambda=+1 scores it higher, lambda=-1 lower, 0 equal."""
    alpha = np.array([[2.0, 1.0, 1.0], [200.0, 100.0, 100.0]])
    tab = level_tables(alpha)
    ctx = np.array([[0], [1]])
    sym = np.array([[0], [0]])
    valid = np.ones((2, 1), bool)
    plus = tab.score(ctx, sym, valid, 1.0).abnormality
    zero = tab.score(ctx, sym, valid, 0.0).abnormality
    minus = tab.score(ctx, sym, valid, -1.0).abnormality
    assert zero[0] == pytest.approx(zero[1])
    assert plus[0] > plus[1] and minus[0] < minus[1]


def test_risk_ranks_the_more_probable_symbol_lower():
    """An action emitting the model's likely symbol is less abnormal than a rare one."""
    tab = level_tables(np.array([[50.0, 5.0, 1.0]]))
    s = tab.score(np.zeros((3, 1), int), np.array([[0], [1], [2]]), np.ones((3, 1), bool), 1.0)
    assert s.abnormality[0] < s.abnormality[1] < s.abnormality[2]


def test_preference_prefers_shorter_makespan_then_distance():
    """Preference grows with the longest tour and, at equal makespan, with the total."""
    w = Weights()
    p = preference(np.array([[100.0, 90.0], [120.0, 50.0], [100.0, 60.0]]), 100.0, w)
    assert p[2] < p[0] < p[1]


def test_bad_weights_and_samples_are_input_errors():
    """Invalid weights or concentrations raise one-line InputErrors."""
    with pytest.raises(InputError, match="eps"):
        Weights(eps=0.0)
    with pytest.raises(InputError, match="beta"):
        Weights(beta=-1.0)
    with pytest.raises(InputError, match="positive"):
        mutual_information(np.array([[1.0, 0.0]]))
