"""Surprise (hgm.site_surprise): observed speed letters against the site level's rows, nats per leg."""

from __future__ import annotations

import numpy as np

from hgm.inference.control.online_flight import OnlineConfig
from hgm.site_grid import SiteGrid
from hgm.site_level import SiteLevel
from hgm.site_surprise import leg_surprise, observed_letters

GRID = SiteGrid((1000.0, 1000.0), nx=5, ny=5)
#: the replanning threshold the online flight uses by default (nats per leg)
THRESHOLD = OnlineConfig().threshold


def _level(wind: tuple[float, float], obs_sd: float, seed: int = 0) -> SiteLevel:
    """A site level whose draws are the uniform wind ``wind`` (m/s) with pass-to-pass sd ``obs_sd``."""
    draws = 50
    fld = np.broadcast_to(np.asarray(wind, float), (1, draws, GRID.n_cells, 2)).copy()
    hyper = {"field_variance": np.ones((1, draws)), "lengthscale": np.ones((1, draws)),
             "obs_sd": np.full((1, draws), obs_sd), "cell_sd": np.ones((1, draws)),
             "mean_wind": np.zeros((1, draws, 2))}
    return SiteLevel(GRID, 20.0, fld, hyper, predictive=200, seed=seed)


def _leg(day_wind: np.ndarray, noise: float, seed: int, track=(0.8, 0.6)) -> tuple[np.ndarray, ...]:
    """50 estimates along a 1000 m leg from (100, 100) along ``track``: the day's wind plus noise."""
    rng = np.random.default_rng(seed)
    u = np.asarray(track, float) / np.hypot(*track)
    s = np.linspace(0, 1, 50)[:, None]
    pts = np.clip(np.array([100.0, 100.0]) + s * 800 * u, 0, 1000)
    tracks = np.tile(u, (50, 1))
    winds = day_wind + noise * rng.standard_normal((50, 2))
    return pts, tracks, winds


def test_still_air_in_a_calm_model_is_not_surprising():
    """A calm model and still-air estimates (0.3 m/s noise) give only the rows' pseudo-count floor
    ``-log((S + 1/2) / (S + 7/2))`` = 0.058 nats per leg (S = 50 samples), below 0.1."""
    lv = _level((0.0, 0.0), 0.3)
    rows = lv.letter_rows()
    floor = -np.log(50.5 / 53.5)
    for seed in range(5):
        c, h, k = observed_letters(GRID, 20.0, *_leg(np.zeros(2), 0.3, seed))
        assert abs(leg_surprise(rows, c, h, k) - floor) < 1e-9 and floor < 0.1


def test_a_day_at_one_and_a_half_times_the_strength_is_surprising():
    """A 4 m/s model flown on a 6 m/s day: tail- and head-wind legs exceed the replan threshold,
    the usual day's legs stay below it (0.8 m/s estimate noise, 5 seeds)."""
    lv = _level((4.0, 0.0), 0.8)
    rows = lv.letter_rows()
    for seed in range(5):
        for track in ((1.0, 0.0), (-1.0, 0.0)):
            usual = leg_surprise(rows, *observed_letters(
                GRID, 20.0, *_leg(np.array([4.0, 0.0]), 0.8, seed, track)))
            strong = leg_surprise(rows, *observed_letters(
                GRID, 20.0, *_leg(np.array([6.0, 0.0]), 0.8, seed, track)))
            assert usual < THRESHOLD < strong, (seed, track, usual, strong)


def test_surprise_is_the_kl_of_the_letter_histogram():
    """All letters in one bin give -log of that bin's predicted mean probability; none gives 0."""
    rows = np.ones((GRID.n_cells, GRID.sectors, GRID.letters))
    rows[:, :, 3] = 7.0  # p = 7 / 13 for letter 3
    c, h = np.zeros(10, int), np.zeros(10, int)
    assert np.isclose(leg_surprise(rows, c, h, np.full(10, 3)), -np.log(7 / 13))
    assert np.isclose(leg_surprise(rows, c, h, np.full(10, 0)), -np.log(1 / 13))
    assert leg_surprise(rows, c[:0], h[:0], np.zeros(0, int)) == 0.0


def test_observed_letter_is_the_wind_triangle_at_the_sector_centre():
    """A 4 m/s tail wind on an eastward track gives ratio 1.2's letter; a head wind 0.8's."""
    c, h, k = observed_letters(GRID, 20.0, np.array([[500.0, 500.0]] * 2),
                               np.array([[1.0, 0.05], [1.0, -0.05]]), np.array([[4.0, 0.0], [-4.0, 0.0]]))
    assert list(h) == [0, 0] and list(c) == [12, 12]
    assert list(k) == [int(GRID.letter_of(1.2)), int(GRID.letter_of(0.8))]
