"""Planning on the site level's predicted leg times (issue 11): outcomes, information, choice."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.planning.choice import term_influence
from hgm.inference.planning.planner import PlannerConfig, plan
from hgm.inference.planning.scoring import Weights
from hgm.inference.planning.site_outcomes import (
    completion_samples,
    matrix_tour_costs,
    outcome_risk,
    predict_leg_times,
    tour_time_samples,
)
from hgm.sim.mission import random_mission
from hgm.site_field import HYPER_NAMES
from hgm.site_grid import SiteGrid
from hgm.site_information import cell_passes, information_gain
from hgm.site_level import SiteLevel, StillAir

WIND = np.array([8.0, 0.0])


def uniform_site(wind: np.ndarray = WIND, draws: int = 6, spread: float = 0.0, obs_sd: float = 1e-9,
                 area: tuple[float, float] = (1000.0, 1000.0), airspeed: float = 20.0) -> SiteLevel:
    """A site level whose every draw is the uniform wind ``wind`` (plus ``spread`` m/s of
    seeded per-draw, per-cell variation) and whose pass-to-pass noise is ``obs_sd``."""
    grid = SiteGrid(area=area, nx=5, ny=5)
    rng = np.random.default_rng(4)
    field = wind + spread * rng.standard_normal((1, draws, grid.n_cells, 2))
    hyper = {k: np.full((1, draws), 1.0) for k in HYPER_NAMES}
    hyper["obs_sd"] = np.full((1, draws), obs_sd)
    hyper["mean_wind"] = np.broadcast_to(wind, (1, draws, 2)).copy()
    return SiteLevel(grid, airspeed, field, hyper, predictive=draws)


def triangle_time(p0: np.ndarray, p1: np.ndarray, wind: np.ndarray, v: float) -> float:
    """Closed-form time of a straight leg in a uniform wind (wind triangle)."""
    d = p1 - p0
    length = float(np.linalg.norm(d))
    if length == 0:
        return 0.0
    u = d / length
    cross = u[0] * wind[1] - u[1] * wind[0]
    return length / (float(u @ wind) + math.sqrt(v * v - cross * cross))


def test_matrix_tour_costs_match_a_leg_by_leg_sum() -> None:
    """Tour costs on an asymmetric matrix (padded orders, stacked matrices) equal the
    explicit sum depot -> targets -> depot."""
    rng = np.random.default_rng(0)
    cost = rng.uniform(1, 10, (3, 7, 7))
    orders = np.array([[2, 0, 5, -1, -1], [4, 3, 1, 0, 5], [-1, -1, -1, -1, -1]])
    got = matrix_tour_costs(cost, orders)
    for s, (r, o) in itertools.product(range(3), enumerate(orders)):
        nodes = [0] + [int(c) + 1 for c in o if c >= 0] + [0]
        want = sum(cost[s, a, b] for a, b in zip(nodes[:-1], nodes[1:], strict=True)) if len(nodes) > 2 else 0
        assert got[s, r] == pytest.approx(want, rel=1e-12)
    assert np.allclose(tour_time_samples(cost, [[2, 0, 5], [4, 3, 1, 0, 5], []]), got)


def test_predicted_leg_times_are_the_wind_triangle_and_asymmetric() -> None:
    """In a uniform predicted wind every entry of the matrix is the closed-form wind-triangle
    time (to 1e-9 relative), and upwind legs take longer than their reverse."""
    m = random_mission(3, n_targets=6, uavs=2)
    legs = predict_leg_times(uniform_site(), m, samples=4)
    pts = m.points
    for a, b in itertools.permutations(range(len(pts)), 2):
        assert legs.mean[a, b] == pytest.approx(triangle_time(pts[a], pts[b], WIND, m.v_max), rel=1e-9)
    east = [(a, b) for a, b in itertools.permutations(range(len(pts)), 2) if pts[b][0] > pts[a][0] + 50]
    assert all(legs.mean[a, b] < legs.mean[b, a] for a, b in east)
    assert legs.samples.shape == (4, len(pts), len(pts)) and np.all(np.diag(legs.mean) == 0)


def test_outcome_risk_is_the_mean_preference_with_the_launch_schedule() -> None:
    """The risk is the sample mean of time * completion / T + distance * mean tour / T,
    completion counting the take-off schedule (longest tour first, 3 s apart)."""
    m = random_mission(5, n_targets=4, uavs=2)
    times = np.stack([np.full((5, 5), 10.0), np.full((5, 5), 20.0)])
    for t in times:
        np.fill_diagonal(t, 0.0)
    routes = [[0, 1, 2], [3]]  # tours of 4 and 2 legs
    w = Weights(time=1.0, distance=0.5, clearance=0.0)
    risk, done = outcome_risk(m, routes, times, 100.0, w)
    assert np.allclose(done, [40.0, 80.0])  # the longer tour takes off first, at t = 0
    want = np.mean([(40 + 0.5 * (40 + 20) / 2) / 100, (80 + 0.5 * (80 + 40) / 2) / 100])
    assert risk == pytest.approx(want, rel=1e-12)
    swapped = [[3], [0, 1, 2]]  # the short tour takes off 3 s after the long one
    assert np.allclose(completion_samples(m, swapped, tour_time_samples(times, swapped)), [40.0, 80.0])
    assert np.allclose(completion_samples(m, [[0], [1, 2, 3]], np.array([[20.0, 20.0]])), [23.0])


def test_information_gain_counts_passes_and_saturates() -> None:
    """Gaussian information of cell passes: a leg along one cell row counts one pass per
    cell it crosses; a second identical pass adds less than the first; a posterior with
    no spread, or still air, teaches nothing."""
    site = uniform_site(spread=2.0, obs_sd=1.0)
    p0, p1 = np.array([[10.0, 100.0]]), np.array([[990.0, 100.0]])
    passes = cell_passes(site.grid, p0, p1)
    assert passes.sum() == pytest.approx(980.0 / 200.0, rel=1e-9) and passes.max() <= 1.0
    once = information_gain(site, p0, p1)
    twice = information_gain(site, np.vstack([p0, p0]), np.vstack([p1, p1]))
    assert 0 < once < twice < 2 * once
    var = site.field.reshape(-1, site.grid.n_cells, 2).var(0)
    want = 0.5 * np.log1p(passes[:, None] * var).sum()  # obs_sd = 1
    assert once == pytest.approx(want, rel=1e-12)
    assert information_gain(uniform_site(spread=0.0, obs_sd=1.0), p0, p1) == 0.0
    assert information_gain(StillAir(20.0), p0, p1) == 0.0


def test_term_influence_against_a_hand_count() -> None:
    """Pairs reordered by a term and its decisiveness, counted by hand on three options."""
    out = term_influence({"a": np.array([0.0, 1.0, 2.0]), "b": np.array([3.0, 0.0, 0.5])})
    # totals 3, 1, 2.5 -> order 1 < 2 < 0; without b: 0 < 1 < 2 (all 3 pairs flip but (1, 2))
    assert out["b"]["reordered"] == 2 and out["b"]["decisive"] == 1
    # without a: 3, 0, 0.5 -> order 1 < 2 < 0, the same as the total's
    assert out["a"]["reordered"] == 0 and out["a"]["decisive"] == 0 and out["a"]["pairs"] == 3


@pytest.fixture(scope="module")
def windy_model(aif_model):  # noqa: ANN001, ANN201
    """The session's tiny world model with a site level of an 11 m/s east wind over the
    southern 400 m of the area and calm air elsewhere (a valley)."""
    site = uniform_site()
    south = site.grid.centres()[:, 1] < 400.0
    field = np.where(south[None, None, :, None], np.array([11.0, 0.0]), 0.0)
    return replace(aif_model, site=replace(site, field=np.broadcast_to(field, site.field.shape).copy()))


def test_the_site_plan_is_faster_in_the_predicted_wind(windy_model) -> None:  # noqa: ANN001
    """With the outcome preference alone (beta = 0: no habit prior to trade time for),
    the plan made on the predicted leg times completes no later, in the predicted wind,
    than the plan made on straight legs (same search budget), and the plan reports the
    predicted completion of its own routes (checked by the closed-form wind triangle)."""
    wins = 0
    w = Weights(beta=0.0)
    for seed in range(3):
        m = random_mission(20 + seed, n_targets=10, uavs=3)
        site_plan = plan(m, windy_model, PlannerConfig(seed=seed, weights=w))
        still_plan = plan(m, windy_model, PlannerConfig(seed=seed, use_site=False, weights=w))
        legs = predict_leg_times(windy_model.site, m, 4)
        done = [completion_samples(m, p.routes, tour_time_samples(legs.samples, p.routes)).mean()
                for p in (site_plan, still_plan)]
        assert done[0] <= done[1] + 1e-9
        wins += done[0] < done[1] - 1e-6
        assert site_plan.scores["site"]["predicted_completion"] == pytest.approx(done[0], rel=1e-9)
        assert "site level" in site_plan.info["planned_on"] and "site" not in still_plan.scores
    assert wins >= 2  # the wind changes the plan on most missions


def test_the_refined_plan_is_the_least_free_energy_and_says_what_decided(windy_model) -> None:  # noqa: ANN001
    """The chosen refined plan minimises risk + abnormality + information over the refined
    population, and the plan file's ``decided`` counts every level's terms."""
    m = random_mission(31, n_targets=10, uavs=3)
    p = plan(m, windy_model, PlannerConfig(seed=1, weights=Weights(lam=-1.0)))
    terms = p.info["refined"]["terms"]
    beta = Weights().beta
    assert np.allclose(terms["information"], [-beta * i for i in terms["information_nats"]])
    total = np.add(np.add(terms["risk"], terms["abnormality"]), terms["information"])
    assert np.allclose(terms["total"], total)
    # the plan's own site score, recomputed from its routes: risk and information
    site = p.scores["site"]
    legs = predict_leg_times(windy_model.site, m, PlannerConfig().site_samples)
    from hgm.inference.planning.planner import clearance_shortfall
    from hgm.inference.planning.site_outcomes import plan_information

    risk, _ = outcome_risk(m, p.routes, legs.samples, mission_time_scale(m), Weights(lam=-1.0),
                           clearance_shortfall(m, p.routes, legs.mean))
    assert site["risk"] == pytest.approx(risk, rel=1e-9)
    nats = plan_information(windy_model.site, m, p.routes)
    assert site["information_nats"] == pytest.approx(nats, rel=1e-9)
    decided = p.info["decided"]
    assert set(decided) == {"mission", "refinement", "route", "motion"}
    assert set(decided["refinement"]) == {"risk", "abnormality", "information"}
    n = len(terms["total"])
    assert all(v["pairs"] == n * (n - 1) // 2 for v in decided["refinement"].values())


def mission_time_scale(m) -> float:  # noqa: ANN001
    """The planner's time scale of a mission (its length scale over v_max)."""
    from hgm.inference.planning.planner import mission_scale

    return mission_scale(m) / m.v_max


