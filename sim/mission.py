"""Missions: depot, targets, UAVs, limits, potential-field gains and obstacles.

A mission is the paper's ``D_m`` (section 2): a depot ``L0``, targets ``C``, ``Q``
UAVs flying at a fixed altitude inside a bounded area, with speed limit ``v_max``,
heading-rate limit ``phi_max``, minimum separation ``d_min``, the repulsive
potential's safety distance ``d0`` and gains ``k_att``, ``k_rep`` (paper eq. 3),
plus static (circular) and dynamic (circular, moving along timed waypoints)
obstacles.

On disk a mission is JSON. The minimal file is
``{"depot": [x, y], "targets": [[x, y], ...], "uavs": Q}``; every other field has
a default (see :data:`DEFAULTS`). Unknown keys, wrong types, non-finite numbers,
targets outside the area, duplicate targets and impossible limits are rejected
with :class:`~hgm.errors.InputError`, and so are values outside the supported
ranges (:data:`RANGES`, :data:`MAX_COORDINATE`, :data:`MAX_TIME`,
:data:`MAX_CROSSING_TIME`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.fileio import read_json, write_json_atomic

#: Defaults for every optional mission field (SI units: metres, seconds, radians).
DEFAULTS: dict[str, Any] = {
    "name": None,
    "area": (1000.0, 1000.0),
    "altitude": 200.0,
    "v_max": 20.0,
    "phi_max": 1.0,
    "d_min": 10.0,
    "d0": 50.0,
    "k_att": 1.0,
    "k_rep": 3.0e7,  # retuned for the motion layer: UAVs keep >= d_min head-on (sim/motion.py)
    "static_obstacles": (),
    "dynamic_obstacles": (),
}

#: Supported range ``(low, high, unit)``, bounds included, of the scalar fields, the
#: area's sides and obstacle radii (``area``, ``k_att`` and radii must moreover be
#: positive). Generous for real UAV missions; they keep every derived quantity
#: (potentials, horizons, numbers of time steps) finite and bounded.
RANGES: dict[str, tuple[float, float, str]] = {
    "area": (0.0, 1.0e5, "m"),
    "altitude": (0.0, 1.0e5, "m"),
    "v_max": (0.1, 1.0e3, "m/s"),
    "phi_max": (1.0e-3, 100.0, "rad/s"),
    "d_min": (0.0, 1.0e4, "m"),
    "d0": (0.1, 1.0e4, "m"),
    "k_att": (0.0, 1.0e6, ""),
    "k_rep": (0.0, 1.0e12, ""),
    "radius": (0.0, 1.0e5, "m"),
}
#: Largest mission sizes anywhere in hgm (generated missions, scenarios, command lines):
#: a bound that keeps a typo from allocating gigabytes.
MAX_TARGETS = 10_000
MAX_UAVS = 1_000
MAX_OBSTACLES = 1_000
#: Most worker processes any command starts: 4 per core, at least 64.
MAX_WORKERS = max(64, 4 * (os.cpu_count() or 1))
#: Most timed events of a scenario.
MAX_EVENTS = 100_000
#: Largest random seed anywhere in hgm (seeds are stored as signed 64-bit integers).
MAX_SEED = 2**63 - 1
#: Largest ``|x|``, ``|y|`` (m) of an obstacle centre or a dynamic obstacle's waypoint
#: (obstacles may lie partly or wholly outside the area).
MAX_COORDINATE = 1.0e7
#: Largest ``|t|`` (s) of a dynamic obstacle's waypoint.
MAX_TIME = 1.0e7
#: Longest time (s) to fly the area's diagonal at ``v_max``: bounds the horizons and the
#: numbers of time steps of plans and flights.
MAX_CROSSING_TIME = 1.0e5

_REQUIRED = ("depot", "targets", "uavs")
_KNOWN = set(_REQUIRED) | set(DEFAULTS)


@dataclass(frozen=True)
class StaticObstacle:
    """A circular no-fly zone of ``radius`` metres around ``center``."""

    center: tuple[float, float]
    radius: float

    def to_json(self) -> dict[str, Any]:
        return {"center": list(self.center), "radius": self.radius}


@dataclass(frozen=True)
class DynamicObstacle:
    """A circular obstacle moving along timed waypoints ``[(t, x, y), ...]``.

    The centre is linearly interpolated between waypoints and held at the first
    (last) waypoint before (after) them.
    """

    radius: float
    waypoints: tuple[tuple[float, float, float], ...]

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Centre at time(s) ``t``: shape ``(2,)`` or ``t.shape + (2,)``."""
        w = np.asarray(self.waypoints, dtype=float)
        tt = np.asarray(t, dtype=float)
        x = np.interp(tt, w[:, 0], w[:, 1])
        y = np.interp(tt, w[:, 0], w[:, 2])
        return np.stack([x, y], axis=-1)

    def to_json(self) -> dict[str, Any]:
        return {"radius": self.radius, "waypoints": [list(p) for p in self.waypoints]}


