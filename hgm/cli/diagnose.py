"""``hgm diagnose``: convergence table, plots and held-out scores of a model file."""

from __future__ import annotations

import argparse
from typing import Any

from hgm.cli.common import add_seed


def add_parser(sub: Any) -> None:
    """Register ``hgm diagnose``."""
    p = sub.add_parser(
        "diagnose", help="diagnose a fitted world model (r_hat/ESS, plots, held-out score, top words)",
        description="Write r_hat and ESS of every hyperparameter (diagnostics.csv), trace and "
                    "posterior plots, heatmaps of the transition operators and the held-out "
                    "log predictive of route and motion words against a uniform model and "
                    "the counts-only plug-in, and the most frequent words of every "
                    "dictionary (summary.json) into a directory.")
    p.add_argument("model", help="model file written by hgm fit")
    p.add_argument("-o", "--output", required=True, help="output directory (created)")
    p.add_argument("--force", action="store_true", help="write into an existing directory")
    p.add_argument("--site", metavar="SITE.nc", default=None,
                   help="a site file whose true wind is drawn beside the learned wind map "
                        "(site_wind.png; display only; the model needs a site level)")
    add_seed(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the diagnostics and print the table and held-out scores."""
    from hgm.fileio import check_distinct, check_output_dir, new_output_dir

    out = check_output_dir(args.output, None, args.force)
    from hgm.diagnose import diagnose, format_summary, output_names
    from hgm.model_file import load_model

    names = output_names()
    check_output_dir(out, names, force=True)  # with --force: no output name is a directory
    check_distinct({"model": args.model}, [out / name for name in names])
    model = load_model(args.model)  # validate the whole model before creating anything
    if args.site is not None:
        from hgm.errors import InputError
        from hgm.sim.site import load_site

        if getattr(model, "site", None) is None:
            raise InputError(f"--site: model file {args.model} has no site level (fit it from "
                             f"demonstrations with flight logs)")
        load_site(args.site)  # a bad site file is refused before anything is written
    # built beside DIR and swapped in whole: DIR never mixes two models' outputs
    with new_output_dir(out, owned=[*names, "operator_*.png"]) as stage:
        summary = diagnose(args.model, stage, seed=args.seed, site_truth=args.site)
    print(format_summary(summary))
    site = ", site_wind.png" if "site" in summary else ""
    print(f"wrote {out}/diagnostics.csv, summary.json, trace.png, posterior.png, "
          f"operator_*.png{site}")
    return 0
