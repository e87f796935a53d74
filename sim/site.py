"""The site: the operating area's persistent environment, read by the simulator only.

A site is the wind at flight altitude on a regular grid, its turbulence (gusts),
hidden static obstacles and its day-to-day variation (format: ``docs/formats/site.md``).
It moves the UAVs in :func:`hgm.sim.motion.fly`; nothing that plans, fits or
controls reads it (the world model learns it from flight logs).

- Wind ``W(x) = (eastward_wind, northward_wind)`` (m/s) on cell centres ``x``, ``y``
  (m, regular, increasing), interpolated bilinearly and held at the edge value outside
  the grid (:func:`wind_at`, vectorised over points).
- Gusts: per UAV a 2-D Ornstein-Uhlenbeck process ``dg = -g / T dt + s sqrt(2 / T) dB``
  (stationary sd ``s = gust_sd`` per component, correlation time ``T =
  gust_time_scale``), advanced by its exact discretisation (:func:`gust_step`).
- Hidden obstacles: circles ``(x, y, radius)`` no mission file shows.
- Wind of the day (:func:`wind_of_day`): the field scaled by ``exp(daily_strength_sd *
  xi_1)`` and rotated by ``daily_direction_sd_deg * xi_2`` degrees (``xi`` standard normal).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.fileio import atomic_path

#: Site kinds of :func:`make_site`.
SITE_KINDS = ("calm", "breezy", "valley", "gusty")
#: Units accepted for the wind components (CF ``m s-1`` and two common spellings).
WIND_UNITS = ("m s-1", "m/s", "m s**-1")
#: Units accepted for the coordinates ``x``, ``y``.
COORD_UNITS = ("m", "metre", "metres", "meter", "meters")
#: CF standard names of the two wind components, in (u, v) order.
WIND_NAMES = ("eastward_wind", "northward_wind")
#: An area is unflyable when the wind exceeds the airspeed over more than this fraction.
UNFLYABLE_FRACTION = 0.5
#: Relative tolerance of the regular-grid check (spacing of cell centres).
GRID_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class Site:
    """A site: ``x`` (nx,), ``y`` (ny,) cell centres (m, regular, increasing);
    ``u``, ``v`` (ny, nx) eastward / northward wind (m/s); ``gust_sd`` (m/s, per
    component) and ``gust_time_scale`` (s) of the OU gust; ``hidden`` (K, 3) hidden
    obstacle circles ``[x, y, radius]``; ``daily_strength_sd`` (relative) and
    ``daily_direction_sd_deg`` (deg) of the wind of the day."""

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    gust_sd: float = 0.0
    gust_time_scale: float = 60.0
    hidden: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    daily_strength_sd: float = 0.0
    daily_direction_sd_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "u", "v", "hidden"):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=float))
        for name in ("x", "y"):
            _check_axis(getattr(self, name), name)
        shape = (self.y.size, self.x.size)
        for name, label in zip(("u", "v"), WIND_NAMES, strict=True):
            a = getattr(self, name)
            if a.shape != shape:
                raise InputError(f"site {label} must have dimensions (y, x) = {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise InputError(f"site {label} holds {int(np.sum(~np.isfinite(a)))} NaN or "
                                 f"infinite value(s)")
        for name in ("gust_sd", "daily_strength_sd", "daily_direction_sd_deg"):
            _check_number(getattr(self, name), name, positive=False)
        _check_number(self.gust_time_scale, "gust_time_scale", positive=True)
        h = self.hidden.reshape(-1, 3) if self.hidden.size == 0 else self.hidden
        if h.ndim != 2 or h.shape[1] != 3:
            raise InputError(f"site hidden obstacles must be rows [x, y, radius], got shape "
                             f"{self.hidden.shape}")
        if not np.all(np.isfinite(h)):
            raise InputError("site hidden obstacles hold NaN or infinite values")
        if np.any(h[:, 2] <= 0):
            raise InputError(f"site hidden_obstacle_radius must be positive, got "
                             f"{h[np.argmin(h[:, 2]), 2]:g}")
        object.__setattr__(self, "hidden", h)
        for name in ("x", "y", "u", "v", "hidden"):
            getattr(self, name).setflags(write=False)

    @property
    def complex_wind(self) -> np.ndarray:
        """The wind on the grid as ``u + iv`` (ny, nx) (computed once)."""
        w = self.__dict__.get("_complex_wind")
        if w is None:
            w = self.u + 1j * self.v
            w.setflags(write=False)
            object.__setattr__(self, "_complex_wind", w)
        return w

    @property
    def spacing(self) -> tuple[float, float]:
        """Grid spacing ``(dx, dy)`` (m)."""
        return float(self.x[1] - self.x[0]), float(self.y[1] - self.y[0])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """Cells' outer edges ``(x0, x1, y0, y1)`` (m): centres plus half a cell."""
        dx, dy = self.spacing
        return (float(self.x[0] - dx / 2), float(self.x[-1] + dx / 2),
                float(self.y[0] - dy / 2), float(self.y[-1] + dy / 2))

    @property
    def is_calm(self) -> bool:
        """No wind anywhere, no gusts and no hidden obstacles (flies as still air)."""
        return bool(not self.u.any() and not self.v.any() and self.gust_sd == 0
                    and self.hidden.shape[0] == 0)

    def speed(self) -> np.ndarray:
        """Wind speed on the grid (ny, nx), m/s."""
        return np.hypot(self.u, self.v)


