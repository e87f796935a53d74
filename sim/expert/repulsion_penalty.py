"""Repulsion-force penalty of GA-RF: UAVs closer than ``d_min`` in time along their paths.

Every UAV flies its straight-leg route at ``v_max`` from ``t = 0`` (the convention
of :func:`hgm.sim.metrics.plan_metrics`); positions are sampled at ``t_k = k dt``,
``k = 0 .. ceil((T + dt) / dt) - 1`` with ``T`` the completion time, exactly the grid
of :func:`hgm.sim.metrics.sample_routes`, and pairs in which either UAV is inside
the depot zone (``d0`` around the depot) are skipped, as in
:func:`hgm.sim.metrics.separations`. The penalty is the time integral of the
squared intrusion below ``d_min``,

    P = sum_{pairs} sum_k dt * max(0, d_min - ||x_a(t_k) - x_b(t_k)||)^2   [m^2 s],

a hinge version of the inter-UAV term of paper eq. 3 that is zero for any plan
that keeps ``d_min``; the minimum separation over the grid is returned with it,
and equals ``plan_metrics(...)["min_separation"]`` for the same plan.

:func:`timed_separation_penalty` takes per-leg flight times instead (say the
predicted times in a wind field): each leg is still the straight segment, flown at
the constant ground speed that takes its given time; with no times (a (0, 0)
array) it is :func:`separation_penalty` exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from hgm.sim.expert.localsearch import route_arrays
from hgm.sim.metrics import check_cost_matrix, separation_step


@njit(cache=True)
def separation_penalty(R: np.ndarray, cnt: np.ndarray, pts: np.ndarray, v_max: float,
                       d_min: float, d0: float, dt: float) -> tuple[float, float]:
    """Penalty ``P`` and minimum separation (``inf`` if no pair is ever measured)
    of the solution ``R`` (Q, N) node ids, ``cnt`` (Q,); ``pts`` (N+1, 2), depot first."""
    return timed_separation_penalty(R, cnt, pts, np.zeros((0, 0)), v_max, d_min, d0, dt)


@njit(cache=True)
def timed_separation_penalty(R: np.ndarray, cnt: np.ndarray, pts: np.ndarray,
                             times: np.ndarray, v_max: float, d_min: float, d0: float,
                             dt: float) -> tuple[float, float]:
    """:func:`separation_penalty` with the leg i -> j taking ``times[i, j]`` seconds
    (node ids; ``times`` of shape (0, 0): straight legs at ``v_max``). Internally a
    leg's "arc" is its time times ``v_max``, so both cases share one clock."""
    Q = R.shape[0]
    timed = times.shape[0] > 0
    nmax = 0
    for q in range(Q):
        nmax = max(nmax, cnt[q])
    arc = np.zeros((Q, nmax + 2))
    horizon = 0.0
    for q in range(Q):
        n = cnt[q]
        prev = 0
        for k in range(n + 1):
            nxt = R[q, k] if k < n else 0
            dx = pts[nxt, 0] - pts[prev, 0]
            dy = pts[nxt, 1] - pts[prev, 1]
            if timed:
                arc[q, k + 1] = arc[q, k] + times[prev, nxt] * v_max
            else:
                arc[q, k + 1] = arc[q, k] + math.sqrt(dx * dx + dy * dy)
            prev = nxt
        horizon = max(horizon, arc[q, n + 1])
    horizon /= v_max
    T = int(math.ceil((horizon + dt) / dt))
    leg = np.zeros(Q, dtype=np.int64)
    x = np.empty(Q)
    y = np.empty(Q)
    near = np.empty(Q, dtype=np.bool_)
    pen = 0.0
    min_sep = np.inf
    dx0 = pts[0, 0]
    dy0 = pts[0, 1]
    for k in range(T):
        s_t = k * dt * v_max
        for q in range(Q):
            n = cnt[q]
            end = arc[q, n + 1]
            s = min(s_t, end)
            while leg[q] < n and arc[q, leg[q] + 1] < s:
                leg[q] += 1
            a = 0 if leg[q] == 0 else R[q, leg[q] - 1]
            b = R[q, leg[q]] if leg[q] < n else 0
            l0 = arc[q, leg[q]]
            span = arc[q, leg[q] + 1] - l0
            f = (s - l0) / span if span > 0 else 0.0
            x[q] = pts[a, 0] + f * (pts[b, 0] - pts[a, 0])
            y[q] = pts[a, 1] + f * (pts[b, 1] - pts[a, 1])
            ex = x[q] - dx0
            ey = y[q] - dy0
            near[q] = math.sqrt(ex * ex + ey * ey) < d0
        for a in range(Q):
            if near[a]:
                continue
            for b in range(a + 1, Q):
                if near[b]:
                    continue
                ex = x[a] - x[b]
                ey = y[a] - y[b]
                d = math.sqrt(ex * ex + ey * ey)
                if d < min_sep:
                    min_sep = d
                if d < d_min:
                    pen += dt * (d_min - d) * (d_min - d)
    return pen, min_sep


@njit(cache=True)
def batch_penalty(R: np.ndarray, cnt: np.ndarray, pts: np.ndarray, times: np.ndarray,
                  v_max: float, d_min: float, d0: float, dt: float) -> np.ndarray:
    """:func:`timed_separation_penalty` over a batch ``R`` (B, Q, N), ``cnt`` (B, Q): (B,)."""
    out = np.empty(R.shape[0])
    for i in range(R.shape[0]):
        out[i] = timed_separation_penalty(R[i], cnt[i], pts, times, v_max, d_min, d0, dt)[0]
    return out


def plan_penalty(mission: Any, routes: Sequence[Sequence[int]],
                 leg_times: np.ndarray | None = None) -> tuple[float, float]:
    """:func:`timed_separation_penalty` of a plan (0-based routes) on the grid of
    :func:`hgm.sim.metrics.separation_step`: (penalty, minimum separation); ``leg_times``
    (N+1, N+1) seconds, or None for straight legs at ``v_max``."""
    R, cnt = route_arrays(routes, mission.n_targets)
    times = np.zeros((0, 0)) if leg_times is None else check_cost_matrix(
        mission, leg_times, "leg times")
    return timed_separation_penalty(R, cnt, mission.points, times, mission.v_max,
                                    mission.d_min, mission.d0, separation_step(mission))
