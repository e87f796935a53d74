"""The per-leg flight overhead: flown legs from logs, the conjugate regression, its use in
leg and tour times, coverage on held-out tours, serialisation; no NUTS (a fixed field)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from synthetic_logs import fly, log_from_track

from hgm.errors import InputError
from hgm.flight_log import FlightLog
from hgm.flown_legs import flown_legs, turn_angles
from hgm.leg_overhead import NOISE_OFFSETS, LegOverhead, fit_overhead, turn_term
from hgm.site_grid import SiteGrid
from hgm.site_io import overhead_from_dataset, overhead_to_dataset
from hgm.site_level import SiteFitConfig, SiteLevel, fit_leg_overhead

AREA = (1000.0, 1000.0)
V = 20.0
#: the known overhead of the synthetic flights: b + c h(theta) + N(0, SD^2) s per leg
B, C, SD = 1.5, 0.8, 0.3
#: The synthetic UAV (tests/synthetic_logs.py) lands on the depot itself, not on a circle.
SYNTH = SiteFitConfig(landing_radius=0.0)


def _calm(p: np.ndarray) -> np.ndarray:
    return np.zeros(np.shape(p))


def _still_site(draws: int = 40) -> SiteLevel:
    """A site level of zero wind: its straight legs are exact in still air."""
    grid = SiteGrid(AREA, nx=4, ny=4)
    zeros = np.zeros((1, draws))
    hyper = {"field_variance": zeros + 1, "lengthscale": zeros + 1, "obs_sd": zeros,
             "cell_sd": zeros, "mean_wind": np.zeros((1, draws, 2))}
    return SiteLevel(grid, V, np.zeros((1, draws, grid.n_cells, 2)), hyper, predictive=draws)


def _tours(n: int, stops: int, seed: int) -> np.ndarray:
    """(n, stops + 2, 2) closed tours from the centre through random stops, legs >= 150 m."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        wp = np.vstack([[500.0, 500.0], rng.uniform(50, 950, (stops, 2)), [500.0, 500.0]])
        if np.linalg.norm(np.diff(wp, axis=0), axis=1).min() >= 150:
            out.append(wp)
    return np.array(out)


def _flights(n: int, seed: int, stops: int = 5):  # noqa: ANN202
    """Still-air flights through random tours with the known overhead at each leg's start
    (flown at half the airspeed for 2 x overhead s): logs, tours, true leg and tour times."""
    wp = _tours(n, stops, seed)
    theta = np.array([turn_angles(w[:-1], w[1:]) for w in wp])  # (n, stops + 1)
    rng = np.random.default_rng(seed + 1)
    over = B + C * turn_term(theta) + SD * rng.standard_normal(theta.shape)
    tracks, airs, times, arrival = fly(_calm, wp, airspeed=V, slow=2 * over, slow_ratio=0.5)
    logs = [log_from_track(tr, a, t, rng, airspeed=V) for tr, a, t in zip(tracks, airs, times, strict=True)]
    return logs, [(w[0], w[1:-1]) for w in wp], np.diff(arrival, axis=1), arrival[:, -1], wp


def test_flown_legs_match_the_true_leg_times():
    """Leg boundaries from 3 m GNSS fixes at 1 Hz: flown leg times unbiased (mean within
    0.1 s), rms under 0.35 s, tours within 1 s (the last leg's end extrapolated from the
    last fix); from exact fixes within 0.4 s, median under 0.15 s (the synthetic UAV turns
    instantly: the squared distance about the pass is lopsided); a log off its route is
    one InputError."""
    import synthetic_logs

    logs, tours, legs, total, wp = _flights(10, seed=3)
    err = np.concatenate([flown_legs(lg, *tour).flown - true
                          for lg, tour, true in zip(logs, tours, legs, strict=True)])
    assert abs(err.mean()) < 0.1 and np.sqrt(np.mean(err**2)) < 0.35, err
    tot = np.array([flown_legs(lg, *tour).flown.sum() for lg, tour in zip(logs, tours, strict=True)])
    np.testing.assert_allclose(tot, total, atol=1.0)
    rng = np.random.default_rng(0)
    tracks, airs, times, arrival = fly(_calm, wp, airspeed=V, slow=np.full(legs.shape, 2.0))
    exact = [synthetic_logs.log_from_track(tr, a, t, rng, gnss_sigma=0.01, airspeed=V)
             for tr, a, t in zip(tracks, airs, times, strict=True)]
    err = np.concatenate([flown_legs(lg, *tour).flown - true for lg, tour, true
                          in zip(exact, tours, np.diff(arrival, axis=1), strict=True)])
    assert np.max(np.abs(err)) < 0.4 and np.median(np.abs(err)) < 0.15, err
    with pytest.raises(InputError, match="never passes within"):
        flown_legs(logs[0], tours[0][0], tours[1][1])


