"""``hgm fit``: learn the hierarchical world model from demonstrations."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from hgm.cli.common import add_output, add_seed, int_range

#: Upper limits of the options (larger values only exhaust memory or time).
MAX_SAMPLES = 10_000
MAX_CHAINS = 64
MAX_STEPS = 100_000


def add_parser(sub: Any) -> None:
    """Register ``hgm fit``."""
    p = sub.add_parser(
        "fit", help="fit the hierarchical world model (netCDF InferenceData)",
        description="Symbolize the demonstrations (mission, route and motion words), count "
                    "the transition operators, fit the concentration hyperprior with NUTS and "
                    "keep S posterior samples of every operator row. The file is an arviz "
                    "InferenceData: az.summary, az.plot_trace and az.loo work on it as it is.")
    p.add_argument("demos", help="demonstrations file written by hgm demos")
    add_output(p, help="output model file (e.g. model.nc)")
    p.add_argument("--samples", type=int_range(1, MAX_SAMPLES), default=200,
                   help=f"posterior samples S kept of every operator, at most {MAX_SAMPLES} "
                        f"(default 200)")
    p.add_argument("--chains", type=int_range(1, MAX_CHAINS), default=4,
                   help=f"NUTS chains, at most {MAX_CHAINS} (default 4)")
    p.add_argument("--warmup", type=int_range(1, MAX_STEPS), default=400,
                   help=f"NUTS warmup, at most {MAX_STEPS} (default 400)")
    p.add_argument("--draws", type=int_range(1, MAX_STEPS), default=400,
                   help=f"NUTS draws per chain, at most {MAX_STEPS} (default 400)")
    p.add_argument("--holdout", type=float, default=0.2,
                   help="fraction of missions kept apart for hgm diagnose's held-out score "
                        "(default 0.2; the model is fitted on all)")
    add_seed(p)
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Fit and write the model file; print a one-line summary."""
    from hgm.errors import InputError
    from hgm.fileio import check_distinct, check_writable

    check_distinct({"demonstrations": args.demos}, {"output": args.output})
    out = check_writable(args.output, args.force)
    if not (0.0 <= args.holdout < 1.0):
        raise InputError(f"--holdout must be in [0, 1), got {args.holdout}")
    import numpyro

    # before any JAX computation: one host device per chain, so chains run in parallel
    # threads (measured faster than vectorised chains even on 2 cores)
    numpyro.set_host_device_count(max(args.chains, os.cpu_count() or 1))
    from hgm.fit import FitConfig, fit_world_model
    from hgm.model_file import save_model
    from hgm.sim.demos import load_demos

    ds = load_demos(args.demos)
    config = FitConfig(samples=args.samples, chains=args.chains, warmup=args.warmup,
                       draws=args.draws, holdout=args.holdout)

    def say(msg: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"hgm fit: {msg}\n")

    result = fit_world_model(ds, config=config, seed=args.seed, progress=say)
    save_model(result, out)
    size = out.stat().st_size / 1e6
    info = result.info
    print(f"wrote {out}: {info['n_missions']} demonstrations, {info['seconds_total']:.1f} s "
          f"(symbolize {info['seconds_symbolize']:.1f} s, NUTS {info['seconds_nuts']:.1f} s), "
          f"{size:.1f} MB")
    return 0
