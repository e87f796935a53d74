"""Paper Fig. 1: hierarchical behaviour, (a) division and routing, (b) motion words.

(a) the active-inference plan of a held-out 50-target mission (eq. 5 division, eq. 7
orders) with each UAV's tour; (b) the same mission flown online with two obstacles
in the way: the trajectory coloured by the motion word in force (eq. 9; magenta:
repulsive words). Prints per-level abnormality and timing.

    python experiments/fig_hierarchical.py              # default size (minutes)
    python experiments/fig_hierarchical.py --paper      # M = 5000 demonstrations
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from _aif_common import figure_main, setup, size

from hgm.inference.control.simulator import simulate
from hgm.inference.figures import _plt, save_fig
from hgm.inference.planning.planner import plan
from hgm.sim.mission import random_mission
from hgm.sim.plot import plot_plan
from hgm.sim.scenario import Event, Scenario


def main(argv: list[str] | None = None) -> int:
    return figure_main(argv, __file__, __doc__,
                       "Paper Fig. 1: hierarchical behaviour (division, routing, motion words)", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    wm, _, work = setup(args)
    n, q = size(args, 50, 5)
    m = random_mission(900_500 + args.seed, n, q, n_static_obstacles=2)
    pl = plan(m, wm)
    print("scores:", {k: round(v["abnormality"], 2) for k, v in pl.scores.items()})
    print("timing (ms):", {k: round(v * 1e3, 1) for k, v in pl.timing.items()})
    spot = next(((x, y) for x in (700.0, 300.0, 650.0, 350.0) for y in (300.0, 700.0, 650.0)
                 if _clear(m, (x, y), 30.0)), None)
    ev = (Event(5.0, "obstacle", position=spot, radius=30.0),) if spot else ()
    res = simulate(Scenario(m, ev, horizon=60.0 if args.quick else 900.0), wm)
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    plot_plan(m, pl.routes, ax=axes[0], title="(a) division (eq. 5) and routing (eq. 7)")
    ax = axes[1]
    plot_plan(res.mission, [[] for _ in range(m.uavs)], ax=ax,
              title="(b) motion words (eq. 9): magenta = repulsive")
    for u in range(m.uavs):
        pos = res.pos[u]
        ax.plot(pos[:, 0], pos[:, 1], lw=1)
        rep = res.repulsive[u]
        ax.scatter(pos[rep, 0], pos[rep, 1], s=5, color="magenta", zorder=4)
    save_fig(fig, work / "fig_hierarchical.png")
    print(f"repulsive fraction of airborne samples: {res.repulsive[res.airborne].mean():.3f}")
    print(f"wrote {work / 'fig_hierarchical.png'}")


def _clear(m, c, r):  # noqa: ANN001, ANN202
    return bool(np.min(np.linalg.norm(m.targets - np.asarray(c), axis=1)) > r + m.d0
                and np.linalg.norm(m.depot - np.asarray(c)) > r)


if __name__ == "__main__":
    sys.exit(main())
