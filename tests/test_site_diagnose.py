"""The site level's diagnostics: wind map, leg-time predictive checks, summary, CLI option."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from synthetic_logs import breezy, random_logs

from hgm.cli import main
from hgm.diagnose import site_section
from hgm.errors import InputError
from hgm.sim.site import make_site, wind_at
from hgm.site_diagnose import (
    WindMap,
    interval_check,
    leg_time_check,
    log_legs,
    map_rmse,
    save_wind_map,
    site_summary,
    wind_map,
)
from hgm.site_level import SiteFitConfig, fit_site_level

AREA = (1000.0, 1000.0)
CONFIG = SiteFitConfig(nx=5, ny=4, basis=4, chains=2, warmup=100, samples=100, predictive=60,
                       seed=1)


@pytest.fixture(scope="module")
def small_level():  # noqa: ANN201
    """A site level fitted by NUTS to 6 seeded synthetic logs in the breezy field (5 x 4 cells)."""
    logs, _, _ = random_logs(breezy(), 6, seed=11)
    return fit_site_level(logs, AREA, CONFIG), logs


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def test_wind_map_numbers_are_the_posterior_mean_and_sd(small_level) -> None:  # noqa: ANN001
    """Each cell's map entry is the mean / sd over all chains and draws of its field draws,
    the speed and direction are those of the mean vector, at the grid's cell centres."""
    level, _ = small_level
    m = wind_map(level)
    g = level.grid
    assert m.u.shape == (g.ny, g.nx)
    for iy in range(g.ny):
        for ix in range(g.nx):
            draws = level.field[:, :, iy * g.nx + ix, :].reshape(-1, 2)
            np.testing.assert_allclose([m.u[iy, ix], m.v[iy, ix]], draws.mean(0), rtol=1e-12)
            np.testing.assert_allclose([m.sd_u[iy, ix], m.sd_v[iy, ix]], draws.std(0, ddof=1),
                                       rtol=1e-12)
            ang = np.degrees(np.arctan2(draws.mean(0)[1], draws.mean(0)[0]))
            assert m.direction_deg[iy, ix] == pytest.approx(ang, abs=1e-9)
    np.testing.assert_allclose(m.speed, np.hypot(m.u, m.v))
    np.testing.assert_allclose(m.x, (np.arange(g.nx) + 0.5) * AREA[0] / g.nx)
    np.testing.assert_allclose(m.y, (np.arange(g.ny) + 0.5) * AREA[1] / g.ny)
    assert np.all(m.sd > 0), "a posterior with 2 x 100 draws has a positive sd in every cell"


def test_wind_map_png_has_a_third_panel_only_with_the_truth(small_level, tmp_path: Path) -> None:  # noqa: ANN001
    """The map is written as a PNG; given a site, a third (truth) panel widens it by half."""
    level, _ = small_level
    m = save_wind_map(level, tmp_path / "map.png")
    w2, h2 = _png_size(tmp_path / "map.png")
    save_wind_map(level, tmp_path / "truth.png", make_site("breezy", 0))
    w3, h3 = _png_size(tmp_path / "truth.png")
    assert h2 == h3 and w3 == pytest.approx(1.5 * w2, rel=0.02)
    np.testing.assert_array_equal(m.u, wind_map(level).u)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png", "truth.png"], "no temp left"


def _map_of(u: np.ndarray, v: np.ndarray, x: np.ndarray, y: np.ndarray) -> WindMap:
    zero = np.zeros_like(u)
    return WindMap(x, y, u, v, zero, zero, np.hypot(u, v), np.degrees(np.arctan2(v, u)), zero)


def test_map_rmse_against_the_truth_at_the_cell_centres() -> None:
    """A map equal to the site's wind at its centres has RMSE 0; a (3, 4) m/s offset in
    every cell gives 5; the offset in one cell of n gives 5 / sqrt(n) (closed form)."""
    site = make_site("breezy", 3)
    x, y = (np.arange(7) + 0.5) * 1000 / 7, (np.arange(5) + 0.5) * 1000 / 5
    gx, gy = np.meshgrid(x, y)
    tw = wind_at(site, np.column_stack([gx.ravel(), gy.ravel()])).reshape(5, 7, 2)
    u, v = tw[..., 0], tw[..., 1]
    assert map_rmse(_map_of(u, v, x, y), site) == pytest.approx(0.0, abs=1e-12)
    assert map_rmse(_map_of(u + 3.0, v + 4.0, x, y), site) == pytest.approx(5.0, rel=1e-12)
    u1, v1 = u.copy(), v.copy()
    u1[2, 4] += 3.0
    v1[2, 4] -= 4.0
    assert map_rmse(_map_of(u1, v1, x, y), site) == pytest.approx(5.0 / np.sqrt(35), rel=1e-12)


def test_interval_check_on_a_known_answer() -> None:
    """With predictive samples 0, 1, ..., 100 the 90 % interval is [5, 95]: of observations
    5, 50, 95.5, 4.9 the first two are inside (coverage 1/2), median errors known."""
    pred = np.tile(np.arange(101.0)[:, None], (1, 4))
    obs = np.array([5.0, 50.0, 95.5, 4.9])
    c = interval_check(pred, obs)
    np.testing.assert_allclose(c.lo, 5.0)
    np.testing.assert_allclose(c.hi, 95.0)
    np.testing.assert_array_equal(c.inside, [True, True, False, False])
    assert c.coverage == 0.5
    assert c.median_abs_error == pytest.approx(np.median(np.abs(50.0 / obs - 1)))
    with pytest.raises(InputError, match="disagree"):
        interval_check(pred, obs[:3])


