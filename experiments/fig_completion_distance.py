"""Paper Fig. 5: completion time and covered distance, active inference vs GA-RF and
Q-learning (medians with 95 % intervals over held-out missions at 40 and 50 towns).

A small version of ``hgm bench`` (no OR-Tools, no ablations): ``--seeds`` missions per size.

    python experiments/fig_completion_distance.py [--seeds 10] [--paper]
"""

from __future__ import annotations

import argparse
import sys

from _aif_common import QUICK_SIZE, add_args, setup
from _results import record

from hgm.inference.baselines import qlearning as ql
from hgm.inference.bench.bench import BenchConfig, markdown, run_bench
from hgm.inference.figures import bar_chart


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_args(p)
    p.add_argument("--seeds", type=int, default=8)
    return record(p.parse_args(argv), argv, __file__,
                  "Paper Fig. 5: completion time and distance, AIF vs GA-RF and Q-learning", run,
                  fence=False)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    wm, demos, work = setup(args)
    if args.quick:
        cfg = BenchConfig(sizes=(QUICK_SIZE[0],), seeds=1, uavs=QUICK_SIZE[1], ortools_seconds=0.0,
                          ablations=False, replan=False, ql_episodes=2, seed=args.seed)
    else:
        cfg = BenchConfig(seeds=20 if args.paper else args.seeds, ortools_seconds=0.0,
                          ablations=False, replan=False, seed=args.seed)
    _, summary = run_bench(wm, ql.demos_from_file(demos), cfg, progress=print)
    print(markdown(summary))
    for metric, label in (("completion_time", "completion time (s)"),
                          ("total_distance", "total distance (m)")):
        table = {g: {p: tab[p][metric] for p in tab if not p.startswith("_")}
                 for g, tab in summary.items()}
        bar_chart(table, metric, work / f"fig_{metric}.png", label)
    print(f"wrote {work}/fig_completion_time.png, fig_total_distance.png")


if __name__ == "__main__":
    sys.exit(main())
