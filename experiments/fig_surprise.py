"""Paper Fig. 2: a new target, (a) surprise (abnormality spike), (b) corrected path.

The swarm flies its plan of a held-out 30-target mission; at t = 40 s a new target
appears. (a) per-level abnormality and the surprise absorbed at the event; (b) the
initial plan (dashed) and the flown, revised trajectories (eqs. 6 + 8; no expert
rerun). Prints the replanning time and the chosen UAV with the alternatives' scores.

    python experiments/fig_surprise.py [--paper]
"""

from __future__ import annotations

import argparse
import json
import sys

from _aif_common import figure_main, setup, size

from hgm.inference.control.simulator import simulate
from hgm.inference.figures import _plt, save_fig
from hgm.sim.mission import random_mission
from hgm.sim.plot import plot_plan
from hgm.sim.scenario import Event, Scenario


def main(argv: list[str] | None = None) -> int:
    return figure_main(argv, __file__, __doc__,
                       "Paper Fig. 2: a new target, surprise and corrected path", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    wm, _, work = setup(args)
    n, q = size(args, 30, 5)
    m = random_mission(900_600 + args.seed, n, q)
    res = simulate(Scenario(m, (Event(40.0, "new_target", position=(80.0, 930.0)),),
                            horizon=80.0 if args.quick else 900.0), wm)
    ev = res.events[0]
    print(f"new target -> UAV {ev['uav']} at position {ev['position_in_route']}; "
          f"surprise {ev['surprise']:.3f}; replanning {ev['replan_seconds'] * 1e3:.2f} ms")
    print(json.dumps(ev["eq6"]["alternatives"], indent=1)[:1500])
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
    ax = axes[0]
    for key in ("mission", "route", "motion"):
        ax.plot(res.t, res.abnormality[key], label=f"A_{key}")
    ax.bar(res.t, res.surprise * 5, width=2.0, color="red", label="surprise x 5")
    ax.axvline(40.0, ls=":", color="0.4")
    ax.set_xlabel("t (s)")
    ax.legend()
    ax.set_title("(a) surprise at the new target")
    ax = axes[1]
    plot_plan(m, res.routes_initial, ax=ax, title="(b) initial plan (dashed), flown (solid)")
    for u in range(m.uavs):
        ax.plot(res.pos[u, :, 0], res.pos[u, :, 1], lw=1.2)
    ax.scatter(*ev["position"], marker="*", s=250, color="red", zorder=5, label="new target")
    save_fig(fig, work / "fig_surprise.png")
    print(f"wrote {work / 'fig_surprise.png'}")


if __name__ == "__main__":
    sys.exit(main())
