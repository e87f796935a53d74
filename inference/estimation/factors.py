"""GTSAM factors of the motion layer on UAV states ``[x, y, vx, vy]`` (4-vectors).

Linear parts stay in C++ (:func:`linear_factor`: a pre-whitened ``JacobianFactor``
inside a ``LinearContainerFactor``): the motion prior, the measurements and the
attraction toward the reference path (``U_att = 1/2 k ||x - p||^2`` is a linear
least-squares term). The nonlinear parts are Python ``CustomFactor`` s:

- :func:`uav_repulsion_factor`, :func:`obstacle_repulsion_factor`: the paper's
  eq. 3, ``U_rep = 1/2 k_rep [max(0, 1/d - 1/d0)]^2``, written as the scalar error
  ``e = sqrt(k_rep) max(0, 1/d - 1/d0)`` so that ``1/2 e^2 = U_rep``; ``d`` is the
  centre distance between two UAVs (or to an obstacle's boundary) minus a safety
  ``margin`` (the estimate's uncertainty);
- :func:`speed_limit_factor`: soft ``|v| <= v_max`` (eq. 2),
  ``e = max(0, |v| - v_max) / sigma``;
- :func:`turn_limit_factor`: soft heading-rate limit (eq. 2) between consecutive
  states, ``e = sign(a) max(0, |a| - phi_max dt) / sigma`` with ``a`` the signed angle
  from ``v_k`` to ``v_{k+1}``.

Every Jacobian is analytic and 2-D (a 1-D Jacobian crashes the interpreter);
``tests/test_estimation_factors.py`` checks each against numerical derivatives.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

#: Distances are floored here: below it the repulsion is flat (keeps the linear systems
#: well conditioned; a UAV that close has collided anyway).
EPS_DISTANCE = 0.5
#: Below this speed a heading is undefined and the turn factor is inactive.
EPS_SPEED = 0.1


def linear_factor(keys: Sequence[int], blocks: Sequence[np.ndarray], b: np.ndarray,
                  cov: np.ndarray) -> gtsam.LinearContainerFactor:
    """The linear Gaussian factor ``sum_i A_i x_i - b ~ N(0, cov)`` on 4-vector keys.

    Pre-whitened with the Cholesky factor of ``cov`` (full covariances allowed) and
    wrapped in a ``LinearContainerFactor`` linearised at zero, so that its error is
    exactly ``1/2 ||L^-1 (sum_i A_i x_i - b)||^2`` at any values.
    """
    cov = np.atleast_2d(np.asarray(cov, dtype=float))
    w = _whitener(cov)
    m = cov.shape[0]
    unit = _unit(m)
    wb = w @ np.asarray(b, dtype=float).reshape(m)
    wa = [np.ascontiguousarray(w @ np.asarray(a, dtype=float)) for a in blocks]
    if len(keys) == 1:
        jf = gtsam.JacobianFactor(keys[0], wa[0], wb, unit)
    elif len(keys) == 2:
        jf = gtsam.JacobianFactor(keys[0], wa[0], keys[1], wa[1], wb, unit)
    else:
        raise ValueError("linear_factor takes one or two keys")
    lin = gtsam.Values()
    for k in keys:
        lin.insert(k, np.zeros(4))
    return gtsam.LinearContainerFactor(jf, lin)


_WHITENERS: dict[bytes, np.ndarray] = {}
_UNITS: dict[int, gtsam.noiseModel.Unit] = {}


def _whitener(cov: np.ndarray) -> np.ndarray:
    """``L^-1`` for ``cov = L L^T``, cached (the loop reuses a few covariances)."""
    key = cov.tobytes()
    w = _WHITENERS.get(key)
    if w is None:
        if len(_WHITENERS) > 4096:
            _WHITENERS.clear()
        w = np.linalg.inv(np.linalg.cholesky(cov))
        _WHITENERS[key] = w
    return w


def _unit(m: int) -> gtsam.noiseModel.Unit:
    u = _UNITS.get(m)
    if u is None:
        u = _UNITS[m] = gtsam.noiseModel.Unit.Create(m)
    return u


def _rep_error(d: float, d0: float, sqrt_k: float) -> tuple[float, float]:
    """Error ``sqrt(k) max(0, 1/d - 1/d0)`` and its derivative in ``d``."""
    if d < EPS_DISTANCE:
        return sqrt_k * (1.0 / EPS_DISTANCE - 1.0 / d0), 0.0
    s = 1.0 / d - 1.0 / d0
    if s <= 0.0:
        return 0.0, 0.0
    return sqrt_k * s, -sqrt_k / (d * d)


def uav_repulsion_error(xa: np.ndarray, xb: np.ndarray, d0: float, k_rep: float,
                        margin: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Error (1,) and Jacobians (1, 4), (1, 4) of the UAV-UAV repulsion factor."""
    diff = xa[:2] - xb[:2]
    dist = float(np.hypot(diff[0], diff[1]))
    e, de = _rep_error(dist - margin, d0, float(np.sqrt(k_rep)))
    ha = np.zeros((1, 4))
    if de != 0.0 and dist > EPS_DISTANCE:
        ha[0, :2] = de * diff / dist
    return np.array([e]), ha, -ha