def overhead_site(noise_sd: float = 0.8) -> SiteLevel:
    """:func:`uniform_site` with spread plus a per-leg overhead of known coefficients
    (a = 2 %, b = 0.5 s, c = 0.3 s/rad) and noise."""
    from hgm.leg_overhead import LegOverhead

    ov = LegOverhead(coef=np.tile([0.02, 0.5, 0.3, 0.0], (6, 1)), noise_sd=np.full(6, noise_sd),
                     noise_offset=5.0, t_ref=20.0, mean_turn=0.5, n_legs=100, seed=3)
    return replace(uniform_site(spread=1.0, obs_sd=0.3), overhead=ov)


def test_predicted_matrix_is_the_same_in_blocks_and_its_mean_is_noise_free(monkeypatch) -> None:
    """With a per-leg overhead: the sample matrices do not depend on how the legs are cut
    into blocks (the noise belongs to the node pair), and the mean matrix the search reads
    is the noise-free expectation (equal to the site's own prediction with zero noise)."""
    import hgm.inference.planning.site_outcomes as so

    site = overhead_site()
    m = random_mission(8, n_targets=9, uavs=2)
    whole = predict_leg_times(site, m, 6)
    monkeypatch.setattr(so, "LEG_BLOCK", 7)
    cut = predict_leg_times(site, m, 6)
    assert np.array_equal(whole.samples, cut.samples) and np.array_equal(whole.mean, cut.mean)
    pts = m.points
    a, b = np.array([1, 4, 7]), np.array([3, 0, 2])
    level = replace(site, airspeed=m.v_max, predictive=6)
    expected = level.leg_times(pts[a], pts[b], eps=np.zeros((6, 3))).mean(0)
    assert np.allclose(whole.mean[a, b], expected, rtol=1e-12)
    assert not np.allclose(whole.samples.mean(0)[a, b], expected, rtol=1e-6)  # the samples are noisy
    price = so.site_leg_cost(site, m, 6)
    assert np.allclose(price(pts[a], pts[b]), expected, rtol=1e-12)
    assert np.allclose(price(pts[a][::-1], pts[b][::-1]), expected[::-1], rtol=1e-12)


