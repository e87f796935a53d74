"""A small seeded flight-log generator for the site-model tests and the site benchmark.

Independent of the simulator: UAVs fly straight legs between waypoints at airspeed
``v`` through a known analytic wind field ``w(x, y)``, integrated at ``dt = 0.1 s`` with
the wind triangle (the air velocity is chosen so the ground track follows the leg:
ground speed ``g = w_par + sqrt(v^2 - w_perp^2)``), with GNSS fixes at 1 Hz of noise
``sigma`` per axis and the mean commanded air velocity over each interval.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hgm.flight_log import FlightLog

WindFn = Callable[[np.ndarray], np.ndarray]


def breezy(area: tuple[float, float] = (1000.0, 1000.0), prevailing: float = 5.0,
           variation: float = 5.0, direction_deg: float = 30.0) -> WindFn:
    """Prevailing wind plus a smooth divergence-free-like swirl; |w| at most ~prevailing + variation."""
    w, h = area
    th = np.deg2rad(direction_deg)
    base = prevailing * np.array([np.cos(th), np.sin(th)])

    def wind(p: np.ndarray) -> np.ndarray:
        x = np.asarray(p)[..., 0] / w
        y = np.asarray(p)[..., 1] / h
        u = variation * np.sin(np.pi * (x + 0.3)) * np.cos(np.pi * (y - 0.2))
        v = -variation * np.cos(np.pi * (x + 0.3)) * np.sin(np.pi * (y - 0.2)) * 0.8
        return np.stack([base[0] + u, base[1] + v], axis=-1)

    return wind


def fly(wind: WindFn, waypoints: np.ndarray, airspeed: float = 20.0, dt: float = 0.1,
        max_steps: int = 200_000, slow: np.ndarray | None = None, slow_ratio: float = 0.5
        ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Fly K UAVs through their waypoints (K, P, 2) at once.

    ``slow`` (K, P - 1): seconds at the start of each leg flown at ``slow_ratio`` times
    the airspeed (a known per-leg overhead: ``slow * (1 - slow_ratio)`` s in still air).

    Returns per UAV the positions (n_k, 2), the commanded air velocities (n_k - 1, 2) and
    the times (n_k,) of every step of ``dt`` (a step is shortened to land on a waypoint),
    and the arrival time of every waypoint (K, P) with waypoint 0 the start (time 0).
    """
    wp = np.asarray(waypoints, dtype=np.float64)
    k, n_wp = wp.shape[:2]
    pos = wp[:, 0].copy()
    target = np.ones(k, dtype=int)
    t = np.zeros(k)
    slow_s = np.zeros((k, n_wp - 1)) if slow is None else np.asarray(slow, dtype=np.float64)
    left = slow_s[:, 0].copy()  # slow seconds left on the current leg
    arrival = np.zeros((k, n_wp))
    tracks: list[list[np.ndarray]] = [[pos[i].copy()] for i in range(k)]
    airs: list[list[np.ndarray]] = [[] for _ in range(k)]
    times: list[list[float]] = [[0.0] for _ in range(k)]
    for _ in range(max_steps):
        active = np.flatnonzero(target < n_wp)
        if active.size == 0:
            break
        p = pos[active]
        goal = wp[active, target[active]]
        d = goal - p
        dist = np.linalg.norm(d, axis=1)
        u = d / np.maximum(dist, 1e-12)[:, None]
        w = wind(p)
        w_par = np.sum(w * u, axis=1)
        w_perp = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
        v = np.where(left[active] > 0, slow_ratio * airspeed, airspeed)
        g = w_par + np.sqrt(np.maximum(v**2 - w_perp**2, 0.0))
        if np.any(g <= 0.5):
            raise ValueError("synthetic wind too strong for the airspeed")
        air = g[:, None] * u - w
        step = np.minimum(dt, dist / g)
        step = np.where(left[active] > 0, np.minimum(step, left[active]), step)
        left[active] = np.maximum(left[active] - step, 0.0)
        pos[active] = p + g[:, None] * u * step[:, None]
        t[active] += step
        for j, i in enumerate(active):
            tracks[i].append(pos[i].copy())
            airs[i].append(air[j])
            times[i].append(t[i])
        arrived = active[dist <= g * step + 1e-9]
        arrival[arrived, target[arrived]] = t[arrived]
        target[arrived] += 1
        nxt = arrived[target[arrived] < n_wp]
        left[nxt] = slow_s[nxt, target[nxt] - 1]
    else:
        raise RuntimeError("flight did not finish")
    return ([np.array(tr) for tr in tracks], [np.array(a) for a in airs],
            [np.array(tt) for tt in times], arrival)


def log_from_track(track: np.ndarray, air: np.ndarray, times: np.ndarray, rng: np.random.Generator,
                   gnss_sigma: float = 3.0, rate_s: float = 1.0, airspeed: float = 20.0) -> FlightLog:
    """Sample a flight log from a fine track: fixes every ``rate_s`` s, mean air velocity between."""
    fix_t = np.arange(0.0, times[-1] + 1e-9, rate_s)
    xy = np.column_stack([np.interp(fix_t, times, track[:, 0]), np.interp(fix_t, times, track[:, 1])])
    # air velocity is piecewise constant on the fine steps: average over each fix interval
    cum = np.vstack([np.zeros(2), np.cumsum(air * np.diff(times)[:, None], axis=0)])
    cum_at = np.column_stack([np.interp(fix_t, times, cum[:, 0]), np.interp(fix_t, times, cum[:, 1])])
    mean_air = np.diff(cum_at, axis=0) / np.diff(fix_t)[:, None]
    gnss = xy + rng.normal(0.0, gnss_sigma, xy.shape)
    return FlightLog(t=fix_t, gnss=gnss, air_velocity=mean_air, gnss_sigma=gnss_sigma, airspeed=airspeed)


def random_logs(wind: WindFn, n_flights: int, seed: int, area: tuple[float, float] = (1000.0, 1000.0),
                n_waypoints: int = 6, gnss_sigma: float = 3.0, airspeed: float = 20.0,
                region: tuple[float, float, float, float] | None = None
                ) -> tuple[list[FlightLog], list[np.ndarray], list[np.ndarray]]:
    """``n_flights`` seeded logs of straight legs between uniform random waypoints.

    ``region`` = (x0, x1, y0, y1) restricts the waypoints (default: the whole area).
    Returns the logs, the true fine tracks and the true fine step times.
    """
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = region if region is not None else (0.0, area[0], 0.0, area[1])
    wp = np.stack([rng.uniform(x0, x1, (n_flights, n_waypoints)),
                   rng.uniform(y0, y1, (n_flights, n_waypoints))], axis=-1)
    tracks, airs, times, _ = fly(wind, wp, airspeed=airspeed)
    logs = []
    for tr, a, tt in zip(tracks, airs, times, strict=True):
        logs.append(log_from_track(tr, a, tt, rng, gnss_sigma=gnss_sigma, airspeed=airspeed))
    return logs, tracks, times


def flown_leg_times(wind: WindFn, starts: np.ndarray, ends: np.ndarray, airspeed: float = 20.0) -> np.ndarray:
    """True flown time (s) of each straight leg ``starts[i] -> ends[i]`` in ``wind``."""
    wp = np.stack([np.asarray(starts, float), np.asarray(ends, float)], axis=1)
    _, _, _, arrival = fly(wind, wp, airspeed=airspeed)
    return arrival[:, 1]
