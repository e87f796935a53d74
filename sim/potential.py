"""Artificial potential fields of the paper (section 3.2, Motion Dictionary).

- Attractive: ``U_att(x; p) = 1/2 k_att ||x - p||^2``.
- Repulsive (paper eq. 3): for each obstacle or other UAV at distance ``d``,
  ``1/2 k_rep [max(0, 1/d - 1/d0)]^2``; zero beyond the safety distance ``d0``.

Distances to circular obstacles are measured to their boundary
(``||x - c|| - r``); distances to UAVs centre to centre. Every function is
vectorised over leading axes so that one call serves the whole swarm. Gradients
are analytic; ``tests/test_potential.py`` checks them against finite differences.
"""

from __future__ import annotations

import numpy as np

#: Distances are floored here to keep the repulsive potential finite on contact.
EPS_DISTANCE = 1e-3


def attractive_potential(x: np.ndarray, goal: np.ndarray, k_att: float) -> np.ndarray:
    """``U_att`` for positions ``x`` (..., 2) toward ``goal`` (..., 2); shape (...)."""
    diff = np.asarray(x) - np.asarray(goal)
    return 0.5 * k_att * np.sum(diff * diff, axis=-1)


def attractive_gradient(x: np.ndarray, goal: np.ndarray, k_att: float) -> np.ndarray:
    """``grad U_att = k_att (x - p)``, shape (..., 2)."""
    return k_att * (np.asarray(x) - np.asarray(goal))


def _rep_terms(d: np.ndarray, d0: float, k_rep: float) -> tuple[np.ndarray, np.ndarray]:
    """Potential and derivative dU/dd of one repulsive term at distances ``d``."""
    d = np.maximum(d, EPS_DISTANCE)
    s = np.maximum(0.0, 1.0 / d - 1.0 / d0)
    u = 0.5 * k_rep * s * s
    du_dd = -k_rep * s / (d * d)
    return u, du_dd


def obstacle_potential(
    x: np.ndarray, circles: np.ndarray, d0: float, k_rep: float
) -> tuple[np.ndarray, np.ndarray]:
    """Repulsive potential and gradient from circular obstacles.

    ``x``: (Q, 2) positions; ``circles``: (K, 3) rows ``[cx, cy, r]``.
    Returns ``U`` (Q,) and ``grad U`` (Q, 2).
    """
    x = np.asarray(x, dtype=float)
    if circles.shape[0] == 0:
        return np.zeros(x.shape[0]), np.zeros_like(x)
    diff = x[:, None, :] - circles[None, :, :2]  # (Q, K, 2)
    dist_c = np.sqrt(np.sum(diff * diff, axis=-1))
    d = dist_c - circles[None, :, 2]
    u, du_dd = _rep_terms(d, d0, k_rep)
    unit = diff / np.maximum(dist_c, EPS_DISTANCE)[..., None]
    return u.sum(axis=1), np.sum(du_dd[..., None] * unit, axis=1)


def uav_potential(
    x: np.ndarray, d0: float, k_rep: float, active: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Repulsive potential and gradient between UAVs (the second sum of eq. 3).

    ``x``: (Q, 2). ``active``: optional (Q,) mask of UAVs that repel and are
    repelled (landed UAVs do not). Returns ``U`` (Q,) and ``grad U`` (Q, 2), each
    UAV's own term (the pair potential is felt by both members of a pair).
    """
    x = np.asarray(x, dtype=float)
    q = x.shape[0]
    diff = x[:, None, :] - x[None, :, :]  # (Q, Q, 2), row i: x_i - x_j
    dist = np.sqrt(np.sum(diff * diff, axis=-1))
    u, du_dd = _rep_terms(dist, d0, k_rep)
    mask = ~np.eye(q, dtype=bool)
    if active is not None:
        mask &= active[:, None] & active[None, :]
    u = np.where(mask, u, 0.0)
    du_dd = np.where(mask, du_dd, 0.0)
    unit = diff / np.maximum(dist, EPS_DISTANCE)[..., None]
    return u.sum(axis=1), np.sum(du_dd[..., None] * unit, axis=1)
