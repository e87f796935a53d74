"""Escape look-ahead: does a UAV keep a way out of the obstacles' predicted paths?

A UAV can squeeze into a pocket that a dynamic obstacle closes behind it (a pocket
between obstacles whose gaps are narrower than ``2 d_min``): every short-horizon check
passes on the way in, and once inside no command keeps ``d_min``. The remedy is a
viability test over a longer horizon: a command is *viable* when, after one control
step with it, at least one *escape manoeuvre* keeps ``d_min + margin`` from every
obstacle's predicted circle for ``horizon`` seconds.

Escape manoeuvres respect the eq. 2 limits: a turn at a constant heading rate
``omega`` in ``{-phi_max, -phi_max/2, 0, phi_max/2, phi_max}`` held for a quarter, half
or the whole horizon and then straight flight, at airspeed ``v_max`` or ``v_max / 2``,
plus hovering; a UAV (nearly) at rest may leave in any of 16 directions. The manoeuvres
are air-velocity programmes: in a wind ``w`` (the estimate, held over the horizon) the
ground track is the air track plus ``w t``, and hovering commands the air velocity that
holds position (``-w``; into the wind at ``v_max`` where ``|w| > v_max``) through the
heading-rate limit (:func:`hgm.inference.control.limits.limit_command`), step by step
from the UAV's air velocity: a UAV flying downwind first stops its airspeed and drifts
one step with the wind before it holds. So what is checked is what the UAV can fly (in
a 14 m/s headwind an escape "at v_max" over the ground does not exist). Positions are
integrated at the control step, the obstacles' circles come from their known paths
(:func:`hgm.inference.control.collision.obstacle_tracks`), as in the short-horizon
safety filter.
Other UAVs are left to the short-horizon filter: they manoeuvre too, and holding their
velocity for seconds would see conflicts that never happen.
"""

from __future__ import annotations

import numpy as np

from hgm.inference.control.limits import REST_SPEED, limit_command

#: Heading rates as fractions of ``phi_max``.
_RATES = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: How long the turn is held, as fractions of the horizon (straight flight after).
_HOLDS = (0.25, 0.5, 1.0)
#: Escape speeds as fractions of ``v_max``.
_SPEEDS = (1.0, 0.5)
_FREE_DIRECTIONS = 16


def _wind(wind: np.ndarray | None, c: int) -> np.ndarray:
    """The wind (C, 2) per start state (None: still air; one (2,) vector: for all)."""
    if wind is None:
        return np.zeros((c, 2))
    return np.broadcast_to(np.asarray(wind, dtype=float), (c, 2))


def hover_velocity(wind: np.ndarray, v_max: float) -> np.ndarray:
    """The air velocity (C, 2) that holds position in ``wind`` (C, 2): ``-w``, or into
    the wind at ``v_max`` where ``|w| > v_max``."""
    speed = np.linalg.norm(wind, axis=-1, keepdims=True)
    return -wind * np.minimum(1.0, v_max / np.maximum(speed, 1e-12))