def test_too_many_site_samples_are_refused() -> None:
    """A sample stack beyond the memory budget is a one-line InputError naming the limit."""
    import hgm.inference.planning.site_outcomes as so

    with pytest.raises(InputError, match="use at most"):
        so.check_budget(4096, 501)


def test_no_site_level_plans_as_before(aif_model) -> None:  # noqa: ANN001
    """A model without a site level plans exactly as with ``use_site=False``."""
    m = random_mission(41, n_targets=10, uavs=3)
    assert plan(m, aif_model).routes == plan(m, aif_model, PlannerConfig(use_site=False)).routes
    assert aif_model.site is None


def test_a_mission_outside_the_site_level_is_refused(windy_model) -> None:  # noqa: ANN001
    """A mission area larger than the site level's is a one-line InputError saying by how much."""
    m = random_mission(42, n_targets=10, uavs=3, area=(1200.0, 1000.0))
    with pytest.raises(InputError, match="by 200 m east"):
        plan(m, windy_model)


def test_new_target_eqs_6_and_8_price_legs_with_the_site(windy_model) -> None:  # noqa: ANN001
    """Eqs. 6 and 8 with the site's leg prices: the straight-line pricer reproduces the
    default exactly, and with the site's pricer the extra cost of the chosen UAV is the
    predicted detour (leg times through the valley wind, checked leg by leg)."""
    from hgm.inference.planning.division import new_city_uav, straight_length
    from hgm.inference.planning.ordering import insertion_position
    from hgm.inference.planning.planner import mission_scale, tables_for
    from hgm.inference.planning.site_outcomes import leg_pricing

    m = random_mission(51, n_targets=11, uavs=3)
    routes = [list(r) for r in plan(m, windy_model, PlannerConfig(seed=0)).routes]
    city = routes[0].pop(len(routes[0]) // 2)  # taken out, then offered as the new city
    w = Weights()
    tabs = tables_for(windy_model, w.eps)
    g = windy_model.geometry(m)
    scale = mission_scale(m)
    kw = {"tables": tabs["mission"], "weights": w}
    plain = new_city_uav(windy_model, g, m, routes, city, scale=scale, **kw)
    priced = new_city_uav(windy_model, g, m, routes, city, scale=scale, leg_cost=straight_length, **kw)
    assert plain.index == priced.index and np.array_equal(plain.total, priced.total)
    cost, t_scale = leg_pricing(windy_model, m, scale)
    assert cost is not None and t_scale == pytest.approx(scale / m.v_max)
    c6 = new_city_uav(windy_model, g, m, routes, city, scale=t_scale, leg_cost=cost, **kw)
    u, j = int(c6.chosen), int(c6.extra["insertion"][int(c6.chosen)])
    path = np.vstack([m.depot, m.targets[routes[u]], m.depot])
    want = (cost(path[j:j + 1], m.targets[city][None]) + cost(m.targets[city][None], path[j + 1:j + 2])
            - cost(path[j:j + 1], path[j + 1:j + 2]))
    assert c6.extra["extra_length"][u] == pytest.approx(float(want[0]), rel=1e-9)
    c8 = insertion_position(windy_model, g, m, routes[u], city, tables=tabs["route"], weights=w,
                            scale=t_scale, leg_cost=cost)
    for pos, length in zip(c8.alternatives, c8.extra["lengths"], strict=True):
        order = routes[u][:pos] + [city] + routes[u][pos:]
        pts = np.vstack([m.depot, m.targets[order], m.depot])
        assert length == pytest.approx(float(cost(pts[:-1], pts[1:]).sum()), rel=1e-9)


def test_site_replan_trial_against_the_resolve(windy_model) -> None:  # noqa: ANN001
    """The new-target trial on the site's prices returns a ratio to GA-RF's re-solve on
    the same predicted times between 0.9 (GA-RF is a heuristic: an insertion may beat it a
    little) and 1.5, and a decision timed in CPU seconds."""
    from hgm.inference.bench.site_replan import site_replan_trial
    from hgm.sim.expert.garf import GARFConfig

    m = random_mission(61, n_targets=10, uavs=3)
    out = site_replan_trial(m, windy_model, seed=0, garf=GARFConfig(generations=40))
    assert 0.9 < out["ratio"] < 1.5 and out["absorb_cpu_seconds"] > 0
