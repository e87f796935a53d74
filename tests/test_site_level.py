"""The site level: leg geometry, the pooled wind field fitted by NUTS, free rows, still air."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_logs import breezy, flown_leg_times, random_logs

from hgm.errors import InputError
from hgm.site_grid import SiteGrid, segment_legs
from hgm.site_level import (
    FreeRows,
    SiteFitConfig,
    SiteLevel,
    StillAir,
    fit_site_level,
    free_rows,
    prior_site_level,
    smooth_logs,
)
from hgm.wind_smoother import SmoothedWind

AREA = (1000.0, 1000.0)
#: cells (iy, ix) whose passes are removed from the data: a 2 x 2 hole mid-area
HOLE = [(4, 4), (4, 5), (5, 4), (5, 5)]
CONFIG = SiteFitConfig(chains=4, warmup=400, samples=500, predictive=200, seed=3)


def _drop_hole(sw: SmoothedWind, grid: SiteGrid) -> SmoothedWind:
    hole = {iy * grid.nx + ix for iy, ix in HOLE}
    keep = ~np.isin(grid.cell_of(sw.midpoint), list(hole))
    return sw._replace(midpoint=sw.midpoint[keep], t_mid=sw.t_mid[keep], wind=sw.wind[keep],
                       wind_cov=sw.wind_cov[keep], ground_velocity=sw.ground_velocity[keep])


@pytest.fixture(scope="module")
def fitted():  # noqa: ANN201
    """30 logs in the breezy field, the hole's passes removed, the pooled fit and the free rows."""
    wind = breezy()
    logs, _, _ = random_logs(wind, 30, seed=21)
    grid = CONFIG.grid(AREA)
    smoothed = [_drop_hole(sw, grid) for sw in smooth_logs(logs, CONFIG)]
    site = fit_site_level(logs, AREA, CONFIG, smoothed=smoothed)
    rows = free_rows(logs, AREA, CONFIG, smoothed=smoothed)
    return wind, grid, site, rows


def _constant_site(wind: tuple[float, float], grid: SiteGrid) -> SiteLevel:
    fld = np.broadcast_to(np.asarray(wind, float), (1, 3, grid.n_cells, 2)).copy()
    hyper = {"field_variance": np.ones((1, 3)), "lengthscale": np.ones((1, 3)),
             "obs_sd": np.zeros((1, 3)), "cell_sd": np.zeros((1, 3)),
             "mean_wind": np.broadcast_to(np.asarray(wind, float), (1, 3, 2))}
    return SiteLevel(grid, 20.0, fld, hyper, predictive=3)


def test_segments_cover_each_leg_in_the_right_cells():
    """Per-cell segments sum to the leg length and each lies in the cell of its midpoint."""
    grid = SiteGrid(AREA, nx=10, ny=10)
    rng = np.random.default_rng(0)
    p0, p1 = rng.uniform(0, 1000, (50, 2)), rng.uniform(0, 1000, (50, 2))
    p1[0] = p0[0]  # a zero-length leg
    p1[1] = p0[1] + np.array([300.0, 0.0])  # an axis-aligned leg
    seg = segment_legs(grid, p0, p1)
    np.testing.assert_allclose(seg.lengths.sum(1), np.linalg.norm(p1 - p0, axis=1), atol=1e-9)
    # brute force: sample 2000 points along leg 5 and count the metres in each cell
    s = (np.arange(2000) + 0.5) / 2000
    cells = grid.cell_of(p0[5] + s[:, None] * (p1[5] - p0[5]))
    brute = np.bincount(cells, minlength=grid.n_cells) * seg.length[5] / 2000
    exact = np.bincount(seg.cells[5], seg.lengths[5], minlength=grid.n_cells)
    np.testing.assert_allclose(exact, brute, atol=seg.length[5] / 2000 * 2)


def test_leg_times_match_the_wind_triangle_in_a_uniform_wind():
    """In a uniform wind every leg takes length / (w_par + sqrt(v^2 - w_perp^2)), tours sum legs."""
    grid = SiteGrid(AREA)
    site = _constant_site((4.0, -3.0), grid)
    rng = np.random.default_rng(1)
    p0, p1 = rng.uniform(0, 1000, (40, 2)), rng.uniform(0, 1000, (40, 2))
    d = p1 - p0
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    w = np.array([4.0, -3.0])
    g = u @ w + np.sqrt(400.0 - (u[:, 0] * w[1] - u[:, 1] * w[0]) ** 2)
    np.testing.assert_allclose(site.leg_times(p0, p1), np.broadcast_to(length / g, (3, 40)), rtol=1e-12)
    depot, targets = np.array([500.0, 500.0]), rng.uniform(0, 1000, (5, 2))
    tours = site.tour_times(depot, targets, [[0, 1], [], [2, 3, 4]])
    legs = site.leg_times(np.array([depot, targets[0], targets[1]]),
                          np.array([targets[0], targets[1], depot]))
    np.testing.assert_allclose(tours[:, 0], legs.sum(1))
    assert np.all(tours[:, 1] == 0)
    still = StillAir(20.0).tour_times(depot, targets, [[0, 1]])
    assert still.shape == (1, 1) and np.isclose(still[0, 0] * 20.0, np.linalg.norm(
        np.diff(np.array([depot, targets[0], targets[1], depot]), axis=0), axis=1).sum())


