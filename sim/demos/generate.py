"""One mission's demonstration ``tau_m = {D_m, A_m, P_m, M_m}`` (paper section 3.1).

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
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.sim.demos.schema import SCHEMA_VERSION
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.mission import Mission, random_mission
from hgm.sim.motion import Flight, MotionConfig, fly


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
