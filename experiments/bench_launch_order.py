"""Flown completion time: longest planned tour first vs UAV-index take-off order.

GA-RF plans of held-out missions are flown with the potential-field motion layer
(:func:`hgm.sim.motion.fly`) twice in the same process, once per
``MotionConfig.launch_order``; prints the median per-mission ratio of the flown
completion times (longest first / index order) with its 95 % bootstrap interval.

    python experiments/bench_launch_order.py [--missions 20] [--targets 50] [--uavs 5]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from _results import parse, record

from hgm.inference.bench.bench import bootstrap_median
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.mission import random_mission
from hgm.sim.motion import MotionConfig, fly


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=20)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--quick", action="store_true", help="smoke run: 2 missions of 10 targets, 3 UAVs")
    return record(parse(p, argv), argv, __file__,
                  "Take-off order: longest planned tour first vs UAV index", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    garf = GARFConfig.demo_default()
    if args.quick:
        args.missions, args.targets, args.uavs = 2, 10, 3
        garf = GARFConfig(generations=5, population=8, offspring=8)
    ratios = []
    for s in range(args.missions):
        m = random_mission(900_900 + s, args.targets, args.uavs, n_static_obstacles=3)
        routes = solve(m, garf, seed=0).routes
        t = {}
        for rule in ("longest_first", "index"):
            f = fly(m, routes, MotionConfig(launch_order=rule))
            t[rule] = float(np.nanmax(f.done))
        ratios.append(t["longest_first"] / t["index"])
        print(f"mission {s}: flown completion {t['index']:.1f} s (index order) -> "
              f"{t['longest_first']:.1f} s (longest first), ratio {ratios[-1]:.4f}")
    med, lo, hi = bootstrap_median(np.asarray(ratios))
    print(f"flown completion longest-first / index order: median {med:.4f} [{lo:.4f}, {hi:.4f}] "
          f"over {len(ratios)} missions; shorter on {np.mean(np.asarray(ratios) < 1 - 1e-9):.0%}")


if __name__ == "__main__":
    sys.exit(main())