def escape_paths(start: np.ndarray, velocity: np.ndarray, v_max: float, phi_max: float,
                 dt: float, steps: int, wind: np.ndarray | None = None) -> np.ndarray:
    """Positions (C, E, steps, 2) of every escape manoeuvre from each start state.

    ``start`` (C, 2) positions and ``velocity`` (C, 2) air velocities (the heading; free
    when slower than :data:`~hgm.inference.control.limits.REST_SPEED`); ``wind`` (C, 2)
    or (2,) the wind the UAV drifts with (None: still air); position ``j`` is ``j + 1``
    control steps on.
    """
    start = np.asarray(start, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    c = start.shape[0]
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])  # (C,)
    at_rest = np.linalg.norm(velocity, axis=1) < REST_SPEED
    j = np.arange(1, steps + 1, dtype=float)  # (S,)
    # turning manoeuvres: heading change after step j, per (rate, hold)
    turns = []
    for rate in _RATES:
        for hold in (_HOLDS if rate != 0.0 else (1.0,)):
            turns.append(rate * phi_max * dt * np.minimum(j, max(1.0, hold * steps)))
    dtheta = np.asarray(turns)  # (M, S)
    free = 2 * np.pi * np.arange(_FREE_DIRECTIONS) / _FREE_DIRECTIONS  # (F,)
    m, f = dtheta.shape[0], free.size
    width = max(m, f)
    # headings (C, width, S): turning manoeuvres, or free directions for UAVs at rest
    # (padded by repeating the last manoeuvre / direction, which changes no minimum)
    turn_h = heading[:, None, None] + np.pad(dtheta, ((0, width - m), (0, 0)), mode="edge")[None]
    free_h = np.broadcast_to(np.pad(free, (0, width - f), mode="edge")[None, :, None],
                             (c, width, steps))
    theta = np.where(at_rest[:, None, None], free_h, turn_h)
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (C, width, S, 2)
    w = _wind(wind, c)
    drift = dt * j[None, None, :, None] * w[:, None, None, :]  # (C, 1, S, 2)
    paths = [start[:, None, None, :] + drift + dt * v_max * s * np.cumsum(unit, axis=2)
             for s in _SPEEDS]
    hover = _hover_path(start, velocity, w, v_max, phi_max * dt, dt, steps)
    return np.concatenate([*paths, hover[:, None]], axis=1)


def _hover_path(start: np.ndarray, velocity: np.ndarray, wind: np.ndarray, v_max: float,
                max_turn: float, dt: float, steps: int) -> np.ndarray:
    """Positions (C, steps, 2) of hovering: each step the hover command
    (:func:`hover_velocity`) through the heading-rate limit from the air velocity flown
    the step before, integrated at air + ``wind``."""
    target = hover_velocity(wind, v_max)
    v, p = velocity, start
    out = np.empty((start.shape[0], steps, 2))
    for k in range(steps):
        v = limit_command(target, v, v_max, max_turn)
        p = p + dt * (v + wind)
        out[:, k] = p
    return out


def escape_velocities(position: np.ndarray, velocity: np.ndarray, v_max: float,
                      phi_max: float, dt: float, wind: np.ndarray | None = None) -> np.ndarray:
    """First-step air velocities (E, 2) of the escape manoeuvres from one state: the
    commands that start them (within the heading-rate limit of the air velocity
    ``velocity``), in ``wind`` (2,) (None: still air)."""
    p = np.asarray(position, dtype=float).reshape(1, 2)
    w = _wind(wind, 1)
    first = escape_paths(p, np.asarray(velocity, dtype=float).reshape(1, 2), v_max, phi_max,
                         dt, 1, w)[0, :, 0]
    return np.unique(np.round((first - p) / dt - w, 9), axis=0)


def escape_clearance(start: np.ndarray, velocity: np.ndarray, tracks: np.ndarray,
                     v_max: float, phi_max: float, dt: float, d_min: float,
                     margin: float, wind: np.ndarray | None = None) -> np.ndarray:
    """Best escape's worst clearance (C,): ``max`` over manoeuvres of ``min`` over steps
    and obstacles of ``distance - radius - d_min - margin``. Viable where >= 0.

    ``start`` (C, 2) and ``velocity`` (C, 2) (air) the states after the candidate
    commands; ``tracks`` (K, S, 3): obstacle circles at the ``S`` times after the start
    state (``+inf`` when there is no obstacle); ``wind`` as in :func:`escape_paths`.
    """
    start = np.asarray(start, dtype=float)
    if tracks.shape[0] == 0:
        return np.full(start.shape[0], np.inf)
    paths = escape_paths(start, velocity, v_max, phi_max, dt, tracks.shape[1], wind)  # (C,E,S,2)
    d = (np.linalg.norm(paths[:, :, None] - tracks[None, None, :, :, :2], axis=-1)
         - tracks[None, None, :, :, 2])  # (C, E, K, S)
    return (d.min(axis=(2, 3)) - d_min - margin).max(axis=1)
