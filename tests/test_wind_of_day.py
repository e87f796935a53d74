"""The wind-of-the-day bench's days (hgm.inference.bench.wind_of_day)."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.bench.wind_of_day import day_multiplier, day_of, oracle_routes
from hgm.sim.site import make_site, wind_of_day


def test_day_multiplier_is_the_one_wind_of_day_applies():
    """The day's field equals the site's field times day_multiplier (complex), for 5 day seeds."""
    site = make_site("breezy", 3)
    for s in range(5):
        day = wind_of_day(site, s)
        np.testing.assert_allclose(day.u + 1j * day.v,
                                   day_multiplier(site, s) * (site.u + 1j * site.v), atol=1e-12)


def test_days_differ_from_the_mean_strength_by_the_asked_share():
    """day_of picks days with |strength - 1| >= 0.2, deterministic in (seed, mission)."""
    site = make_site("breezy", 3)
    picks = [day_of(site, 0, i, 0.2) for i in range(20)]
    assert all(abs(abs(m) - 1.0) >= 0.2 for _, m in picks)
    assert picks == [day_of(site, 0, i, 0.2) for i in range(20)]
    assert len({s for s, _ in picks}) == 20
    with pytest.raises(InputError, match="no daily variation"):
        day_of(make_site("calm", 0), 0, 0, 0.2)


def test_oracle_is_at_least_as_good_as_every_start_on_the_true_leg_times():
    """oracle_routes' longest tour on the day's true leg times is <= that of its own GA-RF
    solve and of each given start (no repulsion term, so fitness is the longest tour)."""
    from hgm.sim.expert.garf import GARFConfig
    from hgm.sim.expert.oracle import oracle_cost, solve_oracle
    from hgm.sim.metrics import route_costs
    from hgm.sim.mission import random_mission

    m = random_mission(5, n_targets=12, uavs=3)
    day = wind_of_day(make_site("breezy", 3), 1)
    garf = GARFConfig(population=8, offspring=8, generations=15, repulsion_weight=0.0)
    order = np.argsort(np.hypot(*(m.targets - m.depot).T))
    starts = [[[int(i) for i in part] for part in np.array_split(order, 3)],
              [[int(i) for i in order], [], []]]
    cost = oracle_cost(m, day)
    got = route_costs(cost, oracle_routes(m, day, starts, garf, seed=0)).max()
    own = solve_oracle(m, day, garf, seed=0).routes
    for r in [own, *starts]:
        assert got <= route_costs(cost, r).max() + 1e-9


def test_the_bench_never_hands_the_sites_daily_variation_to_the_learner(monkeypatch):
    """wind_of_day_trial builds its monitors from the OnlineConfig it is given (DailyPrior
    passed through unchanged), never from site.daily_strength_sd / daily_direction_sd_deg."""
    import hgm.inference.bench.wind_of_day as bench

    seen = []

    class Spy(bench.OnlineFlight):
        def __init__(self, mission, wm, config=None, seed=0, replan=None):  # noqa: ANN001
            seen.append(config.daily)
            raise RuntimeError("stop")

    monkeypatch.setattr(bench, "OnlineFlight", Spy)
    monkeypatch.setattr(bench, "plan", lambda *a, **k: type("P", (), {"routes": [[0], [1]]})())
    monkeypatch.setattr(bench, "fly", lambda *a, **k: None)
    from hgm.inference.control.online_flight import OnlineConfig
    from hgm.sim.mission import random_mission
    from hgm.site_online import DailyPrior

    daily = DailyPrior(0.123, 4.56)
    m = random_mission(5, n_targets=4, uavs=2)
    with pytest.raises(RuntimeError, match="stop"):
        bench.wind_of_day_trial(m, None, make_site("breezy", 3), 1, 0, 0,  # type: ignore[arg-type]
                                OnlineConfig(daily=daily))
    assert seen == [daily]
