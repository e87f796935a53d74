"""Tour times flown in the learned field (hgm/tour_simulation.py): the field as a site,
the log-ratio calibration and the predictive samples."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.mission import random_mission
from hgm.sim.motion import MotionConfig, fly, launch_times
from hgm.sim.site import wind_at
from hgm.site_grid import SiteGrid
from hgm.site_level import SiteLevel
from hgm.tour_simulation import (
    IncompleteFlight,
    calibrate,
    field_site,
    fit_calibration,
    fly_tours,
    simulated_tours,
)


def _level(field: np.ndarray, nx: int = 5, ny: int = 4) -> SiteLevel:
    grid = SiteGrid(area=(1000.0, 1000.0), nx=nx, ny=ny)
    return SiteLevel(grid, 20.0, field, {"obs_sd": np.full(field.shape[:2], 0.5)})


def test_field_site_interpolates_the_cells_as_the_site_grid_does():
    """The learned field as a site gives, at any point (inside, near the edges and outside
    the area), the site grid's bilinear interpolation of the posterior mean cell winds."""
    rng = np.random.default_rng(0)
    field = rng.normal(0.0, 4.0, size=(2, 3, 20, 2))
    level = _level(field)
    pts = rng.uniform(-100.0, 1100.0, size=(400, 2))
    cells, w = level.grid.bilinear(pts)
    want = np.einsum("nk,nkd->nd", w, field.mean(axis=(0, 1))[cells])
    assert np.allclose(wind_at(field_site(level), pts), want, atol=1e-9)
    one = field_site(level, draw=4)  # flattened (chain, draw) index 4 = chain 1, draw 1
    assert np.allclose(wind_at(one, pts), np.einsum("nk,nkd->nd", w, field[1, 1][cells]), atol=1e-9)


def test_calibration_draws_match_the_reference_posterior():
    """log(flown / simulated) of n tours: the draws' mu has mean the sample mean and sd
    sqrt(v (n - 1) / (n (n - 3))) (Student t, n - 1 dof, scale sqrt(v / n)), within 3 %
    over 40000 draws; the residuals are the log ratios less their mean."""
    rng = np.random.default_rng(1)
    sim = rng.uniform(60.0, 120.0, size=12)
    flown = sim * np.exp(0.02 + 0.03 * rng.standard_normal(12))
    cal = fit_calibration(flown, sim, draws=40000, seed=2)
    r = np.log(flown / sim)
    n, v = r.size, r.var(ddof=1)
    assert cal.mu.mean() == pytest.approx(r.mean(), abs=0.03 * np.sqrt(v))
    assert cal.mu.std() == pytest.approx(np.sqrt(v * (n - 1) / (n * (n - 3))), rel=0.03)
    assert np.allclose(cal.residuals, r - r.mean(), atol=1e-12) and cal.n_tours == n


def test_calibration_refuses_too_few_or_bad_tours():
    """Fewer than three tours, non-positive times or mismatched shapes: one-line InputError."""
    with pytest.raises(InputError, match="at least 3"):
        fit_calibration(np.ones(2), np.ones(2))
    with pytest.raises(InputError, match="positive"):
        fit_calibration(np.array([1.0, 0.0, 2.0]), np.ones(3))
    with pytest.raises(InputError, match="differ"):
        fit_calibration(np.ones(3), np.ones(4))