def test_log_legs_cut_the_logs_fix_to_fix(small_level) -> None:  # noqa: ANN001
    """Chunks start and end at the logs' own fixes, ``span`` s apart, followed along the fixes
    every ``sub`` s; durations from the log times (1 Hz logs)."""
    _, logs = small_level
    legs = log_legs(logs[:1], span=30.0, sub=5.0)
    lg = logs[0]
    idx = np.arange(0, lg.n_fixes, 30)
    np.testing.assert_allclose(legs.durations, np.diff(lg.t[idx]))
    k = np.arange(0, idx[-1] + 1, 5)
    np.testing.assert_array_equal(legs.starts, lg.gnss[k[:-1]])
    np.testing.assert_array_equal(legs.ends, lg.gnss[k[1:]])
    np.testing.assert_array_equal(np.bincount(legs.chunk), np.full(idx.size - 1, 6))
    with pytest.raises(InputError, match="span"):
        log_legs(logs, span=0.0)


def test_leg_check_and_summary_of_a_fitted_level(small_level, tmp_path: Path) -> None:  # noqa: ANN001
    """The check scores the level's own predictions on held-out logs, and the site section
    writes site_wind.png and a JSON-ready dict with the level's NUTS diagnostics."""
    level, _ = small_level
    held, _, _ = random_logs(breezy(), 2, seed=99)
    c = leg_time_check(level, held)
    legs = log_legs(held)
    sub = level.leg_times(legs.starts, legs.ends)
    direct = interval_check(np.stack([sub[:, legs.chunk == j].sum(1)
                                      for j in range(legs.durations.size)], axis=1), legs.durations)
    obs = legs.durations
    np.testing.assert_array_equal(c.inside, direct.inside)
    assert 0.0 <= c.coverage <= 1.0 and c.observed.size == obs.size
    s = site_section(level, tmp_path, None)
    _png_size(tmp_path / "site_wind.png")
    d = level.diagnostics
    assert s["convergence"] == {"r_hat_max": d.r_hat_max, "ess_bulk_min": d.ess_bulk_min,
                                "divergences": d.divergences, "nuts_seconds": d.nuts_seconds}
    assert s["mean_speed_max"] == pytest.approx(float(wind_map(level).speed.max()))
    assert json.loads(json.dumps(site_summary(level, c)))["leg_check"]["n_legs"] == obs.size


def test_site_option_on_a_model_without_a_site_level(aif_model_file: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """``hgm diagnose MODEL --site SITE.nc`` on a model without a site level: exit 2, one
    error line, no output directory."""
    from hgm.sim.site import save_site

    save_site(make_site("breezy", 0), tmp_path / "site.nc")
    try:
        code = main(["diagnose", str(aif_model_file), "-o", str(tmp_path / "out"),
                     "--site", str(tmp_path / "site.nc")])
    except SystemExit as exc:
        code = int(exc.code or 0)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no site level" in err[0], err
    assert not (tmp_path / "out").exists()


class _WithSite:
    """A loaded world model seen with a site level (until WorldModel.site lands)."""

    def __init__(self, wm: object, site: object) -> None:
        self._wm, self.site = wm, site

    def __getattr__(self, name: str) -> object:
        return getattr(self._wm, name)


def test_diagnose_writes_the_site_map_when_the_model_has_a_site_level(
        aif_model_file: Path, small_level, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,  # noqa: ANN001
        capsys: pytest.CaptureFixture[str]) -> None:
    """``hgm diagnose MODEL -o DIR --site SITE.nc --held-out-logs DEMOS.nc`` on a model
    with a site level writes site_wind.png (three panels: the truth beside the map),
    site_legs.png and a ``site`` section whose leg check scores the demos' logs."""
    import hgm.model_file
    from hgm.flight_log import FlightLog
    from hgm.sim.demos import DemoConfig, generate_demos, iter_flight_logs, load_demos
    from hgm.sim.demos.flight_log import DemoSite
    from hgm.sim.expert.garf import GARFConfig
    from hgm.sim.site import save_site

    level, _ = small_level
    real = hgm.model_file.model_from_idata
    monkeypatch.setattr(hgm.model_file, "model_from_idata",
                        lambda idata, source="model": _WithSite(real(idata, source), level))
    save_site(make_site("breezy", 0), tmp_path / "site.nc")
    demos = tmp_path / "held.nc"
    generate_demos(demos, DemoConfig(missions=1, targets=6, uavs=2, seed=5,
                                     garf=GARFConfig(generations=5, population=8, offspring=8),
                                     site=DemoSite.load(tmp_path / "site.nc")), workers=1)
    logs = [FlightLog(a.t, a.gnss, a.air, a.gnss_sigma, a.airspeed)
            for a in iter_flight_logs(load_demos(demos))]
    code = main(["diagnose", str(aif_model_file), "-o", str(tmp_path / "out"),
                 "--site", str(tmp_path / "site.nc"), "--held-out-logs", str(demos)])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    expected = site_summary(level, leg_time_check(level, logs))
    assert summary["site"] == json.loads(json.dumps(expected))
    assert summary["site"]["leg_check"]["n_legs"] == log_legs(logs).durations.size > 0
    _png_size(tmp_path / "out" / "site_legs.png")
    save_wind_map(level, tmp_path / "two.png")
    w3, _ = _png_size(tmp_path / "out" / "site_wind.png")
    assert w3 == pytest.approx(1.5 * _png_size(tmp_path / "two.png")[0], rel=0.02)
    assert "site level (posterior, 5 x 4 cells)" in capsys.readouterr().out
