"""Tests of the GTSAM factors of the motion layer (hgm.inference.estimation.factors)."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from hgm.inference.estimation.factors import (
    linear_factor,
    obstacle_repulsion_factor,
    speed_limit_factor,
    turn_limit_factor,
    uav_repulsion_factor,
)

H = 1e-6


def _values(xs: list[np.ndarray]) -> gtsam.Values:
    v = gtsam.Values()
    for i, x in enumerate(xs):
        v.insert(i, np.asarray(x, float))
    return v


def _check_jacobian(factor: gtsam.NonlinearFactor, xs: list[np.ndarray], tol: float) -> float:
    """Compare the factor's analytic Jacobian (via linearize) with central differences
    of its unwhitened error; return the largest absolute error magnitude checked."""
    values = _values(xs)
    a, b = factor.linearize(values).jacobian()
    e0 = factor.unwhitenedError(values)
    np.testing.assert_allclose(-b, e0, rtol=1e-9, atol=1e-12)
    num = np.zeros((e0.size, 4 * len(xs)))
    for i in range(len(xs)):
        for j in range(4):
            plus = [x.copy() for x in xs]
            minus = [x.copy() for x in xs]
            plus[i][j] += H
            minus[i][j] -= H
            num[:, 4 * i + j] = (factor.unwhitenedError(_values(plus))
                                 - factor.unwhitenedError(_values(minus))) / (2 * H)
    np.testing.assert_allclose(a, num, rtol=1e-5, atol=tol)
    return float(np.abs(e0).max())


@pytest.mark.parametrize("seed", range(5))
def test_uav_repulsion_jacobian(seed: int) -> None:
    """UAV-UAV repulsion (eq. 3) Jacobians match central differences inside d0 (rtol 1e-5)."""
    rng = np.random.default_rng(seed)
    xa = rng.uniform(0, 100, 4)
    xb = xa + np.concatenate([rng.uniform(-25, 25, 2), rng.normal(0, 5, 2)])
    f = uav_repulsion_factor(0, 1, 50.0, 2e4, margin=1.5)
    assert _check_jacobian(f, [xa, xb], 1e-6) > 0


def test_uav_repulsion_value_and_gate() -> None:
    """Half the squared error equals U_rep of eq. 3, and the factor is zero beyond d0."""
    xa = np.array([0.0, 0.0, 1.0, 0.0])
    xb = np.array([20.0, 0.0, 0.0, 0.0])
    f = uav_repulsion_factor(0, 1, 50.0, 2e4)
    e = f.unwhitenedError(_values([xa, xb]))
    assert 0.5 * e[0] ** 2 == pytest.approx(0.5 * 2e4 * (1 / 20 - 1 / 50) ** 2, rel=1e-12)
    far = uav_repulsion_factor(0, 1, 50.0, 2e4)
    assert far.unwhitenedError(_values([xa, xb + [40, 0, 0, 0]]))[0] == 0.0
    a, _ = far.linearize(_values([xa, xb + [40, 0, 0, 0]])).jacobian()
    assert np.all(a == 0)


@pytest.mark.parametrize("seed", range(5))
def test_obstacle_repulsion_jacobian(seed: int) -> None:
    """Obstacle repulsion Jacobians (distance to the circle's boundary) match central
    differences (rtol 1e-5)."""
    rng = np.random.default_rng(100 + seed)
    circle = np.array([50.0, 50.0, 20.0])
    ang = rng.uniform(0, 2 * np.pi)
    r = rng.uniform(25, 60)
    x = np.array([50 + r * np.cos(ang), 50 + r * np.sin(ang), *rng.normal(0, 5, 2)])
    f = obstacle_repulsion_factor(0, circle, 50.0, 2e4, margin=1.0)
    assert _check_jacobian(f, [x], 1e-6) > 0


@pytest.mark.parametrize("vel", [(25.0, 3.0), (-18.0, -15.0), (0.0, 30.0)])
def test_speed_limit_jacobian(vel: tuple[float, float]) -> None:
    """The soft speed limit is active above v_max and its Jacobian matches central
    differences (rtol 1e-5)."""
    x = np.array([1.0, 2.0, *vel])
    f = speed_limit_factor(0, 20.0, 0.05)
    assert _check_jacobian(f, [x], 1e-6) > 0


def test_speed_limit_inactive_below_limit() -> None:
    """No error and no gradient below v_max."""
    f = speed_limit_factor(0, 20.0, 0.05)
    v = _values([np.array([0.0, 0.0, 10.0, 10.0])])
    assert f.unwhitenedError(v)[0] == 0.0
    assert np.all(f.linearize(v).jacobian()[0] == 0)


@pytest.mark.parametrize("angle", [0.6, -0.9, 2.5, -3.0])
def test_turn_limit_jacobian(angle: float) -> None:
    """The soft heading-rate limit is active beyond phi_max dt (both senses) and its
    Jacobians match central differences (rtol 1e-5)."""
    v1 = np.array([12.0, 5.0])
    c, s = np.cos(angle), np.sin(angle)
    v2 = 1.3 * np.array([c * v1[0] - s * v1[1], s * v1[0] + c * v1[1]])
    x1 = np.array([0.0, 0.0, *v1])
    x2 = np.array([3.0, 1.0, *v2])
    f = turn_limit_factor(0, 1, 0.25, 0.01)
    err = _check_jacobian(f, [x1, x2], 1e-5)
    assert err == pytest.approx((abs(angle) - 0.25) / 0.01, rel=1e-9)


def test_turn_limit_inactive_at_rest_and_small_turns() -> None:
    """No error for a turn within the limit or for a UAV at rest (heading undefined)."""
    f = turn_limit_factor(0, 1, 0.25, 0.01)
    small = _values([np.array([0, 0, 10.0, 0]), np.array([0, 0, 10.0, 1.0])])
    rest = _values([np.array([0, 0, 0.0, 0]), np.array([0, 0, -10.0, 1.0])])
    assert f.unwhitenedError(small)[0] == 0.0
    assert f.unwhitenedError(rest)[0] == 0.0


def test_linear_factor_full_covariance() -> None:
    """The pre-whitened C++ factor's error is 1/2 r^T S^-1 r for a full covariance S, at
    any values (linear, not linearised at a point)."""
    rng = np.random.default_rng(3)
    a1 = rng.normal(size=(4, 4))
    a2 = rng.normal(size=(4, 4))
    b = rng.normal(size=4)
    m = rng.normal(size=(4, 4))
    cov = m @ m.T + 0.5 * np.eye(4)
    f = linear_factor([0, 1], [a1, a2], b, cov)
    for _ in range(3):
        x1, x2 = rng.normal(size=4) * 10, rng.normal(size=4) * 10
        r = a1 @ x1 + a2 @ x2 - b
        want = 0.5 * r @ np.linalg.solve(cov, r)
        assert f.error(_values([x1, x2])) == pytest.approx(want, rel=1e-9)