@dataclass(frozen=True)
class Mission:
    """One multi-UAV mission (paper section 2). Build with :func:`mission_from_dict`
    or :func:`load_mission` to get validation; the constructor validates too."""

    depot: np.ndarray
    targets: np.ndarray
    uavs: int
    name: str | None = None
    area: tuple[float, float] = DEFAULTS["area"]
    altitude: float = DEFAULTS["altitude"]
    v_max: float = DEFAULTS["v_max"]
    phi_max: float = DEFAULTS["phi_max"]
    d_min: float = DEFAULTS["d_min"]
    d0: float = DEFAULTS["d0"]
    k_att: float = DEFAULTS["k_att"]
    k_rep: float = DEFAULTS["k_rep"]
    static_obstacles: tuple[StaticObstacle, ...] = field(default=())
    dynamic_obstacles: tuple[DynamicObstacle, ...] = field(default=())

    def __post_init__(self) -> None:
        depot = np.asarray(self.depot, dtype=float).reshape(-1)
        targets = np.asarray(self.targets, dtype=float)
        if targets.ndim == 1 and targets.size == 0:
            targets = targets.reshape(0, 2)
        depot.setflags(write=False)
        targets.setflags(write=False)
        object.__setattr__(self, "depot", depot)
        object.__setattr__(self, "targets", targets)
        _validate(self)

    @property
    def n_targets(self) -> int:
        """Number of targets ``N``."""
        return int(self.targets.shape[0])

    @property
    def points(self) -> np.ndarray:
        """Depot followed by the targets, shape ``(N + 1, 2)`` (node 0 is the depot)."""
        return np.vstack([self.depot[None, :], self.targets])

    def distance_matrix(self) -> np.ndarray:
        """Euclidean distances ``d_ij`` between all nodes (depot = node 0), ``(N+1, N+1)``."""
        p = self.points
        return np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))

    def obstacle_circles(self, t: float = 0.0) -> np.ndarray:
        """All obstacles at time ``t`` as rows ``[x, y, radius]``, static first."""
        rows = [[*o.center, o.radius] for o in self.static_obstacles]
        rows += [[*o.position(t), o.radius] for o in self.dynamic_obstacles]
        return np.asarray(rows, dtype=float).reshape(-1, 3)

    def replace(self, **changes: Any) -> Mission:
        """A copy with some fields changed (validated again)."""
        data = {k: getattr(self, k) for k in self.__dataclass_fields__}
        data.update(changes)
        return Mission(**data)

    def to_json(self) -> dict[str, Any]:
        """The mission as a JSON-ready dict (all fields explicit)."""
        out: dict[str, Any] = {}
        if self.name is not None:
            out["name"] = self.name
        out.update(
            depot=self.depot.tolist(),
            targets=self.targets.tolist(),
            uavs=self.uavs,
            area=list(self.area),
            altitude=self.altitude,
            v_max=self.v_max,
            phi_max=self.phi_max,
            d_min=self.d_min,
            d0=self.d0,
            k_att=self.k_att,
            k_rep=self.k_rep,
            static_obstacles=[o.to_json() for o in self.static_obstacles],
            dynamic_obstacles=[o.to_json() for o in self.dynamic_obstacles],
        )
        return out


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _float(value: Any, key: str) -> float:
    """``float(value)``, with an InputError for an integer too large for a float."""
    try:
        return float(value)
    except OverflowError:
        raise InputError(f"mission field {key!r} holds a number too large to represent") from None


def _number(value: Any, key: str) -> float:
    if not _is_number(value):
        raise InputError(f"mission field {key!r} must be a number, got {type(value).__name__}")
    v = _float(value, key)
    if not math.isfinite(v):
        raise InputError(f"mission field {key!r} is not finite ({value})")
    return v


