"""Scenarios for online simulation (``hgm simulate``): a mission plus timed events.

A scenario is a TOML file::

    name = "new-target"          # optional
    horizon = 900.0              # s: the simulation stops here at the latest
    dt = 0.5                     # s: motion step
    record_every = 2             # steps between recorded samples
    seed = 0                     # sensing noise, planner randomness
    estimator = "none"           # "none" | "kalman" | "gtsam" (owner C's estimators), or a
                                 # table: estimator = { kind = "gtsam", wind_sigma = 1.5 }
    site = "site.nc"             # optional, the truth the UAVs fly in: a site file
                                 # (relative to the scenario) or { kind = "breezy", seed = 3 }

    [mission]                    # exactly one of: file = "m.json" (relative to the
    random = { seed = 3, targets = 20, uavs = 4 }   # scenario), random = {...}, or
                                                   # inline mission fields
    [[events]]
    time = 60.0
    kind = "new_target"          # position = [x, y]
    position = [850.0, 900.0]

    [[events]]
    time = 120.0
    kind = "obstacle"            # a static obstacle appears: center = [x, y], radius = r
    center = [500.0, 650.0]
    radius = 40.0

    [[events]]
    time = 200.0
    kind = "uav_lost"            # uav = index (0-based)
    uav = 2

The estimator's wind latent (``wind_sigma``, m/s per sqrt(s), the random walk of the
wind the estimator carries, :class:`hgm.inference.estimation.estimator.EstimatorConfig`):
by default :data:`DEFAULT_WIND_SIGMA` when the scenario names a site, unless it declares
it calm (``site = { kind = "calm", ... }``: decided on the scenario's words, never on
the site's data, so a site file counts as windy), and its estimator is ``"kalman"`` or
``"gtsam"``, else 0 (a site-less or calm scenario flies in still air, as before); the
table's ``wind_sigma`` overrides it, 0 switches it off (:attr:`Scenario.latent_wind_sigma`).
Estimator ``"none"`` has no estimator to carry it: a ``wind_sigma`` there is refused.

Obstacle events are the truth's: such an obstacle exists from its event time, but enters
the UAVs' obstacle map only when one of them senses it within the sensing range, as
the site's hidden obstacles (:mod:`hgm.inference.control.world`).

Validation (:func:`load_scenario`): unknown keys or kinds, events out of time order,
times outside ``[0, horizon]``, positions outside the area, an obstacle covering the
depot or a target, a new target inside a static obstacle (the mission's or one that appeared
earlier), a UAV lost twice or all UAVs lost, a site that does not cover the mission
area, whose hidden obstacles cover the depot or a target or whose wind exceeds the
airspeed over most of the area are rejected with a one-line
:class:`~hgm.errors.InputError`. The site is the simulator's truth (wind, gusts, hidden
obstacles): only :mod:`hgm.inference.control.world` reads it, never the controller. The
integers of ``random = {...}`` must be integers (not floats or strings): ``seed >= 0``,
``1 <= uavs <= targets <=`` :data:`~hgm.sim.mission.MAX_TARGETS` (UAVs ``MAX_UAVS``), obstacle counts in
``0..``:data:`~hgm.sim.mission.MAX_OBSTACLES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hgm.checks import is_number
from hgm.errors import InputError
from hgm.fileio import load_structured
from hgm.sim.mission import (
    MAX_EVENTS,
    MAX_OBSTACLES,
    MAX_SEED,
    MAX_TARGETS,
    MAX_UAVS,
    Mission,
    check_range,
    load_mission,
    mission_from_dict,
    random_mission,
)
from hgm.sim.site import (
    SITE_KINDS,
    Site,
    check_covers,
    check_flyable,
    check_hidden_clear,
    load_site,
    make_site,
)

KINDS = ("new_target", "obstacle", "uav_lost")
ESTIMATORS = ("none", "kalman", "gtsam")
#: The wind latent's random walk (m/s per sqrt(s)) by default in a scenario that names a
#: site with wind: the OU increments of the gusty site's 3 m/s gusts over 8 s
#: (``3 sqrt(2 / 8)``), the acceptance benchmark's setting. Fixed, not read from the
#: site: the estimator never reads the site's truth.
DEFAULT_WIND_SIGMA = 1.5
_TOP = {"name", "horizon", "dt", "record_every", "seed", "estimator", "mission", "events", "site"}
_EVENT_KEYS = {"new_target": {"position"}, "obstacle": {"center", "radius"}, "uav_lost": {"uav"}}
#: Longest scenario horizon (s) and most simulation steps (``horizon / dt``).
MAX_HORIZON = 1.0e5
MAX_STEPS = 10_000_000
#: Integer keys of ``[mission] random = {...}`` and their ranges.
_RANDOM_INTS: dict[str, tuple[int, int]] = {
    "seed": (0, MAX_SEED), "targets": (1, MAX_TARGETS), "uavs": (1, MAX_UAVS),
    "static_obstacles": (0, MAX_OBSTACLES), "dynamic_obstacles": (0, MAX_OBSTACLES)}
_RANDOM_KEYS = {*_RANDOM_INTS, "distribution"}


@dataclass(frozen=True)
class Event:
    """One scenario event at ``time`` s: ``kind`` and its data (``position``,
    ``center``/``radius`` or ``uav``)."""

    time: float
    kind: str
    position: tuple[float, float] | None = None
    radius: float | None = None
    uav: int | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"time": self.time, "kind": self.kind}
        if self.kind == "new_target":
            out["position"] = list(self.position or ())
        elif self.kind == "obstacle":
            out["center"] = list(self.position or ())
            out["radius"] = self.radius
        else:
            out["uav"] = self.uav
        return out


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (module docstring)."""

    mission: Mission
    events: tuple[Event, ...]
    horizon: float = 900.0
    dt: float = 0.5
    record_every: int = 2
    seed: int = 0
    estimator: str = "none"
    name: str | None = None
    site: Site | None = field(default=None, compare=False)
    wind_sigma: float | None = None  #: the estimator table's; None: the default
    #: the kind the scenario declares (``site = { kind = ... }``); None for a site file
    site_kind: str | None = None

    def __post_init__(self) -> None:
        _check(self)
        if self.wind_sigma is not None:
            w = self.wind_sigma
            if not (is_number(w) and w >= 0):
                raise InputError(f"scenario estimator wind_sigma must be a finite number >= 0, "
                                 f"got {_show(w)}")
            if self.estimator == "none":
                raise InputError("scenario estimator wind_sigma needs kind kalman or gtsam "
                                 "(estimator none carries no wind)")
        if self.site is not None:
            check_covers(self.site, self.mission.area)
            check_hidden_clear(self.site, self.mission.depot, self.mission.targets)
            check_flyable(self.site, self.mission.v_max, self.mission.area)


    @property
    def latent_wind_sigma(self) -> float:
        """The estimator's wind latent (module docstring): the table's ``wind_sigma``, else
        :data:`DEFAULT_WIND_SIGMA` with a site the scenario does not declare calm and an
        estimator, else 0. Decided on what the scenario says (its ``site_kind``), never on
        the site's data: a site file counts as windy."""
        if self.wind_sigma is not None:
            return float(self.wind_sigma)
        windy = self.site is not None and self.site_kind != "calm"
        return DEFAULT_WIND_SIGMA if windy and self.estimator != "none" else 0.0


