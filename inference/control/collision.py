"""Collision prediction from state estimates: the input that raises motion-level
abnormality (paper eq. 9 and the sentence after it: "when the state estimator predicts
possible collisions or obstacles, abnormality increases, prompting a policy switch
toward motion words with higher likelihood of repulsive motion letters").

Each UAV's estimate ``N(mean, cov)`` is extrapolated at constant velocity over the
horizon on a time grid ``tau``: mean ``F(tau) x``, covariance
``F(tau) P F(tau)^T + Q(tau)`` (white-noise acceleration ``accel_sigma``). For a pair
of UAVs the relative position is Gaussian, ``N(mu, S)`` with ``S`` the sum of both
position covariances (independent estimates); for a UAV and an obstacle ``mu`` is
the offset to the obstacle's (known) centre and ``S`` the UAV's covariance.

Closed form (the standard 1-D conjunction approximation): the separation is
projected on the direction of ``mu``, ``m = |mu|``, ``s^2 = mu_hat^T S mu_hat``, and the
probability of coming closer than ``D`` (``d_min``, plus the radius for an obstacle)
at ``tau`` is ``Phi((D - m)/s) - Phi((-D - m)/s)``. At the time of closest approach
``mu`` is perpendicular to the relative velocity, so this is the miss-distance
probability of linear encounters; the probability over the horizon is its maximum
over ``tau`` (exact for a known relative velocity, slightly low otherwise).
:func:`collision_risk_mc` is the Monte Carlo reference used by the tests.

Per UAV, the probability of any conflict combines its pairs as independent events,
``1 - prod(1 - p)``. :attr:`CollisionRisk.surprise` ``= -ln(1 - p)`` (nats) is the
quantity the motion-level planner adds to the abnormality of attractive motion words.

A candidate motion word's conflicts (:mod:`hgm.inference.control.motion_choice`) are the
same closed form with the means moving at the word's command instead of the estimated
velocity (``collision_risk(..., velocity=, others=)``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.special import ndtr

from hgm.errors import InputError
from hgm.inference.estimation.estimator import Estimate
from hgm.sim.mission import Mission


class CollisionRisk(NamedTuple):
    """Predicted conflicts over the horizon.

    ``probability`` (Q,): of UAV q coming below ``d_min`` of any UAV or obstacle.
    ``min_separation`` (Q,): smallest predicted mean distance to another UAV (inf: none).
    ``min_clearance`` (Q,): smallest predicted mean distance to an obstacle boundary.
    ``pair_probability`` (Q, Q), ``obstacle_probability`` (Q, K): the single terms.
    ``time_of_max`` (Q,): seconds ahead of the most probable conflict.
    """

    probability: np.ndarray
    min_separation: np.ndarray
    min_clearance: np.ndarray
    pair_probability: np.ndarray
    obstacle_probability: np.ndarray
    time_of_max: np.ndarray

    @property
    def surprise(self) -> np.ndarray:
        """``-ln(1 - probability)`` per UAV (nats), the abnormality increment."""
        return -np.log1p(-np.minimum(self.probability, 1.0 - 1e-12))


def _propagate(est: Estimate, tau: np.ndarray, accel_sigma: float,
               vel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean positions (Q, T, 2) and position covariances (Q, T, 2, 2) at ``t + tau``;
    the means move at ``vel`` (Q, 2) (default the estimate's velocities)."""
    m = est.mean
    v = m[:, 2:] if vel is None else vel
    pos = m[:, None, :2] + tau[None, :, None] * v[:, None, :]
    pp = est.cov[:, None, :2, :2]
    pv = est.cov[:, None, :2, 2:]
    vv = est.cov[:, None, 2:, 2:]
    tt = tau[None, :, None, None]
    cov = pp + tt * (pv + np.swapaxes(pv, -1, -2)) + tt * tt * vv
    cov = cov + (accel_sigma**2 * tau**3 / 3.0)[None, :, None, None] * np.eye(2)
    return pos, cov


def _strip_probability(mu: np.ndarray, cov: np.ndarray, radius: np.ndarray | float,
                       direction: np.ndarray) -> np.ndarray:
    """``P(|n . X| < radius)`` for ``X ~ N(mu, cov)`` and unit vectors ``n`` (broadcast)."""
    m = np.abs(np.einsum("...i,...i->...", direction, mu))
    s2 = np.einsum("...i,...ij,...j->...", direction, cov, direction)
    s = np.sqrt(np.maximum(s2, 1e-12))
    return ndtr((radius - m) / s) - ndtr((-radius - m) / s)


