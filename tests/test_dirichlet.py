"""hgm.dirichlet's own digamma (kept off scipy.special for the import time of hgm plan)
against scipy.special.digamma; the closed forms built on it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import digamma as scipy_digamma

from hgm import dirichlet
from hgm.errors import InputError


def test_digamma_matches_scipy_over_the_positive_axis() -> None:
    x = np.logspace(-8, 10, 20001)
    ours = dirichlet.digamma(x)
    ref = scipy_digamma(x)
    # absolute near the root (x ~ 1.46), relative elsewhere
    np.testing.assert_allclose(ours, ref, rtol=1e-14, atol=1e-14)


def test_digamma_keeps_shape_and_does_not_touch_its_input() -> None:
    a = np.array([[0.5, 9.999, 10.0], [10.001, 3e4, 1e-3]])
    before = a.copy()
    out = dirichlet.digamma(a)
    assert out.shape == a.shape
    np.testing.assert_array_equal(a, before)
    np.testing.assert_allclose(out, scipy_digamma(a), rtol=1e-14, atol=1e-14)


def test_log_minus_digamma_has_no_cancellation_for_large_x() -> None:
    """Against scipy's difference ``log x - digamma x`` where that keeps its digits (its
    error is ~1e-15 absolute on numbers ~log x, so relative ~2e-15 x log x: below 1e-7
    up to x = 1e6), and against the leading terms of the expansion beyond (a guard against
    going back to the difference form, which is 0 or noise there)."""
    x = np.logspace(-6, 3, 2001)
    np.testing.assert_allclose(dirichlet.log_minus_digamma(x), np.log(x) - scipy_digamma(x), rtol=1e-11)
    mid = np.logspace(3, 6, 61)
    np.testing.assert_allclose(dirichlet.log_minus_digamma(mid), np.log(mid) - scipy_digamma(mid),
                               rtol=1e-7)
    big = np.logspace(6, 12, 61)
    series = 1 / (2 * big) + 1 / (12 * big**2)
    np.testing.assert_allclose(dirichlet.log_minus_digamma(big), series, rtol=1e-12)


def test_digamma_at_the_ends_of_the_float_range_gives_no_warning() -> None:
    """Huge x (z^2 would overflow) and tiny x (1/x overflows) under warnings-as-errors:
    scipy's values, -inf at the bottom."""
    x = np.array([1e200, 1e300, 1e-300, 1e-320])
    np.testing.assert_allclose(dirichlet.digamma(x[:2]), scipy_digamma(x[:2]), rtol=1e-14)
    np.testing.assert_allclose(dirichlet.digamma(x[2:3]), scipy_digamma(x[2:3]), rtol=1e-14)
    assert dirichlet.digamma(x[3:])[0] == scipy_digamma(x[3:])[0] == -np.inf


def test_expected_log_is_the_mean_of_log_samples() -> None:
    rng = np.random.default_rng(3)
    a = np.array([0.7, 2.0, 5.5])
    theta = rng.dirichlet(a, size=400_000)
    # Monte Carlo: standard error of log theta_1 (a = 0.7) is about 0.003 at this size
    np.testing.assert_allclose(dirichlet.expected_log(a), np.log(theta).mean(0), atol=0.015)


def test_expected_kl_split_sums_to_expected_kl() -> None:
    rng = np.random.default_rng(4)
    a = rng.gamma(1.5, 3.0, size=(6, 5)) + 0.05
    q = rng.dirichlet(np.ones(5), size=6)
    risk, info = dirichlet.expected_kl_split(q, a)
    np.testing.assert_allclose(risk + info, dirichlet.expected_kl(q, a), rtol=1e-12)
    assert np.all(info > 0)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_non_positive_concentrations_are_refused(bad: float) -> None:
    with pytest.raises(InputError, match="positive"):
        dirichlet.expected_log(np.array([1.0, bad]))
