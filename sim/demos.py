"""Expert demonstrations ``tau_m = {D_m, A_m, P_m, M_m}`` (paper section 3.1).

One demonstration per mission ``m``: the random mission ``D_m`` (targets, depot,
limits, static obstacles), the GA-RF expert's allocation ``A_m`` (UAV of each
target) and visiting order ``P_m`` (routes), and the motion ``M_m`` flown along
the routes by the potential-field controller (:mod:`hgm.sim.motion`), with the
attractive and repulsive potential values along the path.

Reproducibility: mission ``m`` of a run with seed ``S`` draws everything from
``numpy.random.SeedSequence([S, m])`` (one child for the mission, one for the
GA-RF seed), so results do not depend on the number of workers, the chunking or
on resuming. The GA-RF runs with its deterministic budget (no time limit).
``expert_seconds`` (wall-clock time of the expert) is the only value that
differs between two runs with the same seed.

File (netCDF4 through xarray + h5netcdf, zlib-compressed, float32 for the motion):
attrs ``schema = "hgm.demos"``, ``schema_version``, ``seed``, ``config`` (JSON of
:class:`DemoConfig`), ``dt`` (recorded motion interval, s) and ``motion_dt``
(integration step, s). Ragged data are padded arrays plus lengths (pads: -1 for
integers, NaN for floats); see :data:`VARIABLES` for every variable.

Writing is chunked: finished chunks go to ``<output>.parts/`` (each file written
atomically, with the run's configuration in ``config.json``); the output file
is assembled from the chunks at the end and the directory removed. ``resume``
continues an interrupted run, refusing if the configuration differs; at most the
chunks in flight are lost.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hgm.errors import InputError
from hgm.fileio import atomic_path, check_parent_dir, check_writable, write_json_atomic
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.mission import MAX_COORDINATE, RANGES, Mission, StaticObstacle, random_mission
from hgm.sim.motion import Flight, MotionConfig, fly

if TYPE_CHECKING:
    import xarray as xr

SCHEMA = "hgm.demos"
SCHEMA_VERSION = 1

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

_PAD_DIMS = ("target", "uav", "stop", "step", "obstacle")


@dataclass(frozen=True)
class DemoConfig:
    """What to generate: ``missions`` random missions of ``targets`` targets and
    ``uavs`` UAVs with ``obstacles`` static obstacles, targets drawn from
    ``distribution``; GA-RF and motion settings; ``chunk_size`` missions per chunk;
    ``mission_params`` other :func:`~hgm.sim.mission.random_mission` arguments."""

    missions: int
    targets: int = 50
    uavs: int = 5
    seed: int = 0
    obstacles: int = 3
    distribution: str = "uniform"
    chunk_size: int = 50
    garf: GARFConfig = field(default_factory=GARFConfig.demo_default)
    motion: MotionConfig = field(default_factory=MotionConfig)
    mission_params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key, lo in (("missions", 1), ("targets", 1), ("uavs", 1), ("chunk_size", 1),
                        ("obstacles", 0), ("seed", 0)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise InputError(f"demos {key} must be an integer >= {lo}, got {v!r}")
        if self.uavs > self.targets:
            raise InputError(f"demos uavs ({self.uavs}) must not exceed targets ({self.targets})")
        if self.distribution not in ("uniform", "clustered"):
            raise InputError(
                f"demos distribution must be 'uniform' or 'clustered', got {self.distribution!r}")
        try:
            json.dumps(self.mission_params)
        except TypeError:
            raise InputError("demos mission_params must be JSON-serialisable") from None

    def to_json(self) -> dict[str, Any]:
        """Everything that determines the file's content, as a JSON-ready dict
        (``chunk_size`` does not, and is left out)."""
        return {
            "schema_version": SCHEMA_VERSION,
            "missions": int(self.missions),
            "targets": int(self.targets),
            "uavs": int(self.uavs),
            "seed": int(self.seed),
            "obstacles": int(self.obstacles),
            "distribution": self.distribution,
            "garf": self.garf.to_json(),
            "motion": self.motion.to_json(),
            "mission_params": self.mission_params,
        }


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


@dataclass(frozen=True)
class DemosSummary:
    """Outcome of :func:`generate_demos`."""

    path: Path
    missions: int
    generated: int
    resumed_chunks: int
    seconds: float


def mission_seeds(seed: int, index: int) -> tuple[np.random.SeedSequence, int]:
    """The mission's seed sequence and the GA-RF seed of mission ``index``."""
    mission_ss, garf_ss = np.random.SeedSequence([seed, index]).spawn(2)
    return mission_ss, int(garf_ss.generate_state(1)[0])


