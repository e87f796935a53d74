"""Paper Fig. 4: trajectories, active inference vs the modified Q-learning baseline,
(a) 40 towns and (b) 50 towns (held-out missions; plans flown with the motion layer).

    python experiments/fig_trajectories_ql.py [--paper]
"""

from __future__ import annotations

import argparse
import sys

from _aif_common import QUICK_SIZE, figure_main, setup

from hgm.inference.baselines import qlearning as ql
from hgm.inference.figures import _plt, save_fig
from hgm.inference.planning.planner import plan
from hgm.sim.metrics import plan_metrics
from hgm.sim.mission import random_mission
from hgm.sim.motion import fly
from hgm.sim.plot import plot_plan


def main(argv: list[str] | None = None) -> int:
    return figure_main(argv, __file__, __doc__,
                       "Paper Fig. 4: trajectories, active inference vs Q-learning", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    wm, demos, work = setup(args)
    qlc = ql.QLConfig(seed=args.seed, episodes=2) if args.quick else ql.QLConfig(seed=args.seed)
    table = ql.train(wm, ql.demos_from_file(demos), qlc)
    uavs = QUICK_SIZE[1] if args.quick else 5
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 11))
    for col, n in enumerate((8, 10) if args.quick else (40, 50)):
        m = random_mission(900_700 + n + args.seed, n, uavs)
        for row, (name, routes) in enumerate((("active inference", plan(m, wm).routes),
                                              ("Q-learning", ql.plan(m, wm, table)))):
            pm = plan_metrics(m, routes)
            plot_plan(m, routes, flight=fly(m, routes), ax=axes[row, col],
                      title=f"{name}, {n} towns: {pm['completion_time']:.0f} s, "
                            f"{pm['total_distance']:.0f} m")
            print(f"N={n} {name}: completion {pm['completion_time']:.1f} s, "
                  f"distance {pm['total_distance']:.0f} m")
    save_fig(fig, work / "fig_trajectories_ql.png")
    print(f"wrote {work / 'fig_trajectories_ql.png'}")


if __name__ == "__main__":
    sys.exit(main())
