"""Demonstrations in a site: flight logs (no wind), their physics, the oracle, determinism,
resume, bad input and old files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from hgm.errors import InputError
from hgm.sim.demos import (
    LOG_VARIABLES,
    VARIABLES,
    DemoConfig,
    DemoSite,
    generate_demos,
    has_flight_logs,
    iter_demonstrations,
    iter_flight_logs,
    load_demos,
    make_mission,
    mission_streams,
    parts_dir,
    write_dataset,
)
from hgm.sim.demos.generate import day_site
from hgm.sim.expert.garf import GARFConfig
from hgm.sim.motion import fly
from hgm.sim.site import Site, make_site, save_site, wind_at

TINY_GARF = GARFConfig(population=8, offspring=8, generations=8, sweep_starts=2)
#: A uniform wind (m/s) of the test site: the mean of the log residual must equal it.
WIND = (4.0, -3.0)


def tiny(site: DemoSite | None, missions: int = 4, chunk_size: int = 2, seed: int = 3,
         **kw) -> DemoConfig:
    """A small demos configuration in ``site``: 8 targets, 2 UAVs, 1 obstacle."""
    return DemoConfig(missions=missions, targets=8, uavs=2, seed=seed, obstacles=1,
                      chunk_size=chunk_size, garf=TINY_GARF, site=site, **kw)


def content(path) -> xr.Dataset:
    """A file's dataset without the wall-clock timing (the one non-reproducible value)."""
    return load_demos(path).drop_vars("expert_seconds")


def uniform_site(u: float, v: float, gust_sd: float = 0.0) -> Site:
    """A site with the same wind (u, v) everywhere over [0, 1000] m x [0, 1000] m."""
    x = (np.arange(4) + 0.5) * 250.0
    return Site(x, x, np.full((4, 4), u), np.full((4, 4), v), gust_sd=gust_sd)


@pytest.fixture(scope="module")
def sites(tmp_path_factory):
    """Site files: 'uniform' (WIND, no gusts), 'gusty' (gusts, hidden obstacles, daily
    variation), 'breezy' (seed 1)."""
    d = tmp_path_factory.mktemp("sites")
    paths = {"uniform": d / "uniform.nc", "gusty": d / "gusty.nc", "breezy": d / "breezy.nc"}
    save_site(uniform_site(*WIND), paths["uniform"])
    save_site(make_site("gusty", 2), paths["gusty"])
    save_site(make_site("breezy", 1), paths["breezy"])
    return {k: DemoSite.load(p) for k, p in paths.items()}


@pytest.fixture(scope="module")
def gusty_run(tmp_path_factory, sites):
    """An uninterrupted in-process run in the gusty site with daily wind: (config, path)."""
    path = tmp_path_factory.mktemp("gusty") / "demos.nc"
    config = tiny(sites["gusty"], daily=True)
    generate_demos(path, config, workers=1)
    return config, path


@pytest.fixture(scope="module")
def uniform_run(tmp_path_factory, sites):
    """A run of 3 missions, 3 UAVs each, in the uniform-wind site: (config, path)."""
    path = tmp_path_factory.mktemp("uniform") / "demos.nc"
    config = DemoConfig(missions=3, targets=12, uavs=3, seed=5, obstacles=0,
                        garf=TINY_GARF, site=sites["uniform"])
    generate_demos(path, config, workers=1)
    return config, path


def test_logs_hold_no_wind(gusty_run):
    """A site run holds exactly the demos and log variables (none of them a wind), and its
    attributes are scalars or strings (the site's path and hash, never its field)."""
    _, path = gusty_run
    ds = load_demos(path)
    assert set(ds.data_vars) == set(VARIABLES) | set(LOG_VARIABLES)
    assert [n for n in ds.variables if "wind" in str(n)] == ["wind_limited_s"]
    for k, v in ds.attrs.items():
        assert np.ndim(v) == 0, k
    assert ds.attrs["site_sha256"] and ds.attrs["expert"] == "blind"
    assert json.loads(ds.attrs["config"])["site"]["daily"] is True


def test_log_variables_are_checksummed(gusty_run):
    """Every log variable carries HDF5's fletcher32 filter, like the other variables."""
    import h5py

    _, path = gusty_run
    with h5py.File(path, "r") as f:
        assert {n for n in LOG_VARIABLES if f[n].fletcher32} == set(LOG_VARIABLES)


