"""The planners on held-out missions: active inference against GA-RF, Q-learning, OR-Tools.

The same benchmark as ``hgm bench`` (:func:`hgm.inference.bench.bench.run_bench`: the
ablations, the new-target trial, optionally the public min-max mTSP set), run in one
process so that every ratio (``time_ratio_vs_ga-rf``, ``time_ratio_vs_ortools``, the
paired learned / uniform ratios) is against a baseline measured in the same run. Its
markdown tables become the result page (``bench_aif``, or ``bench_aif_mtsplib`` with
``--mtsplib``).

    python experiments/bench_aif.py --model model5000.nc --demos demos5000.nc \\
        --sizes 50 40 --seeds 20 --ortools-seconds 10
    python experiments/bench_aif.py --model model5000.nc --demos demos5000.nc \\
        --sizes 50 --seeds 1 --no-replan --mtsplib hgm/data/mtsplib
"""

from __future__ import annotations

import argparse
import sys

from _results import parse, record

from hgm.errors import InputError


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    p.add_argument("--demos", required=True, help="demonstrations (train the Q-learning baseline)")
    p.add_argument("--sizes", type=int, nargs="+", default=[40, 50])
    p.add_argument("--seeds", type=int, default=20, help="held-out missions per size")
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--ortools-seconds", type=float, default=10.0, help="0 skips OR-Tools")
    p.add_argument("--no-ablations", action="store_true")
    p.add_argument("--no-replan", action="store_true", help="skip the new-target trial")
    p.add_argument("--budget-starts", type=int, default=2)
    p.add_argument("--mtsplib", default=None, help="directory of the public MTSP instances")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 mission of 10 targets, 3 UAVs, OR-Tools 0.5 s")
    args = parse(p, argv)
    if args.quick:
        args.sizes, args.seeds, args.uavs, args.ortools_seconds = [10], 1, 3, 0.5
    return record(args, argv, __file__, "Planners on held-out missions: active inference, GA-RF, "
                  "Q-learning, OR-Tools", run, fence=False,
                  name="bench_aif_mtsplib" if args.mtsplib else None)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print its markdown tables (exit code)."""
    from hgm import load_model
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.bench.bench import BenchConfig, markdown, mtsplib_missions, run_bench
    from hgm.sim.baselines import ortools_mtsp

    try:
        if args.ortools_seconds > 0 and not ortools_mtsp.available():
            raise InputError("OR-Tools is not installed (pip install -e '.[bench]'); "
                             "or pass --ortools-seconds 0")
        config = BenchConfig(sizes=tuple(args.sizes), seeds=args.seeds, uavs=args.uavs,
                             ortools_seconds=args.ortools_seconds, ablations=not args.no_ablations,
                             replan=not args.no_replan, budget_starts=args.budget_starts,
                             seed=args.seed)
        mtsplib = mtsplib_missions(args.mtsplib) if args.mtsplib else None
        wm = load_model(args.model)
        demos = ql.demos_from_file(args.demos)
    except InputError as err:
        print(f"bench_aif: {err}", file=sys.stderr)
        return 2
    _, summary = run_bench(wm, demos, config, mtsplib=mtsplib,
                           progress=lambda msg: print(msg, file=sys.stderr))
    print(markdown(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
