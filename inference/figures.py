"""Figures of plans, online runs and benchmarks (matplotlib, loaded lazily, Agg backend).

Every function writes its PNG/GIF through :func:`hgm.fileio.atomic_path`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hgm.fileio import atomic_path


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_fig(fig: Any, path: str | Path) -> None:
    """Save a matplotlib figure atomically and close it."""
    plt = _plt()
    with atomic_path(path, suffix=Path(path).suffix) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format=Path(path).suffix.lstrip(".") or "png")
    plt.close(fig)


def save_plan_png(mission: Any, routes: Sequence[Sequence[int]], path: str | Path,
                  title: str | None = None, flight: Any = None) -> None:
    """The plan (and optionally a flight) drawn by :func:`hgm.sim.plot.plot_plan`."""
    plt = _plt()
    from hgm.sim.plot import plot_plan

    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    plot_plan(mission, routes, flight=flight, ax=ax, title=title)
    save_fig(fig, path)


def bar_chart(table: dict[str, dict[str, tuple[float, float, float]]], metric: str,
              path: str | Path, ylabel: str) -> None:
    """Bars of ``table[group][planner] = (median, lo, hi)`` for one metric with 95 % intervals."""
    plt = _plt()
    groups = list(table)
    planners = sorted({p for g in groups for p in table[g]}, key=lambda p: list(table[groups[0]]).index(p)
                      if p in table[groups[0]] else 99)
    fig, ax = plt.subplots(figsize=(1.6 + 1.2 * len(groups) * max(len(planners), 1) / 3, 4))
    width = 0.8 / max(len(planners), 1)
    x = np.arange(len(groups))
    for k, p in enumerate(planners):
        med = np.array([table[g].get(p, (np.nan,) * 3)[0] for g in groups])
        lo = np.array([table[g].get(p, (np.nan,) * 3)[1] for g in groups])
        hi = np.array([table[g].get(p, (np.nan,) * 3)[2] for g in groups])
        ax.bar(x + (k - (len(planners) - 1) / 2) * width, med, width,
               yerr=np.vstack([med - lo, hi - med]), capsize=3, label=p)
    ax.set_xticks(x, groups)
    ax.set_ylabel(ylabel)
    ax.set_title(f"{metric} (median, 95 % interval of the median)")
    ax.legend(fontsize=7, ncol=2)
    save_fig(fig, path)


def save_run_figures(res: Any, out_dir: Path) -> list[str]:
    """Trajectories, per-level abnormality and a GIF animation of a simulation run."""
    plt = _plt()
    from matplotlib.patches import Circle

    written = []
    m = res.mission
    colors = plt.get_cmap("tab10")
    # trajectories
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    _draw_world(ax, m, Circle)
    for u in range(res.pos.shape[0]):
        air = res.airborne[u]
        p = res.pos[u]
        ax.plot(p[:, 0], p[:, 1], color=colors(u % 10), lw=1.2, label=f"UAV {u}")
        rep = res.repulsive[u] & air
        ax.scatter(p[rep, 0], p[rep, 1], s=4, color="magenta", zorder=3)
        if res.est is not None:
            ax.plot(res.est[u, air, 0], res.est[u, air, 1], ls=":", color=colors(u % 10), lw=0.8)
    for e in res.events:
        if e["kind"] == "new_target":
            ax.scatter(*e["position"], marker="*", s=140, color="red", zorder=4)
    ax.scatter([], [], s=4, color="magenta", label="repulsive word")
    ax.set_title("flown trajectories (stars: new targets)")
    ax.legend(fontsize=7, loc="upper right")
    save_fig(fig, out_dir / "trajectories.png")
    written.append("trajectories.png")
    # abnormality per level
    fig, axes = plt.subplots(4, 1, figsize=(7, 7), sharex=True)
    for ax, key in zip(axes, ("mission", "route", "motion"), strict=False):
        ax.plot(res.t, res.abnormality[key], lw=1)
        ax.set_ylabel(f"A_{key[:3]}")
    axes[3].bar(res.t, res.surprise, width=max(float(res.t[1] - res.t[0]) if res.t.size > 1 else 1.0, 1.0),
                color="red")
    axes[3].set_ylabel("surprise")
    for ax in axes:
        for e in res.events:
            ax.axvline(e["time"], color="0.5", ls=":", lw=0.8)
    axes[3].set_xlabel("t (s)")
    axes[0].set_title("abnormality per level (dotted: events)")
    save_fig(fig, out_dir / "abnormality.png")
    written.append("abnormality.png")
    # animation
    fig, ax = plt.subplots(figsize=(5, 5))
    _draw_world(ax, m, Circle)
    dots = ax.scatter(res.pos[:, 0, 0], res.pos[:, 0, 1],
                      c=[colors(u % 10) for u in range(res.pos.shape[0])], s=25, zorder=5)
    title = ax.set_title("t = 0 s")
    frames = np.unique(np.linspace(0, res.t.size - 1, min(80, res.t.size)).astype(int))
    with atomic_path(out_dir / "animation.gif", suffix=".gif") as tmp:
        writer = _GifWriter(fps=10)
        with writer.saving(fig, str(tmp), dpi=70):
            for i in frames:
                dots.set_offsets(res.pos[:, i])
                title.set_text(f"t = {res.t[i]:.0f} s")
                writer.grab_frame()
    plt.close(fig)
    written.append("animation.gif")
    return written


def _draw_world(ax: Any, m: Any, circle: Any) -> None:
    for o in m.static_obstacles:
        ax.add_patch(circle(o.center, o.radius, color="0.2", alpha=0.7))
    for o in m.dynamic_obstacles:
        path = o.position(np.asarray([w[0] for w in o.waypoints]))
        ax.plot(path[:, 0], path[:, 1], ls=":", color="hotpink")
    ax.scatter(m.targets[:, 0], m.targets[:, 1], s=12, color="k", zorder=2)
    ax.scatter(*m.depot, marker="s", s=50, color="tab:green", zorder=3)
    ax.set_xlim(0, m.area[0])
    ax.set_ylim(0, m.area[1])
    ax.set_aspect("equal")


def _gif_writer_class() -> Any:
    from matplotlib.animation import PillowWriter

    class GifWriter(PillowWriter):
        """PillowWriter that names the format (the atomic temp file has no .gif suffix)."""

        def finish(self) -> None:
            frames = self._frames  # type: ignore[attr-defined]
            frames[0].save(self.outfile, format="GIF", save_all=True, append_images=frames[1:],
                                 duration=int(1000 / self.fps), loop=0)

    return GifWriter


def _GifWriter(fps: int) -> Any:  # noqa: N802 - reads like the class it builds
    return _gif_writer_class()(fps=fps)