def test_site_demonstrations_are_the_flights_of_their_day(gusty_run):
    """Each stored flight equals fly() in the day's wind with the mission's gust stream, and
    no target lies within d0 of a hidden obstacle (missions redrawn from their stream)."""
    config, path = gusty_run
    ds = load_demos(path)
    hidden = config.site.site.hidden
    for d in iter_demonstrations(ds):
        mission = make_mission(config, d.index)
        assert d.mission.to_json() == mission.to_json()
        site = day_site(config, d.index)
        assert not np.array_equal(site.u, config.site.site.u)  # the day's wind differs
        flight = fly(mission, d.routes, config.motion, site=site,
                     seed=mission_streams(config.seed, d.index).gust)
        np.testing.assert_allclose(d.flight.pos, flight.pos, rtol=1e-6, atol=1e-3)
        gap = np.hypot(*(mission.points[:, None, :] - hidden[None, :, :2]).transpose(2, 0, 1))
        assert np.all(gap - hidden[None, :, 2] > mission.d0)
    still = tiny(None)  # the same seed without a site: the first draws
    redrawn = [make_mission(config, m).to_json() != make_mission(still, m).to_json()
               for m in range(config.missions)]
    assert any(redrawn)  # the rule was exercised: some first draw came too close
    np.testing.assert_array_equal(ds["wind_limited_s"].values >= 0, True)


def test_log_fixes_are_the_flight_plus_gnss_noise(uniform_run):
    """GNSS residuals against the recorded positions at the fix times have mean 0 and sd
    sigma = 3 m (tolerance 10 % on the sd, 4 standard errors on the mean)."""
    config, path = uniform_run
    ds = load_demos(path)
    dt = float(ds.attrs["dt"])
    res = []
    for log in iter_flight_logs(ds):
        k = np.rint(log.t / dt).astype(int)
        pos = ds["motion_pos"].values[log.mission, log.uav, k].astype(float)
        res.append(log.gnss - pos)
        assert log.airspeed == 20.0
        assert log.gnss_sigma == 3.0 and log.air.shape == (log.t.size - 1, 2)
        np.testing.assert_allclose(np.diff(log.t), 1.0 / config.gnss_rate, atol=1e-9)
    r = np.concatenate(res).ravel()
    assert r.size > 500
    assert abs(r.std() - 3.0) < 0.3 and abs(r.mean()) < 4 * 3.0 / np.sqrt(r.size)


def test_log_motion_residual_is_the_wind(uniform_run):
    """In a uniform wind without gusts, gnss[k+1] - gnss[k] - dt * air[k] averages to the
    wind (within 0.1 m/s per component) over the airborne intervals (all but the last of
    each log, in which the UAV lands part-way)."""
    _, path = uniform_run
    parts = []
    for log in iter_flight_logs(load_demos(path)):
        step = np.diff(log.gnss, axis=0) - np.diff(log.t)[:, None] * log.air
        parts.append(step[:-1] / np.diff(log.t)[:-1, None])
    mean = np.concatenate(parts).mean(axis=0)
    np.testing.assert_allclose(mean, WIND, atol=0.1)