def _check_number(v: Any, name: str, positive: bool) -> None:
    ok = isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool) \
        and math.isfinite(float(v)) and (float(v) > 0 if positive else float(v) >= 0)
    if not ok:
        raise InputError(f"site attribute {name!r} must be a {'positive' if positive else 'non-negative'}"
                         f" finite number, got {v!r}")


def _check_axis(a: np.ndarray, name: str) -> None:
    if a.ndim != 1 or a.size < 2:
        raise InputError(f"site coordinate {name!r} needs at least 2 cells, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"site coordinate {name!r} holds NaN or infinite values")
    d = np.diff(a)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise InputError(f"site coordinate {name!r} must be increasing; {name}[{i + 1}] = "
                         f"{a[i + 1]:g} follows {a[i]:g}")
    if np.max(np.abs(d - d[0])) > GRID_RTOL * max(abs(d[0]), 1e-12):
        raise InputError(f"site coordinate {name!r} must be regular; spacings range from "
                         f"{d.min():g} to {d.max():g} m")


def wind_at(site: Site, xy: np.ndarray) -> np.ndarray:
    """Bilinear wind (..., 2) at points ``xy`` (..., 2), held at the edge value outside
    the grid (points are clipped to the cell centres' hull)."""
    xy = np.asarray(xy, dtype=float)
    w = wind_at_complex(site, xy[..., 0], xy[..., 1])
    return np.stack([w.real, w.imag], axis=-1)


def wind_at_complex(site: Site, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """:func:`wind_at` on coordinate arrays ``px``, ``py`` (...), as ``u + iv`` (...)."""
    fx, ix = _frac(site.x, px)
    fy, iy = _frac(site.y, py)
    a = site.complex_wind
    return (1 - fy) * ((1 - fx) * a[iy, ix] + fx * a[iy, ix + 1]) \
        + fy * ((1 - fx) * a[iy + 1, ix] + fx * a[iy + 1, ix + 1])


def _frac(axis: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell index ``i`` (lower corner) and fraction in [0, 1] of ``p`` clipped to ``axis``."""
    d = axis[1] - axis[0]
    s = np.clip((np.asarray(p, dtype=float) - axis[0]) / d, 0.0, axis.size - 1.0)
    i = np.minimum(s.astype(np.int64), axis.size - 2)
    return s - i, i


def gust_step(g: np.ndarray, dt: float, site: Site, rng: np.random.Generator) -> np.ndarray:
    """Advance OU gusts ``g`` (..., 2) by ``dt`` exactly: ``g' = g a + s sqrt(1 - a^2) xi``,
    ``a = exp(-dt / T)``. With ``gust_sd = 0`` returns zeros without drawing."""
    if site.gust_sd == 0:
        return np.zeros_like(g)
    a = math.exp(-dt / site.gust_time_scale)
    return g * a + site.gust_sd * math.sqrt(1.0 - a * a) * rng.standard_normal(g.shape)


def gust_init(shape: tuple[int, ...], site: Site, rng: np.random.Generator) -> np.ndarray:
    """Gusts (*shape, 2) drawn from the OU stationary law ``N(0, gust_sd^2)``."""
    if site.gust_sd == 0:
        return np.zeros((*shape, 2))
    return site.gust_sd * rng.standard_normal((*shape, 2))


def wind_of_day(site: Site, seed: int) -> Site:
    """The wind of one day: the field scaled by ``exp(daily_strength_sd * xi_1)`` and
    rotated by ``daily_direction_sd_deg * xi_2`` degrees (``xi`` standard normal, drawn
    from ``seed``); gusts and hidden obstacles unchanged; the day's site has no further
    daily variation."""
    xi = np.random.default_rng(seed).standard_normal(2)
    scale = math.exp(site.daily_strength_sd * xi[0])
    ang = math.radians(site.daily_direction_sd_deg * xi[1])
    c, s = math.cos(ang), math.sin(ang)
    return Site(site.x, site.y, scale * (c * site.u - s * site.v), scale * (s * site.u + c * site.v),
                site.gust_sd, site.gust_time_scale, site.hidden)


def _area_box(area_or_points: Any) -> tuple[np.ndarray, str]:
    """``(W, H)`` -> the rectangle's corners; (N, 2) points as they are; and a label."""
    a = np.asarray(area_or_points, dtype=float)
    if a.shape == (2,):
        return np.array([[0.0, 0.0], [a[0], a[1]]]), f"mission area [0, {a[0]:g}] x [0, {a[1]:g}] m"
    if a.ndim == 2 and a.shape[1] == 2 and a.shape[0] > 0:
        return a, f"{a.shape[0]} mission point(s)"
    raise InputError(f"expected an area (W, H) or points (N, 2), got shape {a.shape}")


def check_covers(site: Site, area_or_points: Any) -> None:
    """Refuse a mission area ``(W, H)`` (or points (N, 2)) reaching outside the site's
    cells (their outer edges); the message says by how much on each side."""
    pts, label = _area_box(area_or_points)
    x0, x1, y0, y1 = site.extent
    over = {"west": x0 - pts[:, 0].min(), "east": pts[:, 0].max() - x1,
            "south": y0 - pts[:, 1].min(), "north": pts[:, 1].max() - y1}
    out = [f"{v:g} m {k}" for k, v in over.items() if v > 1e-9]
    if out:
        raise InputError(f"{label} reaches outside the site grid [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] m "
                         f"by {', '.join(out)}")


def check_hidden_clear(site: Site, depot: Any, targets: Any, margin: float = 0.0) -> None:
    """Refuse hidden obstacles that come within ``margin`` m of the depot or a target
    (``margin = 0``: covering one, the rule missions apply to their static obstacles;
    a generator that wants every target reachable should use ``d0``, as
    :func:`hgm.sim.mission.random_mission` does for static obstacles)."""
    pts = np.vstack([np.asarray(depot, dtype=float).reshape(1, 2),
                     np.asarray(targets, dtype=float).reshape(-1, 2)])
    h = site.hidden
    if h.shape[0] == 0:
        return
    gap = np.hypot(pts[:, None, 0] - h[None, :, 0], pts[:, None, 1] - h[None, :, 1]) - h[None, :, 2]
    bad = np.argwhere(gap <= margin)
    if bad.size:
        i, k = (int(v) for v in bad[0])
        what = "the depot" if i == 0 else f"target {i - 1}"
        where = "covers" if gap[i, k] <= 0 else f"lies within {margin:g} m of"
        raise InputError(f"hidden obstacle {k} at ({h[k, 0]:.0f}, {h[k, 1]:.0f}) m, radius "
                         f"{h[k, 2]:.0f} m, {where} {what}")


def check_flyable(site: Site, v_max: float, area: tuple[float, float], n: int = 64) -> None:
    """Refuse a site whose wind exceeds the airspeed ``v_max`` over more than
    :data:`UNFLYABLE_FRACTION` of ``area`` (W, H), sampled on an ``n`` x ``n`` lattice
    of cell centres; the message says how much and where the worst is."""
    w, h = float(area[0]), float(area[1])
    gx, gy = np.meshgrid((np.arange(n) + 0.5) * w / n, (np.arange(n) + 0.5) * h / n)
    pts = np.stack([gx, gy], axis=-1).reshape(-1, 2)
    speed = np.hypot(*wind_at(site, pts).T)
    frac = float(np.mean(speed > v_max))
    if frac > UNFLYABLE_FRACTION:
        i = int(np.argmax(speed))
        raise InputError(f"wind exceeds v_max = {v_max:g} m/s over {100 * frac:.0f} % of the area, "
                         f"worst {speed[i]:.0f} m/s at ({pts[i, 0]:.0f}, {pts[i, 1]:.0f}) m")


def to_dataset(site: Site) -> Any:
    """The site as an ``xarray.Dataset`` in the file format (docs/formats/site.md)."""
    import xarray as xr

    def wind(a: np.ndarray, name: str, what: str) -> Any:
        return xr.Variable(("y", "x"), np.asarray(a), {
            "standard_name": name, "units": "m s-1", "long_name": f"{what} wind at flight altitude"})

    data = {"eastward_wind": wind(site.u, "eastward_wind", "eastward"),
            "northward_wind": wind(site.v, "northward_wind", "northward")}
    if site.hidden.shape[0]:
        for k, name in enumerate(("x", "y", "radius")):
            data[f"hidden_obstacle_{name}"] = xr.Variable(("hidden_obstacle",),
                                                         site.hidden[:, k].copy(), {"units": "m"})
    coords = {"x": ("x", np.asarray(site.x), {"units": "m", "axis": "X",
                                               "long_name": "easting of the cell centre"}),
              "y": ("y", np.asarray(site.y), {"units": "m", "axis": "Y",
                                               "long_name": "northing of the cell centre"})}
    attrs = {"Conventions": "CF-1.8", "title": "hgm site", "gust_sd": float(site.gust_sd),
             "gust_time_scale": float(site.gust_time_scale),
             "daily_strength_sd": float(site.daily_strength_sd),
             "daily_direction_sd_deg": float(site.daily_direction_sd_deg)}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def save_site(site: Site, path: str | os.PathLike[str]) -> None:
    """Write ``site`` as netCDF4 (h5netcdf), Fletcher-32 checksummed, atomically."""
    ds = to_dataset(site)
    encoding = {name: {"fletcher32": True} for name in ds.data_vars}
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding)


def load_site(path: str | os.PathLike[str]) -> Site:
    """Read a site file, with one-line :class:`InputError` for every bad input."""
    import xarray as xr

    p = Path(path)
    if not p.is_file():
        raise InputError(f"site file {p} {'is a directory' if p.is_dir() else 'not found'}")
    try:
        with xr.open_dataset(p, engine="h5netcdf") as ds:
            ds.load()
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file
        raise InputError(f"site file {p} is not a readable netCDF file "
                         f"({type(exc).__name__})") from None
    return site_from_dataset(ds, str(p))


def site_from_dataset(ds: Any, source: str = "site") -> Site:
    """A :class:`Site` from an ``xarray.Dataset`` in the file format (other variables
    and attributes ignored)."""
    uv = []
    for name in WIND_NAMES:
        if name not in ds.variables:
            raise InputError(f"{source}: missing variable {name!r}")
        var = ds[name]
        if tuple(var.dims) != ("y", "x"):
            raise InputError(f"{source}: {name} must have dimensions (y, x), got {tuple(var.dims)}")
        units = var.attrs.get("units")
        if units not in WIND_UNITS:
            raise InputError(f"{source}: {name} units must be one of {', '.join(WIND_UNITS)}, "
                             f"got {units!r}")
        if var.dtype.kind not in "fiu":
            raise InputError(f"{source}: {name} must be numeric, got dtype {var.dtype}")
        uv.append(np.asarray(var.values, dtype=float))
    for c in ("x", "y"):
        if c not in ds.coords and c not in ds.variables:
            raise InputError(f"{source}: missing coordinate {c!r} (cell centres in m)")
        if ds[c].dtype.kind not in "fiu":
            raise InputError(f"{source}: coordinate {c} must be numeric, got dtype {ds[c].dtype}")
        units = ds[c].attrs.get("units")
        if units not in COORD_UNITS:
            raise InputError(f"{source}: coordinate {c} units must be one of "
                             f"{', '.join(COORD_UNITS)}, got {units!r}")
    hidden = _hidden_from(ds, source)
    attrs = {k: ds.attrs[k] for k in ("gust_sd", "gust_time_scale", "daily_strength_sd",
                                      "daily_direction_sd_deg") if k in ds.attrs}
    for k, v in attrs.items():
        a = np.asarray(v)
        attrs[k] = float(a.reshape(-1)[0]) if a.size == 1 and a.dtype.kind in "fiu" else v
    try:
        return Site(np.asarray(ds["x"].values), np.asarray(ds["y"].values), uv[0], uv[1],
                    hidden=hidden, **attrs)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


def _hidden_from(ds: Any, source: str) -> np.ndarray:
    names = [f"hidden_obstacle_{k}" for k in ("x", "y", "radius")]
    present = [n for n in names if n in ds.variables]
    if not present:
        return np.zeros((0, 3))
    if len(present) < 3:
        missing = sorted(set(names) - set(present))
        raise InputError(f"{source}: hidden obstacles need {', '.join(names)}; missing "
                         f"{', '.join(missing)}")
    if any(ds[n].dtype.kind not in "fiu" for n in names):
        raise InputError(f"{source}: hidden obstacle variables must be numeric")
    cols = [np.asarray(ds[n].values, dtype=float) for n in names]
    if any(c.ndim != 1 for c in cols) or len({c.size for c in cols}) != 1:
        raise InputError(f"{source}: hidden obstacle arrays must be 1-D of one length, got "
                         f"lengths {[c.size for c in cols]}")
    return np.stack(cols, axis=1)


def make_site(kind: str, seed: int, area: tuple[float, float] = (1000.0, 1000.0),
              resolution: float = 50.0) -> Site:
    """A synthetic site of ``kind`` over ``area`` (W, H) m, cells of ``resolution`` m:

    - ``calm``: no wind, no gusts;
    - ``breezy``: a prevailing 5 m/s wind in a random direction plus smooth spatial
      variation (a few random Fourier modes) scaled so the peak is 10-11 m/s; gusts
      1 m/s over 20 s;
    - ``valley``: a 10-12 m/s channelled flow in a band 250-350 m wide across the area
      (random direction, through the central half), calm elsewhere, tanh edges 40 m
      wide; gusts 1 m/s over 20 s;
    - ``gusty``: breezy with 3 m/s gusts over 8 s and 3-6 hidden obstacles (radius
      20-40 m) in the area, at least 150 m from its centre (the default depot).

    Non-calm kinds vary from day to day (strength sd 0.25, direction sd 20 deg).
    """
    if kind not in SITE_KINDS:
        raise InputError(f"site kind must be one of {', '.join(SITE_KINDS)}, got {kind!r}")
    w, h = (float(a) for a in area)
    if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
        raise InputError(f"site area must be positive and finite, got {list(area)}")
    if not (resolution > 0 and math.isfinite(resolution)) or min(w, h) / resolution < 2:
        raise InputError(f"site resolution {resolution:g} m gives fewer than 2 cells across {w:g} x {h:g} m")
    x = (np.arange(int(round(w / resolution))) + 0.5) * (w / round(w / resolution))
    y = (np.arange(int(round(h / resolution))) + 0.5) * (h / round(h / resolution))
    gx, gy = np.meshgrid(x, y)
    rng = np.random.default_rng(seed)
    if kind == "calm":
        return Site(x, y, np.zeros_like(gx), np.zeros_like(gx))
    daily = (0.25, 20.0)  # daily strength sd (relative), direction sd (deg)
    if kind == "valley":
        u, v = _valley(gx, gy, w, h, rng)
        return Site(x, y, u, v, 1.0, 20.0, np.zeros((0, 3)), *daily)
    u, v = _breezy(gx, gy, w, h, rng)
    if kind == "breezy":
        return Site(x, y, u, v, 1.0, 20.0, np.zeros((0, 3)), *daily)
    return Site(x, y, u, v, 3.0, 8.0, _hidden(w, h, rng), *daily)


def _breezy(gx: np.ndarray, gy: np.ndarray, w: float, h: float,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Prevailing 5 m/s plus smooth variation scaled to a 10-11 m/s peak."""
    theta = rng.uniform(-math.pi, math.pi)
    base = 5.0 * np.array([math.cos(theta), math.sin(theta)])
    var = np.zeros((2, *gx.shape))
    scale = max(w, h)
    for _ in range(6):
        k = rng.normal(size=2) * 2 * math.pi / scale * 1.5
        var += rng.normal(size=(2, 1, 1)) * np.cos(k[0] * gx + k[1] * gy + rng.uniform(0, 2 * math.pi))
    target = rng.uniform(10.0, 11.0)

    def peak(a: float) -> float:
        return float(np.max(np.hypot(base[0] + a * var[0], base[1] + a * var[1])))

    lo, hi = 0.0, 1.0
    while peak(hi) < target:
        lo, hi = hi, 2 * hi
    for _ in range(60):  # bisection on the first crossing bracket
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak(mid) < target else (lo, mid)
    return base[0] + hi * var[0], base[1] + hi * var[1]


def _valley(gx: np.ndarray, gy: np.ndarray, w: float, h: float,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A channelled flow along a band, calm outside, smooth (tanh) edges."""
    theta = rng.uniform(-math.pi, math.pi)
    e = np.array([math.cos(theta), math.sin(theta)])
    c = np.array([rng.uniform(0.25, 0.75) * w, rng.uniform(0.25, 0.75) * h])
    half = 0.5 * rng.uniform(250.0, 350.0) * max(w, h) / 1000.0
    d = np.abs(-(gx - c[0]) * e[1] + (gy - c[1]) * e[0])  # distance across the band
    along = (gx - c[0]) * e[0] + (gy - c[1]) * e[1]
    speed = rng.uniform(10.5, 11.5) * (1 + 0.05 * np.sin(2 * math.pi * along / max(w, h)))
    profile = 0.5 * (1.0 - np.tanh((d - half) / 20.0))
    return speed * profile * e[0], speed * profile * e[1]


def _hidden(w: float, h: float, rng: np.random.Generator) -> np.ndarray:
    """3-6 hidden circles inside the area, clear of its centre by 150 m."""
    n = int(rng.integers(3, 7))
    rows: list[list[float]] = []
    for _ in range(10_000):
        if len(rows) == n:
            break
        r = rng.uniform(20.0, 40.0)
        p = rng.uniform([r, r], [w - r, h - r])
        if math.hypot(p[0] - w / 2, p[1] - h / 2) >= 150.0 + r:
            rows.append([float(p[0]), float(p[1]), r])
    if len(rows) < n:
        raise InputError(f"area {w:g} x {h:g} m is too small for hidden obstacles 150 m clear "
                         f"of its centre")
    return np.array(rows)
