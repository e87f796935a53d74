"""``hgm demos``: GA-RF expert demonstrations (mission, allocation, order, motion)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from hgm.cli.common import add_output, add_seed, non_negative_int, positive_int
from hgm.errors import InputError


def add_parser(sub: Any) -> None:
    """Register ``hgm demos``."""
    p = sub.add_parser(
        "demos", help="generate GA-RF expert demonstrations (netCDF)",
        description="Generate one demonstration tau_m = {D_m, A_m, P_m, M_m} per random "
                    "mission: the GA-RF plan flown by the potential-field controller. "
                    "Written in chunks; --resume continues an interrupted run.")
    p.add_argument("--missions", type=positive_int, required=True, help="number of missions M")
    p.add_argument("--targets", type=positive_int, default=50, help="targets per mission N (default 50)")
    p.add_argument("--uavs", type=positive_int, default=5, help="UAVs per mission Q (default 5)")
    p.add_argument("--obstacles", type=non_negative_int, default=3,
                   help="random static obstacles per mission K (default 3)")
    p.add_argument("--distribution", choices=("uniform", "clustered"), default="uniform",
                   help="target distribution (default uniform)")
    add_seed(p)
    add_output(p, help="output netCDF file (e.g. demos.nc)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run of the same output and options")
    p.add_argument("--chunk-size", type=positive_int, default=50,
                   help="missions per written chunk (default 50)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: all cores)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the missions as Ray tasks on the cluster at ADDRESS "
                        "(e.g. 'auto'; needs pip install 'hgm[ray]')")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def progress_bar(total: int, quiet: bool, desc: str) -> Any:
    """A tqdm bar on stderr, disabled with ``quiet`` or when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="mission", file=sys.stderr,
                disable=quiet or not sys.stderr.isatty(), dynamic_ncols=True)


def run(args: argparse.Namespace) -> int:
    """Generate the demonstrations and print a one-line summary."""
    from hgm.sim.demos import DemoConfig, generate_demos

    if args.uavs > args.targets:
        raise InputError(f"--uavs ({args.uavs}) must not exceed --targets ({args.targets})")
    if args.seed < 0:
        raise InputError(f"--seed must be non-negative, got {args.seed}")
    config = DemoConfig(missions=args.missions, targets=args.targets, uavs=args.uavs,
                        seed=args.seed, obstacles=args.obstacles,
                        distribution=args.distribution, chunk_size=args.chunk_size)
    bar = progress_bar(args.missions, args.quiet, "demos")

    def callback(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        summary = generate_demos(args.output, config, workers=args.workers, resume=args.resume,
                                 force=args.force, ray_address=args.ray, callback=callback)
    finally:
        bar.close()
    rate = summary.generated / summary.seconds if summary.seconds > 0 else float("inf")
    resumed = f", {summary.resumed_chunks} chunks resumed" if summary.resumed_chunks else ""
    print(f"wrote {summary.path}: {summary.missions} demonstrations "
          f"({summary.generated} generated in {summary.seconds:.1f} s, "
          f"{rate:.2f} missions/s{resumed})")
    return 0