def test_a_calm_field_flies_as_still_air_and_the_calibration_recovers_a_scale():
    """In a zero field the flown tours are the still-air flight's (landing - take-off);
    tours logged 5 % longer calibrate to mu = log 1.05 and the predictive samples (S, Q)
    centre on 1.05 x the still-air tours."""
    m = random_mission(3, n_targets=6, uavs=2)
    routes = [[0, 2, 4], [1, 3, 5]]
    motion = MotionConfig()
    level = _level(np.zeros((1, 4, 20, 2)))
    still = fly(m, routes, motion)
    want = still.done - launch_times(m, routes, motion.launch_interval, motion.launch_order)
    got = fly_tours(field_site(level), m, routes, motion)
    assert np.allclose(got, want, atol=1e-9)
    noise = np.array([1.0, 1.01, 0.99, 1.0])
    flights = [(m, routes, 1.05 * want * noise[2 * i: 2 * i + 2]) for i in range(2)]
    cal = calibrate(level, flights, motion, seed=0)
    assert np.median(cal.mu) == pytest.approx(np.log(1.05), abs=0.01)
    pred = simulated_tours(level, cal, m, routes, motion, samples=40, field_draws=2)
    assert pred.shape == (40, 2)
    assert np.allclose(np.median(pred, axis=0) / want, 1.05, atol=0.015)


def test_simulated_tours_refuses_more_field_draws_than_samples():
    """field_draws above samples: one-line InputError (no sample would be drawn)."""
    level = _level(np.zeros((1, 2, 20, 2)))
    cal = fit_calibration(np.ones(3) * 2, np.ones(3) * 2 * np.array([1.0, 1.01, 0.99]))
    m = random_mission(3, n_targets=4, uavs=2)
    with pytest.raises(InputError, match="field_draws"):
        simulated_tours(level, cal, m, [[0, 1], [2, 3]], samples=4, field_draws=8)


def test_the_predictive_keeps_the_skew_of_the_logged_ratios():
    """Nineteen tours flown as simulated and one 50 % longer: the predictive median stays
    at the simulated tour (within 0.6 %; a normal shape would put it at the mean log ratio,
    +2 %) while the predictive mean is pulled up by the long tail."""
    m = random_mission(3, n_targets=6, uavs=2)
    routes = [[0, 2, 4], [1, 3, 5]]
    ratios = np.r_[np.ones(19), 1.5]
    cal = fit_calibration(100.0 * ratios, np.full(20, 100.0), draws=4000, seed=1)
    level = _level(np.zeros((1, 4, 20, 2)))
    sim = fly_tours(field_site(level), m, routes)
    pred = simulated_tours(level, cal, m, routes, samples=8000, field_draws=2, seed=3)
    assert np.all(np.abs(np.log(np.median(pred, axis=0) / sim)) < 0.006)
    assert np.all(pred.mean(axis=0) / sim > 1.015)


def test_a_tour_that_does_not_complete_is_refused_or_left_out(monkeypatch: pytest.MonkeyPatch):
    """A flight in the learned field whose UAV 1 never lands (forced here: the real case is a
    UAV held by an obstacle in a wind its true flight did not meet): fly_tours raises by
    default and gives NaN for that tour with incomplete="nan"; calibrate leaves the tour
    out (its logged time, 3 x the others', does not move the location)."""
    import dataclasses

    import hgm.sim.motion as motion_module

    m = random_mission(3, n_targets=6, uavs=2)
    routes = [[0, 2, 4], [1, 3, 5]]
    level = _level(np.zeros((1, 4, 20, 2)))
    full = fly_tours(field_site(level), m, routes)
    real = motion_module.fly

    def stuck(*a, **k):  # noqa: ANN002, ANN003, ANN202
        f = real(*a, **k)
        return dataclasses.replace(f, done=np.array([f.done[0], np.nan]))

    monkeypatch.setattr(motion_module, "fly", stuck)
    with pytest.raises(IncompleteFlight, match="does not complete"):
        fly_tours(field_site(level), m, routes)
    got = fly_tours(field_site(level), m, routes, incomplete="nan")
    assert got[0] == pytest.approx(full[0]) and np.isnan(got[1])
    flights = [(m, routes, full * np.array([1.05 * s, 3.0])) for s in (1.0, 1.01, 0.99)]
    cal = calibrate(level, flights, seed=0)
    assert cal.n_tours == 3 and cal.left_out == 3
    assert np.median(cal.mu) == pytest.approx(np.log(1.05), abs=0.01)
    with pytest.raises(InputError, match="incomplete"):
        fly_tours(field_site(level), m, routes, incomplete="skip")