def _points(value: Any, key: str) -> np.ndarray:
    if not isinstance(value, list | tuple | np.ndarray):
        raise InputError(f"mission field {key!r} must be a list of [x, y] pairs")
    rows = []
    for i, p in enumerate(value):
        if not isinstance(p, list | tuple | np.ndarray) or len(p) != 2:
            raise InputError(f"mission field {key!r}: entry {i} must be an [x, y] pair")
        if not all(_is_number(c) or isinstance(c, np.floating | np.integer) for c in p):
            raise InputError(f"mission field {key!r}: entry {i} must hold two numbers")
        rows.append([_float(p[0], f"{key}[{i}]"), _float(p[1], f"{key}[{i}]")])
    return np.asarray(rows, dtype=float).reshape(-1, 2)


def _pair(value: Any, key: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise InputError(f"mission field {key!r} must be a pair [a, b]")
    return (_number(value[0], key), _number(value[1], key))


def _static(value: Any) -> tuple[StaticObstacle, ...]:
    if not isinstance(value, list | tuple):
        raise InputError("mission field 'static_obstacles' must be a list")
    out = []
    for i, o in enumerate(value):
        if isinstance(o, StaticObstacle):
            out.append(o)
            continue
        if not isinstance(o, dict) or set(o) != {"center", "radius"}:
            raise InputError(f"static obstacle {i} must be {{'center': [x, y], 'radius': r}}")
        out.append(
            StaticObstacle(_pair(o["center"], "static_obstacles.center"),
                           _number(o["radius"], "static_obstacles.radius"))
        )
    return tuple(out)


def _dynamic(value: Any) -> tuple[DynamicObstacle, ...]:
    if not isinstance(value, list | tuple):
        raise InputError("mission field 'dynamic_obstacles' must be a list")
    out = []
    for i, o in enumerate(value):
        if isinstance(o, DynamicObstacle):
            out.append(o)
            continue
        if not isinstance(o, dict) or set(o) != {"radius", "waypoints"}:
            raise InputError(
                f"dynamic obstacle {i} must be {{'radius': r, 'waypoints': [[t, x, y], ...]}}"
            )
        wps = o["waypoints"]
        if not isinstance(wps, list | tuple) or len(wps) == 0:
            raise InputError(f"dynamic obstacle {i}: 'waypoints' must be a non-empty list")
        rows = []
        for w in wps:
            if not isinstance(w, list | tuple) or len(w) != 3:
                raise InputError(f"dynamic obstacle {i}: each waypoint must be [t, x, y]")
            t_, x_, y_ = (_number(c, "dynamic_obstacles.waypoints") for c in w)
            rows.append((t_, x_, y_))
        out.append(DynamicObstacle(_number(o["radius"], "dynamic_obstacles.radius"), tuple(rows)))
    return tuple(out)


def check_range(value: float, what: str, key: str) -> None:
    """InputError unless ``value`` lies in the supported range ``RANGES[key]``."""
    lo, hi, unit = RANGES[key]
    if not lo <= value <= hi:
        raise InputError(f"{what} must be in [{lo:g}, {hi:g}]{' ' + unit if unit else ''} "
                         f"(the supported range), got {value:g}")


def _validate(m: Mission) -> None:
    """Check a constructed mission for consistency; raise InputError naming the problem."""
    _validate_points(m)
    _validate_limits(m)
    _validate_positions(m)
    _validate_obstacles(m)


def _validate_points(m: Mission) -> None:
    """Depot and targets: shapes, finite coordinates, UAV count."""
    if m.depot.shape != (2,):
        raise InputError("mission field 'depot' must be an [x, y] pair")
    if m.targets.ndim != 2 or m.targets.shape[1] != 2:
        raise InputError("mission field 'targets' must be a list of [x, y] pairs")
    if not np.all(np.isfinite(m.depot)):
        raise InputError("mission depot has a non-finite coordinate")
    bad = np.flatnonzero(~np.all(np.isfinite(m.targets), axis=1))
    if bad.size:
        raise InputError(f"mission target {int(bad[0])} has a non-finite coordinate")
    if not isinstance(m.uavs, int | np.integer) or isinstance(m.uavs, bool):
        raise InputError(f"mission field 'uavs' must be an integer, got {m.uavs!r}")
    n = m.n_targets
    if n < 1:
        raise InputError("mission has no targets")
    if m.uavs < 1 or m.uavs > n:
        raise InputError(f"mission field 'uavs' must be between 1 and {n} (targets), got {m.uavs}")


def _validate_limits(m: Mission) -> None:
    """The numeric fields and the area: finite, signed right, inside :data:`RANGES`."""
    w, h = m.area
    for key in ("altitude", "v_max", "phi_max", "d_min", "d0", "k_att", "k_rep"):
        v = getattr(m, key)
        if not _is_number(v) and not isinstance(v, np.floating):
            raise InputError(f"mission field {key!r} must be a number")
        if not math.isfinite(v):
            raise InputError(f"mission field {key!r} is not finite")
    if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
        raise InputError(f"mission area must be positive and finite, got {list(m.area)}")
    for key in ("v_max", "phi_max", "d0", "k_att"):
        if getattr(m, key) <= 0:
            raise InputError(f"mission field {key!r} must be positive, got {getattr(m, key)}")
    for key in ("altitude", "d_min", "k_rep"):
        if getattr(m, key) < 0:
            raise InputError(f"mission field {key!r} must be non-negative, got {getattr(m, key)}")
    for key in ("altitude", "v_max", "phi_max", "d_min", "d0", "k_att", "k_rep"):
        check_range(getattr(m, key), f"mission field {key!r}", key)
    check_range(max(w, h), "mission field 'area' (each side)", "area")
    crossing = math.hypot(w, h) / m.v_max
    if crossing > MAX_CROSSING_TIME:
        raise InputError(f"mission area diagonal takes {crossing:.3g} s to fly at v_max = {m.v_max:g} "
                         f"m/s; at most {MAX_CROSSING_TIME:g} s is supported (raise v_max or "
                         f"shrink the area)")
    if m.d_min >= m.d0 and m.d_min > 0:
        raise InputError(f"mission d_min ({m.d_min}) must be below the safety distance d0 ({m.d0})")


def _validate_positions(m: Mission) -> None:
    """Depot and targets inside the area, no duplicate targets."""
    w, h = m.area
    if not (0 <= m.depot[0] <= w and 0 <= m.depot[1] <= h):
        raise InputError(f"mission depot {m.depot.tolist()} lies outside the area [0, {w}] x [0, {h}]")
    outside = np.flatnonzero(
        (m.targets[:, 0] < 0) | (m.targets[:, 0] > w) | (m.targets[:, 1] < 0) | (m.targets[:, 1] > h)
    )
    if outside.size:
        i = int(outside[0])
        raise InputError(
            f"mission target {i} {m.targets[i].tolist()} lies outside the area [0, {w}] x [0, {h}]"
        )
    _, first, counts = np.unique(m.targets, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = m.targets[first[np.argmax(counts > 1)]]
        idx = np.flatnonzero(np.all(m.targets == dup, axis=1))
        raise InputError(f"mission targets {int(idx[0])} and {int(idx[1])} are duplicates")


def _validate_obstacles(m: Mission) -> None:
    """Obstacles: radii, coordinates and times in range, none covering the depot or a target."""
    for i, so in enumerate(m.static_obstacles):
        if not (so.radius > 0 and math.isfinite(so.radius)):
            raise InputError(f"static obstacle {i} must have a positive radius")
        check_range(so.radius, f"static obstacle {i} radius", "radius")
        c = np.asarray(so.center, dtype=float)
        if not np.all(np.abs(c) <= MAX_COORDINATE):
            raise InputError(f"static obstacle {i} centre {c.tolist()} is beyond the supported "
                             f"|x|, |y| <= {MAX_COORDINATE:g} m")
        if np.linalg.norm(m.depot - c) <= so.radius:
            raise InputError(f"static obstacle {i} covers the depot")
        inside = np.flatnonzero(np.linalg.norm(m.targets - c, axis=1) <= so.radius)
        if inside.size:
            raise InputError(f"static obstacle {i} covers target {int(inside[0])}")
    for i, o in enumerate(m.dynamic_obstacles):
        if not (o.radius > 0 and math.isfinite(o.radius)):
            raise InputError(f"dynamic obstacle {i} must have a positive radius")
        check_range(o.radius, f"dynamic obstacle {i} radius", "radius")
        w_ = np.asarray(o.waypoints, dtype=float).reshape(-1, 3)
        far = np.flatnonzero(~(np.abs(w_[:, 1:]) <= MAX_COORDINATE).all(1)
                             | ~(np.abs(w_[:, 0]) <= MAX_TIME))
        if far.size:
            raise InputError(f"dynamic obstacle {i}: waypoint {int(far[0])} {w_[far[0]].tolist()} "
                             f"is beyond the supported |t| <= {MAX_TIME:g} s, |x|, |y| <= "
                             f"{MAX_COORDINATE:g} m")
        times = [wp[0] for wp in o.waypoints]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise InputError(f"dynamic obstacle {i}: waypoint times must increase")
        if np.linalg.norm(m.depot - o.position(0.0)) <= o.radius:
            raise InputError(f"dynamic obstacle {i} covers the depot at t = 0 (the UAVs' start)")


def mission_from_dict(data: Any, source: str = "mission") -> Mission:
    """Build and validate a :class:`Mission` from parsed JSON (see module docstring)."""
    if not isinstance(data, dict):
        raise InputError(f"{source} must be a JSON object")
    unknown = sorted(set(data) - _KNOWN)
    if unknown:
        raise InputError(f"{source} has unknown key {unknown[0]!r}")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise InputError(f"{source} is missing required key {missing[0]!r}")
    uavs = data["uavs"]
    if not isinstance(uavs, int) or isinstance(uavs, bool):
        raise InputError(f"mission field 'uavs' must be an integer, got {uavs!r}")
    _check_counts(data, source)
    name = data.get("name", None)
    if name is not None and not isinstance(name, str):
        raise InputError("mission field 'name' must be a string")
    depot = _points([data["depot"]], "depot")[0] if isinstance(data["depot"], list) else None
    if depot is None:
        raise InputError("mission field 'depot' must be an [x, y] pair")
    kwargs: dict[str, Any] = {
        "depot": depot,
        "targets": _points(data["targets"], "targets"),
        "uavs": uavs,
        "name": name,
    }
    if "area" in data:
        kwargs["area"] = _pair(data["area"], "area")
    for key in ("altitude", "v_max", "phi_max", "d_min", "d0", "k_att", "k_rep"):
        if key in data:
            kwargs[key] = _number(data[key], key)
    kwargs["static_obstacles"] = _static(data.get("static_obstacles", []))
    kwargs["dynamic_obstacles"] = _dynamic(data.get("dynamic_obstacles", []))
    return Mission(**kwargs)


def _check_counts(data: dict[str, Any], source: str) -> None:
    """Refuse more UAVs, targets or obstacles than hgm supports, before any array is built."""
    for key, most in (("uavs", MAX_UAVS), ("targets", MAX_TARGETS),
                      ("static_obstacles", MAX_OBSTACLES), ("dynamic_obstacles", MAX_OBSTACLES)):
        v = data.get(key)
        n = v if isinstance(v, int) else len(v) if isinstance(v, list | tuple) else 0
        if n > most:
            raise InputError(f"{source} has {n} {key.replace('_', ' ')}; at most {most} "
                             f"are supported")


def load_mission(path: str | Path, what: str = "mission file") -> Mission:
    """Read and validate a mission JSON file (``what`` names it in errors)."""
    return mission_from_dict(read_json(path, what), source=f"{what} {path}")


def save_mission(mission: Mission, path: str | Path) -> None:
    """Write ``mission`` as JSON atomically."""
    write_json_atomic(path, mission.to_json())


def random_mission(
    seed: int | np.random.Generator,
    n_targets: int = 50,
    uavs: int = 5,
    *,
    area: tuple[float, float] = (1000.0, 1000.0),
    depot: tuple[float, float] | str = "center",
    distribution: str = "uniform",
    clusters: int = 4,
    n_static_obstacles: int = 0,
    n_dynamic_obstacles: int = 0,
    obstacle_radius: tuple[float, float] = (20.0, 60.0),
    horizon: float = 600.0,
    margin: float = 0.0,
    **params: Any,
) -> Mission:
    """A seeded random mission.

    Targets are uniform in the area (``distribution="uniform"``) or drawn from
    ``clusters`` Gaussian blobs (``"clustered"``), keeping ``margin`` metres from the
    border. The depot is the area's centre by default, ``"corner"`` for (0, 0) or an
    explicit ``(x, y)``. Obstacles are placed by rejection so that none covers the
    depot or a target: static obstacles keep ``d0`` from them, and so do the start and
    end points of the dynamic obstacles, which cross the area in straight lines at
    3-10 m/s and then stay at their end point (so a parked obstacle never blocks the
    depot or a target).
    ``params`` sets any other mission field (``v_max``, ``d_min``, ...).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if n_targets < 1:
        raise InputError(f"n_targets must be at least 1, got {n_targets}")
    if not 1 <= uavs <= n_targets:
        raise InputError(f"uavs must be between 1 and n_targets ({n_targets}), got {uavs}")
    w, h = float(area[0]), float(area[1])
    if isinstance(depot, str):
        if depot == "center":
            dep = np.array([w / 2, h / 2])
        elif depot == "corner":
            dep = np.array([0.0, 0.0])
        else:
            raise InputError(f"depot must be 'center', 'corner' or [x, y], got {depot!r}")
    else:
        dep = np.asarray(depot, dtype=float)
    targets = _random_targets(rng, n_targets, (w, h), distribution, clusters, margin)
    d0 = float(params.get("d0", DEFAULTS["d0"]))
    pts = np.vstack([dep[None], targets])
    statics = _place_static(rng, pts, (w, h), n_static_obstacles, obstacle_radius, d0)
    dynamics = _place_dynamic(rng, pts, (w, h), n_dynamic_obstacles, obstacle_radius, d0, horizon)
    return Mission(
        depot=dep,
        targets=targets,
        uavs=int(uavs),
        area=(w, h),
        static_obstacles=tuple(statics),
        dynamic_obstacles=tuple(dynamics),
        **params,
    )


def _random_targets(rng: np.random.Generator, n: int, area: tuple[float, float], distribution: str,
                    clusters: int, margin: float) -> np.ndarray:
    """``n`` targets (n, 2), uniform or from ``clusters`` Gaussian blobs, ``margin`` from the border."""
    w, h = area
    lo = np.array([margin, margin])
    hi = np.array([w - margin, h - margin])
    if distribution == "uniform":
        return rng.uniform(lo, hi, size=(n, 2))
    if distribution == "clustered":
        centres = rng.uniform(lo + 0.15 * (hi - lo), hi - 0.15 * (hi - lo), size=(clusters, 2))
        which = rng.integers(0, clusters, size=n)
        spread = 0.08 * min(w, h)
        return np.clip(centres[which] + rng.normal(0, spread, (n, 2)), lo, hi)
    raise InputError(f"distribution must be 'uniform' or 'clustered', got {distribution!r}")


def _place_static(rng: np.random.Generator, pts: np.ndarray, area: tuple[float, float], count: int,
                  obstacle_radius: tuple[float, float], d0: float) -> list[StaticObstacle]:
    """``count`` static obstacles by rejection, ``d0`` clear of ``pts`` and of each other."""
    w, h = area
    statics: list[StaticObstacle] = []
    tries = 0
    while len(statics) < count:
        tries += 1
        if tries > 10000:
            raise InputError("could not place the static obstacles clear of depot and targets")
        r = rng.uniform(*obstacle_radius)
        c = rng.uniform([r, r], [w - r, h - r])
        if np.min(np.linalg.norm(pts - c, axis=1)) <= r + d0:
            continue
        if any(np.linalg.norm(c - np.asarray(o.center)) < r + o.radius for o in statics):
            continue
        statics.append(StaticObstacle((float(c[0]), float(c[1])), float(r)))
    return statics


def _place_dynamic(rng: np.random.Generator, pts: np.ndarray, area: tuple[float, float], count: int,
                   obstacle_radius: tuple[float, float], d0: float, horizon: float
                   ) -> list[DynamicObstacle]:
    """``count`` dynamic obstacles crossing the area, start and end ``d0`` clear of ``pts``."""
    w, h = area
    dynamics: list[DynamicObstacle] = []
    tries = 0
    while len(dynamics) < count:
        tries += 1
        if tries > 10000:
            raise InputError("could not place the dynamic obstacles' start and end points clear "
                             "of depot and targets")
        r = rng.uniform(*obstacle_radius) * 0.5
        a, b = rng.uniform([0, 0], [w, h], size=(2, 2))
        length = float(np.linalg.norm(b - a))
        speed = rng.uniform(3.0, 10.0)
        t1 = max(length / speed, 1.0)
        if min(np.min(np.linalg.norm(pts - a, axis=1)), np.min(np.linalg.norm(pts - b, axis=1))) \
                <= r + d0:
            continue
        start = (0.0, float(a[0]), float(a[1]))
        end = (float(min(t1, horizon)), float(b[0]), float(b[1]))
        dynamics.append(DynamicObstacle(float(r), (start, end)))
    return dynamics
