"""Online conjugate updates of the site level (hgm.site_online) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from hgm.errors import InputError
from hgm.site_grid import SiteGrid
from hgm.site_level import SiteLevel
from hgm.site_online import DailyPrior, OnlineSite

GRID = SiteGrid((1000.0, 1000.0), nx=4, ny=4)


def _site(seed: int = 0, obs_sd: float = 0.8, draws: int = 60) -> SiteLevel:
    """A small site level: a 4 m/s eastward field with smooth variation, posterior draws around it."""
    rng = np.random.default_rng(seed)
    c = GRID.centres()
    mean = np.stack([4.0 + np.sin(c[:, 1] / 300.0), 1.5 * np.cos(c[:, 0] / 400.0)], -1)
    fld = mean[None, None] + 0.3 * rng.standard_normal((1, draws, GRID.n_cells, 2))
    hyper = {"field_variance": np.ones((1, draws)), "lengthscale": np.ones((1, draws)),
             "obs_sd": np.full((1, draws), obs_sd), "cell_sd": np.ones((1, draws)),
             "mean_wind": np.zeros((1, draws, 2))}
    return SiteLevel(GRID, 20.0, fld, hyper, predictive=400, seed=1)


def _brute_force_m(online: OnlineSite, p: np.ndarray, y: np.ndarray, var: float,
                   half: float = 1.2, n: int = 241) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and covariance of (a, b) on an n x n grid of m, residuals integrated
    out in closed form (y | m Gaussian), written without the update's design matrix."""
    cells, w = GRID.bilinear(p)
    fbar = online.fbar[:, 0] + 1j * online.fbar[:, 1]
    blend = np.sum(w * fbar[cells], axis=1)  # (n,) complex
    tau = np.diag(online.prior_cov)[2:].reshape(-1, 2)
    wmat = np.zeros((len(p), GRID.n_cells))
    np.add.at(wmat, (np.repeat(np.arange(len(p)), 4), cells.ravel()), w.ravel())
    covs = [wmat @ np.diag(tau[:, k]) @ wmat.T + var * np.eye(len(p)) for k in (0, 1)]
    m0, p0 = online.prior_mean[:2], online.prior_cov[:2, :2]
    a, b = np.meshgrid(np.linspace(m0[0] - half, m0[0] + half, n),
                       np.linspace(m0[1] - half, m0[1] + half, n), indexing="ij")
    m = (a + 1j * b).ravel()
    pred = m[:, None] * blend[None, :]
    logp = multivariate_normal(m0, p0).logpdf(np.stack([a.ravel(), b.ravel()], -1))
    for k, part in enumerate((np.real, np.imag)):
        logp = logp + multivariate_normal(np.zeros(len(p)), covs[k]).logpdf(y[:, k] - part(pred))
    wts = np.exp(logp - logp.max())
    wts /= wts.sum()
    ab = np.stack([a.ravel(), b.ravel()], -1)
    mean = wts @ ab
    d = ab - mean
    return mean, (wts[:, None] * d).T @ d


def test_multiplier_posterior_matches_brute_force_on_a_grid_of_m():
    """The conjugate posterior of m equals a brute-force Bayesian grid over m (residuals integrated)."""
    online = OnlineSite.start(_site(), DailyPrior(0.25, 20.0))
    rng = np.random.default_rng(4)
    p = rng.uniform(0, 1000, (12, 2))
    f = online.fbar[:, 0] + 1j * online.fbar[:, 1]
    cells, w = GRID.bilinear(p)
    day = 1.3 * np.exp(0.3j) * np.sum(w * f[cells], axis=1)
    y = np.stack([day.real, day.imag], -1) + rng.normal(0.0, 1.2, (12, 2))
    post = online.update(p, y, np.full(12, 1.5))
    mean_bf, cov_bf = _brute_force_m(online, p, y, 1.5)
    m, cov = post.multiplier()
    np.testing.assert_allclose([m.real, m.imag], mean_bf, atol=2e-3)
    np.testing.assert_allclose(cov, cov_bf, atol=2e-4)


def test_joint_posterior_matches_covariance_form_conditioning():
    """Information-form accumulation in two batches equals one Gaussian conditioning in covariance form."""
    online = OnlineSite.start(_site(1))
    rng = np.random.default_rng(5)
    p, y = rng.uniform(0, 1000, (20, 2)), rng.normal(3.0, 2.0, (20, 2))
    v = rng.uniform(0.5, 2.0, 20)
    post = online.update(p[:7], y[:7], v[:7]).update(p[7:], y[7:], v[7:])
    h = online.design(p)
    s0 = online.prior_cov
    gain = s0 @ h.T @ np.linalg.inv(h @ s0 @ h.T + np.diag(np.repeat(v, 2)))
    mean = online.prior_mean + gain @ (y.reshape(-1) - h @ online.prior_mean)
    np.testing.assert_allclose(post.mean, mean, atol=1e-8)
    np.testing.assert_allclose(post.cov, s0 - gain @ h @ s0, atol=1e-8)


