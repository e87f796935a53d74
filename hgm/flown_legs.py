"""Flown leg times from a flight log and the route it flew (the data of :mod:`hgm.leg_overhead`).

A log (:class:`~hgm.flight_log.FlightLog`) holds time-stamped noisy GNSS fixes from take-off
to just before landing; the demonstrations file says which targets the UAV visited, in
order (its route). The boundary between two legs is the time of closest approach to the
target between them: the fix nearest to the target inside the first pass within
``radius`` of it, refined by the vertex of the parabola through the squared distances of
that fix and its two neighbours (a straight pass at constant speed has a quadratic
squared distance in time; with 3 m noise and 1 Hz fixes the vertex is within a fraction
of a second, where the nearest fix alone is up to half a fix interval off). The first leg
starts at the first fix (take-off); the last leg ends at the last fix plus the time to
cover the remaining distance to the landing circle (``landing_radius`` around the depot:
the controller lands a UAV on entering it, :attr:`hgm.sim.motion.MotionConfig.acceptance_radius`;
0 by default, the depot itself) at the last interval's ground speed, at most one fix
interval. Only the log, the route and the controller's own landing radius are read:
nothing of the site or of the simulator's state.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.flight_log import FlightLog

#: Default radius (m) of the pass around a target in which its closest approach is sought.
PASS_RADIUS = 60.0
#: Legs per ``leg_times`` call in :func:`leg_data` (bounds the memory of many thousand logs).
CHUNK_LEGS = 4096


class FlownLegs(NamedTuple):
    """The legs of one flight: ``start``, ``end`` (K+1, 2) the straight legs' end points
    (depot -> targets -> depot), ``flown`` (K+1,) their flown durations (s), ``turn``
    (K+1,) the heading change (rad, in [0, pi]) at the start of each leg (0 for the first)."""

    start: np.ndarray
    end: np.ndarray
    flown: np.ndarray
    turn: np.ndarray


def turn_angles(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(n,) heading change (rad) between consecutive straight legs ``start[i] -> end[i]``
    of one tour, at the start of each leg: 0 for the first leg and after a zero-length leg."""
    d = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    ang = np.zeros(len(d))
    if len(d) > 1:
        a, b = d[:-1], d[1:]
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        ang[1:] = np.abs(np.arctan2(cross, np.sum(a * b, axis=1)))
    return ang


def _closest_time(t: np.ndarray, d2: np.ndarray, k: int) -> float:
    """Vertex time of the parabola through ``d2`` at fixes k-1, k, k+1 (the fix time itself
    at the ends of the log or when the three do not bend upward)."""
    if k == 0 or k == len(t) - 1:
        return float(t[k])
    coef = np.polyfit(t[k - 1:k + 2] - t[k], d2[k - 1:k + 2], 2)
    if coef[0] <= 0:
        return float(t[k])
    vertex = -coef[1] / (2 * coef[0])
    return float(t[k] + np.clip(vertex, t[k - 1] - t[k], t[k + 1] - t[k]))


