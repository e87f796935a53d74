"""Planner speed and quality: full plan time after warm-up and a new target's absorption
time (eqs. 6 + 8), each against GA-RF measured in the same process.

    python experiments/bench_planner.py --model model.nc [--missions 10] [--targets 50]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _results import parse, record

from hgm import load_model
from hgm.inference.bench.bench import replan_trial
from hgm.inference.planning.planner import PlannerConfig, plan
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.metrics import plan_metrics
from hgm.sim.mission import random_mission


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True)
    p.add_argument("--missions", type=int, default=10)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--generations", type=int, default=None,
                   help="refinement rounds (default: PlannerConfig's)")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 mission of 10 targets, 3 UAVs, 1 refinement round")
    return record(parse(p, argv), argv, __file__,
                  "Planner speed and quality against GA-RF in the same process", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    if args.quick:
        args.missions, args.targets, args.uavs, args.generations = 1, 10, 3, 1
    wm = load_model(args.model)
    cfg = PlannerConfig() if args.generations is None else PlannerConfig(generations=args.generations)
    plan(random_mission(1, args.targets, args.uavs), wm, cfg)  # warm-up
    rows = []
    for s in range(args.missions):
        m = random_mission(900_800 + s, args.targets, args.uavs)
        t0 = time.perf_counter()
        c0 = time.process_time()
        pl = plan(m, wm, cfg)
        t_aif = time.perf_counter() - t0
        cpu = time.process_time() - c0
        g = solve(m, GARFConfig(), seed=0)
        ct = plan_metrics(m, pl.routes)["completion_time"]
        ct_g = plan_metrics(m, g.routes)["completion_time"]
        rep = replan_trial(m, wm, pl.routes, s)
        rows.append((t_aif, g.seconds, ct / ct_g, rep["absorb_seconds"], rep["ratio"], cpu,
                     rep["absorb_cpu_seconds"]))
        print(f"mission {s}: plan {t_aif * 1e3:.1f} ms wall, {cpu * 1e3:.1f} ms CPU "
              f"(GA-RF {g.seconds:.2f} s), completion "
              f"ratio {ct / ct_g:.4f}; new target {rep['absorb_seconds'] * 1e3:.2f} ms, "
              f"ratio to GA-RF re-solve {rep['ratio']:.4f}")
    a = np.asarray(rows)
    print(f"median plan time {np.median(a[:, 0]) * 1e3:.1f} ms wall, "
          f"{np.median(a[:, 5]) * 1e3:.1f} ms CPU; GA-RF {np.median(a[:, 1]):.2f} s "
          f"(speed-up x{np.median(a[:, 1] / a[:, 0]):.0f}); completion ratio aif/GA-RF median "
          f"{np.median(a[:, 2]):.4f}; absorb {np.median(a[:, 3]) * 1e3:.2f} ms wall, "
          f"{np.median(a[:, 6]) * 1e3:.2f} ms CPU; "
          f"ratio to re-solve median {np.median(a[:, 4]):.4f}")


if __name__ == "__main__":
    sys.exit(main())
