"""Wind-triangle leg times (sim.leg_times): uniform wind exact, varying wind against quadrature."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from hgm.errors import InputError
from hgm.sim.leg_times import ground_speed, leg_time_matrix, leg_times
from hgm.sim.site import make_site, wind_at


def test_uniform_wind_matches_the_wind_triangle_in_closed_form():
    """In a uniform wind every leg takes L / (w_par + sqrt(v^2 - w_perp^2)), to 1e-9."""
    rng = np.random.default_rng(0)
    w = np.array([4.0, -3.0])
    a, b = rng.uniform(0, 1000, (20, 2)), rng.uniform(0, 1000, (20, 2))
    t = leg_times(lambda p: np.broadcast_to(w, p.shape), a, b, airspeed=20.0)
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    e = d / length[:, None]
    par = e @ w
    perp = e[:, 0] * w[1] - e[:, 1] * w[0]
    np.testing.assert_allclose(t, length / (par + np.sqrt(400.0 - perp**2)), rtol=1e-9)


def test_calm_matrix_is_distance_over_airspeed_and_wind_makes_it_asymmetric():
    """No wind gives distance / v (symmetric); a breezy site gives A->B != B->A."""
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 1000, (8, 2))
    calm = leg_time_matrix(lambda x: np.zeros_like(x), p, 20.0)
    dist = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    np.testing.assert_allclose(calm, dist / 20.0, rtol=1e-12)
    site = make_site("breezy", seed=3)
    windy = leg_time_matrix(lambda x: wind_at(site, x), p, 20.0)
    off = ~np.eye(8, dtype=bool)
    assert np.max(np.abs(windy - windy.T)[off] / windy[off]) > 0.05
    assert np.all(np.diag(windy) == 0)


def test_varying_wind_converges_to_adaptive_quadrature():
    """Along a leg through a sheared field the midpoint rule agrees with scipy.quad to 1e-4."""
    def w(p):
        return np.stack([5 + 0.01 * p[..., 1], 2 * np.sin(p[..., 0] / 200.0)], axis=-1)
    a, b = np.array([50.0, 80.0]), np.array([900.0, 700.0])
    d = b - a
    L = float(np.hypot(*d))
    e = d / L

    def inv_g(s):
        x = a + s * e
        return 1.0 / float(ground_speed(w(x), e, 20.0))
    ref = quad(inv_g, 0.0, L, limit=200)[0]
    got = leg_times(w, a[None], b[None], 20.0, spacing=2.0)[0]
    assert got == pytest.approx(ref, rel=1e-4)


def test_unflyable_leg_is_infinite_and_zero_length_is_zero():
    """A head wind at the airspeed makes a leg inf; a leg of no length takes 0 s."""
    head = leg_times(lambda p: np.broadcast_to([-25.0, 0.0], p.shape),
                     np.array([[0.0, 0.0], [5.0, 5.0]]), np.array([[100.0, 0.0], [5.0, 5.0]]), 20.0)
    assert math.isinf(head[0]) and head[1] == 0.0


@pytest.mark.parametrize("kw", [{"airspeed": 0.0}, {"airspeed": float("nan")},
                                {"airspeed": 20.0, "spacing": -1.0}])
def test_impossible_parameters_are_refused(kw):
    """A non-positive or non-finite airspeed or spacing is an InputError."""
    with pytest.raises(InputError):
        leg_times(lambda p: np.zeros_like(p), np.zeros((1, 2)), np.ones((1, 2)), **kw)