def flown_legs(log: FlightLog, depot: np.ndarray, stops: np.ndarray,
               radius: float = PASS_RADIUS, landing_radius: float = 0.0) -> FlownLegs:
    """The K+1 legs of a flight through ``stops`` (K, 2) from and back to ``depot`` (2,),
    the last ending on the ``landing_radius`` circle around the depot (module docstring).

    One-line InputError when the log never passes within ``radius`` of a stop after the
    previous one (the log does not fly that route)."""
    depot = np.asarray(depot, dtype=np.float64).reshape(2)
    stops = np.asarray(stops, dtype=np.float64).reshape(-1, 2)
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"flown legs: radius must be positive, got {radius}")
    if not (np.isfinite(landing_radius) and landing_radius >= 0):
        raise InputError(f"flown legs: landing_radius must be >= 0, got {landing_radius}")
    t, x = log.t, log.gnss
    bounds = [float(t[0])]
    k0 = 0
    for j, p in enumerate(stops):
        d2 = np.sum((x - p) ** 2, axis=1)
        inside = np.flatnonzero(d2[k0:] <= radius**2) + k0
        if inside.size == 0:
            raise InputError(f"flown legs: the log never passes within {radius:g} m of stop {j} "
                             f"({p[0]:.1f}, {p[1]:.1f}) after stop {j - 1}")
        first = int(inside[0])
        out = np.flatnonzero(d2[first:] > radius**2)
        last = first + (int(out[0]) if out.size else len(t) - first)
        k = first + int(np.argmin(d2[first:last]))
        bounds.append(max(_closest_time(t, d2, k), bounds[-1]))
        k0 = k
    speed = np.linalg.norm(x[-1] - x[-2]) / (t[-1] - t[-2])
    rest = max(float(np.linalg.norm(x[-1] - depot)) - landing_radius, 0.0) / max(speed, 1e-9 * log.airspeed)
    bounds.append(float(t[-1]) + min(rest, float(t[-1] - t[-2])))
    pts = np.vstack([depot, stops, depot])
    start, end = pts[:-1], pts[1:]
    return FlownLegs(start, end, np.diff(bounds), turn_angles(start, end))


class LegData(NamedTuple):
    """The legs of many flights for the overhead regression: predicted straight time
    ``straight`` (n,) s, ``flown`` (n,) s, starting heading change ``theta`` (n,) rad,
    ``length`` (n,) m, ``tour`` (n,) index of the flight of each leg; ``skipped`` logs
    whose route the log does not fly (:func:`flown_legs` refused them); ``wind`` (n,) the
    predictor's wind ratio of each leg (mean wind speed along it over the airspeed)."""

    straight: np.ndarray
    flown: np.ndarray
    theta: np.ndarray
    length: np.ndarray
    tour: np.ndarray
    skipped: int
    wind: np.ndarray


def leg_data(predictor: Any, logs: Sequence[FlightLog],
             tours: Sequence[tuple[np.ndarray, np.ndarray]], radius: float = PASS_RADIUS,
             landing_radius: float = 0.0) -> LegData:
    """Every leg of every log, with ``predictor.leg_times`` (S, n) averaged over its samples
    as the straight time and ``predictor.leg_wind`` (n,) as its wind ratio (in chunks of
    :data:`CHUNK_LEGS` legs); ``tours[i] = (depot,
    stops)`` is the route log ``i`` flew; ``radius`` and ``landing_radius`` as in
    :func:`flown_legs`.
    Zero-length legs (a stop at the depot) are left out: they have no overhead."""
    if len(tours) != len(logs):
        raise InputError(f"flown legs: {len(logs)} logs but {len(tours)} routes")
    legs, skipped = [], 0
    for i, (log, (depot, stops)) in enumerate(zip(logs, tours, strict=True)):
        try:
            fl = flown_legs(log, depot, stops, radius, landing_radius)
        except InputError:
            skipped += 1
            continue
        legs.append((fl, np.full(len(fl.flown), i)))
    if not legs:
        raise InputError(f"flown legs: none of the {len(logs)} logs flies its route")
    start, end, flown, theta = (np.concatenate([fl[k] for fl, _ in legs]) for k in range(4))
    tour = np.concatenate([i for _, i in legs])
    length = np.linalg.norm(end - start, axis=1)
    keep = length > 0
    p0, p1 = start[keep], end[keep]
    chunks = range(0, len(p0), CHUNK_LEGS)
    straight = np.concatenate([np.asarray(predictor.leg_times(p0[i:i + CHUNK_LEGS], p1[i:i + CHUNK_LEGS]))
                               .mean(axis=0) for i in chunks])
    wind = np.concatenate([np.asarray(predictor.leg_wind(p0[i:i + CHUNK_LEGS], p1[i:i + CHUNK_LEGS]))
                           for i in chunks])
    return LegData(straight, flown[keep], theta[keep], length[keep], tour[keep], skipped, wind)
