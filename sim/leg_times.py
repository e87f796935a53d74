"""Leg times in a wind field by the wind triangle (straight legs at constant airspeed).

A UAV holding airspeed ``v`` along a straight leg of direction ``e`` in wind ``w``
cancels the cross-track wind and keeps the rest of its airspeed along the leg, so
its ground speed is

    g = w . e + sqrt(v^2 - (w x e)^2)        (the wind triangle)

and the leg takes ``integral ds / g(s)`` along it. Where the cross wind reaches the
airspeed, or the ground speed is not positive, the leg cannot be flown: its time is
``inf``. This is the mean-wind leg time (no turns, no gusts): the cost matrix of the
oracle expert (GA-RF on the true leg times, for benchmarks only) when ``wind`` is the
site's truth, and of a planner when ``wind`` is a model's posterior sample.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hgm.errors import InputError

#: Default spacing (m) of the quadrature points along a leg.
SPACING = 10.0


def ground_speed(wind: np.ndarray, direction: np.ndarray, airspeed: float) -> np.ndarray:
    """Ground speed (...) along unit ``direction`` (..., 2) in ``wind`` (..., 2) at
    ``airspeed``; ``nan`` where the cross wind reaches the airspeed or the ground speed
    is not positive."""
    along = wind[..., 0] * direction[..., 0] + wind[..., 1] * direction[..., 1]
    cross = wind[..., 0] * direction[..., 1] - wind[..., 1] * direction[..., 0]
    rest = airspeed * airspeed - cross * cross
    with np.errstate(invalid="ignore"):
        g = along + np.sqrt(rest)
    return np.where((rest > 0) & (g > 0), g, np.nan)


def leg_times(wind: Callable[[np.ndarray], np.ndarray], starts: np.ndarray, ends: np.ndarray,
              airspeed: float, spacing: float = SPACING) -> np.ndarray:
    """Times (n,) of the straight legs ``starts[i] -> ends[i]`` ((n, 2) each, m) at
    ``airspeed`` (m/s) through the field ``wind(xy (..., 2)) -> (..., 2)`` (m/s), by the
    midpoint rule on sub-segments at most ``spacing`` m long; ``inf`` for a leg that
    cannot be flown somewhere along it, 0 for a leg of zero length."""
    if not (np.isfinite(airspeed) and airspeed > 0):
        raise InputError(f"airspeed must be a positive number, got {airspeed!r}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InputError(f"leg-time spacing must be a positive number, got {spacing!r}")
    a = np.asarray(starts, dtype=float).reshape(-1, 2)
    b = np.asarray(ends, dtype=float).reshape(-1, 2)
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    k = max(1, int(np.ceil(length.max(initial=0.0) / spacing)))
    frac = (np.arange(k) + 0.5) / k
    pts = a[:, None, :] + frac[None, :, None] * d[:, None, :]  # (n, k, 2)
    unit = np.divide(d, length[:, None], out=np.zeros_like(d), where=length[:, None] > 0)
    g = ground_speed(np.asarray(wind(pts), dtype=float), unit[:, None, :], airspeed)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (length / k) * np.sum(1.0 / g, axis=1)
    t = np.where(np.isnan(t), np.inf, t)
    return np.where(length > 0, t, 0.0)


def leg_time_matrix(wind: Callable[[np.ndarray], np.ndarray], points: np.ndarray,
                    airspeed: float, spacing: float = SPACING) -> np.ndarray:
    """The (n, n) matrix of :func:`leg_times` between all ordered pairs of ``points``
    (n, 2) (node 0 the depot, as :meth:`hgm.sim.mission.Mission.distance_matrix`);
    asymmetric in wind, zero on the diagonal."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    n = p.shape[0]
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return leg_times(wind, p[i.ravel()], p[j.ravel()], airspeed, spacing).reshape(n, n)
