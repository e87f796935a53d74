"""The site file: interpolation, gusts, wind of the day, synthetic kinds, bad input."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from hgm.errors import InputError
from hgm.sim.site import (
    Site,
    check_covers,
    check_flyable,
    check_hidden_clear,
    gust_init,
    gust_step,
    load_site,
    make_site,
    save_site,
    to_dataset,
    wind_at,
    wind_of_day,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "formats" / "site.md"


def linear_site() -> Site:
    """u = 1 + 0.01 x - 0.02 y, v = -2 + 0.005 x + 0.03 y on an 8 x 5 grid, 50 m cells."""
    x = 25.0 + 50.0 * np.arange(8)
    y = 100.0 + 50.0 * np.arange(5)
    gx, gy = np.meshgrid(x, y)
    return Site(x, y, 1 + 0.01 * gx - 0.02 * gy, -2 + 0.005 * gx + 0.03 * gy)


def test_bilinear_exact_on_linear_field():
    """Bilinear interpolation reproduces a linear field exactly inside the grid (1e-12)."""
    s = linear_site()
    rng = np.random.default_rng(0)
    p = rng.uniform([25.0, 100.0], [375.0, 300.0], size=(7, 11, 2))
    got = wind_at(s, p)
    assert got.shape == (7, 11, 2)
    want = np.stack([1 + 0.01 * p[..., 0] - 0.02 * p[..., 1],
                     -2 + 0.005 * p[..., 0] + 0.03 * p[..., 1]], axis=-1)
    assert np.max(np.abs(got - want)) < 1e-12


def test_bilinear_matches_scipy_on_random_field():
    """On a random field the bilinear matches scipy's RegularGridInterpolator (1e-12)."""
    from scipy.interpolate import RegularGridInterpolator

    rng = np.random.default_rng(1)
    x, y = np.linspace(0, 900, 10), np.linspace(-50, 450, 6)
    u, v = rng.normal(size=(6, 10)), rng.normal(size=(6, 10))
    s = Site(x, y, u, v)
    p = rng.uniform([0, -50], [900, 450], size=(200, 2))
    ref = RegularGridInterpolator((y, x), u)(p[:, ::-1])
    assert np.max(np.abs(wind_at(s, p)[:, 0] - ref)) < 1e-12


def test_edge_hold_outside_grid():
    """Outside the grid the wind is the value at the nearest grid point of the hull."""
    s = linear_site()
    p = np.array([[-500.0, 200.0], [1e4, 1e4], [100.0, -3.0], [375.0, 300.0]])
    clipped = np.clip(p, [25.0, 100.0], [375.0, 300.0])
    assert np.array_equal(wind_at(s, p), wind_at(s, clipped))


def test_ou_gust_stationary_sd_and_correlation_time():
    """OU gusts: sd = gust_sd within 3 % and autocorrelation exp(-1) at lag T within 0.03
    (4000 chains x 2 components, dt = 0.5 s, T = 10 s, seeded)."""
    s = Site([0.0, 1.0], [0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 2)), gust_sd=2.5,
             gust_time_scale=10.0)
    rng = np.random.default_rng(42)
    g0 = gust_init((4000,), s, rng)
    g = g0
    for _ in range(20):  # 20 x 0.5 s = T
        g = gust_step(g, 0.5, s, rng)
    assert np.std(g) == pytest.approx(2.5, rel=0.03)
    corr = np.mean(g0 * g) / np.sqrt(np.mean(g0**2) * np.mean(g**2))
    assert corr == pytest.approx(math.exp(-1.0), abs=0.03)


def test_zero_gust_is_zero_and_draws_nothing():
    """gust_sd = 0 gives zero gusts and leaves the generator untouched."""
    s = linear_site()
    rng = np.random.default_rng(3)
    assert not gust_step(np.ones((4, 2)), 0.1, s, rng).any()
    assert rng.random() == np.random.default_rng(3).random()


