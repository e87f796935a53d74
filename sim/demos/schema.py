"""The demos file: its variables, writing, loading and checks (paper section 3.1).

File (netCDF4 through xarray + h5netcdf, zlib-compressed, every variable with HDF5's
fletcher32 checksum so that corrupted data is refused on reading, float32 for the
motion): attrs ``schema = "hgm.demos"``, ``schema_version``, ``seed``, ``config``
(JSON of :class:`~hgm.sim.demos.generate.DemoConfig`), ``dt`` (recorded motion
interval, s) and ``motion_dt`` (integration step, s). Ragged data are padded
arrays plus lengths (pads: -1 for integers, NaN for floats); see :data:`VARIABLES` for every variable.

Flight logs (schema version 2): a run in a site (``hgm demos --site``) also holds
:data:`LOG_VARIABLES` (per UAV the time-stamped noisy GNSS fixes, the commanded air
velocity averaged over each fix interval, the wind-limited time; never the true wind)
and the attributes ``gnss_sigma`` (m), ``gnss_rate`` (Hz), ``expert`` (``blind`` or
``oracle``), ``site`` and ``site_sha256`` (provenance only); :func:`iter_flight_logs`
reads them. A run without a site has no log variables: its content is version 1's.
A version-1 file therefore loads as it always did, as a run without logs (no site
data for the fit: :func:`has_flight_logs` is False and :func:`iter_flight_logs`
yields nothing).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.fileio import atomic_path, check_input_file
from hgm.sim.mission import MAX_COORDINATE, RANGES, Mission, StaticObstacle
from hgm.sim.motion import Flight

if TYPE_CHECKING:
    import xarray as xr

SCHEMA = "hgm.demos"
SCHEMA_VERSION = 2
#: Versions this hgm reads (version 1: no flight logs, otherwise the same variables).
READ_VERSIONS = (1, 2)

#: name -> (dims, dtype, description) of every variable in a demos file.
VARIABLES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "depot": (("mission", "xy"), "f8", "depot position L0 (m)"),
    "targets": (("mission", "target", "xy"), "f8", "target positions (m), NaN pad"),
    "n_targets": (("mission",), "i4", "number of targets N"),
    "n_uavs": (("mission",), "i4", "number of UAVs Q"),
    "v_max": (("mission",), "f8", "speed limit (m/s)"),
    "phi_max": (("mission",), "f8", "heading-rate limit (rad/s)"),
    "d_min": (("mission",), "f8", "minimum separation (m)"),
    "d0": (("mission",), "f8", "repulsion safety distance (m)"),
    "k_att": (("mission",), "f8", "attractive gain"),
    "k_rep": (("mission",), "f8", "repulsive gain"),
    "area_w": (("mission",), "f8", "area width (m)"),
    "area_h": (("mission",), "f8", "area height (m)"),
    "obstacles": (("mission", "obstacle", "xyr"), "f8", "static obstacles [x, y, r] (m), NaN pad"),
    "n_obstacles": (("mission",), "i4", "number of static obstacles"),
    "assignment": (("mission", "target"), "i2", "A_m: UAV of each target, -1 pad"),
    "route": (("mission", "uav", "stop"), "i2", "P_m: target index of each stop, -1 pad"),
    "route_len": (("mission", "uav"), "i2", "number of stops of each route"),
    "motion_pos": (("mission", "uav", "step", "xy"), "f4", "M_m: position (m), NaN pad"),
    "motion_vel": (("mission", "uav", "step", "xy"), "f4", "M_m: velocity (m/s), NaN pad"),
    "motion_u_att": (("mission", "uav", "step"), "f4", "attractive potential U_att, NaN pad"),
    "motion_u_rep": (("mission", "uav", "step"), "f4", "repulsive potential U_rep (eq. 3), NaN pad"),
    "motion_leg": (("mission", "uav", "step"), "i2",
                   "leg being flown (leg i ends at stop i, the last at the depot); -1 on the "
                   "ground or pad"),
    "motion_len": (("mission", "uav"), "i4",
                   "recorded samples of the UAV up to and including its landing sample"),
    "motion_done": (("mission", "uav"), "f8", "landing time (s), NaN if not landed"),
    "arrival": (("mission", "target"), "f8", "time the target was reached (s), NaN if never"),
    "expert_makespan": (("mission",), "f8", "GA-RF longest tour length (m)"),
    "expert_total": (("mission",), "f8", "GA-RF total tour length (m)"),
    "expert_cost": (("mission",), "f8", "GA-RF objective value"),
    "expert_seconds": (("mission",), "f8", "GA-RF wall-clock time (s)"),
}

#: name -> (dims, dtype, description) of the flight-log variables (runs in a site only).
LOG_VARIABLES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "log_t": (("mission", "uav", "fix"), "f8", "flight log: GNSS fix times (s), NaN pad"),
    "log_gnss": (("mission", "uav", "fix", "xy"), "f4",
                 "flight log: noisy GNSS position fixes (m), NaN pad"),
    "log_air": (("mission", "uav", "fix", "xy"), "f4",
                "flight log: commanded air velocity averaged from this fix to the next (m/s); "
                "NaN at the last fix and in the pad"),
    "log_len": (("mission", "uav"), "i4", "flight log: number of fixes (0: never took off)"),
    "wind_limited_s": (("mission", "uav"), "f8",
                       "time (s) during which the wind could not be compensated within v_max"),
}

PAD_DIMS = ("target", "uav", "stop", "step", "obstacle", "fix")


def variables_of(names: Any) -> dict[str, tuple[tuple[str, ...], str, str]]:
    """The schema of a record or dataset holding ``names``: :data:`VARIABLES`, plus
    :data:`LOG_VARIABLES` when it holds flight logs (``log_len``)."""
    return {**VARIABLES, **LOG_VARIABLES} if "log_len" in names else dict(VARIABLES)


def has_flight_logs(ds: xr.Dataset) -> bool:
    """The dataset holds flight logs (a run in a site, schema version 2)."""
    return "log_len" in ds


@dataclass(frozen=True)
class Demonstration:
    """One demonstration: mission ``D_m``, routes ``P_m`` (which also give ``A_m``),
    flight ``M_m``, its index in the file and the expert's tour lengths."""

    mission: Mission
    routes: list[list[int]]
    flight: Flight
    index: int = -1
    expert_makespan: float = math.nan
    expert_total: float = math.nan

    @property
    def assignment(self) -> np.ndarray:
        """UAV of each target (``A_m``), shape (N,)."""
        out = np.full(self.mission.n_targets, -1, dtype=int)
        for q, r in enumerate(self.routes):
            out[r] = q
        return out