def test_no_data_leaves_the_prior_unchanged():
    """With no estimate the posterior is the prior: m at its daily-variation moments, residuals at 0."""
    online = OnlineSite.start(_site(), DailyPrior(0.3, 15.0))
    same = online.update(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    m, cov = same.multiplier()
    mu, p0 = DailyPrior(0.3, 15.0).moments()
    assert m == complex(*mu) and np.array_equal(cov, p0)
    r, rv = same.residuals()
    assert np.array_equal(r, np.zeros_like(r))
    np.testing.assert_allclose(rv, np.diag(online.prior_cov)[2:].reshape(-1, 2))
    np.testing.assert_allclose(same.cell_winds(), online.fbar)


def test_daily_prior_moments_match_monte_carlo():
    """The prior of m (moment-matched s e^{i theta} / E m) agrees with 400k Monte Carlo draws."""
    d = DailyPrior(0.25, 20.0)
    rng = np.random.default_rng(0)
    s = np.exp(0.25 * rng.standard_normal(400_000))
    th = np.radians(20.0) * rng.standard_normal(400_000)
    m = s * np.exp(1j * th)
    m = m / m.mean()
    mu, cov = d.moments()
    np.testing.assert_allclose(mu, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cov, np.cov(np.stack([m.real, m.imag])), atol=2e-3)


def test_many_observations_recover_the_days_multiplier():
    """Estimates of a day at 1.4 x strength rotated 15 deg, all over the area, recover m within 3 %."""
    base = _site(2)
    online = OnlineSite.start(base)
    m_true = 1.4 * np.exp(1j * np.radians(15.0))
    rng = np.random.default_rng(6)
    p = rng.uniform(0, 1000, (3000, 2))
    cells, w = GRID.bilinear(p)
    f = online.fbar[:, 0] + 1j * online.fbar[:, 1]
    truth = m_true * np.sum(w * f[cells], axis=1) + 0.5 * (rng.standard_normal(3000)
                                                           + 1j * rng.standard_normal(3000))
    post = online.update(p, np.stack([truth.real, truth.imag], -1), np.full(3000, 0.25))
    m, cov = post.multiplier()
    assert abs(m - m_true) < 0.03 * abs(m_true)
    # the residuals share what the data say (16 cells): the sd shrinks to ~1/6, not to 0
    assert np.sqrt(np.diag(cov)).max() < 0.2 * np.sqrt(np.diag(online.prior_cov[:2, :2])).max()


def test_cells_never_flown_keep_their_prior_residual():
    """Estimates in the south-west quarter move m but leave the residual of unweighted cells at prior."""
    online = OnlineSite.start(_site(3))
    rng = np.random.default_rng(7)
    p = rng.uniform(0, 240, (40, 2))  # inside the first cell's centre box: 4 corner cells weigh
    post = online.update(p, rng.normal(6.0, 1.0, (40, 2)), np.full(40, 0.5))
    cells, w = GRID.bilinear(p)
    touched = np.unique(cells[w > 0])
    never = np.setdiff1d(np.arange(GRID.n_cells), touched)
    r, rv = post.residuals()
    r0, rv0 = online.residuals()
    assert never.size >= 10
    np.testing.assert_allclose(r[never], 0.0, atol=1e-9)
    np.testing.assert_allclose(rv[never], rv0[never], rtol=1e-9)
    assert np.all(rv[touched] < rv0[touched])
    assert post.multiplier()[0] != online.multiplier()[0]
    # the multiplier moved the prediction in cells never flown through as well
    assert np.all(np.abs(post.cell_winds()[never] - online.cell_winds()[never]) > 1e-3)


def test_level_predicts_the_posterior_cell_winds():
    """The online site level's predictive fields have the posterior's mean (S = 4000, 4 sd of MC error)."""
    online = OnlineSite.start(_site(4))
    rng = np.random.default_rng(8)
    post = online.update(rng.uniform(0, 1000, (30, 2)), rng.normal(5, 1, (30, 2)), np.ones(30))
    from dataclasses import replace
    lv = replace(post.level(), predictive=4000)
    f = lv.predictive_fields()
    sd = np.sqrt(f.var(0) / 4000)
    assert np.all(np.abs(f.mean(0) - post.cell_winds()) < 4 * sd + 1e-9)
    t = lv.leg_times(np.array([[100.0, 100.0]]), np.array([[900.0, 900.0]]))
    assert t.shape == (4000, 1) and np.all(t > 0)


def test_bad_estimates_are_refused_in_one_line():
    """Non-finite or non-positive-variance estimates raise InputError."""
    online = OnlineSite.start(_site())
    with pytest.raises(InputError, match="finite"):
        online.update(np.array([[1.0, np.nan]]), np.zeros((1, 2)), np.ones(1))
    with pytest.raises(InputError, match="positive"):
        online.update(np.ones((1, 2)), np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(InputError, match="points but"):
        online.update(np.ones((2, 2)), np.zeros((1, 2)), np.ones(2))