def test_the_last_leg_ends_on_the_landing_circle():
    """Out 200 m and back at 20 m/s, landing on entering the 10 m circle (t = 19.5 s), the
    log's last fix at t = 19 s, 20 m out: with the landing radius the last leg ends at
    19.5 s exactly; without it, on the depot, one fix interval later (20 s)."""
    t = np.arange(20.0)
    x = np.where(t <= 10, 20.0 * t, 400.0 - 20.0 * t)
    gnss = np.column_stack([x, np.zeros_like(x)])
    air = np.diff(gnss, axis=0)  # still air: air velocity = ground velocity over 1 s
    log = FlightLog(t, gnss, air, 0.01, 20.0)
    depot, stops = np.zeros(2), np.array([[200.0, 0.0]])
    at_circle = flown_legs(log, depot, stops, landing_radius=10.0)
    np.testing.assert_allclose(at_circle.flown, [10.0, 9.5], atol=1e-9)
    np.testing.assert_allclose(flown_legs(log, depot, stops).flown, [10.0, 10.0], atol=1e-9)
    with pytest.raises(InputError, match="landing_radius"):
        flown_legs(log, depot, stops, landing_radius=-1.0)


def test_regression_matches_weighted_least_squares_and_recovers_known_coefficients():
    """On simulated legs y = 1.02 T + 1.5 + 0.8 h + 0.6 r + N(0, (0.2 (T + 5) / (T_ref + 5))^2)
    (r the wind ratio): the posterior mean is the weighted least squares fit (closed
    form), each coefficient within 3 posterior sd of the truth, the noise sd within 5 %,
    t0 = 5 chosen, mean_wind_ratio the legs' mean r (the term is centred on it, so the
    constant b is the truth's 1.5 + 0.6 mean r)."""
    rng = np.random.default_rng(0)
    n = 3000
    t = rng.uniform(2, 30, n)
    th = rng.uniform(0, np.pi, n)
    r = rng.uniform(0, 0.6, n)
    shape = (t + 5) / (t.mean() + 5)
    y = 1.02 * t + 1.5 + 0.8 * turn_term(th) + 0.6 * r + 0.2 * shape * rng.standard_normal(n)
    ov = fit_overhead(t, y, th, draws=4000, seed=1, wind=r)
    assert ov.noise_offset == 5.0 and ov.mean_wind_ratio == pytest.approx(r.mean())
    x = np.column_stack([t, np.ones(n), turn_term(th), r - r.mean()]) / shape[:, None]
    wls = np.linalg.lstsq(x, (y - t) / shape, rcond=None)[0]
    # Monte Carlo error of the mean of 4000 exact draws: 4 sd of it
    mc = 4 * ov.coef.std(0) / np.sqrt(4000)
    assert np.all(np.abs(ov.coef.mean(0) - wls) < mc), (ov.coef.mean(0), wls, mc)
    truth = np.array([0.02, 1.5 + 0.6 * r.mean(), 0.8, 0.6])
    assert np.all(np.abs(ov.coef.mean(0) - truth) < 3 * ov.coef.std(0)), (ov.coef.mean(0), ov.coef.std(0))
    assert abs(ov.noise_sd.mean() / 0.2 - 1) < 0.05