def _fill(dtype: str) -> float | int:
    return -1 if dtype.startswith("i") else np.nan


def _pad(a: np.ndarray, shape: Sequence[int], fill: float | int) -> np.ndarray:
    out = np.full(tuple(shape), fill, dtype=a.dtype)
    out[tuple(slice(0, n) for n in a.shape)] = a
    return out


def stack_records(records: Sequence[dict[str, Any]], sizes: dict[str, int] | None = None) -> xr.Dataset:
    """Stack records into a padded dataset; pad dims to ``sizes`` (default: the maxima)."""
    import xarray as xr

    sizes = dict(sizes or {})
    schema = variables_of(records[0])
    if any(variables_of(rec).keys() != schema.keys() for rec in records):
        raise InputError("demonstrations with and without flight logs cannot share a file")
    shapes: dict[str, int] = {"xy": 2, "xyr": 3}
    for rec in records:
        for name, (dims, _, _) in schema.items():
            for dim, n in zip(dims[1:], np.shape(rec[name]), strict=True):
                shapes[dim] = max(shapes.get(dim, 0), n)
    for dim in PAD_DIMS:
        shapes[dim] = max(shapes.get(dim, 0), sizes.get(dim, 0), 1)
    data = {}
    for name, (dims, dtype, desc) in schema.items():
        shape = [shapes[d] for d in dims[1:]]
        stacked = np.stack([_pad(np.asarray(rec[name]).astype(dtype), shape, _fill(dtype))
                            for rec in records])
        data[name] = xr.Variable(dims, stacked, attrs={"description": desc})
    return xr.Dataset(data)