def test_wind_of_day_scales_and_rotates_uniformly():
    """The day's wind is the field times one factor, rotated by one angle (every cell)."""
    s = make_site("breezy", 2)
    d = wind_of_day(s, 11)
    ratio = d.speed() / s.speed()
    assert np.allclose(ratio, ratio.flat[0]) and ratio.flat[0] != 1.0
    ang = np.angle((d.u + 1j * d.v) / (s.u + 1j * s.v))
    assert np.allclose(ang, ang.flat[0]) and ang.flat[0] != 0.0
    assert np.array_equal(wind_of_day(s, 11).u, d.u)
    calm_day = wind_of_day(Site(s.x, s.y, s.u, s.v), 11)  # no daily variation
    assert np.allclose(calm_day.u, s.u) and np.allclose(calm_day.v, s.v)


def test_wind_of_day_spread_matches_attributes():
    """Over 2000 days log-strength sd is daily_strength_sd and direction sd is
    daily_direction_sd_deg, each within 5 %."""
    s = make_site("valley", 1)
    k = np.unravel_index(np.argmax(s.speed()), s.u.shape)
    days = [wind_of_day(s, i) for i in range(2000)]
    w0 = s.u[k] + 1j * s.v[k]
    w = np.array([d.u[k] + 1j * d.v[k] for d in days])
    assert np.std(np.log(np.abs(w) / abs(w0))) == pytest.approx(s.daily_strength_sd, rel=0.05)
    assert np.degrees(np.std(np.angle(w / w0))) == pytest.approx(s.daily_direction_sd_deg, rel=0.05)


def test_round_trip_and_identical_bytes(tmp_path):
    """save/load round-trips every field; the same seed writes the same bytes."""
    s = make_site("gusty", 5)
    a, b = tmp_path / "a.nc", tmp_path / "b.nc"
    save_site(s, a)
    save_site(make_site("gusty", 5), b)
    assert a.read_bytes() == b.read_bytes()
    t = load_site(a)
    for name in ("x", "y", "u", "v", "hidden"):
        assert np.array_equal(getattr(t, name), getattr(s, name)), name
    for name in ("gust_sd", "gust_time_scale", "daily_strength_sd", "daily_direction_sd_deg"):
        assert getattr(t, name) == getattr(s, name), name
    with xr.open_dataset(a, engine="h5netcdf") as ds:
        assert ds["eastward_wind"].encoding.get("fletcher32") is True
        assert ds["northward_wind"].attrs["standard_name"] == "northward_wind"


def test_make_site_kinds():
    """calm is all zero; breezy has a ~5 m/s mean and a 10-11 m/s peak; valley is fast
    in a band and calm elsewhere; gusty has 3-6 hidden obstacles inside the area and
    stronger gusts; non-calm kinds vary by day."""
    for seed in range(4):
        calm, breezy = make_site("calm", seed), make_site("breezy", seed)
        valley, gusty = make_site("valley", seed), make_site("gusty", seed)
        assert calm.is_calm and not calm.u.any() and calm.daily_strength_sd == 0
        assert 10.0 - 1e-6 <= breezy.speed().max() <= 11.0 + 1e-6
        assert 3.0 < np.mean(breezy.speed()) < 7.0
        sp = valley.speed()
        assert sp.max() >= 10.0 and np.mean(sp < 0.5) > 0.4 and np.mean(sp > 8.0) > 0.1
        assert 3 <= gusty.hidden.shape[0] <= 6 and gusty.gust_sd > breezy.gust_sd
        h = gusty.hidden
        assert np.all(h[:, :2] - h[:, 2:] >= 0) and np.all(h[:, :2] + h[:, 2:] <= 1000)
        for s in (breezy, valley, gusty):
            assert s.daily_strength_sd == 0.25 and s.daily_direction_sd_deg == 20.0
    assert make_site("breezy", 0, area=(2000, 500)).extent == (0.0, 2000.0, 0.0, 500.0)


def test_make_site_bad_arguments():
    """Unknown kind, bad area or too coarse a resolution are InputErrors."""
    with pytest.raises(InputError, match="kind"):
        make_site("stormy", 0)
    with pytest.raises(InputError, match="area"):
        make_site("calm", 0, area=(0, 100))
    with pytest.raises(InputError, match="fewer than 2 cells"):
        make_site("calm", 0, area=(100, 100), resolution=80)


def good_dataset() -> xr.Dataset:
    return to_dataset(make_site("gusty", 1))