def test_a_term_the_legs_never_exercise_stays_out():
    """Without wind ratios the wind coefficient is 0 in every draw and the others are the
    three-term regression's (posterior mean = its weighted least squares, to the Monte
    Carlo error); legs all of one wind ratio (a uniform field) give the same draws, with
    that ratio as the centre, instead of a singular fit; a negative or non-finite wind
    ratio is refused."""
    rng = np.random.default_rng(5)
    n = 500
    t = rng.uniform(2, 30, n)
    th = rng.uniform(0, np.pi, n)
    y = 1.01 * t + 1.0 + 0.5 * turn_term(th) + 0.3 * rng.standard_normal(n)
    bare = fit_overhead(t, y, th, draws=4000, seed=2)
    assert np.all(bare.coef[:, 3] == 0) and bare.mean_wind_ratio == 0.0
    shape = (t + bare.noise_offset) / (t.mean() + bare.noise_offset) if np.isfinite(bare.noise_offset) \
        else np.ones(n)
    x = np.column_stack([t, np.ones(n), turn_term(th)]) / shape[:, None]
    wls = np.linalg.lstsq(x, (y - t) / shape, rcond=None)[0]
    mc = 4 * bare.coef[:, :3].std(0) / np.sqrt(4000)
    assert np.all(np.abs(bare.coef[:, :3].mean(0) - wls) < mc), (bare.coef.mean(0), wls, mc)
    uniform = fit_overhead(t, y, th, draws=4000, seed=2, wind=np.full(n, 0.3))
    np.testing.assert_array_equal(uniform.coef, bare.coef)
    assert uniform.mean_wind_ratio == pytest.approx(0.3)
    for bad in (np.full(500, -0.1), np.full(500, np.nan)):
        with pytest.raises(InputError, match="wind"):
            fit_overhead(t, y, th, wind=bad)


def test_apply_adds_the_wind_term_per_leg():
    """apply: (1 + a) T + b + c h + d (r - rbar) per leg without noise; r defaults to rbar
    (mean_wind_ratio), which adds nothing."""
    ov = LegOverhead(np.array([[0.1, 2.0, 1.0, 5.0]]), np.array([0.5]), np.inf, 10.0, 0.3, 100,
                     mean_wind_ratio=0.25)
    t, length = np.array([[10.0, 20.0]]), np.array([200.0, 400.0])
    theta, r = np.array([0.0, np.pi / 2]), np.array([0.1, 0.4])
    h = turn_term(theta)
    np.testing.assert_allclose(ov.apply(t, length, theta, np.zeros((1, 2)), r)[0],
                               1.1 * t[0] + 2.0 + h + 5.0 * (r - 0.25))
    np.testing.assert_allclose(ov.apply(t, length, theta, np.zeros((1, 2)))[0],
                               1.1 * t[0] + 2.0 + h)
    with pytest.raises(InputError, match="wind must be"):
        ov.apply(t, length, theta, np.zeros((1, 2)), np.zeros(3))


def test_overhead_fitted_from_synthetic_logs_recovers_the_known_overhead():
    """From 40 still-air logs (240 legs) with overhead 1.5 s + 0.8 h(theta) + N(0, 0.3^2):
    a within 0.01, the mean per-leg overhead b + c mean(h) within 0.1 s of the truth's, c
    positive; sigma (calibrated on the 40 flights) within 0.15 s of 0.3 s. (The split of b
    and c depends on where a pass is timed: the synthetic UAV's instant turn makes sharp
    passes late, moving time between neighbouring legs, not out of the tour.)"""
    logs, tours, _, _, _ = _flights(40, seed=11)
    site = fit_leg_overhead(_still_site(), logs, tours, config=SYNTH)
    ov = site.overhead
    assert ov is not None and ov.n_legs == 240 and ov.n_tours == 40
    a, b, c, d = ov.coef.mean(0)
    assert d == 0.0  # still air: no leg has wind, the term stays out
    assert abs(a) < 0.01 and c > 0 and abs(b + c * ov.mean_turn - (B + C * ov.mean_turn)) < 0.1, (a, b, c)
    assert abs(ov.noise_sd.mean() - SD) < 0.15, ov.noise_sd.mean()


