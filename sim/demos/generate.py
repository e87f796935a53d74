"""One mission's demonstration ``tau_m = {D_m, A_m, P_m, M_m}`` (paper section 3.1).

One demonstration per mission ``m``: the random mission ``D_m`` (targets, depot,
limits, static obstacles), the GA-RF expert's allocation ``A_m`` (UAV of each
target) and visiting order ``P_m`` (routes), and the motion ``M_m`` flown along
the routes by the potential-field controller (:mod:`hgm.sim.motion`), with the
attractive and repulsive potential values along the path.

In a site (``DemoConfig.site``) the mission is flown in the site's wind (the day's
wind, :func:`hgm.sim.site.wind_of_day`, with ``daily``), the plan is the blind expert's
(GA-RF in still air, the paper's) or the oracle's (GA-RF on the true leg times,
:mod:`hgm.sim.expert.oracle`), and the demonstration also holds the UAVs' flight logs
(:mod:`hgm.sim.demos.flight_log`); random missions are redrawn (from the mission's own
stream, deterministically) until no hidden obstacle comes within ``d0`` of the depot or
a target.

Reproducibility: mission ``m`` of a run with seed ``S`` draws everything from
``numpy.random.SeedSequence([S, m])``, one child per use (:func:`mission_streams`: the
mission, the GA-RF seed, the gusts, the GNSS noise, the day), so results do not depend
on the number of workers, the chunking or on resuming (the first two children are the
ones of a run without a site, which is therefore unchanged). The GA-RF runs with its
deterministic budget (no time limit). ``expert_seconds`` (wall-clock time of the
expert) is the only value that differs between two runs with the same seed.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_integers
from hgm.errors import InputError
from hgm.sim.demos.flight_log import (
    DEFAULT_GNSS_RATE,
    DEFAULT_GNSS_SIGMA,
    DemoSite,
    check_gnss_sigma,
    fix_step,
    flight_logs,
    landing_samples,
)
from hgm.sim.demos.schema import SCHEMA_VERSION
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.metrics import route_lengths
from hgm.sim.mission import Mission, random_mission
from hgm.sim.motion import Flight, MotionConfig, fly
from hgm.sim.site import Site, check_covers, check_flyable, check_hidden_clear, wind_of_day

#: Experts of a demos run: GA-RF in still air (the paper's) or on the true leg times.
EXPERTS = ("blind", "oracle")
#: Draws of a random mission before giving up on keeping hidden obstacles off its targets.
MAX_REDRAWS = 1000


@dataclass(frozen=True)
class DemoConfig:
    """What to generate: ``missions`` random missions of ``targets`` targets and
    ``uavs`` UAVs with ``obstacles`` static obstacles, targets drawn from
    ``distribution``; GA-RF and motion settings; ``chunk_size`` missions per chunk;
    ``mission_params`` other :func:`~hgm.sim.mission.random_mission` arguments.

    In a site: ``site`` (:class:`~hgm.sim.demos.flight_log.DemoSite`), ``expert``
    (``"blind"`` or ``"oracle"``), ``daily`` (fly each mission in its wind of the day),
    ``gnss_sigma`` (m) and ``gnss_rate`` (Hz) of the logs. Without a site only the
    defaults are accepted (a still-air run has no logs and no oracle)."""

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
    site: DemoSite | None = None
    expert: str = "blind"
    daily: bool = False
    gnss_sigma: float = DEFAULT_GNSS_SIGMA
    gnss_rate: float = DEFAULT_GNSS_RATE

    def __post_init__(self) -> None:
        check_integers(self, "demos", {"missions": (1, None), "targets": (1, None),
                                       "uavs": (1, None), "chunk_size": (1, None),
                                       "obstacles": (0, None), "seed": (0, None)})
        if self.uavs > self.targets:
            raise InputError(f"demos uavs ({self.uavs}) must not exceed targets ({self.targets})")
        if self.distribution not in ("uniform", "clustered"):
            raise InputError(
                f"demos distribution must be 'uniform' or 'clustered', got {self.distribution!r}")
        try:
            json.dumps(self.mission_params)
        except TypeError:
            raise InputError("demos mission_params must be JSON-serialisable") from None
        self._check_site_options()

    def _check_site_options(self) -> None:
        if self.expert not in EXPERTS:
            raise InputError(f"demos expert must be one of {', '.join(EXPERTS)}, "
                             f"got {self.expert!r}")
        check_gnss_sigma(self.gnss_sigma)
        fix_step(self.motion.record_dt, self.gnss_rate)
        if self.site is None:
            given = [k for k, v, d in (("expert", self.expert, "blind"), ("daily", self.daily, False),
                                       ("gnss_sigma", self.gnss_sigma, DEFAULT_GNSS_SIGMA),
                                       ("gnss_rate", self.gnss_rate, DEFAULT_GNSS_RATE))
                     if v != d]
            if given:
                raise InputError(f"demos {given[0]} needs a site (--site SITE.nc): a still-air "
                                 f"run has no flight logs and no oracle")

    def to_json(self) -> dict[str, Any]:
        """Everything that determines the file's content, as a JSON-ready dict
        (``chunk_size`` does not, and is left out). Without a site the keys are today's
        plus ``"site": null``; with one, the site's path and hash, the expert, the day
        and the GNSS options."""
        out: dict[str, Any] = {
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
            "site": None,
        }
        if self.site is not None:
            out["site"] = {**self.site.to_json(), "expert": self.expert, "daily": bool(self.daily),
                           "gnss_sigma": float(self.gnss_sigma),
                           "gnss_rate": float(self.gnss_rate)}
        return out


class MissionStreams(NamedTuple):
    """One random stream per use of mission ``m``: children of ``SeedSequence([S, m])``
    in this order (the first two are those of a run without a site)."""

    mission: np.random.SeedSequence
    garf: int
    gust: int
    gnss: np.random.SeedSequence
    day: int


def mission_streams(seed: int, index: int) -> MissionStreams:
    """The random streams of mission ``index`` of a run with ``seed``."""
    mission, garf, gust, gnss, day = np.random.SeedSequence([seed, index]).spawn(5)
    return MissionStreams(mission, int(garf.generate_state(1)[0]), int(gust.generate_state(1)[0]),
                          gnss, int(day.generate_state(1)[0]))


def mission_seeds(seed: int, index: int) -> tuple[np.random.SeedSequence, int]:
    """The mission's seed sequence and the GA-RF seed of mission ``index``."""
    s = mission_streams(seed, index)
    return s.mission, s.garf