def make_mission(config: DemoConfig, index: int) -> Mission:
    """The random mission ``D_m`` of mission ``index``."""
    mission_ss, _ = mission_seeds(config.seed, index)
    return random_mission(np.random.default_rng(mission_ss), config.targets, config.uavs,
                          distribution=config.distribution,
                          n_static_obstacles=config.obstacles, **config.mission_params)


def demonstrate(config: DemoConfig, index: int) -> dict[str, Any]:
    """Generate demonstration ``index``: mission, GA-RF plan, flight, as a record."""
    mission = make_mission(config, index)
    _, garf_seed = mission_seeds(config.seed, index)
    t0 = time.perf_counter()
    result = solve(mission, config.garf, seed=garf_seed)
    seconds = time.perf_counter() - t0
    flight = fly(mission, result.routes, config.motion)
    return _record(mission, result.routes, flight,
                   (result.makespan_length, result.total_length, result.cost, seconds))


def _record(mission: Mission, routes: Sequence[Sequence[int]], flight: Flight,
            expert: tuple[float, float, float, float]) -> dict[str, Any]:
    """Unpadded arrays of one demonstration (keys of :data:`VARIABLES`)."""
    q = mission.uavs
    lens = np.empty(q, dtype=int)
    for i in range(q):
        if np.isfinite(flight.done[i]):
            after = np.flatnonzero(flight.t >= flight.done[i] - 1e-9)
            lens[i] = int(after[0]) + 1
        else:
            lens[i] = flight.t.size
    motion = {"motion_pos": flight.pos, "motion_vel": flight.vel, "motion_u_att": flight.u_att,
              "motion_u_rep": flight.u_rep, "motion_leg": flight.leg}
    for name, arr in motion.items():  # samples after the landing sample are padding
        arr = arr.copy() if arr.dtype.kind == "i" else arr.astype(float)
        for i in range(q):
            arr[i, lens[i]:] = -1 if arr.dtype.kind == "i" else np.nan
        motion[name] = arr
    assignment = np.full(mission.n_targets, -1)
    for i, r in enumerate(routes):
        assignment[list(r)] = i
    obstacles = np.asarray([[*o.center, o.radius] for o in mission.static_obstacles],
                           dtype=float).reshape(-1, 3)
    rows = max((len(r) for r in routes), default=0)
    route = np.full((q, rows), -1)
    for i, r in enumerate(routes):
        route[i, : len(r)] = r
    return {
        "depot": mission.depot, "targets": mission.targets,
        "n_targets": mission.n_targets, "n_uavs": q,
        "v_max": mission.v_max, "phi_max": mission.phi_max, "d_min": mission.d_min,
        "d0": mission.d0, "k_att": mission.k_att, "k_rep": mission.k_rep,
        "area_w": mission.area[0], "area_h": mission.area[1],
        "obstacles": obstacles, "n_obstacles": obstacles.shape[0],
        "assignment": assignment, "route": route,
        "route_len": np.array([len(r) for r in routes]),
        **motion, "motion_len": lens, "motion_done": flight.done, "arrival": flight.arrival,
        "expert_makespan": expert[0], "expert_total": expert[1],
        "expert_cost": expert[2], "expert_seconds": expert[3],
    }


def _fill(dtype: str) -> float | int:
    return -1 if dtype.startswith("i") else np.nan


def _pad(a: np.ndarray, shape: Sequence[int], fill: float | int) -> np.ndarray:
    out = np.full(tuple(shape), fill, dtype=a.dtype)
    out[tuple(slice(0, n) for n in a.shape)] = a
    return out


