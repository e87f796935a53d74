"""Potential fields (paper eq. 3): values and analytic gradients."""

from __future__ import annotations

import numpy as np

from hgm.sim.potential import (
    attractive_gradient,
    attractive_potential,
    obstacle_potential,
    uav_potential,
)


def _numeric_grad(f, x, h=1e-5):
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        g[idx] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_attractive_gradient_matches_finite_differences():
    """grad U_att equals central differences of U_att (rel. tol 1e-6)."""
    rng = np.random.default_rng(0)
    x, p = rng.uniform(0, 100, (4, 2)), rng.uniform(0, 100, (4, 2))
    num = _numeric_grad(lambda z: attractive_potential(z, p, 0.7).sum(), x)
    assert np.allclose(attractive_gradient(x, p, 0.7), num, rtol=1e-6)


def test_obstacle_gradient_matches_finite_differences():
    """grad of the obstacle term of eq. 3 equals central differences (rel. tol 1e-5)."""
    x = np.array([[10.0, 0.0], [0.0, 31.0], [200.0, 200.0]])
    circles = np.array([[0.0, 0.0, 5.0], [5.0, 20.0, 3.0]])
    u, g = obstacle_potential(x, circles, d0=50.0, k_rep=1e4)
    num = _numeric_grad(lambda z: obstacle_potential(z, circles, 50.0, 1e4)[0].sum(), x)
    assert np.allclose(g, num, rtol=1e-5, atol=1e-9)
    assert u[2] == 0.0 and np.all(g[2] == 0.0)  # beyond d0: no influence


def test_uav_gradient_matches_finite_differences_per_uav():
    """Each UAV's repulsion gradient is the derivative of its own pair terms."""
    x = np.array([[0.0, 0.0], [20.0, 5.0], [30.0, -10.0], [500.0, 500.0]])
    _, g = uav_potential(x, d0=50.0, k_rep=1e4)
    for i in range(x.shape[0]):
        def own(z, i=i):
            y = x.copy()
            y[i] = z
            return uav_potential(y, 50.0, 1e4)[0][i]
        num = _numeric_grad(own, x[i].copy())
        assert np.allclose(g[i], num, rtol=1e-5, atol=1e-9)
    assert np.all(g[3] == 0.0)


def test_inactive_uavs_do_not_repel():
    """A landed (inactive) UAV neither repels nor is repelled."""
    x = np.array([[0.0, 0.0], [10.0, 0.0]])
    u, g = uav_potential(x, 50.0, 1e4, active=np.array([True, False]))
    assert np.all(u == 0) and np.all(g == 0)


def test_repulsion_pushes_away():
    """The descent direction -grad U_rep points away from the obstacle."""
    _, g = obstacle_potential(np.array([[10.0, 0.0]]), np.array([[0.0, 0.0, 2.0]]), 50.0, 1.0)
    assert -g[0, 0] > 0 and abs(g[0, 1]) < 1e-12