def test_same_seed_same_site_file_whatever_workers_chunks_or_resume(tmp_path, gusty_run,
                                                                   sites):
    """In a site: 2 workers with chunks of 3, and an interrupted run resumed, give the
    in-process file; another seed differs in its logs."""
    config, ref = gusty_run
    pool = tmp_path / "pool.nc"
    generate_demos(pool, tiny(sites["gusty"], daily=True, chunk_size=3), workers=2)
    assert content(pool).identical(content(ref))
    resumed = tmp_path / "resumed.nc"

    def stop(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_demos(resumed, config, workers=1, callback=stop)
    generate_demos(resumed, config, workers=1, resume=True)
    assert content(resumed).identical(content(ref))
    other = tmp_path / "other.nc"
    generate_demos(other, tiny(sites["gusty"], daily=True, missions=1, seed=4), workers=1)
    assert not np.array_equal(load_demos(other)["log_gnss"].values[0, 0, :5],
                              load_demos(ref)["log_gnss"].values[0, 0, :5])


def test_resume_refuses_another_site(tmp_path, sites):
    """An unfinished run in one site does not resume when the site file's content changed
    (the hash is named), in another site file, without a site or with another expert."""
    path, site_file = tmp_path / "demos.nc", tmp_path / "site.nc"
    save_site(make_site("breezy", 1), site_file)

    def stop(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_demos(path, tiny(DemoSite.load(site_file)), workers=1, callback=stop)
    save_site(make_site("breezy", 2), site_file)
    with pytest.raises(InputError, match="site.sha256"):
        generate_demos(path, tiny(DemoSite.load(site_file)), workers=1, resume=True)
    with pytest.raises(InputError, match="site.path"):
        generate_demos(path, tiny(sites["uniform"]), workers=1, resume=True)
    with pytest.raises(InputError, match="site"):
        generate_demos(path, tiny(None), workers=1, resume=True)
    with pytest.raises(InputError, match="expert"):
        generate_demos(path, tiny(sites["breezy"], expert="oracle"), workers=1, resume=True)


def test_site_that_does_not_cover_the_area_or_is_unflyable_is_refused(tmp_path):
    """A site over half the area, or a 25 m/s wind (> v_max = 20 m/s) everywhere: one-line
    InputError before any work (no parts directory, no output)."""
    small, strong = tmp_path / "small.nc", tmp_path / "strong.nc"
    save_site(make_site("breezy", 1, area=(500.0, 500.0)), small)
    save_site(uniform_site(25.0, 0.0), strong)
    out = tmp_path / "demos.nc"
    for site, match in ((small, "reaches outside the site grid"), (strong, "exceeds v_max")):
        with pytest.raises(InputError, match=match):
            generate_demos(out, tiny(DemoSite.load(site)), workers=1)
        assert not out.exists() and not parts_dir(out).exists()


@pytest.mark.parametrize("bad, match", [
    ({"gnss_rate": 3.0}, "does not divide"), ({"gnss_rate": 0.3}, "does not divide"),
    ({"gnss_sigma": -1.0}, "GNSS sigma"), ({"expert": "psychic"}, "expert"),
])
def test_bad_log_options_are_refused(sites, bad, match):
    """A fix rate that does not divide the 1 Hz recorded rate, a negative sigma or an
    unknown expert: InputError."""
    with pytest.raises(InputError, match=match):
        tiny(sites["uniform"], **bad)


@pytest.mark.parametrize("bad", [{"expert": "oracle"}, {"daily": True}, {"gnss_rate": 0.5}])
def test_site_options_without_a_site_are_refused(bad):
    """The oracle, the day's wind or log options without a site: InputError naming 'site'."""
    with pytest.raises(InputError, match="needs a site"):
        tiny(None, **bad)


def test_half_rate_logs_average_the_air_velocity_over_two_samples(tmp_path, sites, uniform_run):
    """At 0.5 Hz the fixes are every 2 s at the 1 Hz run's even samples and the air
    velocity is the mean of the two 1 s means (float32 tolerance)."""
    config, ref = uniform_run
    path = tmp_path / "half.nc"
    half = DemoConfig(missions=1, targets=12, uavs=3, seed=5, obstacles=0, garf=TINY_GARF,
                      site=sites["uniform"], gnss_rate=0.5, gnss_sigma=0.0)
    generate_demos(path, half, workers=1)
    full = {(g.mission, g.uav): g for g in iter_flight_logs(load_demos(ref)) if g.mission == 0}
    logs = list(iter_flight_logs(load_demos(path)))
    assert logs
    for log in logs:
        f = full[(log.mission, log.uav)]
        np.testing.assert_array_equal(log.t, f.t[: 2 * log.t.size: 2])
        n = log.air.shape[0]
        np.testing.assert_allclose(log.air, f.air[: 2 * n].reshape(n, 2, 2).mean(1), atol=1e-4)


def test_run_without_a_site_has_no_logs(tmp_path):
    """Without a site the file holds today's variables only (no logs) and 'site': null."""
    path = tmp_path / "calm.nc"
    generate_demos(path, tiny(None, missions=1), workers=1)
    ds = load_demos(path)
    assert set(ds.data_vars) == set(VARIABLES) and not has_flight_logs(ds)
    assert list(iter_flight_logs(ds)) == [] and json.loads(ds.attrs["config"])["site"] is None


def test_version_1_file_loads_as_a_run_without_logs(tmp_path, gusty_run):
    """A version-1 file (no logs) loads with no flight logs; a version-1 file holding log
    variables, and a version-2 file missing one, are refused naming the problem."""
    _, path = gusty_run
    ds = load_demos(path)
    attrs = {k: v for k, v in ds.attrs.items() if k != "attrs_sha256"}
    old = tmp_path / "v1.nc"
    write_dataset(ds.drop_vars(list(LOG_VARIABLES)), old, {**attrs, "schema_version": 1})
    v1 = load_demos(old)
    assert not has_flight_logs(v1) and list(iter_flight_logs(v1)) == []
    assert len(list(iter_demonstrations(v1))) == ds.sizes["mission"]
    mixed = tmp_path / "mixed.nc"
    write_dataset(ds, mixed, {**attrs, "schema_version": 1})
    with pytest.raises(InputError, match="version 1 but holds flight-log"):
        load_demos(mixed)
    partial = tmp_path / "partial.nc"
    write_dataset(ds.drop_vars("log_air"), partial, attrs)
    with pytest.raises(InputError, match="lacks the demos variable 'log_air'"):
        load_demos(partial)


def test_corrupt_log_values_are_refused(tmp_path, gusty_run):
    """A NaN GNSS fix inside a log, or fix times that go backwards: InputError naming the
    variable and the mission."""
    _, path = gusty_run
    ds = load_demos(path)
    attrs = {k: v for k, v in ds.attrs.items() if k != "attrs_sha256"}
    gnss = ds["log_gnss"].values.copy()
    gnss[1, 0, 2, 0] = np.nan
    t = ds["log_t"].values.copy()
    t[0, 1, 3] = t[0, 1, 1]
    for name, arr, match in (("log_gnss", gnss, "log_gnss of mission 1"),
                             ("log_t", t, "log_t of mission 0 is not increasing")):
        bad = tmp_path / f"{name}.nc"
        write_dataset(ds.assign({name: (ds[name].dims, arr)}), bad, attrs)
        with pytest.raises(InputError, match=match):
            load_demos(bad)


def _tour_times(cost: np.ndarray, routes) -> np.ndarray:
    """Closed tour time of each route on a leg-time matrix (node 0 the depot)."""
    return np.array([sum(cost[a, b] for a, b in zip([0, *np.add(r, 1)], [*np.add(r, 1), 0],
                                                    strict=True)) for r in routes])


def test_oracle_plans_are_no_worse_than_blind_on_true_leg_times(sites):
    """On 4 seeded missions (N = 10, Q = 2) in a breezy site, with the repulsion penalty
    off so that both experts minimise their makespan alone, the oracle's makespan in
    true leg times (s) is at most the blind plan's (and the oracle reports it)."""
    from hgm.sim.expert.garf import solve
    from hgm.sim.expert.oracle import oracle_cost, solve_oracle

    garf = GARFConfig(population=16, offspring=16, generations=40, repulsion_weight=0.0)
    site = sites["breezy"].site
    gains = []
    for m in range(4):
        mission = make_mission(DemoConfig(missions=1, targets=10, uavs=2, seed=m, obstacles=0),
                               0)
        cost = oracle_cost(mission, site)
        blind = _tour_times(cost, solve(mission, garf, seed=1).routes).max()
        oracle = solve_oracle(mission, site, garf, seed=1)
        flown = _tour_times(cost, oracle.routes).max()
        np.testing.assert_allclose(oracle.makespan_length, flown, rtol=1e-9)
        assert flown <= blind * (1 + 1e-9)
        gains.append(blind / flown)
    assert max(gains) > 1.0  # the wind changed at least one plan


def test_oracle_cost_is_the_wind_triangle_time_in_a_uniform_wind(sites):
    """oracle_cost in a uniform wind equals the closed-form wind-triangle leg time."""
    from hgm.sim.expert.oracle import oracle_cost

    mission = make_mission(DemoConfig(missions=1, targets=5, uavs=1, obstacles=0), 0)
    cost = oracle_cost(mission, sites["uniform"].site)
    p = mission.points
    d = p[None, :, :] - p[:, None, :]
    length = np.hypot(d[..., 0], d[..., 1])
    e = d / np.where(length > 0, length, 1.0)[..., None]
    w = wind_at(sites["uniform"].site, p[:1])[0]
    along = e @ w
    cross = e[..., 0] * w[1] - e[..., 1] * w[0]
    g = along + np.sqrt(mission.v_max ** 2 - cross ** 2)
    np.testing.assert_allclose(cost, np.where(length > 0, length / g, 0.0), rtol=1e-9)


def test_noise_free_log_residual_is_the_wind_at_each_interval(tmp_path):
    """In a breezy field without gusts and GNSS noise, each airborne interval's
    (gnss[k+1] - gnss[k]) / dt - air[k] is the site's wind at the interval's midpoint:
    median error below 0.05 m/s and every error below 0.25 m/s (measured 0.02 and 0.10 in
    a mean wind of 6 m/s: the path curves within an interval at a turn)."""
    b = make_site("breezy", 4)
    site_file = tmp_path / "breezy-still.nc"
    save_site(Site(b.x, b.y, b.u, b.v), site_file)
    config = DemoConfig(missions=2, targets=10, uavs=2, seed=1, obstacles=0, garf=TINY_GARF,
                        site=DemoSite.load(site_file), gnss_sigma=0.0)
    path = tmp_path / "demos.nc"
    generate_demos(path, config, workers=1)
    errors = []
    for log in iter_flight_logs(load_demos(path)):
        dt = np.diff(log.t)[:-1, None]
        residual = np.diff(log.gnss, axis=0)[:-1] / dt - log.air[:-1]
        mid = 0.5 * (log.gnss[:-2] + log.gnss[1:-1])
        errors.append(np.hypot(*(residual - wind_at(b, mid)).T))
    e = np.concatenate(errors)
    assert e.size > 100 and np.median(e) < 0.05 and e.max() < 0.25, (np.median(e), e.max())
