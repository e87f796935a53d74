"""Figures of a mission, an expert plan and its flown trajectories (matplotlib, lazy)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hgm.sim.mission import Mission
from hgm.sim.motion import Flight


def plot_plan(mission: Mission, routes: Sequence[Sequence[int]], flight: Flight | None = None,
              ax: Any = None, title: str | None = None) -> Any:
    """Draw targets, depot, obstacles, each UAV's planned tour (dashed, straight legs)
    and, if given, its flown trajectory (solid). Returns the matplotlib Axes."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 6.4))
    colors = plt.get_cmap("tab10")
    for k, o in enumerate(mission.static_obstacles):
        ax.add_patch(Circle(o.center, o.radius, color="0.6", alpha=0.6,
                            label="obstacle" if k == 0 else None))
        ax.add_patch(Circle(o.center, o.radius + mission.d0, fill=False, ls=":", color="0.6"))
    for k, o in enumerate(mission.dynamic_obstacles):
        path = o.position(np.asarray([w[0] for w in o.waypoints]))
        ax.plot(path[:, 0], path[:, 1], ls=":", color="0.3",
                label="dynamic obstacle path" if k == 0 else None)
    for q, route in enumerate(routes):
        c = colors(q % 10)
        pts = np.vstack([mission.depot, mission.targets[list(route)], mission.depot])
        ax.plot(pts[:, 0], pts[:, 1], ls="--", lw=0.8, color=c, alpha=0.7)
        ax.scatter(mission.targets[list(route), 0], mission.targets[list(route), 1], s=18,
                   color=c, zorder=3)
        if flight is not None:
            ax.plot(flight.pos[q, :, 0], flight.pos[q, :, 1], lw=1.6, color=c, label=f"UAV {q}")
    ax.scatter(*mission.depot, marker="s", s=60, color="k", zorder=4, label="depot")
    w, h = mission.area
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=7)
    if title:
        ax.set_title(title)
    return ax