def test_too_few_legs_give_no_overhead():
    """One flight of 5 stops (6 legs, under MIN_LEGS) leaves the site level without an
    overhead (straight legs), where 2 flights (12 legs) give one."""
    logs, tours, _, _, _ = _flights(2, seed=8)
    assert fit_leg_overhead(_still_site(), logs[:1], tours[:1], config=SYNTH).overhead is None
    assert fit_leg_overhead(_still_site(), logs, tours, config=SYNTH).overhead is not None


def test_held_out_tours_are_covered_and_unbiased():
    """90 % tour intervals of the fitted overhead cover 85-97 % of 200 held-out flown tours
    (binomial sd 2 %; measured 95.5 %: the training tours' last leg ends by extrapolation
    from the last fix, about 0.3 s of noise the exact held-out tours lack), median error
    under 1 %; straight legs alone almost never reach the flown time. Their 1200 legs, each
    with its own turn, are covered 88-97 % (measured 94.7 %; binomial sd 0.9 %)."""
    logs, tours, _, _, _ = _flights(60, seed=21)
    site = fit_leg_overhead(_still_site(200), logs, tours, config=SYNTH)
    _, _, legs, flown, wp = _flights(200, seed=99)
    theta = np.concatenate([turn_angles(w[:-1], w[1:]) for w in wp])
    leg_pred = site._leg_times(np.concatenate(wp[:, :-1]), np.concatenate(wp[:, 1:]), theta)
    lo, hi = np.percentile(leg_pred, [5, 95], axis=0)
    leg_cover = float(np.mean((legs.ravel() >= lo) & (legs.ravel() <= hi)))
    assert 0.88 <= leg_cover <= 0.97, leg_cover
    pred = np.concatenate([site.tour_times(w[0], w[1:-1], [list(range(len(w) - 2))]) for w in wp], axis=1)
    lo, hi = np.percentile(pred, [5, 95], axis=0)
    cover = float(np.mean((flown >= lo) & (flown <= hi)))
    assert 0.85 <= cover <= 0.97, cover
    assert np.median(np.abs(pred.mean(0) / flown - 1)) < 0.01
    bare = np.concatenate([_still_site().tour_times(w[0], w[1:-1], [list(range(len(w) - 2))])
                           for w in wp], axis=1)
    assert np.mean(bare[0] >= flown) < 0.05


def test_leg_times_carry_the_per_leg_constant_and_tours_their_turns():
    """leg_times adds (1 + a) T + b + c mean_h per leg (mean over samples, to 3 sd of the
    noise mean); tour_times adds each leg's own turn; a zero-length leg costs nothing."""
    draws = 4000
    ov = LegOverhead(np.tile([0.1, 2.0, 1.0, 5.0], (draws, 1)), np.full(draws, 0.5), np.inf, 10.0, 0.3, 100)
    site = replace(_still_site(draws), overhead=ov)
    p0, p1 = np.array([[0.0, 0.0], [100.0, 100.0]]), np.array([[400.0, 0.0], [100.0, 100.0]])
    legs = site.leg_times(p0, p1)
    assert legs.shape == (draws, 2) and np.all(legs[:, 1] == 0)
    assert abs(legs[:, 0].mean() - (1.1 * 20.0 + 2.0 + 0.3)) < 3 * 0.5 / np.sqrt(draws)
    depot, targets = np.array([0.0, 0.0]), np.array([[400.0, 0.0], [400.0, 300.0]])
    tour = site.tour_times(depot, targets, [[0, 1], []])
    # legs 20, 15, 25 s; turns 0, pi/2, pi - atan(4/3): h = 0, pi/2 - 1, (pi - atan(4/3)) - 1
    h = turn_term(np.array([0.0, np.pi / 2, np.pi - np.arctan(4 / 3)]))
    want = 1.1 * 60.0 + 3 * 2.0 + h.sum()
    assert abs(tour[:, 0].mean() - want) < 3 * 0.5 * np.sqrt(3 / draws) and np.all(tour[:, 1] == 0)
    # still air: the wind term adds nothing; in a 4 m/s wind at airspeed 20 the ratio is 0.2
    # (the posterior mean field's), and the site level's leg times carry d (0.2 - rbar)
    np.testing.assert_array_equal(site.leg_wind(p0, p1), [0.0, 0.0])
    windy = _constant_wind_site()
    np.testing.assert_allclose(windy.leg_wind(p0, p1), [0.2, 0.0], atol=1e-12)
    flat = LegOverhead(np.tile([0.1, 2.0, 1.0, 0.0], (5, 1)), np.zeros(5), np.inf, 10.0, 0.3, 100,
                       mean_wind_ratio=0.05)
    steep = replace(flat, coef=np.tile([0.1, 2.0, 1.0, 5.0], (5, 1)))
    quiet = np.zeros((windy.predictive, 2))
    gap = (replace(windy, overhead=steep).leg_times(p0, p1, quiet)
           - replace(windy, overhead=flat).leg_times(p0, p1, quiet))
    np.testing.assert_allclose(gap, np.tile([5.0 * (0.2 - 0.05), 0.0], (windy.predictive, 1)), atol=1e-9)