def _dataset(records: Sequence[dict[str, Any]], sizes: dict[str, int] | None = None) -> xr.Dataset:
    """Stack records into a padded dataset; pad dims to ``sizes`` (default: the maxima)."""
    import xarray as xr

    sizes = dict(sizes or {})
    shapes: dict[str, int] = {"xy": 2, "xyr": 3}
    for rec in records:
        for name, (dims, _, _) in VARIABLES.items():
            for dim, n in zip(dims[1:], np.shape(rec[name]), strict=True):
                shapes[dim] = max(shapes.get(dim, 0), n)
    for dim in _PAD_DIMS:
        shapes[dim] = max(shapes.get(dim, 0), sizes.get(dim, 0), 1)
    data = {}
    for name, (dims, dtype, desc) in VARIABLES.items():
        shape = [shapes[d] for d in dims[1:]]
        stacked = np.stack([_pad(np.asarray(rec[name]).astype(dtype), shape, _fill(dtype))
                            for rec in records])
        data[name] = xr.Variable(dims, stacked, attrs={"description": desc})
    return xr.Dataset(data)


def _pad_dataset(ds: xr.Dataset, sizes: dict[str, int]) -> xr.Dataset:
    """Pad a chunk dataset's ragged dims up to ``sizes``."""
    import xarray as xr

    data = {}
    for name, (dims, dtype, _) in VARIABLES.items():
        var = ds[name]
        shape = [var.shape[0], *(sizes.get(d, n) for d, n in zip(dims[1:], var.shape[1:],
                                                                  strict=True))]
        data[name] = xr.Variable(dims, _pad(var.values.astype(dtype), shape, _fill(dtype)),
                                 attrs=dict(var.attrs))
    return xr.Dataset(data)


