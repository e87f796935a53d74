"""Learning in flight end to end: fly's monitor -> online site update -> surprise -> replan."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.control.online_flight import OnlineConfig, OnlineFlight, remaining_completion
from hgm.inference.planning import replan as replan_module
from hgm.sim.mission import random_mission
from hgm.sim.motion import fly
from hgm.sim.site import Site, make_site, wind_at
from hgm.site_grid import SiteGrid
from hgm.site_level import SiteLevel

GRID = SiteGrid((1000.0, 1000.0), nx=10, ny=10)


def _scaled(site: Site, scale: float) -> Site:
    return Site(site.x, site.y, scale * site.u, scale * site.v, site.gust_sd, site.gust_time_scale,
                site.hidden)


def _learned(site: Site, airspeed: float) -> SiteLevel:
    """A site level that learned the mean day well: the true cell winds plus 0.2 m/s draws."""
    rng = np.random.default_rng(0)
    cells = wind_at(site, GRID.centres())
    fld = cells[None, None] + 0.2 * rng.standard_normal((1, 40, GRID.n_cells, 2))
    hyper = {"field_variance": np.ones((1, 40)), "lengthscale": np.ones((1, 40)),
             "obs_sd": np.full((1, 40), 0.5), "cell_sd": np.ones((1, 40)),
             "mean_wind": np.zeros((1, 40, 2))}
    return SiteLevel(GRID, airspeed, fld, hyper, predictive=32, seed=0)


@pytest.fixture(scope="module")
def setting(aif_model):  # noqa: ANN001, ANN201
    """A 10-target, 3-UAV mission, the breezy truth and the tiny world model with a learned site level."""
    m = random_mission(11, n_targets=10, uavs=3)
    site = make_site("breezy", 2)
    return m, site, replace(aif_model, site=_learned(site, float(m.v_max)))


def _routes(m) -> list[list[int]]:  # noqa: ANN001
    rel = m.targets - m.depot
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))
    return [[int(i) for i in part] for part in np.array_split(order, m.uavs)]


def test_learning_in_flight_recovers_a_strong_day_without_touching_the_flight(setting):
    """On a 1.5 x day, replans off: the posterior |m| ends within 8 % of 1.5, the flight unchanged."""
    m, site, wm = setting
    day = _scaled(site, 1.5)
    mon = OnlineFlight(m, wm, OnlineConfig(max_replans=0), seed=1)
    watched = fly(m, _routes(m), site=day, seed=4, monitor=mon.monitor())
    plain = fly(m, _routes(m), site=day, seed=4)
    assert np.array_equal(watched.pos, plain.pos)
    assert abs(abs(mon.checks[-1].multiplier) - 1.5) < 0.08 * 1.5
    assert sum(c.n_obs for c in mon.checks) > 50


def test_a_strong_day_triggers_a_replan_from_the_mid_flight_positions(setting):
    """On a 1.5 x day the surprise crosses the threshold, replan_remaining gets the last fixes
    (within 15 m of the flown positions) and the alive UAVs, and the flight still visits every target."""
    m, site, wm = setting
    calls = []

    def spy(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202 - the real replan, recorded
        out = replan_module.replan_remaining(*args, **kwargs)
        calls.append((args, out))
        return out

    mon = OnlineFlight(m, wm, OnlineConfig(), seed=1, replan=spy)
    f = fly(m, _routes(m), site=_scaled(site, 1.5), seed=4, monitor=mon.monitor())
    assert f.completed
    hit = [c for c in mon.checks if c.replanned]
    assert hit and all(c.surprise > OnlineConfig().threshold for c in hit)
    assert len(calls) == len(hit)
    (mission, wm_used, positions, remaining, alive, *_), out = calls[0]
    assert wm_used.site.kind == "online" and alive.dtype == bool
    k = int(round(hit[0].t / f.t[1]))
    assert np.max(np.hypot(*(positions - f.pos[:, k]).T)) < 15.0
    assert sorted(x for r in out.routes for x in r) == sorted(x for r in remaining for x in r)


def test_remaining_completion_is_the_longest_priced_route(setting):
    """remaining_completion equals the largest sum of the site's priced legs position -> targets -> depot."""
    from hgm.inference.planning.site_outcomes import site_leg_cost

    m, _, wm = setting
    pos = np.array([[100.0, 200.0], [800.0, 300.0], m.depot])
    routes = [[0, 1], [2], []]
    cost = site_leg_cost(wm.site, m)
    legs = [cost(np.array([pos[0], m.targets[0], m.targets[1]]),
                 np.array([m.targets[0], m.targets[1], m.depot])).sum(),
            cost(np.array([pos[1], m.targets[2]]), np.array([m.targets[2], m.depot])).sum()]
    assert remaining_completion(wm.site, m, pos, routes) == pytest.approx(max(legs), rel=1e-12)


def test_online_flight_needs_a_site_level_and_valid_settings(aif_model):
    """A model without a site level, or a non-positive threshold, is refused in one line."""
    m = random_mission(11, n_targets=10, uavs=3)
    with pytest.raises(InputError, match="site level"):
        OnlineFlight(m, replace(aif_model, site=None))
    with pytest.raises(InputError, match="threshold"):
        OnlineConfig(threshold=0.0)