def test_round_trip_and_bad_overhead_datasets():
    """overhead_to_dataset / overhead_from_dataset keeps every draw and attribute (a constant
    noise sd included); a missing variable, wrong schema or negative noise is one InputError."""
    rng = np.random.default_rng(4)
    for offset in (5.0, np.inf):
        ov = LegOverhead(rng.normal(0, 0.1, (50, 4)), rng.uniform(0.1, 1, 50), offset, 8.0, 0.4, 300,
                         -12.5, 7, 30, 0.35)
        back = overhead_from_dataset(overhead_to_dataset(ov))
        np.testing.assert_array_equal(back.coef, ov.coef)
        np.testing.assert_array_equal(back.noise_sd, ov.noise_sd)
        assert (back.noise_offset, back.t_ref, back.mean_turn, back.n_legs, back.log_evidence,
                back.seed, back.n_tours, back.mean_wind_ratio) == (offset, 8.0, 0.4, 300, -12.5, 7, 30, 0.35)
    ds = overhead_to_dataset(ov)
    # a file written before the wind term: schema 1, no overhead_wind, no mean_wind_ratio: d = 0
    old = ds.drop_vars("overhead_wind").assign_attrs(schema="hgm-leg-overhead-1")
    del old.attrs["mean_wind_ratio"]
    back = overhead_from_dataset(old)
    np.testing.assert_array_equal(back.coef[:, :3], ov.coef[:, :3])
    assert np.all(back.coef[:, 3] == 0) and back.mean_wind_ratio == 0.0
    bad = ds.copy(deep=True)
    bad["noise_sd"].values[0, 3] = -1.0
    for broken, match in ((ds.drop_vars("overhead_turn"), "lacks variable"),
                          (ds.drop_vars("overhead_wind"), "lacks variable"),
                          (ds.assign_attrs(schema="x"), "schema"), (bad, "noise_sd")):
        with pytest.raises(InputError, match="leg overhead") as info:
            overhead_from_dataset(broken)
        assert match in str(info.value)


@pytest.mark.parametrize("kw, match", [({"flown": np.full(20, np.nan)}, "finite"),
                                       ({"straight": np.zeros(20)}, "positive"),
                                       ({"theta": np.zeros(5)}, "one length"),
                                       ({"draws": 0}, "draws")])
def test_bad_regression_input_is_refused(kw, match):
    """Non-finite or impossible legs, mismatched lengths, no draws: one-line InputError."""
    args = {"straight": np.linspace(1, 20, 20), "flown": np.linspace(2, 21, 20), "theta": np.zeros(20)}
    args.update(kw)
    with pytest.raises(InputError, match=match):
        fit_overhead(**args)


def test_noise_offsets_include_a_constant_sd():
    """The evidence can choose a constant noise sd (inf among the offsets) and picks it for
    homoscedastic legs."""
    assert np.inf in NOISE_OFFSETS
    rng = np.random.default_rng(2)
    t = rng.uniform(2, 30, 2000)
    ov = fit_overhead(t, t + 1.0 + 0.3 * rng.standard_normal(2000), np.zeros(2000))
    assert ov.noise_offset >= 20.0


