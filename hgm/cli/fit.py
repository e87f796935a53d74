"""``hgm fit``: learn the hierarchical world model from demonstrations (and, when the
demonstrations hold flight logs, the site level: the operating area's wind)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from hgm.cli.common import add_output, add_seed, int_range

#: The defaults of :class:`hgm.site_level.SiteFitConfig` the site options show (written out
#: so the CLI does not import the site level, and GTSAM, to print its help; a test checks them).
SITE_DEFAULTS = {"nx": 10, "ny": 10, "basis": 6, "chains": 4, "warmup": 500, "samples": 500}
#: Largest site grid side (cells) the option accepts.
MAX_CELLS = 100
#: HSGP basis functions per axis the option accepts, as ``hgm campaign``'s config (NUTS
#: factorises a matrix of basis^2 + 1 rows at every step: 12 per axis took 952 s).
BASIS_RANGE = (2, 64)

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
                    "InferenceData: az.summary, az.plot_trace and az.loo work on it as it is. "
                    "Demonstrations made with hgm demos --site hold flight logs: from them "
                    "hgm fit also fits the site level (a latent wind field, NUTS), stored in "
                    "the groups site_posterior and site_operators.")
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
    _add_site_options(p)
    add_seed(p)
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(run=run)


def _cells(text: str) -> tuple[int, int]:
    """argparse type: ``N`` (N x N cells) or ``NXxNY``, each side 1 to :data:`MAX_CELLS`."""
    parts = text.lower().split("x")
    side = int_range(1, MAX_CELLS)
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"expected N or NXxNY (e.g. 10 or 12x8), got {text!r}")
    nx = side(parts[0])
    return nx, side(parts[-1])


def _add_site_options(p: argparse.ArgumentParser) -> None:
    """--no-site and the site level's grid and NUTS settings (defaults of SiteFitConfig)."""
    g = p.add_argument_group("site level (demonstrations with flight logs only)")
    g.add_argument("--no-site", action="store_true",
                   help="do not fit the site level even when the demonstrations hold flight logs")
    d = SITE_DEFAULTS
    g.add_argument("--site-cells", type=_cells, default=(d["nx"], d["ny"]), metavar="N|NXxNY",
                   help=f"site grid cells over the mission area, N x N or NX x NY, each side at "
                        f"most {MAX_CELLS} (default {d['nx']}x{d['ny']})")
    g.add_argument("--site-basis", type=int_range(*BASIS_RANGE), default=d["basis"], metavar="M",
                   help=f"HSGP basis functions per axis of the wind field, {BASIS_RANGE[0]} to "
                        f"{BASIS_RANGE[1]} (default {d['basis']}; finer cells want more, e.g. 10 "
                        f"at 16x16)")
    g.add_argument("--site-chains", type=int_range(1, MAX_CHAINS), default=d["chains"],
                   help=f"NUTS chains of the wind field (default {d['chains']})")
    g.add_argument("--site-warmup", type=int_range(1, MAX_STEPS), default=d["warmup"],
                   help=f"NUTS warmup of the wind field (default {d['warmup']})")
    g.add_argument("--site-samples", type=int_range(1, MAX_STEPS), default=d["samples"],
                   help=f"NUTS draws per chain of the wind field (default {d['samples']})")
    g.add_argument("--site-workers", type=int_range(1, 64), default=1,
                   help="processes smoothing the flight logs (default 1)")


def _site_config(args: argparse.Namespace) -> Any:
    """The :class:`~hgm.site_level.SiteFitConfig` of the options (None with --no-site)."""
    if args.no_site:
        return None
    from hgm.site_level import SiteFitConfig

    nx, ny = args.site_cells
    return SiteFitConfig(nx=nx, ny=ny, basis=args.site_basis, chains=args.site_chains,
                         warmup=args.site_warmup, samples=args.site_samples, seed=args.seed)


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
    numpyro.set_host_device_count(max(args.chains, args.site_chains, os.cpu_count() or 1))
    from hgm.fit import FitConfig, fit_world_model
    from hgm.model_file import save_model
    from hgm.sim.demos import load_demos

    ds = load_demos(args.demos)
    config = FitConfig(samples=args.samples, chains=args.chains, warmup=args.warmup,
                       draws=args.draws, holdout=args.holdout)

    def say(msg: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"hgm fit: {msg}\n")

    result = fit_world_model(ds, config=config, seed=args.seed, progress=say,
                             site_config=_site_config(args), site_workers=args.site_workers)
    save_model(result, out)
    size = out.stat().st_size / 1e6
    info = result.info
    site = (f", site level {info['seconds_site']:.1f} s" if result.site is not None
            else ", no site level" if args.no_site else ", no site level (no flight logs)")
    print(f"wrote {out}: {info['n_missions']} demonstrations, {info['seconds_total']:.1f} s "
          f"(symbolize {info['seconds_symbolize']:.1f} s, NUTS {info['seconds_nuts']:.1f} s)"
          f"{site}, {size:.1f} MB")
    return 0