def pad_dataset(ds: xr.Dataset, sizes: dict[str, int]) -> xr.Dataset:
    """Pad a chunk dataset's ragged dims up to ``sizes``."""
    import xarray as xr

    data = {}
    for name, (dims, dtype, _) in variables_of(ds).items():
        var = ds[name]
        shape = [var.shape[0], *(sizes.get(d, n) for d, n in zip(dims[1:], var.shape[1:],
                                                                  strict=True))]
        data[name] = xr.Variable(dims, _pad(var.values.astype(dtype), shape, _fill(dtype)),
                                 attrs=dict(var.attrs))
    return xr.Dataset(data)


def _encoding(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    enc: dict[str, dict[str, Any]] = {}
    for name, (_, dtype, _) in {**VARIABLES, **LOG_VARIABLES}.items():
        if name not in ds:
            continue
        e: dict[str, Any] = {"zlib": True, "complevel": 4, "shuffle": True,
                             "fletcher32": True}
        e["_FillValue"] = None if dtype.startswith("i") else np.nan
        enc[name] = e
    return enc




#: Attribute holding the digest of every other attribute (HDF5 checksums only the data).
DIGEST = "attrs_sha256"


def _plain(v: Any) -> Any:
    return v.tolist() if isinstance(v, np.ndarray | np.generic) else v


def attrs_digest(ds: xr.Dataset) -> str:
    """SHA-256 of the file's attributes (except :data:`DIGEST`: seed, configuration, dt,
    schema) and of every variable's attributes."""
    import hashlib
    import json

    meta = {"file": {k: _plain(v) for k, v in ds.attrs.items() if k != DIGEST},
            "variables": {n: {k: _plain(v) for k, v in ds[n].attrs.items()}
                          for n in sorted(map(str, ds.data_vars))}}
    return hashlib.sha256(json.dumps(meta, sort_keys=True, default=str).encode()).hexdigest()


def write_dataset(ds: xr.Dataset, path: Path, attrs: dict[str, Any]) -> None:
    """Write ``ds`` with ``attrs`` to ``path`` atomically, compressed, its data checksummed
    (fletcher32) and its attributes digested (:data:`DIGEST`)."""
    ds = ds.assign_attrs(attrs)
    ds = ds.assign_attrs({DIGEST: attrs_digest(ds)})
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf", encoding=_encoding(ds))


def open_loaded(path: str | os.PathLike[str], what: str, load: bool = True) -> xr.Dataset:
    """The netCDF file ``path`` (read into memory if ``load``; else only its metadata,
    the file closed); a missing, non-regular, truncated or corrupted file (a checksum
    mismatch, damaged HDF5 metadata) is one InputError. A half-opened damaged file's
    complaints on closing are silenced (they would print past the one error line)."""
    import gc
    import sys

    import xarray as xr

    p = check_input_file(path, what)
    reason = ""
    hook = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: None
    try:
        try:
            with xr.open_dataset(p, engine="h5netcdf", decode_times=False,
                                 decode_timedelta=False) as ds:
                return ds.load() if load else ds
        except Exception as exc:  # noqa: BLE001 - h5py/h5netcdf raise many types on damage
            reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        gc.collect()  # the half-opened file goes now, while its complaints are silenced
    finally:
        sys.unraisablehook = hook
    raise InputError(f"{what} {p} is not a readable netCDF file (corrupted or not netCDF: "
                     f"{reason})")


def load_demos(path: str | os.PathLike[str]) -> xr.Dataset:
    """Read a demos file into memory, checking its schema, version and contents
    (:func:`check_demos`); InputError otherwise."""
    p = Path(path)
    ds = open_loaded(p, "demos file")
    if ds.attrs.get("schema") != SCHEMA:
        raise InputError(f"{p} is not an hgm demos file (schema {ds.attrs.get('schema')!r})")
    version: Any = ds.attrs.get("schema_version")
    if not (np.ndim(version) == 0 and version in READ_VERSIONS):
        raise InputError(f"{p} has demos schema version {np.asarray(version).tolist()!r}; this "
                         f"hgm reads versions {', '.join(map(str, READ_VERSIONS))} (regenerate "
                         f"it with hgm demos)")
    if DIGEST in ds.attrs and ds.attrs[DIGEST] != attrs_digest(ds):
        raise InputError(f"demos file {p} is corrupted: its attributes do not match their "
                         f"checksum (regenerate it with hgm demos)")
    logs = any(name in ds for name in LOG_VARIABLES)
    if version == 1 and logs:
        raise InputError(f"{p} has demos schema version 1 but holds flight-log variables")
    missing = [name for name in (variables_of(LOG_VARIABLES) if logs else VARIABLES)
               if name not in ds]
    if missing:
        raise InputError(f"{p} lacks the demos variable {missing[0]!r}")
    check_demos(ds, f"demos file {p}")
    return ds


#: Variable of each mission parameter -> its key in :data:`hgm.sim.mission.RANGES`.
_RANGE_KEYS = {"v_max": "v_max", "phi_max": "phi_max", "d_min": "d_min", "d0": "d0",
               "k_att": "k_att", "k_rep": "k_rep", "area_w": "area", "area_h": "area"}


def check_demos(ds: xr.Dataset, source: str = "demonstrations") -> None:
    """Check the contents of a demos dataset (vectorised over the missions).

    The ``dt`` attribute is a positive number; every variable has its dimensions and
    kind (integer or float); per mission ``1 <= n_targets <=`` the target dimension,
    ``1 <= n_uavs <= n_targets`` (and the UAV dimension), ``0 <= n_obstacles <=`` the
    obstacle dimension; depot, targets and obstacles finite, the mission parameters
    inside :data:`hgm.sim.mission.RANGES`; each UAV's route holds ``route_len`` target
    indices, every target visited exactly once by the UAV ``assignment`` gives it; each
    UAV's first ``motion_len >= 1`` motion samples are finite with legs in
    ``-1..route_len``. Raises InputError naming the variable and the first bad mission.
    """
    dt: Any = ds.attrs.get("dt")
    if (np.ndim(dt) != 0 or np.asarray(dt).dtype.kind not in "iuf"
            or not (np.isfinite(dt) and dt > 0)):
        raise InputError(f"{source}: attribute 'dt' must be a positive number of seconds, "
                         f"got {dt!r}")
    for name, (dims, dtype, _) in variables_of(ds).items():
        if ds[name].dims != dims:
            raise InputError(f"{source}: variable {name!r} has dimensions {ds[name].dims}, "
                             f"expected {dims}")
        if ds[name].dtype.kind not in ("iu" if dtype.startswith("i") else "iuf"):
            raise InputError(f"{source}: variable {name!r} has type {ds[name].dtype}, "
                             f"expected {'integers' if dtype.startswith('i') else 'numbers'}")
    if ds.sizes["mission"] == 0:
        raise InputError(f"{source} holds no missions")
    if ds.sizes["xy"] != 2 or ds.sizes["xyr"] != 3:
        raise InputError(f"{source}: dimensions 'xy' and 'xyr' must have sizes 2 and 3")
    a = {name: ds[name].values for name in VARIABLES}

    def check(name: str, ok: np.ndarray, what: str, values: np.ndarray | None = None) -> None:
        _check_missions(source, name, ok, what, values)

    n_t, n_u, n_o = (a[k].astype(np.int64) for k in ("n_targets", "n_uavs", "n_obstacles"))
    t_dim, u_dim = ds.sizes["target"], ds.sizes["uav"]
    check("n_targets", (n_t >= 1) & (n_t <= t_dim),
          f"outside 1..{t_dim} targets (the target dimension)", n_t)
    check("n_uavs", (n_u >= 1) & (n_u <= np.minimum(n_t, u_dim)),
          f"outside 1..min(n_targets, {u_dim}) UAVs (the UAV dimension)", n_u)
    check("n_obstacles", (n_o >= 0) & (n_o <= ds.sizes["obstacle"]),
          f"outside 0..{ds.sizes['obstacle']} obstacles (the obstacle dimension)", n_o)
    target_ok = np.arange(t_dim)[None] < n_t[:, None]  # (M, T)
    uav_ok = np.arange(u_dim)[None] < n_u[:, None]  # (M, Q)
    check("depot", np.isfinite(a["depot"]), "is not finite")
    check("targets", np.isfinite(a["targets"]) | ~target_ok[..., None], "are not finite")
    for name, key in _RANGE_KEYS.items():
        lo, hi, unit = RANGES[key]
        v = a[name]
        check(name, (v >= lo) & (v <= hi) & ((v > 0) | (key not in ("area", "k_att"))),
              f"outside the supported range [{lo:g}, {hi:g}] {unit}".rstrip(), v)
    obst, obst_ok = a["obstacles"], np.arange(ds.sizes["obstacle"])[None] < n_o[:, None]
    good = ((np.abs(obst[..., :2]) <= MAX_COORDINATE).all(-1) & (obst[..., 2] > 0)
            & (obst[..., 2] <= RANGES["radius"][1]))
    check("obstacles", good | ~obst_ok, "are not finite circles of supported size")
    _check_routes_and_motion(ds, a, source, n_t, target_ok, uav_ok)
    if has_flight_logs(ds):
        _check_logs(ds, source, uav_ok)


def _check_missions(source: str, name: str, ok: np.ndarray, what: str,
                    values: np.ndarray | None = None) -> None:
    """InputError for the first mission where ``ok`` (leading axis: mission) fails."""
    per_mission = ok.reshape(ok.shape[0], -1).all(1)
    if not per_mission.all():
        m = int(np.argmin(per_mission))
        value = "" if values is None else f" is {values[m]:g},"
        raise InputError(f"{source}: {name} of mission {m}{value} {what}")


def _check_routes_and_motion(ds: xr.Dataset, a: dict[str, np.ndarray], source: str,
                             n_t: np.ndarray, target_ok: np.ndarray, uav_ok: np.ndarray
                             ) -> None:
    """The route and motion part of :func:`check_demos`."""

    def check(name: str, ok: np.ndarray, what: str, values: np.ndarray | None = None) -> None:
        _check_missions(source, name, ok, what, values)

    t_dim, s_dim = ds.sizes["target"], ds.sizes["step"]
    # routes: route_len target indices per UAV, each target once, as assignment says
    rl = a["route_len"].astype(np.int64)
    check("route_len", ((rl >= 0) & (rl <= ds.sizes["stop"])) | ~uav_ok,
          f"is not in 0..{ds.sizes['stop']} (the stop dimension)")
    route = a["route"].astype(np.int64)
    stop_ok = (np.arange(ds.sizes["stop"])[None, None] < rl[..., None]) & uav_ok[..., None]
    check("route", ((route >= 0) & (route < n_t[:, None, None])) | ~stop_ok,
          "holds a target index outside 0..n_targets-1")
    m_i, q_i, s_i = np.nonzero(stop_ok)
    visits = np.zeros((len(n_t), t_dim), dtype=np.int64)
    np.add.at(visits, (m_i, route[m_i, q_i, s_i]), 1)
    check("route", (visits == 1) | ~target_ok, "does not visit every target exactly once")
    owner = np.full(visits.shape, -1, dtype=np.int64)
    owner[m_i, route[m_i, q_i, s_i]] = q_i
    check("assignment", (a["assignment"] == owner) | ~target_ok, "disagrees with route")
    # motion: the first motion_len samples of every UAV
    ml = a["motion_len"].astype(np.int64)
    check("motion_len", ((ml >= 1) & (ml <= s_dim)) | ~uav_ok,
          f"is not in 1..{s_dim} (the step dimension)")
    step_ok = (np.arange(s_dim)[None, None] < ml[..., None]) & uav_ok[..., None]  # (M, Q, T)
    for name in ("motion_pos", "motion_vel"):
        check(name, np.isfinite(a[name]).all(-1) | ~step_ok, "is not finite")
    for name in ("motion_u_att", "motion_u_rep"):
        check(name, np.isfinite(a[name]) | ~step_ok, "is not finite")
    leg = a["motion_leg"].astype(np.int64)
    check("motion_leg", ((leg >= -1) & (leg <= rl[..., None])) | ~step_ok,
          "is not in -1..route_len")


def iter_demonstrations(ds: xr.Dataset) -> Iterator[Demonstration]:
    """Yield every demonstration of a dataset from :func:`load_demos`, in file order."""
    dt = float(ds.attrs["dt"])
    arrays = {name: ds[name].values for name in VARIABLES}
    for m in range(ds.sizes["mission"]):
        yield _demonstration(arrays, m, dt)


def _demonstration(a: dict[str, np.ndarray], m: int, dt: float) -> Demonstration:
    n, q, k = int(a["n_targets"][m]), int(a["n_uavs"][m]), int(a["n_obstacles"][m])
    obstacles = tuple(StaticObstacle((float(x), float(y)), float(r))
                      for x, y, r in a["obstacles"][m, :k])
    mission = Mission(
        depot=a["depot"][m], targets=a["targets"][m, :n], uavs=q,
        area=(float(a["area_w"][m]), float(a["area_h"][m])),
        v_max=float(a["v_max"][m]), phi_max=float(a["phi_max"][m]), d_min=float(a["d_min"][m]),
        d0=float(a["d0"][m]), k_att=float(a["k_att"][m]), k_rep=float(a["k_rep"][m]),
        static_obstacles=obstacles,
    )
    routes = [[int(i) for i in a["route"][m, u, : int(a["route_len"][m, u])]] for u in range(q)]
    lens = a["motion_len"][m, :q].astype(int)
    t_len = int(lens.max())
    pos = a["motion_pos"][m, :q, :t_len].astype(float)
    vel = a["motion_vel"][m, :q, :t_len].astype(float)
    u_att = a["motion_u_att"][m, :q, :t_len].astype(float)
    u_rep = a["motion_u_rep"][m, :q, :t_len].astype(float)
    leg = a["motion_leg"][m, :q, :t_len].astype(int)
    for u in range(q):  # a landed UAV stays where it landed
        end = lens[u]
        pos[u, end:] = pos[u, end - 1]
        vel[u, end:] = 0.0
        u_att[u, end:] = 0.0
        u_rep[u, end:] = 0.0
        leg[u, end:] = -1
    arrival = a["arrival"][m, :n].astype(float)
    flight = Flight(t=np.arange(t_len) * dt, pos=pos, vel=vel, u_att=u_att, u_rep=u_rep, leg=leg,
                    done=a["motion_done"][m, :q].astype(float), reached=np.isfinite(arrival),
                    arrival=arrival)
    return Demonstration(mission, routes, flight, index=m,
                         expert_makespan=float(a["expert_makespan"][m]),
                         expert_total=float(a["expert_total"][m]))


def _check_logs(ds: xr.Dataset, source: str, uav_ok: np.ndarray) -> None:
    """The flight-log part of :func:`check_demos`: attributes ``gnss_sigma`` >= 0 and
    ``gnss_rate`` > 0; per UAV ``0 <= log_len <=`` the fix dimension, the first
    ``log_len`` fix times finite and increasing, the fixes finite, the air velocities
    finite up to the last fix, and the wind-limited time finite and >= 0."""
    for key, lo in (("gnss_sigma", 0.0), ("gnss_rate", 0.0)):
        v: Any = ds.attrs.get(key)
        if (np.ndim(v) != 0 or np.asarray(v).dtype.kind not in "iuf" or not np.isfinite(v)
                or v < lo or (key == "gnss_rate" and v == 0)):
            raise InputError(f"{source}: attribute {key!r} must be a "
                             f"{'positive' if key == 'gnss_rate' else 'non-negative'} number, "
                             f"got {v!r}")

    def check(name: str, ok: np.ndarray, what: str) -> None:
        _check_missions(source, name, ok, what)

    f_dim = ds.sizes["fix"]
    n = ds["log_len"].values.astype(np.int64)
    check("log_len", ((n >= 0) & (n <= f_dim)) | ~uav_ok, f"is not in 0..{f_dim} (the fix dimension)")
    fix = np.arange(f_dim)[None, None]
    on = (fix < n[..., None]) & uav_ok[..., None]  # (M, Q, F)
    inner = (fix < n[..., None] - 1) & uav_ok[..., None]
    t = ds["log_t"].values
    check("log_t", np.isfinite(t) | ~on, "is not finite")
    with np.errstate(invalid="ignore"):
        check("log_t", (np.diff(t, axis=-1) > 0) | ~inner[..., :-1], "is not increasing")
    check("log_gnss", np.isfinite(ds["log_gnss"].values).all(-1) | ~on, "is not finite")
    check("log_air", np.isfinite(ds["log_air"].values).all(-1) | ~inner, "is not finite")
    w = ds["wind_limited_s"].values
    check("wind_limited_s", (np.isfinite(w) & (w >= 0)) | ~uav_ok, "is not a time >= 0")


class FlightLogArrays(NamedTuple):
    """One UAV's flight log as plain arrays: its ``mission`` (index in the file) and
    ``uav``; fix times ``t`` (T,) s; noisy positions ``gnss`` (T, 2) m; commanded air
    velocity averaged over each fix interval ``air`` (T-1, 2) m/s; the airspeed limit
    ``airspeed`` (m/s, the mission's ``v_max``); the fixes' noise sd ``gnss_sigma`` (m).
    The fields of ``hgm.flight_log.FlightLog`` (``air`` is its ``air_velocity``)."""

    mission: int
    uav: int
    t: np.ndarray
    gnss: np.ndarray
    air: np.ndarray
    airspeed: float
    gnss_sigma: float


def iter_flight_logs(ds: xr.Dataset) -> Iterator[FlightLogArrays]:
    """Yield the flight log of every UAV with at least two fixes, mission by mission,
    UAV by UAV, from a dataset of :func:`load_demos`; nothing for a file without logs
    (version 1, or a run without a site): it holds no site data."""
    if not has_flight_logs(ds):
        return
    sigma = float(ds.attrs["gnss_sigma"])
    n_u, n = ds["n_uavs"].values, ds["log_len"].values
    t, gnss, air = (ds[k].values for k in ("log_t", "log_gnss", "log_air"))
    v_max = ds["v_max"].values
    for m in range(ds.sizes["mission"]):
        for u in range(int(n_u[m])):
            k = int(n[m, u])
            if k >= 2:
                yield FlightLogArrays(m, u, t[m, u, :k].astype(float),
                                      gnss[m, u, :k].astype(float),
                                      air[m, u, : k - 1].astype(float), float(v_max[m]), sigma)
