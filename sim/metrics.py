"""Mission metrics, one module used by every solver, planner and benchmark.

Two views of a plan:

- :func:`plan_metrics`: the routes as straight legs flown at ``v_max`` (the MTSP of
  paper eq. 1, timing included): total distance, completion time (the last UAV
  back at the depot), per-UAV workload, minimum UAV-UAV separation in time along
  the paths and UAV-obstacle clearance, collisions.
- :func:`trajectory_metrics`: the same measures on flown trajectories (the motion
  layer's output), plus smoothness as log dimensionless jerk.

Separation convention: all UAVs share the depot, so pairs in which either UAV is
inside the depot zone (``d0`` around the depot: take-off and landing, sequenced
by the launch controller) are not counted as encounters.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.sim.mission import Mission

Routes = Sequence[Sequence[int]]


def check_routes(mission: Mission, routes: Routes) -> list[list[int]]:
    """Validate that ``routes`` (one list of 0-based target indices per UAV) visit
    every target exactly once; return them as lists of ints."""
    if not isinstance(routes, list | tuple):
        raise InputError("plan 'routes' must be a list with one list of target indices per UAV")
    if len(routes) != mission.uavs:
        raise InputError(f"plan has {len(routes)} routes but the mission has {mission.uavs} UAVs")
    out: list[list[int]] = []
    seen = np.zeros(mission.n_targets, dtype=int)
    for q, r in enumerate(routes):
        if not isinstance(r, list | tuple | np.ndarray):
            raise InputError(f"plan route {q} must be a list of target indices")
        rr = []
        for i in r:
            if isinstance(i, bool) or not isinstance(i, int | np.integer):
                raise InputError(f"plan route {q} holds a non-integer target index {i!r}")
            if not 0 <= int(i) < mission.n_targets:
                raise InputError(
                    f"plan route {q} holds target index {int(i)}, outside 0..{mission.n_targets - 1}"
                )
            seen[int(i)] += 1
            rr.append(int(i))
        out.append(rr)
    twice = np.flatnonzero(seen > 1)
    if twice.size:
        raise InputError(f"plan visits target {int(twice[0])} more than once")
    missing = np.flatnonzero(seen == 0)
    if missing.size:
        raise InputError(f"plan never visits target {int(missing[0])}")
    return out


def route_lengths(mission: Mission, routes: Routes) -> np.ndarray:
    """Closed tour length depot -> targets -> depot of each UAV, shape (Q,)."""
    out = np.zeros(len(routes))
    for q, r in enumerate(routes):
        if len(r) == 0:
            continue
        pts = np.vstack([mission.depot, mission.targets[list(r)], mission.depot])
        out[q] = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
    return out


def check_cost_matrix(mission: Mission, cost: Any, what: str = "cost matrix",
                      allow_inf: bool = False) -> np.ndarray:
    """A leg-cost matrix for ``mission`` as a C-contiguous float64 copy: shape (N+1, N+1)
    (node 0 the depot, target ``i`` node ``i + 1``), finite (``+inf`` off the diagonal
    too if ``allow_inf``: a leg that cannot be flown), non-negative, zero diagonal;
    asymmetric allowed (``cost[i, j]`` is the leg i -> j)."""
    n = mission.n_targets + 1
    try:
        c = np.array(cost, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be an array of numbers") from None
    if c.shape != (n, n):
        raise InputError(f"{what} must have shape ({n}, {n}) for {n - 1} targets and the "
                         f"depot, got {c.shape}")
    if np.any(np.isnan(c)) or (not allow_inf and np.any(np.isinf(c))):
        raise InputError(f"{what} must be finite" + (" or +inf" if allow_inf else ""))
    if np.any(c < 0):
        raise InputError(f"{what} must be non-negative")
    if np.any(np.diag(c) != 0):
        raise InputError(f"{what} must have a zero diagonal")
    return np.ascontiguousarray(c)


def route_costs(cost: np.ndarray, routes: Routes) -> np.ndarray:
    """Closed tour cost depot -> targets -> depot of each UAV on the leg-cost matrix
    ``cost`` (node 0 the depot, target ``i`` node ``i + 1``; asymmetric allowed), (Q,)."""
    from hgm.sim.expert.localsearch import route_length  # the kernels' own sum; loads numba

    D = np.ascontiguousarray(cost, dtype=np.float64)
    out = np.zeros(len(routes))
    for q, r in enumerate(routes):
        nodes = np.asarray(list(r), dtype=np.int64) + 1
        if nodes.size and (nodes.min() < 1 or nodes.max() >= D.shape[0]):
            raise InputError(f"route {q} visits a target outside the {D.shape[0] - 1} of the "
                             f"cost matrix")
        out[q] = route_length(nodes, nodes.size, D)
    return out


def sample_routes(mission: Mission, routes: Routes, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions of every UAV flying its straight-leg route at ``v_max``.

    Returns times (T,) and positions (Q, T, 2); a UAV that is back stays at the depot.
    """
    lengths = route_lengths(mission, routes)
    horizon = float(lengths.max()) / mission.v_max if len(routes) else 0.0
    t = np.arange(0.0, horizon + dt, dt)
    pos = np.empty((len(routes), t.size, 2))
    for q, r in enumerate(routes):
        pts = np.vstack([mission.depot, mission.targets[list(r)], mission.depot])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        s = np.minimum(t * mission.v_max, arc[-1])
        pos[q, :, 0] = np.interp(s, arc, pts[:, 0])
        pos[q, :, 1] = np.interp(s, arc, pts[:, 1])
    return t, pos