def _closest(mu: np.ndarray, cov: np.ndarray, rel_vel: np.ndarray,
             radius: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest approach on the grid (last-but-one axis of ``mu`` (..., T, 2)).

    Returns the probability of coming within ``radius``, the mean distance at closest
    approach and its grid index. At an interior closest approach the miss direction is
    perpendicular to the relative velocity ``rel_vel`` (..., T, 2); at an end of the
    horizon it is the direction of the mean offset.
    """
    dist = np.linalg.norm(mu, axis=-1)
    i = dist.argmin(axis=-1)
    take = i[..., None, None]
    mu_c = np.take_along_axis(mu, take, axis=-2)[..., 0, :]
    cov_c = np.take_along_axis(cov, take[..., None], axis=-3)[..., 0, :, :]
    w = np.take_along_axis(rel_vel, take, axis=-2)[..., 0, :]
    d_c = np.take_along_axis(dist, i[..., None], axis=-1)[..., 0]
    speed = np.linalg.norm(w, axis=-1)
    perp = np.stack([-w[..., 1], w[..., 0]], axis=-1) / np.maximum(speed, 1e-9)[..., None]
    along = mu_c / np.maximum(d_c, 1e-9)[..., None]
    n_t = mu.shape[-2]
    interior = (i > 0) & (i < n_t - 1) & (speed > 1e-6)
    tiny = d_c < 1e-9
    along = np.where(tiny[..., None], np.array([1.0, 0.0]), along)
    direction = np.where(interior[..., None], perp, along)
    r = radius if np.ndim(radius) == 0 else np.take_along_axis(radius, i[..., None], -1)[..., 0]
    return _strip_probability(mu_c, cov_c, r, direction), d_c, i


def obstacle_tracks(mission: Mission, times: np.ndarray) -> np.ndarray:
    """All obstacles at ``times`` (T,) as ``[x, y, r]``, shape (K, T, 3), static first."""
    times = np.asarray(times, dtype=float)
    rows = []
    for o in mission.static_obstacles:
        rows.append(np.broadcast_to([*o.center, o.radius], (times.size, 3)))
    for d in mission.dynamic_obstacles:
        rows.append(np.column_stack([d.position(times), np.full(times.size, d.radius)]))
    if not rows:
        return np.zeros((0, times.size, 3))
    return np.stack(rows, axis=0)


def _velocities(v: np.ndarray | None, q: int, name: str) -> np.ndarray | None:
    """``v`` as a finite (Q, 2) float array (None stays None)."""
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    if v.shape != (q, 2) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be a finite ({q}, 2) array, got shape {v.shape}")
    return v


def _validate(est: Estimate, mission: Mission, horizon: float, n_times: int) -> None:
    q = mission.uavs
    if est.mean.shape != (q, 4) or est.cov.shape != (q, 4, 4):
        raise InputError(f"estimate must have mean ({q}, 4) and cov ({q}, 4, 4)")
    if not (np.all(np.isfinite(est.mean)) and np.all(np.isfinite(est.cov))):
        raise InputError("estimate holds a non-finite value")
    if not (math.isfinite(horizon) and horizon > 0):
        raise InputError(f"collision horizon must be positive, got {horizon}")
    if not (isinstance(n_times, int) and n_times >= 2):
        raise InputError(f"n_times must be an integer >= 2, got {n_times}")


def _masks(est: Estimate, mission: Mission, active: np.ndarray | None,
           exclude_depot: bool) -> tuple[np.ndarray, np.ndarray]:
    """UAVs that fly, and pairs that count (both fly and neither is in the depot zone)."""
    q = mission.uavs
    fly = np.ones(q, bool) if active is None else np.asarray(active, bool)
    pair_ok = fly.copy()
    if exclude_depot:
        pair_ok &= np.linalg.norm(est.pos - mission.depot, axis=1) >= mission.d0
    pairs = pair_ok[:, None] & pair_ok[None, :] & ~np.eye(q, dtype=bool)
    return fly, pairs


def collision_risk(est: Estimate, mission: Mission, t: float | None = None,
                   horizon: float = 10.0, *, n_times: int = 21, accel_sigma: float = 0.0,
                   active: np.ndarray | None = None, exclude_depot: bool = True,
                   velocity: np.ndarray | None = None,
                   others: np.ndarray | None = None) -> CollisionRisk:
    """Closed-form collision prediction (module docstring) from ``est`` at time ``t``
    (default ``est.t``) over ``horizon`` seconds; ``active`` masks UAVs that fly.

    ``velocity`` (Q, 2): the mean velocity UAV ``q`` flies over the horizon (default its
    estimated velocity; e.g. the command of a candidate motion word); ``others`` (Q, 2):
    the velocity UAV ``j`` flies as the other UAV of a pair (default ``velocity``). Row
    ``q`` of the result is then UAV ``q`` at ``velocity[q]`` against every UAV ``j`` at
    ``others[j]`` (``pair_probability`` is not symmetric when they differ). The
    covariances are the estimate's either way."""
    _validate(est, mission, horizon, n_times)
    t = est.t if t is None else float(t)
    q = mission.uavs
    vel = _velocities(velocity, q, "velocity")
    oth = _velocities(others, q, "others")
    v_own = est.vel if vel is None else vel
    v_oth = v_own if oth is None else oth
    tau = np.linspace(0.0, horizon, n_times)
    pos, cov = _propagate(est, tau, accel_sigma, vel)
    pos_o = pos if oth is None else _propagate(est, tau, accel_sigma, oth)[0]
    fly, pairs = _masks(est, mission, active, exclude_depot)
    mu = pos[:, None] - pos_o[None, :]  # (Q, Q, T, 2)
    s_rel = cov[:, None] + cov[None, :]
    w = np.broadcast_to((v_own[:, None] - v_oth[None, :])[:, :, None, :], mu.shape)
    pair_p, dist, i_pair = _closest(mu, s_rel, w, float(mission.d_min))
    pair_p = np.where(pairs, pair_p, 0.0)
    min_sep = np.where(pairs, dist, np.inf).min(axis=1)
    k = len(mission.static_obstacles) + len(mission.dynamic_obstacles)
    obs_p = np.zeros((q, k))
    min_clear = np.full(q, np.inf)
    i_obs = np.zeros((q, k), dtype=int)
    if k:
        circ = obstacle_tracks(mission, t + tau)  # (K, T, 3)
        c_vel = np.gradient(circ[..., :2], tau, axis=1)  # (K, T, 2)
        mu_o = pos[:, None] - circ[None, :, :, :2]  # (Q, K, T, 2)
        w_o = v_own[:, None, None, :] - c_vel[None]
        # Distance to the boundary is what counts: search the closest approach on it.
        cov_o = np.broadcast_to(cov[:, None], mu_o.shape + (2,))
        radius = np.broadcast_to(mission.d_min + circ[None, :, :, 2], mu_o.shape[:-1])
        obs_p, d_c, i_obs = _closest(mu_o, cov_o, w_o, radius)
        obs_p = np.where(fly[:, None], obs_p, 0.0)
        r_c = np.take_along_axis(radius, i_obs[..., None], -1)[..., 0] - mission.d_min
        min_clear = np.where(fly, (d_c - r_c).min(axis=1), np.inf)
    total = 1.0 - np.prod(1.0 - pair_p, axis=1) * np.prod(1.0 - obs_p, axis=1)
    cand_p = np.concatenate([pair_p, obs_p], axis=1)
    cand_t = tau[np.concatenate([i_pair, i_obs], axis=1)]
    t_max = cand_t[np.arange(q), cand_p.argmax(axis=1)] if cand_p.shape[1] else np.zeros(q)
    return CollisionRisk(total, min_sep, min_clear, pair_p, obs_p, t_max)


def collision_risk_mc(est: Estimate, mission: Mission, t: float | None = None,
                      horizon: float = 10.0, *, n_samples: int = 20000, n_times: int = 201,
                      seed: int = 0, active: np.ndarray | None = None,
                      exclude_depot: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo reference: sample states from ``est``, fly them at constant velocity,
    and count samples that come below ``d_min`` at any grid time. Returns the pair
    probabilities (Q, Q) and the obstacle probabilities (Q, K)."""
    _validate(est, mission, horizon, n_times)
    t = est.t if t is None else float(t)
    rng = np.random.default_rng(seed)
    q = mission.uavs
    chol = np.linalg.cholesky(est.cov + 1e-12 * np.eye(4))
    x = est.mean[:, None, :] + np.einsum("qij,qnj->qni", chol, rng.normal(size=(q, n_samples, 4)))
    tau = np.linspace(0.0, horizon, n_times)
    fly, pairs = _masks(est, mission, active, exclude_depot)
    pair_p = np.zeros((q, q))
    for a in range(q):
        for b in range(a + 1, q):
            if not pairs[a, b]:
                continue
            dp = x[a, :, None, :2] - x[b, :, None, :2]
            dv = x[a, :, None, 2:] - x[b, :, None, 2:]
            d = np.linalg.norm(dp + tau[None, :, None] * dv, axis=-1).min(axis=1)
            pair_p[a, b] = pair_p[b, a] = float(np.mean(d < mission.d_min))
    circ = obstacle_tracks(mission, t + tau)
    obs_p = np.zeros((q, circ.shape[0]))
    for a in np.flatnonzero(fly).tolist():
        p = x[a, :, None, :2] + tau[None, :, None] * x[a, :, None, 2:]  # (N, T, 2)
        for o in range(circ.shape[0]):
            d = np.linalg.norm(p - circ[o, None, :, :2], axis=-1) - circ[o, None, :, 2]
            obs_p[a, o] = float(np.mean(d.min(axis=1) < mission.d_min))
    return pair_p, obs_p