def _write(ds: xr.Dataset, path: Path) -> Path:
    ds.to_netcdf(path, engine="h5netcdf")
    return path


def _set(name, value):
    def f(ds):
        a = ds[name].values.copy()
        a[2, 3] = value
        ds[name] = (("y", "x"), a, ds[name].attrs)
        return ds
    return f


def _irregular(ds):
    x = ds["x"].values.copy()
    x[5] += 7.0
    return ds.assign_coords(x=x)


def _decreasing(ds):
    return ds.isel(y=slice(None, None, -1))


def _units(value):
    def f(ds):
        if value is None:
            del ds["eastward_wind"].attrs["units"]
        else:
            ds["eastward_wind"].attrs["units"] = value
        return ds
    return f


def _neg_gust(ds):
    ds.attrs["gust_sd"] = -1.0
    return ds


def _hidden_lengths(ds):
    r = ds["hidden_obstacle_radius"].values
    ds = ds.drop_vars("hidden_obstacle_radius")
    return ds.assign(hidden_obstacle_radius=("hidden_radius_dim", np.append(r, 5.0)))


def _hidden_radius(ds):
    ds["hidden_obstacle_radius"][0] = 0.0
    return ds


BAD = [
    ("NaN", _set("eastward_wind", np.nan), "NaN or infinite"),
    ("inf", _set("northward_wind", -np.inf), "NaN or infinite"),
    ("missing variable", lambda ds: ds.drop_vars("northward_wind"), "missing variable 'northward_wind'"),
    ("wrong dimensions", lambda ds: ds.transpose("x", "y", ...), r"dimensions \(y, x\)"),
    ("wrong units", _units("km/h"), "units"),
    ("missing units", _units(None), "units"),
    ("coordinate in km", lambda ds: ds.assign_coords(x=ds["x"].assign_attrs(units="km")),
     "coordinate x units"),
    ("coordinate units missing", lambda ds: ds.assign_coords(y=("y", ds["y"].values)),
     "coordinate y units"),
    ("text wind", lambda ds: ds.assign(eastward_wind=ds["eastward_wind"].astype(str)),
     "numeric"),
    ("irregular grid", _irregular, "regular"),
    ("non-increasing grid", _decreasing, "increasing"),
    ("one cell", lambda ds: ds.isel(x=slice(0, 1)), "at least 2 cells"),
    ("negative gust", _neg_gust, "gust_sd"),
    ("hidden lengths", _hidden_lengths, "one length"),
    ("hidden radius", _hidden_radius, "radius must be positive"),
]


@pytest.mark.parametrize("name,mutate,message", BAD, ids=[b[0] for b in BAD])
def test_bad_site_files(tmp_path, name, mutate, message):
    """Each bad-input class is one InputError line naming the problem."""
    path = _write(mutate(good_dataset()), tmp_path / "bad.nc")
    with pytest.raises(InputError, match=message) as exc:
        load_site(path)
    assert "\n" not in str(exc.value)


def test_unreadable_site_files(tmp_path):
    """A missing path, a directory and a file that is not netCDF are InputErrors."""
    text = tmp_path / "site.nc"
    text.write_text("eastward_wind = 3\n")
    for p, msg in ((tmp_path / "none.nc", "not found"), (tmp_path, "directory"),
                   (text, "not a readable netCDF")):
        with pytest.raises(InputError, match=msg):
            load_site(p)


@pytest.mark.parametrize("units", ["m s-1", "m/s", "m s**-1"])
def test_accepted_units_and_ignored_extras(tmp_path, units):
    """Three spellings of m/s load; other variables and attributes are ignored."""
    ds = good_dataset()
    for v in ("eastward_wind", "northward_wind"):
        ds[v].attrs["units"] = units
    ds["temperature"] = (("y", "x"), np.ones(ds["eastward_wind"].shape))
    ds.attrs["history"] = "regridded from a weather model"
    s = load_site(_write(ds, tmp_path / "ok.nc"))
    assert np.array_equal(s.u, ds["eastward_wind"].values)