def separations(
    mission: Mission, t: np.ndarray, pos: np.ndarray, present: np.ndarray | None = None,
    obstacle_since: np.ndarray | None = None,
) -> tuple[float, float, int, int]:
    """Minimum UAV-UAV separation, minimum obstacle clearance, and the number of
    UAV pairs and of UAV-obstacle pairs that ever come below ``d_min``.

    ``pos``: (Q, T, 2) at times ``t`` (T,). Obstacle clearance is the distance to
    the obstacle's boundary (negative inside). Depot-zone samples are excluded
    from UAV-UAV pairs (module docstring). ``present`` (Q, T) bool: the samples on which
    a UAV counts at all (e.g. airborne and not lost; default all);
    ``obstacle_since`` (K,): the time from which each obstacle (static ones, then
    dynamic ones) exists (default 0). ``inf`` where there is nothing to measure.
    """
    q = pos.shape[0]
    here = np.ones(pos.shape[:2], bool) if present is None else np.asarray(present, bool)
    counted = here & (np.linalg.norm(pos - mission.depot, axis=-1) >= mission.d0)  # (Q, T)
    min_sep = np.inf
    pair_collisions = 0
    for a in range(q):
        for b in range(a + 1, q):
            valid = counted[a] & counted[b]
            if not np.any(valid):
                continue
            d = np.linalg.norm(pos[a, valid] - pos[b, valid], axis=-1)
            dmin = float(d.min())
            min_sep = min(min_sep, dmin)
            if dmin < mission.d_min:
                pair_collisions += 1
    min_clear = np.inf
    obstacle_collisions = 0
    n_obs = len(mission.static_obstacles) + len(mission.dynamic_obstacles)
    if n_obs:
        centres = np.empty((n_obs, t.size, 2))
        radii = np.empty(n_obs)
        for k, o in enumerate(mission.static_obstacles):
            centres[k] = o.center
            radii[k] = o.radius
        for j, o in enumerate(mission.dynamic_obstacles):
            k = len(mission.static_obstacles) + j
            centres[k] = o.position(t)
            radii[k] = o.radius
        since = np.zeros(n_obs) if obstacle_since is None else np.asarray(obstacle_since, float)
        if since.shape != (n_obs,):
            raise InputError(f"obstacle_since must give one time per obstacle ({n_obs})")
        clear = (
            np.linalg.norm(pos[:, None, :, :] - centres[None], axis=-1) - radii[None, :, None]
        )  # (Q, K, T)
        exists = here[:, None, :] & (t[None, None, :] >= since[None, :, None] - 1e-9)
        clear = np.where(exists, clear, np.inf).min(axis=-1)  # (Q, K)
        min_clear = float(clear.min())
        obstacle_collisions = int(np.sum(clear < mission.d_min))
    return float(min_sep), float(min_clear), pair_collisions, obstacle_collisions