def obstacle_repulsion_error(x: np.ndarray, circle: np.ndarray, d0: float, k_rep: float,
                             margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Error (1,) and Jacobian (1, 4) of the repulsion from circle ``[cx, cy, r]``."""
    diff = x[:2] - circle[:2]
    dist = float(np.hypot(diff[0], diff[1]))
    e, de = _rep_error(dist - circle[2] - margin, d0, float(np.sqrt(k_rep)))
    h = np.zeros((1, 4))
    if de != 0.0 and dist > EPS_DISTANCE:
        h[0, :2] = de * diff / dist
    return np.array([e]), h


def speed_limit_error(x: np.ndarray, v_max: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Error (1,) and Jacobian (1, 4) of the soft speed limit."""
    speed = float(np.hypot(x[2], x[3]))
    h = np.zeros((1, 4))
    if speed <= v_max:
        return np.zeros(1), h
    h[0, 2:] = x[2:] / (speed * sigma)
    return np.array([(speed - v_max) / sigma]), h


def turn_limit_error(x1: np.ndarray, x2: np.ndarray, max_angle: float,
                     sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Error (1,) and Jacobians (1, 4), (1, 4) of the soft heading-change limit."""
    v1, v2 = x1[2:], x2[2:]
    h1 = np.zeros((1, 4))
    h2 = np.zeros((1, 4))
    n1 = float(v1 @ v1)
    n2 = float(v2 @ v2)
    if n1 < EPS_SPEED**2 or n2 < EPS_SPEED**2:
        return np.zeros(1), h1, h2
    c = float(v1[0] * v2[1] - v1[1] * v2[0])
    d = float(v1 @ v2)
    a = float(np.arctan2(c, d))
    excess = abs(a) - max_angle
    if excess <= 0.0:
        return np.zeros(1), h1, h2
    sgn = 1.0 if a >= 0 else -1.0
    r2 = c * c + d * d
    # da = (d dc - c dd) / (c^2 + d^2)
    h1[0, 2:] = (d * np.array([v2[1], -v2[0]]) - c * v2) / (r2 * sigma)
    h2[0, 2:] = (d * np.array([-v1[1], v1[0]]) - c * v1) / (r2 * sigma)
    # e = sgn * excess / sigma; de/da = 1/sigma for either sign
    return np.array([sgn * excess / sigma]), h1, h2


_UNIT1 = gtsam.noiseModel.Unit.Create(1)


def uav_repulsion_factor(ka: int, kb: int, d0: float, k_rep: float,
                         margin: float = 0.0) -> gtsam.CustomFactor:
    """Repulsion (eq. 3) between the positions of keys ``ka`` and ``kb``."""

    def f(this: gtsam.CustomFactor, v: gtsam.Values, h: list | None) -> np.ndarray:
        e, ha, hb = uav_repulsion_error(v.atVector(ka), v.atVector(kb), d0, k_rep, margin)
        if h is not None:
            h[0] = ha
            h[1] = hb
        return e

    return gtsam.CustomFactor(_UNIT1, [ka, kb], f)


def obstacle_repulsion_factor(key: int, circle: np.ndarray, d0: float, k_rep: float,
                              margin: float = 0.0) -> gtsam.CustomFactor:
    """Repulsion (eq. 3) of key ``key`` from the circle ``[cx, cy, r]``."""
    circle = np.asarray(circle, dtype=float).copy()

    def f(this: gtsam.CustomFactor, v: gtsam.Values, h: list | None) -> np.ndarray:
        e, hx = obstacle_repulsion_error(v.atVector(key), circle, d0, k_rep, margin)
        if h is not None:
            h[0] = hx
        return e

    return gtsam.CustomFactor(_UNIT1, [key], f)


def speed_limit_factor(key: int, v_max: float, sigma: float) -> gtsam.CustomFactor:
    """Soft speed limit (eq. 2) on key ``key``."""

    def f(this: gtsam.CustomFactor, v: gtsam.Values, h: list | None) -> np.ndarray:
        e, hx = speed_limit_error(v.atVector(key), v_max, sigma)
        if h is not None:
            h[0] = hx
        return e

    return gtsam.CustomFactor(_UNIT1, [key], f)


def turn_limit_factor(k1: int, k2: int, max_angle: float, sigma: float) -> gtsam.CustomFactor:
    """Soft heading-change limit (eq. 2, ``max_angle = phi_max dt``) from ``k1`` to ``k2``."""

    def f(this: gtsam.CustomFactor, v: gtsam.Values, h: list | None) -> np.ndarray:
        e, h1, h2 = turn_limit_error(v.atVector(k1), v.atVector(k2), max_angle, sigma)
        if h is not None:
            h[0] = h1
            h[1] = h2
        return e

    return gtsam.CustomFactor(_UNIT1, [k1, k2], f)