def _show(v: Any) -> str:
    """``repr(v)``, shortened to 40 characters (a huge integer is a valid TOML value)."""
    r = "a huge integer" if isinstance(v, int) and v.bit_length() > 100 else repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


def _num(v: Any, what: str) -> float:
    try:
        f = math.inf if isinstance(v, bool) or not isinstance(v, int | float) else float(v)
    except OverflowError:  # an integer too large for a float
        f = math.inf
    if not math.isfinite(f):
        raise InputError(f"scenario {what} must be a finite number, got {_show(v)}")
    return f


def _int(v: Any, what: str, lo: int, hi: int | None = None) -> int:
    """``v`` if it is an integer (not a bool) in ``[lo, hi]``, else a one-line InputError."""
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        bound = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise InputError(f"scenario {what} must be an integer {bound}, got {_show(v)}")
    return v


def _pair(v: Any, what: str) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise InputError(f"scenario {what} must be a pair [x, y]")
    return (_num(v[0], what), _num(v[1], what))


def _check(s: Scenario) -> None:
    m = s.mission
    if not (0 < s.horizon <= MAX_HORIZON):
        raise InputError(f"scenario horizon must be in (0, {MAX_HORIZON:g}] s, got {s.horizon}")
    if not (0 < s.dt <= 5.0):
        raise InputError(f"scenario dt must be in (0, 5] s, got {s.dt}")
    if s.horizon / s.dt > MAX_STEPS:
        raise InputError(f"scenario horizon / dt is {s.horizon / s.dt:.3g} steps; at most "
                         f"{MAX_STEPS:,} (raise dt or shorten the horizon)")
    _int(s.record_every, "record_every", 1)
    _int(s.seed, "seed", 0, MAX_SEED)
    if s.estimator not in ESTIMATORS:
        raise InputError(f"scenario estimator must be one of {', '.join(ESTIMATORS)}, "
                         f"got {s.estimator!r}")
    w, h = m.area
    last = -math.inf
    lost: set[int] = set()
    targets = [tuple(t) for t in m.targets.tolist()]
    # (centre, radius, name) of every obstacle present so far, the mission's first
    obstacles = [(np.asarray(o.center), o.radius, f"static obstacle {k} of the mission")
                 for k, o in enumerate(m.static_obstacles)]
    for i, e in enumerate(s.events):
        if e.kind not in KINDS:
            raise InputError(f"scenario event {i}: unknown kind {e.kind!r} "
                             f"(expected one of {', '.join(KINDS)})")
        if e.time < last:
            raise InputError(f"scenario event {i} at t = {e.time} s comes before the previous "
                             f"one (t = {last} s): events must be in time order")
        if not 0 <= e.time <= s.horizon:
            raise InputError(f"scenario event {i} at t = {e.time} s is outside [0, {s.horizon}] "
                             f"(the horizon)")
        last = e.time
        if e.kind in ("new_target", "obstacle"):
            x, y = e.position  # type: ignore[misc]
            if not (0 <= x <= w and 0 <= y <= h):
                raise InputError(f"scenario event {i}: position [{x}, {y}] lies outside the area")
        if e.kind == "new_target":
            if tuple(e.position) in targets:  # type: ignore[arg-type]
                raise InputError(f"scenario event {i}: the new target duplicates a target")
            for c, r, name in obstacles:
                if np.linalg.norm(np.asarray(e.position) - c) <= r:
                    raise InputError(f"scenario event {i} (new_target at t = {e.time} s): "
                                     f"position [{x}, {y}] lies inside {name}")
            targets.append(tuple(e.position))  # type: ignore[arg-type]
        elif e.kind == "obstacle":
            r = float(e.radius)  # type: ignore[arg-type]
            if not r > 0:
                raise InputError(f"scenario event {i}: obstacle radius must be positive")
            check_range(r, f"scenario event {i}: obstacle radius", "radius")
            c = np.asarray(e.position)
            if np.linalg.norm(m.depot - c) <= r:
                raise InputError(f"scenario event {i}: the obstacle covers the depot")
            if np.any(np.linalg.norm(np.asarray(targets) - c, axis=1) <= r):
                raise InputError(f"scenario event {i}: the obstacle covers a target")
            obstacles.append((c, r, f"the obstacle of event {i} (t = {e.time} s)"))
        else:
            u = e.uav
            if isinstance(u, bool) or not isinstance(u, int) or not 0 <= u < m.uavs:
                raise InputError(f"scenario event {i}: uav must be an index in 0..{m.uavs - 1}")
            if u in lost:
                raise InputError(f"scenario event {i}: UAV {u} is already lost")
            lost.add(u)
            if len(lost) == m.uavs:
                raise InputError(f"scenario event {i}: every UAV would be lost")


