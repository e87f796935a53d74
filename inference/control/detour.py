"""Detour reference paths around fixed obstacles, for UAVs stuck in a potential-field
local minimum (a pocket between obstacles that nearly touch, or an obstacle right on
the line to the goal).

:func:`detour_path` runs A* on an 8-connected grid over the mission area in which the
fixed obstacles (static, and dynamic ones parked after their last waypoint) are
inflated by ``clearance``; the path is shortened by line-of-sight
and returned as waypoints (the last is the goal). A UAV stuck in a pocket is often
closer than ``clearance`` to the obstacles around it, so its start cell, though kept
free, has no free neighbour: the search is then repeated once with the inflation
reduced to what the start and the goal keep, less one cell (the grid's resolution), but
never below ``d_min``. The closed loop (:mod:`hgm.inference.control.loop`) asks for a
detour when a UAV stops making progress toward its goal (again when it stalls on a
detour, and at once when an obstacle sensed since blocks the detour:
:func:`waypoints_clear`), and then attracts the UAV to the waypoints in turn.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from hgm.sim.mission import Mission


def fixed_circles(mission: Mission, t: float) -> np.ndarray:
    """Obstacles that no longer move at time ``t``: the static ones and the dynamic ones
    past their last waypoint (parked), as rows ``[x, y, r]``."""
    rows = [[*o.center, o.radius] for o in mission.static_obstacles]
    rows += [[*o.waypoints[-1][1:], o.radius] for o in mission.dynamic_obstacles
             if o.waypoints[-1][0] <= t]
    return np.asarray(rows, dtype=float).reshape(-1, 3)


def _blocked(circles: np.ndarray, xy: np.ndarray, clearance: float) -> np.ndarray:
    """Mask of points ``xy`` (..., 2) inside an inflated circle."""
    out = np.zeros(xy.shape[:-1], dtype=bool)
    for c in circles:
        out |= np.linalg.norm(xy - c[:2], axis=-1) < c[2] + clearance
    return out


def _visible(circles: np.ndarray, a: np.ndarray, b: np.ndarray, clearance: float) -> bool:
    n = max(2, int(np.linalg.norm(b - a) / 5.0) + 1)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return not bool(_blocked(circles, pts, clearance).any())


def _clearance_at(circles: np.ndarray, xy: np.ndarray) -> float:
    """Distance from ``xy`` to the nearest circle's edge (inf without circles)."""
    if circles.shape[0] == 0:
        return math.inf
    return float(np.min(np.linalg.norm(circles[:, :2] - xy, axis=1) - circles[:, 2]))


def waypoints_clear(circles: np.ndarray, waypoints: list[np.ndarray] | tuple[np.ndarray, ...],
                    clearance: float) -> bool:
    """Whether a detour's remaining ``waypoints`` and the straight legs between them keep
    ``clearance`` from the ``circles`` (rows ``[x, y, r]``, :func:`fixed_circles`): False
    once an obstacle sensed after the detour was planned (a hidden one) blocks it."""
    pts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if circles.shape[0] == 0 or pts.shape[0] == 0:
        return True
    if _blocked(circles, pts, clearance).any():
        return False
    return all(_visible(circles, a, b, clearance) for a, b in zip(pts[:-1], pts[1:], strict=True))


def detour_path(mission: Mission, start: np.ndarray, goal: np.ndarray,
                clearance: float = 25.0, cell: float = 10.0,
                t: float = 0.0) -> list[np.ndarray] | None:
    """Waypoints from ``start`` to ``goal`` around the inflated obstacles that are fixed
    at time ``t`` (:func:`fixed_circles`), or ``None`` if the grid has no path. Start
    and goal cells are always free; where the search finds no path and
    ``room = min(start's, goal's clearance) - cell`` is below ``clearance``, it is
    repeated once with the inflation ``max(d_min, room)`` (module docstring; not when
    ``d_min >= clearance``, where the retry would inflate no less than the search that
    failed)."""
    circles = fixed_circles(mission, t)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    path = _grid_path(mission, circles, start, goal, clearance, cell)
    room = min(_clearance_at(circles, start), _clearance_at(circles, goal)) - cell
    if path is None and room < clearance and mission.d_min < clearance:
        path = _grid_path(mission, circles, start, goal, max(mission.d_min, room), cell)
    return path


def _grid_path(mission: Mission, circles: np.ndarray, start: np.ndarray, goal: np.ndarray,
               clearance: float, cell: float) -> list[np.ndarray] | None:
    """A* on the grid with the circles inflated by ``clearance``, shortened by
    line-of-sight (:func:`detour_path`)."""
    w, h = mission.area
    nx, ny = int(math.ceil(w / cell)) + 1, int(math.ceil(h / cell)) + 1
    gx, gy = np.meshgrid(np.arange(nx) * cell, np.arange(ny) * cell, indexing="ij")
    free = ~_blocked(circles, np.stack([gx, gy], axis=-1), clearance)
    s = (int(round(start[0] / cell)), int(round(start[1] / cell)))
    g = (int(round(goal[0] / cell)), int(round(goal[1] / cell)))
    s = (min(max(s[0], 0), nx - 1), min(max(s[1], 0), ny - 1))
    g = (min(max(g[0], 0), nx - 1), min(max(g[1], 0), ny - 1))
    free[s] = free[g] = True
    moves = [(dx, dy, math.hypot(dx, dy)) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
             if dx or dy]
    best = {s: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(math.dist(s, g), 0.0, s)]
    while heap:
        _, cost, node = heapq.heappop(heap)
        if node == g:
            break
        if cost > best.get(node, math.inf):
            continue
        for dx, dy, step in moves:
            nb = (node[0] + dx, node[1] + dy)
            if not (0 <= nb[0] < nx and 0 <= nb[1] < ny) or not free[nb]:
                continue
            c = cost + step
            if c < best.get(nb, math.inf):
                best[nb] = c
                parent[nb] = node
                heapq.heappush(heap, (c + math.dist(nb, g), c, nb))
    if g not in best:
        return None
    cells = [g]
    while cells[-1] != s:
        cells.append(parent[cells[-1]])
    pts = [np.asarray(start, float)] + [np.array(c, float) * cell for c in reversed(cells[1:-1])]
    pts.append(np.asarray(goal, float))
    # Line-of-sight shortcutting.
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not _visible(circles, pts[i], pts[j], clearance):
            j -= 1
        out.append(pts[j])
        i = j
    return out[1:]