def test_diagnose_reports_the_overhead_and_checks_log_chunks_without_it():
    """site_summary carries the overhead's posterior means (printed by format_site); the
    leg check of log chunks (which follow the flown track) ignores the overhead."""
    from hgm.diagnose import format_site
    from hgm.site_diagnose import leg_time_check, site_summary

    logs, tours, _, _, _ = _flights(12, seed=5)
    bare = _still_site()
    site = fit_leg_overhead(bare, logs, tours, config=SYNTH)
    summary = site_summary(site)
    ov = summary["overhead"]
    assert ov["legs"] == 72 and ov["flights"] == 12
    assert site.overhead is not None and abs(ov["constant"] - site.overhead.coef[:, 1].mean()) < 1e-12
    assert "per-leg overhead (72 legs, 12 flights)" in format_site(summary)
    assert site_summary(bare)["overhead"] is None
    for a, b in zip(leg_time_check(site, logs[:3]), leg_time_check(bare, logs[:3]), strict=True):
        np.testing.assert_array_equal(a, b)


def test_leg_data_in_chunks_is_the_same(monkeypatch):
    """leg_data predicts the straight legs in chunks: 7 legs a chunk gives the same times."""
    import hgm.flown_legs as fl

    logs, tours, _, _, _ = _flights(3, seed=6)
    site = _constant_wind_site()
    whole = fl.leg_data(site, logs, tours)
    monkeypatch.setattr(fl, "CHUNK_LEGS", 7)
    chunked = fl.leg_data(site, logs, tours)
    np.testing.assert_array_equal(chunked.straight, whole.straight)
    np.testing.assert_array_equal(chunked.wind, whole.wind)
    assert np.all(whole.wind > 0)


def _constant_wind_site() -> SiteLevel:
    """A site level of a 4 m/s easterly with per-cell variation (obs_sd 1 m/s)."""
    site = _still_site()
    fld = np.broadcast_to([4.0, 0.0], site.field.shape).copy()
    return replace(site, field=fld, hyper={**site.hyper, "obs_sd": np.ones((1, 40))})


def _two_flights(rng: np.random.Generator, a: float, b: float, noise: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """12 legs in two flights: straight times 1-9 s, flown ``(1 + a) T + b + noise``."""
    t = rng.uniform(1.0, 9.0, 12)
    y = np.maximum((1 + a) * t + b + noise * rng.standard_normal(12), 0.0)
    return t, y, np.zeros(12), np.repeat([0, 1], 6)


def test_draws_stay_where_a_leg_takes_time_with_two_flights(monkeypatch):
    """With two flights sigma's posterior is heavy-tailed and some untruncated draws put the
    scale term a at or below -1; the fit redraws them (the posterior truncated to a > -1):
    every draw is above -1, and with a single round of draws allowed the same data is refused."""
    import hgm.leg_overhead as lo

    t, y, th, tour = _two_flights(np.random.default_rng(3), a=0.05, b=0.3, noise=1.5)
    ov = fit_overhead(t, y, th, tour=tour, draws=2000, seed=1)
    assert np.all(ov.coef[:, 0] > -1)
    monkeypatch.setattr(lo, "MAX_REDRAWS", 1)
    with pytest.raises(InputError, match="scale term a at or below -1"):
        fit_overhead(t, y, th, tour=tour, draws=2000, seed=1)


def test_logs_that_put_a_below_minus_one_are_refused():
    """Flown times that shrink faster than the straight times grow (a = -1.5, well measured)
    leave no posterior mass above -1: one InputError, not a LegOverhead that fails later."""
    t, y, th, tour = _two_flights(np.random.default_rng(4), a=-1.5, b=6.0, noise=0.01)
    with pytest.raises(InputError, match="scale term a at or below -1"):
        fit_overhead(t, y, th, tour=tour, draws=200, seed=0)