def _mission(data: Any, base: Path) -> Mission:
    if not isinstance(data, dict):
        raise InputError("scenario [mission] must be a table")
    if "file" in data:
        if len(data) != 1:
            raise InputError("scenario [mission] with 'file' takes no other keys")
        return load_mission(base / str(data["file"]))
    if "random" in data:
        if len(data) != 1 or not isinstance(data["random"], dict):
            raise InputError("scenario [mission] 'random' must be the only key, a table")
        r = data["random"]
        bad = sorted(set(r) - _RANDOM_KEYS)
        if bad:
            raise InputError(f"scenario mission.random has unknown key {bad[0]!r}")
        for key in ("seed", "targets", "uavs"):
            if key not in r:
                raise InputError(f"scenario mission.random needs {key!r}")
        n = {key: _int(r.get(key, 0), f"mission.random {key!r}", lo, hi)
             for key, (lo, hi) in _RANDOM_INTS.items()}
        return random_mission(n["seed"], n["targets"], n["uavs"],
                              n_static_obstacles=n["static_obstacles"],
                              n_dynamic_obstacles=n["dynamic_obstacles"],
                              distribution=r.get("distribution", "uniform"))
    return mission_from_dict(data, source="scenario [mission]")


def _site(v: Any, base: Path, area: tuple[float, float]) -> Site:
    """``site = "file.nc"`` (relative to the scenario) or ``{ kind = K, seed = S }``
    (:func:`hgm.sim.site.make_site` over the mission area)."""
    if isinstance(v, str):
        return load_site(base / v)
    if not isinstance(v, dict):
        raise InputError("scenario site must be a file name or a table { kind = ..., seed = ... }")
    bad = sorted(set(v) - {"kind", "seed"})
    if bad or "kind" not in v:
        raise InputError(f"scenario site table takes kind and seed, got "
                         f"{', '.join(sorted(v)) or 'nothing'}")
    if v["kind"] not in SITE_KINDS:
        raise InputError(f"scenario site kind must be one of {', '.join(SITE_KINDS)}, "
                         f"got {_show(v['kind'])}")
    return make_site(v["kind"], _int(v.get("seed", 0), "site seed", 0, MAX_SEED), area)