def _encoding(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    enc: dict[str, dict[str, Any]] = {}
    for name, (_, dtype, _) in VARIABLES.items():
        e: dict[str, Any] = {"zlib": True, "complevel": 4, "shuffle": True}
        e["_FillValue"] = None if dtype.startswith("i") else np.nan
        enc[name] = e
    return enc


def _attrs(config: DemoConfig) -> dict[str, Any]:
    return {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "seed": int(config.seed),
        "config": json.dumps(config.to_json(), sort_keys=True),
        "dt": float(config.motion.record_dt),
        "motion_dt": float(config.motion.dt),
        "title": "hgm expert demonstrations tau_m = {D_m, A_m, P_m, M_m}",
    }


def _write(ds: xr.Dataset, path: Path, attrs: dict[str, Any]) -> None:
    ds = ds.assign_attrs(attrs)
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf", encoding=_encoding(ds))


def parts_dir(path: str | os.PathLike[str]) -> Path:
    """Directory holding the finished chunks of an unfinished run writing ``path``."""
    p = Path(path)
    if not p.name or p.name in (".", ".."):
        raise InputError(f"{str(path)!r} is not a file name; give one such as demos.nc")
    return p.with_name(p.name + ".parts")


def _chunk_path(parts: Path, c: int) -> Path:
    return parts / f"chunk-{c:06d}.nc"


def _local_results(config: DemoConfig, indices: Sequence[int], workers: int
                   ) -> Iterator[dict[str, Any]]:
    """Records of ``indices`` in order, computed in a process pool (or in-process)."""
    if workers <= 1 or len(indices) <= 1:
        for m in indices:
            yield demonstrate(config, m)
        return
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    futures: list[Future[dict[str, Any]]] = []
    try:
        futures = [pool.submit(demonstrate, config, m) for m in indices]
        for f in futures:
            yield f.result()
    finally:
        for f in futures:
            f.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _ray_results(config: DemoConfig, indices: Sequence[int], address: str
                 ) -> Iterator[dict[str, Any]]:
    """Records of ``indices`` in order, computed as Ray tasks on the cluster at ``address``
    (connects and submits at once, so a missing Ray or cluster fails here)."""
    try:
        import ray  # type: ignore[import-not-found]
    except ImportError:
        raise InputError("--ray needs Ray: pip install 'hgm[ray]' (or run without --ray)") from None
    try:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    except Exception as exc:  # noqa: BLE001 - ray raises several types; report one line
        raise InputError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from None
    task = ray.remote(demonstrate)
    refs = [task.remote(config, m) for m in indices]

    def results() -> Iterator[dict[str, Any]]:
        try:
            for ref in refs:
                yield ray.get(ref)
        finally:
            for ref in refs:
                ray.cancel(ref)

    return results()


def generate_demos(
    path: str | os.PathLike[str],
    config: DemoConfig,
    *,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    ray_address: str | None = None,
    callback: Callable[[int, int], None] | None = None,
) -> DemosSummary:
    """Generate ``config.missions`` demonstrations into the netCDF file ``path``.

    ``workers`` processes (default: all cores; 1 runs in-process), or Ray tasks on
    ``ray_address``. ``resume`` continues the unfinished run of ``path`` (same
    configuration required); without it an existing output or unfinished run is
    refused unless ``force``. ``callback(done, total)`` after every mission.

    Everything is checked before the parts directory is made: the options, the first
    mission (e.g. that its obstacles can be placed), Ray, and on ``resume`` that every
    finished chunk can be opened (a damaged one is reported by name, to be deleted and
    regenerated by the next ``resume``). A parts directory this run made is removed
    again if the run fails (an exception, not an interruption) before finishing a chunk.
    """
    t0 = time.perf_counter()
    out = Path(path)
    parts = parts_dir(out)
    manifest = parts / "config.json"
    if out.is_dir():
        raise InputError(f"{out} is a directory; give a file name such as {out / 'demos.nc'}")
    if parts.exists() and not parts.is_dir():
        raise InputError(f"{parts} exists and is not a directory (hgm demos keeps the chunks of "
                         f"an unfinished run of {out} there): move or delete it")
    if resume and out.exists() and not manifest.exists():
        raise InputError(f"nothing to resume: {out} is complete (use --force to regenerate it)")
    if out.exists() and (not force or not out.is_file()):
        check_writable(out, force)  # refuses an existing output, or one not a regular file
    check_parent_dir(out)
    cfg_json = {"config": config.to_json(), "chunk_size": int(config.chunk_size)}
    if resume:
        if not manifest.exists():
            raise InputError(f"nothing to resume: no unfinished run of {out} ({parts} is missing)")
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
            raise InputError(f"cannot resume: {manifest} is unreadable; use --force to start over"
                             ) from None
        if old != cfg_json:
            key, was, now = _first_difference(old, cfg_json)
            raise InputError(f"cannot resume {out}: the unfinished run has {key}={was!r}, this "
                             f"run {key}={now!r} (use the same options, or --force to start over)")
    elif parts.exists() and not force:
        raise InputError(f"an unfinished run of {out} exists ({parts}); pass --resume to "
                         f"continue it or --force to start over")
    n_chunks = math.ceil(config.missions / config.chunk_size)
    chunks = [range(c * config.chunk_size, min((c + 1) * config.chunk_size, config.missions))
              for c in range(n_chunks)]
    todo = [c for c in range(n_chunks) if not (resume and _chunk_path(parts, c).exists())]
    for c in sorted(set(range(n_chunks)) - set(todo)):
        _read_chunk(_chunk_path(parts, c), len(chunks[c]), load=False)
    indices = [m for c in todo for m in chunks[c]]
    if indices:
        make_mission(config, indices[0])  # fails fast, e.g. when the obstacles cannot be placed
    if ray_address is not None:
        results = _ray_results(config, indices, ray_address)
    else:
        results = _local_results(config, indices, workers or os.cpu_count() or 1)
    created, written = not resume, 0
    resumed = n_chunks - len(todo)
    done = sum(len(chunks[c]) for c in range(n_chunks) if c not in set(todo))
    attrs = _attrs(config)
    try:
        if created:
            if parts.exists():
                shutil.rmtree(parts)
            parts.mkdir()
            write_json_atomic(manifest, cfg_json)
        if callback:
            callback(done, config.missions)
        for c in todo:
            records = []
            for _ in chunks[c]:
                records.append(next(results))
                done += 1
                if callback:
                    callback(done, config.missions)
            _write(_dataset(records), _chunk_path(parts, c), attrs)
            written += 1
    except Exception:
        if created and written == 0:  # nothing worth resuming: leave no unfinished run behind
            shutil.rmtree(parts, ignore_errors=True)
        raise
    finally:
        close = getattr(results, "close", None)
        if close:
            close()
    _merge(parts, chunks, out, attrs)
    shutil.rmtree(parts)
    return DemosSummary(out, config.missions, len(indices), resumed, time.perf_counter() - t0)


def _first_difference(a: Any, b: Any, prefix: str = "") -> tuple[str, Any, Any]:
    """Dotted name and both values of the first key where two JSON configs differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
    return prefix.rstrip(".").removeprefix("config.") or "configuration", a, b


def _read_chunk(path: Path, n_missions: int, load: bool = True) -> xr.Dataset | None:
    """The chunk file at ``path`` (loaded if ``load``), after checking that it opens and
    holds ``n_missions`` missions with every variable; one-line InputError otherwise."""
    import xarray as xr

    fix = "delete it and rerun with --resume to regenerate it"
    try:
        with xr.open_dataset(path, engine="h5netcdf", decode_times=False,
                             decode_timedelta=False) as ds:
            ok = ds.sizes.get("mission") == n_missions and all(v in ds for v in VARIABLES)
            data = ds.load() if load and ok else None
    except (OSError, ValueError, KeyError) as exc:  # truncated, empty or not netCDF
        raise InputError(f"the finished chunk {path} cannot be read ({type(exc).__name__}): "
                         f"{fix}") from None
    if not ok:
        raise InputError(f"the finished chunk {path} does not hold its {n_missions} missions "
                         f"with every demos variable: {fix}")
    return data


def _merge(parts: Path, chunks: Sequence[range], out: Path, attrs: dict[str, Any]) -> None:
    """Concatenate the chunk files into ``out`` (atomically)."""
    import xarray as xr

    chunk_ds = []
    for c, missions in enumerate(chunks):
        ds = _read_chunk(_chunk_path(parts, c), len(missions))
        assert ds is not None
        chunk_ds.append(ds)
    sizes = {d: max(ds.sizes[d] for ds in chunk_ds) for d in _PAD_DIMS}
    merged = xr.concat([_pad_dataset(ds, sizes) for ds in chunk_ds], dim="mission")
    _write(merged, out, attrs)


def load_demos(path: str | os.PathLike[str]) -> xr.Dataset:
    """Read a demos file into memory, checking its schema, version and contents
    (:func:`check_demos`); InputError otherwise."""
    import xarray as xr

    p = Path(path)
    if not p.exists():
        raise InputError(f"demos file {p} not found")
    if p.is_dir():
        raise InputError(f"demos file {p} is a directory")
    try:
        with xr.open_dataset(p, engine="h5netcdf", decode_times=False,
                             decode_timedelta=False) as ds:
            ds = ds.load()
    except (OSError, ValueError) as exc:
        raise InputError(f"demos file {p} is not a readable netCDF file ({type(exc).__name__})"
                         ) from None
    if ds.attrs.get("schema") != SCHEMA:
        raise InputError(f"{p} is not an hgm demos file (schema {ds.attrs.get('schema')!r})")
    version = ds.attrs.get("schema_version")
    if version != SCHEMA_VERSION:
        raise InputError(f"{p} has demos schema version {np.asarray(version).tolist()!r}; this "
                         f"hgm reads version {SCHEMA_VERSION} (regenerate it with hgm demos)")
    missing = [name for name in VARIABLES if name not in ds]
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
    for name, (dims, dtype, _) in VARIABLES.items():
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
        """InputError for the first mission where ``ok`` (leading axis: mission) fails."""
        per_mission = ok.reshape(ok.shape[0], -1).all(1)
        if not per_mission.all():
            m = int(np.argmin(per_mission))
            value = "" if values is None else f" is {values[m]:g},"
            raise InputError(f"{source}: {name} of mission {m}{value} {what}")

    n_t, n_u, n_o = (a[k].astype(np.int64) for k in ("n_targets", "n_uavs", "n_obstacles"))
    t_dim, u_dim, s_dim = ds.sizes["target"], ds.sizes["uav"], ds.sizes["step"]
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