def test_free_rows_with_certain_counts_fly_at_the_letter_speed():
    """A context with overwhelming counts on one letter flies at that letter's centre; empty rows at v."""
    grid = SiteGrid(AREA, nx=1, ny=1, sectors=4)
    counts = np.zeros((1, 4, grid.letters))
    counts[0, 0, 5] = 1e6  # eastbound legs: letter 5
    rows = FreeRows(grid, 20.0, counts, predictive=50)
    east = rows.leg_times(np.array([[0.0, 500.0]]), np.array([[1000.0, 500.0]]))
    north = rows.leg_times(np.array([[500.0, 0.0]]), np.array([[500.0, 1000.0]]))
    np.testing.assert_allclose(east, 1000.0 / (grid.letter_centres()[5] * 20.0), rtol=1e-9)
    np.testing.assert_allclose(north, 1000.0 / 20.0)


def test_smoothing_in_worker_processes_matches_one_process():
    """smooth_logs with 2 worker processes returns the same winds as in-process smoothing."""
    logs, _, _ = random_logs(breezy(), 4, seed=8, n_waypoints=3)
    one = smooth_logs(logs, CONFIG)
    two = smooth_logs(logs, CONFIG, workers=2)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.wind, b.wind)
        np.testing.assert_array_equal(a.wind_cov, b.wind_cov)


def test_nuts_converges(fitted):
    """NUTS on the field: r_hat <= 1.01, bulk ESS >= 400 over hyperparameters and cells, no divergence."""
    diag = fitted[2].diagnostics
    assert diag.divergences == 0
    assert diag.r_hat_max <= 1.01, diag
    assert diag.ess_bulk_min >= 400, diag


def test_field_recovers_the_synthetic_wind(fitted):
    """Posterior mean cell winds in observed cells are within 0.7 m/s RMSE of the truth at the centres."""
    wind, grid, site, _ = fitted
    mean = site.field.reshape(-1, grid.n_cells, 2).mean(0)
    hole = [iy * grid.nx + ix for iy, ix in HOLE]
    obs = np.setdiff1d(np.arange(grid.n_cells), hole)
    err = mean[obs] - wind(grid.centres()[obs])
    rmse = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    assert rmse < 0.7, rmse


def test_cells_without_data_borrow_from_their_neighbours(fitted):
    """Hole cells: posterior mean within 1 m/s of the ring of neighbours' and of the truth, sd larger."""
    wind, grid, site, _ = fitted
    f = site.field.reshape(-1, grid.ny, grid.nx, 2)
    mean, sd = f.mean(0), f.std(0)
    hole = mean[4:6, 4:6].reshape(-1, 2)
    ring = np.concatenate([mean[3, 3:7], mean[6, 3:7], mean[4:6, 3], mean[4:6, 6]])
    ring_sd = np.concatenate([sd[3, 3:7], sd[6, 3:7], sd[4:6, 3], sd[4:6, 6]])
    assert np.linalg.norm(hole.mean(0) - ring.mean(0)) < 1.0
    truth = wind(grid.centres().reshape(grid.ny, grid.nx, 2)[4:6, 4:6]).reshape(-1, 2)
    assert np.max(np.linalg.norm(hole - truth, axis=1)) < 1.0
    # the smooth field (lengthscale ~ 400 m) bridges a 200 m hole well: measured sd ratio 1.10
    assert sd[4:6, 4:6].min() > ring_sd.mean()
    assert sd[4:6, 4:6].mean() > 1.05 * ring_sd.mean()


def _held_out_legs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 1000, (n, 2)), rng.uniform(0, 1000, (n, 2))