def _estimator(v: Any) -> dict[str, Any]:
    """``estimator = "kind"`` or ``{ kind = ..., wind_sigma = ... }``: the Scenario's
    ``estimator`` (and ``wind_sigma``) keywords."""
    if not isinstance(v, dict):
        return {"estimator": v}
    bad = sorted(set(v) - {"kind", "wind_sigma"})
    if bad or "kind" not in v:
        raise InputError(f"scenario estimator table takes kind and wind_sigma, got "
                         f"{', '.join(sorted(v)) or 'nothing'}")
    out: dict[str, Any] = {"estimator": v["kind"]}
    if "wind_sigma" in v:
        out["wind_sigma"] = _num(v["wind_sigma"], "estimator wind_sigma")
    return out


def scenario_from_dict(data: Any, base: Path | str = ".") -> Scenario:
    """Build and validate a :class:`Scenario` from parsed TOML."""
    if not isinstance(data, dict):
        raise InputError("scenario must be a TOML table")
    bad = sorted(set(data) - _TOP)
    if bad:
        raise InputError(f"scenario has unknown key {bad[0]!r}")
    if "mission" not in data:
        raise InputError("scenario needs a [mission] table")
    mission = _mission(data["mission"], Path(base))
    raw = data.get("events", [])
    if not isinstance(raw, list):
        raise InputError("scenario 'events' must be an array of tables ([[events]])")
    if len(raw) > MAX_EVENTS:
        raise InputError(f"scenario has {len(raw)} events; at most {MAX_EVENTS} are supported")
    events = []
    for i, e in enumerate(raw):
        if not isinstance(e, dict):
            raise InputError(f"scenario event {i} must be a table")
        kind = e.get("kind")
        if kind not in KINDS:
            raise InputError(f"scenario event {i}: unknown kind {kind!r} "
                             f"(expected one of {', '.join(KINDS)})")
        if "time" not in e:
            raise InputError(f"scenario event {i} needs a 'time'")
        extra = sorted(set(e) - {"time", "kind"} - _EVENT_KEYS[kind])
        if extra:
            raise InputError(f"scenario event {i} ({kind}) has unknown key {extra[0]!r}")
        missing = sorted(_EVENT_KEYS[kind] - set(e))
        if missing:
            raise InputError(f"scenario event {i} ({kind}) needs {missing[0]!r}")
        t = _num(e["time"], f"event {i} time")
        if kind == "new_target":
            events.append(Event(t, kind, position=_pair(e["position"], f"event {i} position")))
        elif kind == "obstacle":
            events.append(Event(t, kind, position=_pair(e["center"], f"event {i} center"),
                                radius=_num(e["radius"], f"event {i} radius")))
        else:
            events.append(Event(t, kind, uav=e["uav"]))
    kw: dict[str, Any] = {}
    for key in ("horizon", "dt"):
        if key in data:
            kw[key] = _num(data[key], key)
    for key in ("record_every", "seed"):
        if key in data:
            kw[key] = data[key]
    if "estimator" in data:
        kw.update(_estimator(data["estimator"]))
    if "name" in data:
        if not isinstance(data["name"], str):
            raise InputError("scenario name must be a string")
        kw["name"] = data["name"]
    if "site" in data:
        kw["site"] = _site(data["site"], Path(base), mission.area)
        if isinstance(data["site"], dict):
            kw["site_kind"] = data["site"]["kind"]
    return Scenario(mission=mission, events=tuple(events), **kw)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (one-line errors)."""
    p = Path(path)
    data = load_structured(p, "scenario file", "TOML")
    return scenario_from_dict(data, p.parent)
