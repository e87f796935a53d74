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
    p.add_argument("--held-out-logs", metavar="DEMOS.nc", default=None,
                   help="demonstrations with flight logs not used in the fit: their leg "
                        "durations against the site level's predictive (site_legs.png and "
                        "the coverage of its 90 %% intervals in summary.json)")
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
    inputs = {"model": args.model, "site": args.site, "held-out logs": args.held_out_logs}
    check_distinct({k: v for k, v in inputs.items() if v is not None}, [out / n for n in names])
    model = load_model(args.model)  # validate the whole model before creating anything
    logs = _site_inputs(args, model)
    site: dict[str, Any] = {}  # only the site options given (the plain call is unchanged)
    if args.site is not None:
        site["site_truth"] = args.site
    if logs:
        site["held_out_logs"] = logs
    # built beside DIR and swapped in whole: DIR never mixes two models' outputs
    with new_output_dir(out, owned=[*names, "operator_*.png"]) as stage:
        summary = diagnose(args.model, stage, seed=args.seed, **site)
    print(format_summary(summary))
    extra = (", site_wind.png" if "site" in summary else "") + (", site_legs.png" if logs else "")
    print(f"wrote {out}/diagnostics.csv, summary.json, trace.png, posterior.png, "
          f"operator_*.png{extra}")
    return 0


def _site_inputs(args: argparse.Namespace, model: Any) -> list[Any] | None:
    """Check ``--site`` and ``--held-out-logs`` before anything is written (one-line
    InputError); return the held-out flight logs (None without the option)."""
    from hgm.errors import InputError

    if args.site is None and args.held_out_logs is None:
        return None
    if getattr(model, "site", None) is None:
        flag = "--site" if args.site is not None else "--held-out-logs"
        raise InputError(f"{flag}: model file {args.model} has no site level (fit it from "
                         f"demonstrations with flight logs)")
    if args.site is not None:
        from hgm.sim.site import load_site

        load_site(args.site)
    if args.held_out_logs is None:
        return None
    from hgm.flight_log import FlightLog
    from hgm.sim.demos import iter_flight_logs, load_demos

    logs = [FlightLog(a.t, a.gnss, a.air, a.gnss_sigma, a.airspeed)
            for a in iter_flight_logs(load_demos(args.held_out_logs))]
    if not logs:
        raise InputError(f"--held-out-logs: {args.held_out_logs} holds no flight logs "
                         f"(made without --site)")
    return logs