def _long_held_out_legs(wind, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
    """150 random legs kept where longer than 200 m, with their flown times in ``wind``."""
    p0, p1 = _held_out_legs(150, seed=seed)
    keep = np.linalg.norm(p1 - p0, axis=1) > 200
    return p0[keep], p1[keep], flown_leg_times(wind, p0[keep], p1[keep])


def test_predictive_intervals_cover_flown_leg_times(fitted):
    """90 % posterior predictive intervals cover 75-99 % of ~130 held-out legs' flown times."""
    wind, _, site, _ = fitted
    p0, p1, flown = _long_held_out_legs(wind, seed=77)
    lo, hi = np.percentile(site.leg_times(p0, p1), [5, 95], axis=0)
    cover = float(np.mean((flown >= lo) & (flown <= hi)))
    # measured 0.84 with 30 logs (the pass-level model ignores the smoother's spatial blur)
    assert 0.75 <= cover <= 0.99, cover


def test_pooled_field_beats_free_rows_and_still_air(fitted):
    """Median relative error of held-out leg times: pooled < free rows < still air."""
    wind, _, site, rows = fitted
    p0, p1, flown = _long_held_out_legs(wind, seed=78)
    err = {name: float(np.median(np.abs(np.median(m.leg_times(p0, p1), axis=0) / flown - 1)))
           for name, m in (("pooled", site), ("free", rows), ("still", StillAir(20.0)))}
    assert err["pooled"] < err["free"] < err["still"], err


def test_round_trip_and_bad_datasets(fitted):
    """to_dataset/from_dataset keeps the draws and predictions; broken datasets raise one InputError."""
    _, _, site, _ = fitted
    ds = site.to_dataset()
    back = SiteLevel.from_dataset(ds)
    p0, p1 = _held_out_legs(10, seed=5)
    np.testing.assert_allclose(back.leg_times(p0, p1), site.leg_times(p0, p1))
    assert site.letters_dataset()["letter_concentration"].shape == (10, 10, 8, 7)
    with pytest.raises(InputError, match="site level"):
        SiteLevel.from_dataset(ds.drop_vars("field"))
    with pytest.raises(InputError, match="site level"):
        SiteLevel.from_dataset(ds.assign_attrs(schema="old"))
    bad = ds.copy(deep=True)
    bad["field"].values[0, 0, 0, 0, 0] = np.nan
    with pytest.raises(InputError, match="site level"):
        SiteLevel.from_dataset(bad)


def test_prior_only_site_level():
    """With no logs the site level is the prior: mean wind near 0, cell sd near the prior's 10 m/s."""
    site = prior_site_level(AREA, 20.0, SiteFitConfig(chains=1, samples=2000, seed=2))
    f = site.field.reshape(-1, site.grid.n_cells, 2)
    assert site.kind == "prior"
    assert np.all(np.abs(f.mean(0)) < 1.5)
    assert np.all((f.std(0) > 8.0) & (f.std(0) < 16.0))
    assert site.leg_times(np.array([[0.0, 0.0]]), np.array([[900.0, 900.0]])).shape == (200, 1)


def test_logdet_quad_gradient_matches_autodiff():
    """The hand-written VJP of (log det P, r^T P^-1 r) equals JAX's autodiff of the plain formula."""
    import jax
    import jax.numpy as jnp

    from hgm.site_field import _logdet_quad

    rng = np.random.default_rng(6)
    m = rng.normal(size=(6, 6))
    p = m @ m.T + 6 * np.eye(6)
    r = rng.normal(size=(6, 2))
    with jax.enable_x64(True):
        def plain(p_, r_):  # noqa: ANN001, ANN202
            return jnp.linalg.slogdet(p_)[1] + 0.3 * jnp.sum(r_ * jnp.linalg.solve(p_, r_))

        def mine(p_, r_):  # noqa: ANN001, ANN202
            ld, q = _logdet_quad(p_, r_)
            return ld + 0.3 * q

        g_plain = jax.grad(plain, argnums=(0, 1))(jnp.asarray(p), jnp.asarray(r))
        g_mine = jax.grad(mine, argnums=(0, 1))(jnp.asarray(p), jnp.asarray(r))
        np.testing.assert_allclose(mine(p, r), plain(p, r), rtol=1e-10)
    for a, b in zip(g_mine, g_plain, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("kw", [{"predictive": 0}, {"predictive": -1}, {"seed": -5}, {"predictive": 2.5}])
def test_impossible_predictive_settings_are_refused(kw):
    """A site level with no predictive samples or a negative seed is a one-line InputError."""
    grid = SiteGrid(AREA, nx=3, ny=1)
    fld = np.zeros((1, 3, grid.n_cells, 2))
    hyper = {"field_variance": np.ones((1, 3)), "lengthscale": np.ones((1, 3)),
             "obs_sd": np.zeros((1, 3)), "cell_sd": np.zeros((1, 3)), "mean_wind": np.zeros((1, 3, 2))}
    with pytest.raises(InputError, match="predictive|seed"):
        SiteLevel(grid, 20.0, fld, hyper, **kw)
