"""Abnormality scoring (paper eq. 4): closed forms against Monte Carlo, lambda, preference."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.dirichlet import expected_kl_split, kl
from hgm.errors import InputError
from hgm.inference.planning.scoring import Weights, event_tables, level_tables, preference, smooth


def _alpha(seed: int = 0, c: int = 5, k: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.gamma(1.0, 3.0, size=(c, k)) + 0.2


def _samples(alpha: np.ndarray, s: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.dirichlet(a, size=s) for a in alpha], 1)


def _event_kl_mc(samples: np.ndarray, eps: float) -> np.ndarray:
    """Monte Carlo oracle of eq. 4 over samples (S, C, K): ``mean_s KL(q_k || theta_s[c])``
    (C, K), ``q_k`` the action's symbol ``k`` smoothed (the word first, the row second)."""
    q = smooth(np.eye(samples.shape[-1]), eps)
    return kl(q[None, None], samples[:, :, None, :]).mean(0)


def test_event_tables_match_monte_carlo_in_eq4_direction():
    """risk + info = mean_s KL(q_k || theta_s[c]) over 40k seeded Dirichlet draws per row
    (2 %), and risk is the plug-in KL(q_k || mean) (1e-12)."""
    alpha = _alpha(3)
    theta = _samples(alpha, 40000)
    risk, info = event_tables(alpha, eps=0.05)
    assert risk.shape == info.shape == alpha.shape
    np.testing.assert_allclose(risk + info, _event_kl_mc(theta, 0.05), rtol=0.02)
    k = alpha.shape[1]
    plug = kl(smooth(np.eye(k), 0.05)[None], (alpha / alpha.sum(1, keepdims=True))[:, None])
    np.testing.assert_allclose(risk, plug, rtol=1e-12)


def test_event_tables_equal_the_dirichlet_split():
    """The tables' contraction equals hgm.dirichlet.expected_kl_split per (context, symbol)."""
    alpha = _alpha(5, c=6, k=7)
    risk, info = event_tables(alpha, eps=0.1)
    r2, i2 = expected_kl_split(smooth(np.eye(7), 0.1)[None], alpha[:, None])
    np.testing.assert_allclose(risk, r2, rtol=1e-12)
    np.testing.assert_allclose(info, i2, rtol=1e-12)


def test_information_term_is_non_negative_depends_on_the_symbol_and_shrinks():
    """info >= 0, differs across symbols of one row (largest on the rarest), and falls as
    alpha_0 grows at a fixed mean (tends to 0)."""
    alpha = np.array([[8.0, 2.0, 0.5]])
    _, info = event_tables(alpha)
    assert np.all(info > 0)
    assert info[0, 2] > info[0, 1] > info[0, 0]
    infos = [event_tables(alpha * s)[1] for s in (1.0, 10.0, 100.0, 1000.0)]
    assert all(np.all(a > b) for a, b in zip(infos, infos[1:], strict=False))
    assert infos[-1].max() < 1e-2


def test_equal_rows_give_exactly_equal_costs():
    """A row of equal concentrations (the uniform ablation) costs every symbol exactly the
    same, bit for bit, so that no rounding breaks ties between candidate actions."""
    risk, info = event_tables(np.full((3, 40), 1.0))
    assert np.unique(risk).size == 1 and np.unique(info).size == 1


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
        event_tables(np.array([[1.0, 0.0]]))