def test_check_flyable_says_where():
    """A wind above v_max over most of the area is refused with its share and the worst
    point; a wind above v_max over a small corner only is accepted."""
    x = np.linspace(50, 950, 10)
    gx, gy = np.meshgrid(x, x)
    strong = Site(x, x, 15 + 0.02 * gx, np.zeros_like(gx))  # 16-34 m/s, fastest east
    with pytest.raises(InputError) as exc:
        check_flyable(strong, 20.0, (1000, 1000))
    msg = str(exc.value)
    m = re.search(r"over (\d+) % of the area, worst (\d+) m/s at \((\d+), (\d+)\) m", msg)
    assert m, msg
    assert 70 <= int(m.group(1)) <= 85 and int(m.group(2)) == 34 and int(m.group(3)) >= 950
    corner = Site(x, x, np.where((gx > 800) & (gy > 800), 30.0, 5.0), np.zeros_like(gx))
    check_flyable(corner, 20.0, (1000, 1000))


def test_check_covers_says_by_how_much():
    """A mission area or points beyond the grid's cells are refused, naming the sides
    and the overshoot; an area inside is accepted."""
    s = make_site("breezy", 0, area=(1000, 800))
    check_covers(s, (1000, 800))
    with pytest.raises(InputError, match=r"by 200 m east, 100 m north"):
        check_covers(s, (1200, 900))
    with pytest.raises(InputError, match=r"by 30 m west"):
        check_covers(s, np.array([[-30.0, 10.0], [500.0, 500.0]]))


def test_site_dataclass_validates():
    """The Site constructor refuses shapes that do not match the grid."""
    with pytest.raises(InputError, match=r"\(y, x\)"):
        Site([0.0, 1.0, 2.0], [0.0, 1.0], np.zeros((3, 2)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="gust_time_scale"):
        Site([0.0, 1.0], [0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 2)), gust_time_scale=0.0)


def test_docs_regrid_example_runs(tmp_path):
    """The worked example of docs/formats/site.md regrids a synthetic lat/lon field with a
    linear wind into a site file whose wind equals the field at the projected points."""
    code = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert code, "no python block in docs/formats/site.md"
    namespace: dict = {}
    exec(compile(code[0], str(DOC), "exec"), namespace)  # noqa: S102 - the doc's own example
    lat0, lon0 = 45.0, 6.0
    lat = np.linspace(lat0 - 0.02, lat0 + 0.02, 9)
    lon = np.linspace(lon0 - 0.03, lon0 + 0.03, 13)
    glon, glat = np.meshgrid(lon, lat)
    field = xr.Dataset({"u": (("latitude", "longitude"), 3 + 100 * (glon - lon0)),
                        "v": (("latitude", "longitude"), -1 + 50 * (glat - lat0))},
                       coords={"latitude": lat, "longitude": lon})
    out = tmp_path / "site.nc"
    namespace["regrid_to_site"](field, lat0, lon0, (1000.0, 1000.0), 50.0, out)
    s = load_site(out)
    r = 6371000.0
    lon_c = lon0 + np.degrees(s.x / (r * math.cos(math.radians(lat0))))
    lat_c = lat0 + np.degrees(s.y / r)
    assert np.allclose(s.u, 3 + 100 * (lon_c[None, :] - lon0), atol=1e-9)
    assert np.allclose(s.v, -1 + 50 * (lat_c[:, None] - lat0), atol=1e-9)


def test_check_hidden_clear():
    """A hidden obstacle covering a target, or within the margin of the depot, is refused
    naming both; clear points pass."""
    s = Site([0.0, 1000.0], [0.0, 1000.0], np.zeros((2, 2)), np.zeros((2, 2)),
             hidden=[[300.0, 300.0, 20.0], [700.0, 500.0, 30.0]])
    check_hidden_clear(s, [500.0, 500.0], [[100.0, 100.0], [900.0, 900.0]], margin=50.0)
    with pytest.raises(InputError, match="hidden obstacle 0 .* covers target 1"):
        check_hidden_clear(s, [500.0, 500.0], [[100.0, 100.0], [310.0, 300.0]])
    with pytest.raises(InputError, match="hidden obstacle 1 .* within 200 m of the depot"):
        check_hidden_clear(s, [500.0, 500.0], [[100.0, 100.0]], margin=200.0)
