"""The last line of the closed loop: the safety filter on a limited air command.

:func:`safety_filter` checks, for each flying UAV, the positions its command reaches
over the next few control steps against the obstacles' known paths and the other UAVs'
extrapolated positions, and replaces a failing command by an admissible alternative
(the first; near a dynamic obstacle the one with the widest way out). It works in
the frame the UAV flies in: commands and alternatives are air velocities, each
alternative is passed through the eq. 2 limits
(:func:`hgm.inference.control.limits.limit_command`), and the positions checked are
integrated at ground velocity = air + the estimated wind. So what is
checked is what the UAV can fly: a candidate "away at full speed over the ground" that
a headwind makes impossible is never taken for a way out (before, the filter reasoned
on ground velocities and the airspeed was clipped afterwards; in a 14 m/s headwind a
UAV overtaken by a dynamic obstacle was then sent on escapes it could not fly, and came
8.3 m from it, acceptance seed 63).

The clearance demanded at the ``j``-th step ahead is ``d_min + margin_j``, where the
caller's ``margin`` holds ``margin_sigmas`` standard deviations of the predicted
position error at that step (:func:`predicted_sd`: the estimate's position and
ground-velocity covariance propagated at constant velocity; the ground-velocity part
is the wind's uncertainty, since the air velocity is the UAV's own; without a wind
model it stands for the unmodelled disturbance of the ground velocity around the
command, which the positions are then predicted at).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from hgm.inference.control.collision import obstacle_tracks
from hgm.inference.control.escape import escape_clearance, escape_velocities, hover_velocity
from hgm.inference.control.limits import REST_SPEED, limit_command
from hgm.sim.mission import Mission

#: Headings tried for a UAV at rest (its heading is free).
_REST_DIRECTIONS = np.stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)], 1)
#: The last candidates' grid (:func:`_reachable_grid`): turns (x ``phi_max dt``) and
#: airspeeds (x ``v_max``).
_GRID_TURNS = np.linspace(-1.0, 1.0, 5)
_GRID_SPEEDS = np.linspace(0.0, 1.0, 5)


def predicted_sd(cov: np.ndarray, dt: float, steps: int) -> np.ndarray:
    """(Q, steps): the standard deviation (per axis, the mean of the two) of the position
    predicted ``j dt`` ahead (``j = 1..steps``) at constant velocity from estimates with
    covariances ``cov`` (Q, 4, 4) over ``[x, y, vx, vy]``:
    ``P_pp + 2 tau P_pv + tau^2 P_vv`` with ``tau = j dt``."""
    tau = dt * np.arange(1, steps + 1)[None, :]  # (1, S)
    pp = (cov[:, 0, 0] + cov[:, 1, 1])[:, None]
    pv = (cov[:, 0, 2] + cov[:, 1, 3])[:, None]
    vv = (cov[:, 2, 2] + cov[:, 3, 3])[:, None]
    return np.sqrt(np.maximum(pp + 2 * tau * pv + tau**2 * vv, 0.0) / 2)


def safety_filter(pos: np.ndarray, v_cmd: np.ndarray, v_prev: np.ndarray, flying: np.ndarray,
                  mission: Mission, t_next: float, dt: float, margin: np.ndarray,
                  depot_zone: float, steps: int = 3, escape_steps: int = 0,
                  wind: np.ndarray | None = None) -> tuple[np.ndarray, int, int]:
    """Last guard on the air-velocity commands ``v_cmd`` (Q, 2), ``steps`` control steps
    ahead from the estimated positions ``pos`` (module docstring).

    ``v_prev`` (Q, 2): the UAVs' air velocities (the heading-rate limit's reference);
    ``wind`` (Q, 2): the estimated wind (None: still air); ``margin`` (Q,) or
    (Q, steps): the clearance demanded beyond ``d_min`` (at each step ahead).

    For each flying UAV (in order; earlier UAVs' filtered commands are used for the
    later ones) the positions ``p + j dt (v + w)`` (``j = 1..steps``) must keep
    ``d_min + margin`` from the obstacles then and from the other flying UAVs'
    extrapolated positions (pairs outside the depot zone). A failing command is replaced
    by the first admissible candidate (:func:`_candidates`), else the clearest. With
    ``escape_steps`` > 0, a UAV a dynamic obstacle can reach must also keep a way out
    (:mod:`hgm.inference.control.escape`): some escape manoeuvre after the command keeps
    ``d_min + margin`` (the first step's) for ``escape_steps`` steps: the widest way out
    of the candidates passing both tests is taken, else the best worse of the two
    (:func:`_choose`). Returns the air commands, the number of UAVs changed and how many
    of those only for the escape look-ahead (their command kept the short-horizon test).
    """
    q = pos.shape[0]
    v = v_cmd.copy()
    w = np.zeros((q, 2)) if wind is None else np.asarray(wind, dtype=float)
    margin = np.broadcast_to(np.asarray(margin, dtype=float).reshape(q, -1), (q, steps))
    ahead = t_next + dt * np.arange(steps)
    tracks = obstacle_tracks(mission, ahead)  # (K, S, 3)
    d_min = mission.d_min
    away = np.linalg.norm(pos - mission.depot, axis=1) >= depot_zone
    mult = dt * np.arange(1, steps + 1)  # (S,)
    changed = 0

    def clearance(i: int, cand: np.ndarray) -> np.ndarray:
        p = pos[i] + mult[None, :, None] * (cand + w[i])[:, None, :]  # (C, S, 2)
        c = np.full(cand.shape[0], np.inf)
        if tracks.shape[0]:
            d = (np.linalg.norm(p[:, None] - tracks[None, :, :, :2], axis=-1)
                 - tracks[None, :, :, 2])  # (C, K, S)
            c = np.minimum(c, (d.min(axis=1) - d_min - margin[i]).min(axis=1))
        if away[i]:
            others = np.flatnonzero(flying & away & (np.arange(q) != i))
            if others.size:
                po = pos[others][:, None] + mult[None, :, None] * (v + w)[others][:, None]
                d = np.linalg.norm(p[:, None] - po[None], axis=-1)  # (C, O, S)
                need = np.hypot(margin[i][None], margin[others])  # (O, S)
                c = np.minimum(c, (d - d_min - need[None]).min(axis=(1, 2)))
        return c

    escape_at = np.zeros(q, dtype=bool)
    long_tracks = np.zeros((0, 0, 3))
    if escape_steps > 0 and mission.dynamic_obstacles:
        # every obstacle from t_next on, once: the watch's reach and the escapes' tracks
        ahead_long = obstacle_tracks(mission, t_next + dt * np.arange(0, escape_steps + 1))
        escape_at = _escape_watch(pos, flying, mission,
                                  ahead_long[len(mission.static_obstacles):], dt,
                                  margin[:, 0], w)
        long_tracks = ahead_long[:, 1:]

    def viability(i: int, cand: np.ndarray) -> np.ndarray:
        if not escape_at[i]:
            return np.full(cand.shape[0], np.inf)
        return escape_clearance(pos[i] + dt * (cand + w[i]), cand, long_tracks, mission.v_max,
                                mission.phi_max, dt, d_min, float(margin[i, 0]), w[i])

    escaped = 0
    for i in np.flatnonzero(flying).tolist():
        now = clearance(i, v[i][None])[0]
        way_out = viability(i, v[i][None])[0]
        if now >= 0 and way_out >= 0:
            continue
        cand = _candidates(pos[i], v[i], v_prev[i], w[i], mission, dt, bool(escape_at[i]))
        new = _choose(v[i], cand, now, way_out, clearance(i, cand),
                      functools.partial(viability, i), bool(escape_at[i]))
        if new is not None:
            v[i] = new
            changed += 1
            escaped += int(now >= 0)  # admissible now: changed for the way out only
    return v, changed, escaped


def _candidates(pos: np.ndarray, v: np.ndarray, v_prev: np.ndarray, wind: np.ndarray,
                mission: Mission, dt: float, escape: bool) -> np.ndarray:
    """Air-velocity alternatives to a failing command ``v``, in order of preference
    without the escape look-ahead (with it the order only breaks ties, :func:`_choose`),
    each through :func:`limit_command` from ``v_prev``: the ground
    velocity scaled by 0.5 and 0.25; the command turned by +-phi_max dt at full and half
    speed; holding position; full airspeed along the command and turned (after every
    slower one but the grid's: a UAV speeds up only when nothing slower is admissible);
    at rest every heading; the first steps of the escape manoeuvres; last, a grid over
    what the limits allow (:func:`_reachable_grid`, slowest first, zero airspeed among
    it)."""
    max_turn = mission.phi_max * dt
    v_max = mission.v_max
    ground = v + wind
    cands = [0.5 * ground - wind, 0.25 * ground - wind]
    turned = []
    for ang in (max_turn, -max_turn):
        c, s_ = np.cos(ang), np.sin(ang)
        turned.append(np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1]]))
    for rot in turned:
        cands += [rot, 0.5 * rot]
    cands.append(hover_velocity(wind[None], v_max)[0])
    speed = float(np.linalg.norm(v))
    if speed > 1e-9:
        cands += [v_max / speed * u for u in (v, *turned)]
    if np.linalg.norm(v_prev) < REST_SPEED:
        cands += list(v_max * _REST_DIRECTIONS) + list(0.5 * v_max * _REST_DIRECTIONS)
    if escape:  # the commands that start an escape manoeuvre
        cands += list(escape_velocities(pos, v_prev, v_max, mission.phi_max, dt, wind))
    cands += list(_reachable_grid(v_prev, v_max, max_turn))
    cands_arr = np.asarray(cands)
    return limit_command(cands_arr, np.broadcast_to(v_prev, cands_arr.shape), v_max, max_turn)


def _reachable_grid(v_prev: np.ndarray, v_max: float, max_turn: float) -> np.ndarray:
    """(G, 2): a grid over the air velocities the limits allow next step from ``v_prev``
    (:data:`_GRID_TURNS` x ``max_turn`` about its heading, or every :data:`_REST_DIRECTIONS`
    heading from rest; airspeeds :data:`_GRID_SPEEDS` x ``v_max``, zero among them: the
    UAV stops flying and drifts with the wind, which may carry it clear when every
    heading it can still fly leads in)."""
    speed = float(np.linalg.norm(v_prev))
    if speed < REST_SPEED:
        heads = _REST_DIRECTIONS
    else:
        h = np.arctan2(v_prev[1], v_prev[0]) + _GRID_TURNS * max_turn
        heads = np.stack([np.cos(h), np.sin(h)], axis=1)
    s = _GRID_SPEEDS[_GRID_SPEEDS > 0]
    grid = (v_max * s[:, None, None] * heads[None, :, :]).reshape(-1, 2)  # slowest first
    return np.vstack([np.zeros((1, 2)), grid])


def _choose(v: np.ndarray, cand: np.ndarray, now: float, way_out: float, cl: np.ndarray,
            viability: Callable[[np.ndarray], np.ndarray], escape: bool) -> np.ndarray | None:
    """The command that replaces ``v`` (clearance ``now``, escape clearance ``way_out``)
    among ``cand`` (clearances ``cl``), or None to keep it (see :func:`safety_filter`).
    Taking the widest way out, not the first: with the first (slowest) viable command,
    a UAV between two dynamic obstacles closing in held on barely viable commands until
    none was left, then dashed out 2.4 m from one (acceptance seed 2081; now 19.8 m).

    Without the escape look-ahead: the first admissible candidate, else the clearest, if
    clearer than ``v``. With it (``v`` and every candidate scored on both tests): of those
    passing both, the widest way out; if none does, the largest worse-of-both clearance,
    ``v`` kept on a tie."""
    if not escape:
        ok = np.flatnonzero(cl >= 0)
        pick = int(ok[0]) if ok.size else int(np.argmax(cl))
        return cand[pick] if cl[pick] > now else None
    esc = np.concatenate([[way_out], viability(cand)])
    cl = np.concatenate([[now], cl])
    both = np.flatnonzero((cl >= 0) & (esc >= 0))
    pick = int(both[np.argmax(esc[both])]) if both.size else int(np.argmax(np.minimum(cl, esc)))
    return cand[pick - 1] if pick > 0 else None


def _escape_watch(pos: np.ndarray, flying: np.ndarray, mission: Mission, dyn: np.ndarray,
                  dt: float, margin: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """(Q,) bool: flying UAVs a dynamic obstacle can meet within the look-ahead, ``dyn``
    (D, steps + 1, 3) being the dynamic obstacles at ``t_next + dt * (0..steps)`` (the
    escape look-ahead is needed only there; static obstacles close no pocket behind a
    UAV, and the short-horizon check sees them every step). A UAV's reach is at its top
    ground speed
    ``v_max + |wind|``."""
    top = mission.v_max + np.linalg.norm(wind, axis=1)
    reach = top * dt * dyn.shape[1] + mission.d_min + margin  # (Q,)
    d = (np.linalg.norm(pos[:, None, None] - dyn[None, :, :, :2], axis=-1)
         - dyn[None, :, :, 2]).min(axis=(1, 2))
    return flying & (d < reach)


__all__ = ["predicted_sd", "safety_filter"]