def log_dimensionless_jerk(t: np.ndarray, pos: np.ndarray) -> float:
    """Log dimensionless jerk of one trajectory (Balasubramanian et al. 2015),
    ``-ln(T^3 / v_peak^2 * integral ||d^2 v / dt^2||^2 dt)``; higher is smoother.

    ``pos``: (T, 2) sampled at uniform times ``t``. ``nan`` for fewer than 5 samples
    or a trajectory that never moves.
    """
    if t.size < 5:
        return float("nan")
    dt = float(t[1] - t[0])
    vel = np.gradient(pos, dt, axis=0)
    speed = np.linalg.norm(vel, axis=-1)
    v_peak = float(speed.max())
    if v_peak <= 0:
        return float("nan")
    jerk = np.gradient(np.gradient(vel, dt, axis=0), dt, axis=0)
    duration = float(t[-1] - t[0])
    integral = float(np.sum(np.sum(jerk * jerk, axis=-1)) * dt)
    if integral <= 0:
        return 0.0
    return float(-np.log(duration**3 / v_peak**2 * integral))


def separation_step(mission: Mission) -> float:
    """Time step of the straight-leg separation check: the time to fly ``d_min / 2`` (at
    most 1 s), so no encounter below ``d_min`` falls between samples by more than half
    of ``d_min``."""
    return min(1.0, max(mission.d_min, 1.0) / (2 * mission.v_max))


def plan_metrics(mission: Mission, routes: Routes, dt: float | None = None) -> dict[str, Any]:
    """Metrics of a plan flown as straight legs at ``v_max`` (see module docstring).

    ``dt`` is the time step of the separation check, by default
    :func:`separation_step`.
    """
    routes = check_routes(mission, routes)
    lengths = route_lengths(mission, routes)
    if dt is None:
        dt = separation_step(mission)
    t, pos = sample_routes(mission, routes, dt)
    min_sep, min_clear, pair_coll, obs_coll = separations(mission, t, pos)
    return {
        "total_distance": float(lengths.sum()),
        "max_tour_length": float(lengths.max()),
        "completion_time": float(lengths.max() / mission.v_max),
        "workload": {
            "distance": lengths.tolist(),
            "targets": [len(r) for r in routes],
        },
        "min_separation": _finite_or_none(min_sep),
        "min_obstacle_clearance": _finite_or_none(min_clear),
        "collisions": pair_coll + obs_coll,
        "uav_collisions": pair_coll,
        "obstacle_collisions": obs_coll,
    }


def trajectory_metrics(mission: Mission, t: np.ndarray, pos: np.ndarray,
                       done: np.ndarray | None = None) -> dict[str, Any]:
    """Metrics of flown trajectories ``pos`` (Q, T, 2) at uniform times ``t``.

    ``done``: optional (Q,) time each UAV landed (else the last sample). Path length,
    completion time, separations and collisions as in :func:`plan_metrics`, and the
    median log dimensionless jerk over UAVs.
    """
    steps = np.linalg.norm(np.diff(pos, axis=1), axis=-1)
    lengths = steps.sum(axis=1)
    completion = float(np.max(done)) if done is not None else float(t[-1])
    min_sep, min_clear, pair_coll, obs_coll = separations(mission, t, pos)
    ldlj = []
    for q in range(pos.shape[0]):
        end = t.size if done is None else int(np.searchsorted(t, done[q], side="right"))
        v = log_dimensionless_jerk(t[:end], pos[q, :end])
        if np.isfinite(v):
            ldlj.append(v)
    return {
        "total_distance": float(lengths.sum()),
        "completion_time": completion,
        "workload": {"distance": lengths.tolist()},
        "min_separation": _finite_or_none(min_sep),
        "min_obstacle_clearance": _finite_or_none(min_clear),
        "collisions": pair_coll + obs_coll,
        "uav_collisions": pair_coll,
        "obstacle_collisions": obs_coll,
        "log_dimensionless_jerk": float(np.median(ldlj)) if ldlj else None,
    }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None
