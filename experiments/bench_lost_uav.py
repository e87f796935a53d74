"""A lost UAV's targets handed out by eqs. 6 + 8: farthest first vs route order.

On held-out missions the GA-RF plan loses one UAV at t = 0 (UAV 0, then UAV 2); its
targets are handed out one by one by :func:`hgm.inference.control.simulator.hand_out`, once in
each order, in the same process. Prints the paired completion-time ratio (farthest
first / route order, median with its 95 % bootstrap interval and the shares of
missions better / worse) and both orders against re-solving the mission with GA-RF on
the remaining UAVs (what a hand-out by insertion cannot reach: it does not rebalance
the other tours).

    python experiments/bench_lost_uav.py --model model5000.nc [--missions 30]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

# experiments/ on the path also when a test loads this file by its path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse, record  # noqa: E402

from hgm.errors import InputError  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    p.add_argument("--missions", type=int, default=30)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 mission of 10 targets, 3 UAVs")
    a = parse(p, argv)
    if a.quick:
        a.missions, a.targets, a.uavs = 1, 10, 3
    return record(a, argv, __file__, "A lost UAV's targets handed out: farthest first vs route order",
                  run)


def run(a: argparse.Namespace) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        if a.missions < 1 or a.uavs < 3 or a.targets < a.uavs:
            raise InputError("need --missions >= 1, --uavs >= 3 and --targets >= --uavs")
        from hgm import load_model
        from hgm.inference.bench.bench import HELDOUT_SEED, bootstrap_median
        from hgm.inference.control.simulator import hand_out
        from hgm.inference.planning.planner import tables_for
        from hgm.inference.planning.scoring import Weights
        from hgm.sim.expert.garf import GARFConfig, solve
        from hgm.sim.metrics import plan_metrics
        from hgm.sim.mission import random_mission

        wm = load_model(a.model)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    w = Weights()
    tabs = tables_for(wm, w.eps)
    paired, vs = [], {"farthest": [], "route": []}
    for s in range(a.missions):
        m = random_mission(HELDOUT_SEED + 60_000 + s, a.targets, a.uavs)
        routes = solve(m, GARFConfig.demo_default(), seed=0).routes
        fewer = m.replace(uavs=a.uavs - 1)
        resolve = plan_metrics(fewer, solve(fewer, GARFConfig.demo_default(), seed=0).routes)
        g = wm.geometry(m)
        for lost in (0, 2):
            t = {}
            for order in ("farthest", "route"):
                r = [list(x) for x in routes]
                cities, r[lost] = r[lost], []
                avail = np.ones(a.uavs, bool)
                avail[lost] = False
                hand_out(wm, g, m, r, [0] * a.uavs, cities, avail,
                         np.repeat(m.depot[None], a.uavs, 0), tabs, w, order=order)
                t[order] = plan_metrics(m, r)["completion_time"]
                vs[order].append(t[order] / resolve["completion_time"])
            paired.append(t["farthest"] / t["route"])
    x = np.asarray(paired)
    med, lo, hi = bootstrap_median(x)
    print(f"completion farthest first / route order: median {med:.4f} [{lo:.4f}, {hi:.4f}] over "
          f"{x.size} losses; better on {np.mean(x < 1 - 1e-9):.0%}, worse on {np.mean(x > 1 + 1e-9):.0%}")
    for order, v in vs.items():
        med, lo, hi = bootstrap_median(np.asarray(v))
        print(f"{order}: completion / GA-RF re-solve on {a.uavs - 1} UAVs: median {med:.3f} "
              f"[{lo:.3f}, {hi:.3f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
