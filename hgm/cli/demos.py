"""``hgm demos``: GA-RF expert demonstrations (mission, allocation, order, motion)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from hgm.cli.common import (
    MAX_OBSTACLES,
    MAX_TARGETS,
    MAX_UAVS,
    add_output,
    add_seed,
    add_workers,
    int_range,
    number,
)
from hgm.errors import InputError

#: Upper limits of the options (larger values only exhaust memory before any work).
MAX_MISSIONS = 10_000_000
MAX_CHUNK = 100_000


def add_parser(sub: Any) -> None:
    """Register ``hgm demos``."""
    p = sub.add_parser(
        "demos", help="generate GA-RF expert demonstrations (netCDF)",
        description="Generate one demonstration tau_m = {D_m, A_m, P_m, M_m} per random "
                    "mission: the GA-RF plan flown by the potential-field controller. "
                    "Written in chunks; --resume continues an interrupted run.")
    p.add_argument("--missions", type=int_range(1, MAX_MISSIONS), required=True,
                   help=f"number of missions M, at most {MAX_MISSIONS}")
    p.add_argument("--targets", type=int_range(1, MAX_TARGETS), default=50,
                   help=f"targets per mission N, at most {MAX_TARGETS} (default 50)")
    p.add_argument("--uavs", type=int_range(1, MAX_UAVS), default=5,
                   help=f"UAVs per mission Q, at most {MAX_UAVS} (default 5)")
    p.add_argument("--obstacles", type=int_range(0, MAX_OBSTACLES), default=3,
                   help=f"random static obstacles per mission K, at most {MAX_OBSTACLES} "
                        f"(default 3)")
    p.add_argument("--distribution", choices=("uniform", "clustered"), default="uniform",
                   help="target distribution (default uniform)")
    add_seed(p)
    add_output(p, help="output netCDF file (e.g. demos.nc)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run of the same output and options")
    p.add_argument("--chunk-size", type=int_range(1, MAX_CHUNK), default=50,
                   help=f"missions per written chunk, at most {MAX_CHUNK} (default 50)")
    add_workers(p)
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the missions as Ray tasks on the cluster at ADDRESS "
                        "(e.g. 'auto'; needs pip install 'hgm[ray]')")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_site_options(p)
    p.set_defaults(run=run)


def add_site_options(p: Any) -> None:
    """``--site`` and the options of a run in a site (the expert, the day, the logs)."""
    g = p.add_argument_group("flying in a site (flight logs)")
    g.add_argument("--site", metavar="SITE.nc", default=None,
                   help="fly the missions in this site's wind and store each UAV's flight log "
                        "(noisy GNSS fixes and commanded air velocity, never the wind)")
    g.add_argument("--expert", choices=("blind", "oracle"), default=None,
                   help="blind: GA-RF in still air (default, the paper's expert); oracle: "
                        "GA-RF on the true leg times through the site (benchmarks only)")
    g.add_argument("--gnss-sigma", type=number(0.0, 1000.0), default=None, metavar="M",
                   help="GNSS noise sd per component, 0 to 1000 m (default 3)")
    g.add_argument("--gnss-rate", type=number(1e-6, 1e6), default=None, metavar="HZ",
                   help="GNSS fix rate; must divide the recorded sample rate of 1 Hz "
                        "(default 1 Hz)")
    g.add_argument("--daily", action="store_true",
                   help="fly each mission in its own wind of the day (the site's daily variation)")


def site_options(args: argparse.Namespace) -> dict[str, Any]:
    """DemoConfig arguments of the site options; InputError for a site option without
    --site."""
    from hgm.sim.demos import DemoSite

    if args.site is None:
        given = [f"--{k.replace('_', '-')}" for k in ("expert", "gnss_sigma", "gnss_rate")
                 if getattr(args, k) is not None] + (["--daily"] if args.daily else [])
        if given:
            raise InputError(f"{given[0]} needs --site SITE.nc (a still-air run has no flight "
                             f"logs and no oracle)")
        return {}
    options = {k: getattr(args, k) for k in ("expert", "gnss_sigma", "gnss_rate")
               if getattr(args, k) is not None}  # the others: DemoConfig's defaults
    return {"site": DemoSite.load(args.site), "daily": bool(args.daily), **options}


def progress_bar(total: int, quiet: bool, desc: str) -> Any:
    """A tqdm bar on stderr, disabled with ``quiet`` or when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="mission", file=sys.stderr,
                disable=quiet or not sys.stderr.isatty(), dynamic_ncols=True)


def run(args: argparse.Namespace) -> int:
    """Generate the demonstrations and print a one-line summary."""
    from hgm.fileio import check_distinct, check_parent_dir
    from hgm.sim.demos import DemoConfig, generate_demos

    if args.uavs > args.targets:
        raise InputError(f"--uavs ({args.uavs}) must not exceed --targets ({args.targets})")
    check_parent_dir(args.output)
    check_distinct({"site": args.site}, {"output": args.output})
    config = DemoConfig(missions=args.missions, targets=args.targets, uavs=args.uavs,
                        seed=args.seed, obstacles=args.obstacles,
                        distribution=args.distribution, chunk_size=args.chunk_size,
                        **site_options(args))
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