def make_mission(config: DemoConfig, index: int) -> Mission:
    """The random mission ``D_m`` of mission ``index``; in a site, redrawn from the same
    stream until no hidden obstacle comes within ``d0`` of its depot or targets."""
    rng = np.random.default_rng(mission_streams(config.seed, index).mission)
    for _ in range(MAX_REDRAWS):
        mission = random_mission(rng, config.targets, config.uavs,
                                 distribution=config.distribution,
                                 n_static_obstacles=config.obstacles, **config.mission_params)
        if config.site is None or _hidden_clear(config.site.site, mission):
            return mission
    raise InputError(f"mission {index}: {MAX_REDRAWS} draws all put a target or the depot "
                     f"within d0 of a hidden obstacle of the site; use fewer targets or "
                     f"another site")


def _hidden_clear(site: Site, mission: Mission) -> bool:
    try:
        check_hidden_clear(site, mission.depot, mission.targets, margin=mission.d0)
    except InputError:
        return False
    return True


def check_site(config: DemoConfig, mission: Mission) -> None:
    """Refuse a site that does not cover ``mission``'s area or that is unflyable at its
    ``v_max`` (one-line InputError; nothing to do without a site)."""
    if config.site is not None:
        check_covers(config.site.site, mission.area)
        check_flyable(config.site.site, mission.v_max, mission.area)


def day_site(config: DemoConfig, index: int) -> Site | None:
    """The site mission ``index`` flies in: the day's wind with ``daily``, else the
    site as given (None without a site)."""
    if config.site is None:
        return None
    if config.daily:
        return wind_of_day(config.site.site, mission_streams(config.seed, index).day)
    return config.site.site


def demonstrate(config: DemoConfig, index: int) -> dict[str, Any]:
    """Generate demonstration ``index``: mission, expert plan, flight (and in a site
    the flight logs), as a record."""
    mission = make_mission(config, index)
    streams = mission_streams(config.seed, index)
    site = day_site(config, index)
    t0 = time.perf_counter()
    if site is not None and config.expert == "oracle":
        from hgm.sim.expert.oracle import solve_oracle

        result = solve_oracle(mission, site, config.garf, seed=streams.garf)
        lengths = route_lengths(mission, result.routes)  # the file's lengths stay in metres
        makespan, total = float(lengths.max()), float(lengths.sum())
    else:
        result = solve(mission, config.garf, seed=streams.garf)
        makespan, total = result.makespan_length, result.total_length
    seconds = time.perf_counter() - t0
    if site is None:
        flight = fly(mission, result.routes, config.motion)
    else:
        flight = fly(mission, result.routes, config.motion, site=site, seed=streams.gust)
    rec = _record(mission, result.routes, flight,
                  (makespan, total, result.cost, seconds))
    if site is not None:
        step = fix_step(config.motion.record_dt, config.gnss_rate)
        rec.update(flight_logs(flight, rec["motion_len"], step, config.gnss_sigma,
                               np.random.default_rng(streams.gnss)))
    return rec


def _record(mission: Mission, routes: Sequence[Sequence[int]], flight: Flight,
            expert: tuple[float, float, float, float]) -> dict[str, Any]:
    """Unpadded arrays of one demonstration (keys of :data:`VARIABLES`)."""
    q = mission.uavs
    lens = landing_samples(flight)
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
