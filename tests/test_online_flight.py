"""Learning in flight end to end: fly's monitor -> online site update -> surprise -> replan."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.control.online_flight import OnlineConfig, OnlineFlight, current_objective
from hgm.inference.planning import replan as replan_module
from hgm.sim import motion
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


def test_current_objective_counts_a_uav_flying_home(setting):
    """With UAV 0 far out and flying home (no targets left) the current objective is its leg
    home (longest), priced by leg_pricing as the replan prices it; the total adds the others."""
    from hgm.inference.planning.planner import PlannerConfig, Weights, mission_scale
    from hgm.inference.planning.site_outcomes import leg_pricing

    m, _, wm = setting
    near = [int(i) for i in np.argsort(np.hypot(*(m.targets - m.depot).T))[:2]]
    pos = np.array([_far(m), m.depot + 1.0, m.depot + 2.0])
    routes = [[], [near[0]], [near[1]]]
    alive = np.ones(3, dtype=bool)
    cost, _ = leg_pricing(wm, m, mission_scale(m), True)

    def price(*pts: np.ndarray) -> float:
        p = np.array(pts)
        return float(np.sum(cost(p[:-1], p[1:])))

    legs = [price(pos[0], m.depot), price(pos[1], m.targets[near[0]], m.depot),
            price(pos[2], m.targets[near[1]], m.depot)]
    assert legs[0] == max(legs)
    got = current_objective(m, wm, pos, routes, alive, PlannerConfig())
    assert got == pytest.approx(legs[0], rel=1e-9)
    total = PlannerConfig(weights=Weights(time=0.0, distance=1.0))
    assert current_objective(m, wm, pos, routes, alive, total) == pytest.approx(sum(legs), rel=1e-9)


def test_a_replan_is_flown_only_when_it_beats_the_current_routes_like_for_like(setting):
    """A replan predicting 0.5 % below the current objective (a UAV flying home the longest) is
    flown at min_gain 0 and refused at min_gain 0.01: both sides are priced on one problem."""
    from hgm.inference.planning.replan import Replan

    m, site, wm = setting
    snap = _snapshot(m)
    now = current_objective(m, wm, snap.gnss[:, -1, :], [list(r) for r in snap.remaining],
                            ~snap.landed, OnlineConfig().planner)
    for gain, flown in ((0.0, True), (0.01, False)):
        def stub(mission, wm_, positions, current, *rest):  # noqa: ANN001, ANN002, ANN202
            return Replan([list(r)[::-1] for r in current], 0.995 * now, 0.0)

        mon = OnlineFlight(m, wm, OnlineConfig(min_gain=gain, learn=False), seed=1, replan=stub)
        assert (mon._replan(snap) is not None) == flown


def _far(m) -> np.ndarray:  # noqa: ANN001
    """The area's corner farthest from the depot, 5 % inside."""
    w, h = m.area
    corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]])
    c = corners[np.argmax(np.hypot(*(corners - m.depot).T))]
    return c + 0.05 * (np.array([w, h]) / 2 - c)


def _snapshot(m):  # noqa: ANN001, ANN202
    """A hand-made snapshot: UAV 0 far out flying home, UAVs 1, 2 near the depot with targets."""
    from hgm.sim.flight_monitor import InFlight

    pos = np.array([_far(m), m.depot + 1.0, m.depot + 2.0])[:, None, :]
    z = np.zeros((3, 1, 2))
    return InFlight(np.array([50.0]), pos, z, z, np.ones((3, 1), bool), [[0], [], []],
                    [[], [1, 2], [3]], np.zeros(3, bool))


class _Poisoned(motion._WindFlight):
    """The autopilot's wind estimate readable only inside its own step (the truth side)."""

    inside = False

    @property
    def est(self) -> np.ndarray:  # noqa: D102
        if not _Poisoned.inside:
            raise AssertionError("the autopilot's wind estimate was read outside the autopilot")
        return self._est

    @est.setter
    def est(self, value: np.ndarray) -> None:
        self._est = value

    def step(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201, D102
        _Poisoned.inside = True
        try:
            return super().step(*args, **kwargs)
        finally:
            _Poisoned.inside = False


def test_the_learner_never_reads_the_autopilots_wind_estimate(setting, monkeypatch):
    """With the onboard estimate poisoned outside the autopilot the online flight still runs,
    learns a 1.5 x day within 8 % from the fixes alone, and flies the same as unpoisoned."""
    m, site, wm = setting
    day = _scaled(site, 1.5)
    plain = OnlineFlight(m, wm, OnlineConfig(max_replans=0), seed=1)
    f0 = fly(m, _routes(m), site=day, seed=4, monitor=plain.monitor())
    monkeypatch.setattr(motion, "_WindFlight", _Poisoned)
    mon = OnlineFlight(m, wm, OnlineConfig(max_replans=0), seed=1)
    f1 = fly(m, _routes(m), site=day, seed=4, monitor=mon.monitor())
    assert np.array_equal(f0.pos, f1.pos)
    assert mon.checks == plain.checks
    assert abs(abs(mon.checks[-1].multiplier) - 1.5) < 0.08 * 1.5


def test_online_flight_needs_a_site_level_and_valid_settings(aif_model):
    """A model without a site level, a non-positive threshold or a wind window shorter than
    the monitor period plus the lag is refused in one line."""
    m = random_mission(11, n_targets=10, uavs=3)
    with pytest.raises(InputError, match="site level"):
        OnlineFlight(m, replace(aif_model, site=None))
    with pytest.raises(InputError, match="threshold"):
        OnlineConfig(threshold=0.0)
    with pytest.raises(InputError, match="wind window"):
        OnlineConfig(every=60.0)
