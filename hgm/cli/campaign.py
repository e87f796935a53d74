"""``hgm campaign SITE.nc -o DIR``: missions flown one after another, the model learning the site.

``hgm campaign SITE.nc --missions 30 [--model MODEL.nc] --lam L --seed S -o DIR``:
missions flown one after another in the site, each on its wind of the day, planned with
the current model, flown in the true site and logged as a real flight log (noisy GNSS
fixes and the commanded air velocity); the model's site level is refitted on the
campaign's logs (plus, with ``--demos``, the logs of the model's own demonstrations)
after each mission (never with ``--no-refit``: the prior-only arm). Without ``--model``
the campaign starts from the prior site level and plans by GA-RF on its predicted leg
times with expected free energy choosing among the results (there are no symbolic levels
to sample from). ``DIR/campaign.json`` holds per mission the flown and oracle completion
(s; the oracle: the campaign's plan search on the day's true leg times), the model's
predicted completion with its 5-95 % interval and the plan / fit seconds; it is written
after every mission, and a rerun with the same arguments resumes after the last
completed one (other arguments are refused). See :mod:`hgm.inference.bench.campaign`.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hgm.cli.common import MAX_OBSTACLES, MAX_TARGETS, MAX_UAVS, add_seed, int_range, number, weight
from hgm.errors import InputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from hgm.inference.bench.campaign_defaults import DEFAULT_LAMBDA, MAX_MISSIONS

    p = subparsers.add_parser("campaign", help="fly missions one after another, learning the site",
                              description=__doc__.splitlines()[0])
    p.add_argument("site", metavar="SITE.nc", help="the site (read by the simulator and the oracle only)")
    p.add_argument("-o", "--output", required=True, help="output directory (resumed when it holds "
                                                          "a campaign with the same arguments)")
    p.add_argument("--missions", type=int_range(1, MAX_MISSIONS), default=30,
                   help=f"missions, at most {MAX_MISSIONS} (default 30)")
    p.add_argument("--model", default=None, help="world model with a site level (hgm fit); "
                                                 "default: the prior, no model")
    p.add_argument("--demos", default=None, help="the model's demonstrations: their flight logs "
                                                 "join every refit (needs --model)")
    p.add_argument("--lam", "--lambda", dest="lam", type=weight, default=DEFAULT_LAMBDA,
                   help=f"information weight of expected free energy (default {DEFAULT_LAMBDA:g})")
    add_seed(p)
    p.add_argument("--targets", type=int_range(1, MAX_TARGETS), default=50,
                   help="targets per mission (default 50)")
    p.add_argument("--uavs", type=int_range(1, MAX_UAVS), default=5,
                   help="UAVs (default 5; with --model the planner maps it to the model's contexts)")
    p.add_argument("--obstacles", type=int_range(0, MAX_OBSTACLES), default=3,
                   help="static obstacles per mission (default 3)")
    g = p.add_argument_group("the refits of the site level (NUTS) and the plans")
    g.add_argument("--chains", type=int_range(1, 64), default=1, help="NUTS chains (default 1)")
    g.add_argument("--warmup", type=int_range(1, 100_000), default=150, help="NUTS warmup (default 150)")
    g.add_argument("--samples", type=int_range(1, 100_000), default=150,
                   help="NUTS samples per chain (default 150)")
    g.add_argument("--cells", type=int_range(2, 100), default=10,
                   help="site-level cells per axis without --model (default 10)")
    g.add_argument("--candidates", type=int_range(1, 1000), default=1,
                   help="GA-RF seeds of the starts of a plan without --model (default 1)")
    g.add_argument("--gnss-sigma", type=number(0.0, 1000.0), default=3.0, help="GNSS noise sd, m (default 3)")
    g.add_argument("--gnss-rate", type=number(1e-6, 1e6), default=1.0, help="GNSS fix rate, Hz (default 1)")
    g.add_argument("--no-refit", dest="refit", action="store_false",
                   help="never refit: every mission planned on mission 0's site level (the "
                        "prior-only arm a campaign's learning is measured against)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(run=run)


def _sha256(path: str) -> str:
    from hgm.fileio import check_input_file

    return hashlib.sha256(check_input_file(path, "input file").read_bytes()).hexdigest()


def _model(args: argparse.Namespace, truth: Any) -> tuple[Any, Any, int, dict[str, Any]]:
    """The model (or None), its demonstrations' logs and routes, its HSGP basis and the
    identity of both files for the resume check."""
    from hgm.inference.bench import site_bench

    if args.model is None:
        if args.demos is not None:
            raise InputError("--demos needs --model (the demonstrations the model was fitted on)")
        return None, ((), ()), 6, {}
    from hgm import load_model

    wm = load_model(args.model)
    site_bench.check_model(wm, truth.site, [], what=f"model {args.model}")
    ident: dict[str, Any] = {"model_sha256": _sha256(args.model)}
    extra: Any = ((), ())
    if args.demos is not None:
        from hgm.sim.demos import load_demos
        from hgm.site_demos import demos_logs, demos_tours

        ds = load_demos(args.demos)
        flown_in = ds.attrs.get("site_sha256")
        if flown_in and flown_in != truth.sha256:
            raise InputError(f"demonstrations {args.demos} were flown in another site, not in {args.site}")
        extra = (demos_logs(ds), demos_tours(ds))
        ident["demos_sha256"] = _sha256(args.demos)
    return wm, extra, site_bench.model_basis(args.model), ident


def run(args: argparse.Namespace) -> int:
    from hgm.fileio import check_distinct, check_output_dir
    from hgm.inference.bench.campaign import CampaignConfig, run_campaign
    from hgm.inference.bench.site_bench import load_truth

    out = check_output_dir(args.output, ("campaign.json",), True, dirs=("logs",))
    check_distinct({"site": args.site, "model": args.model, "demonstrations": args.demos},
                   [out / "campaign.json"])
    config = CampaignConfig(missions=args.missions, targets=args.targets, uavs=args.uavs,
                            obstacles=args.obstacles, lam=args.lam, seed=args.seed,
                            chains=args.chains, warmup=args.warmup, samples=args.samples,
                            cells=args.cells, candidates=args.candidates,
                            gnss_sigma=args.gnss_sigma, gnss_rate=args.gnss_rate, refit=args.refit)
    truth = load_truth(args.site)
    wm, extra, basis, ident = _model(args, truth)
    ident_json = {"campaign": asdict(config), "site_sha256": truth.sha256, **ident,
                  "paths": {"site": str(Path(args.site).resolve()), "model": args.model,
                            "demos": args.demos}}

    def say(rec: dict[str, Any]) -> None:
        if args.quiet:
            return
        f, o = rec["flown_completion"], rec["oracle_completion"]
        ratio = "-" if rec["ratio"] is None else f"{rec['ratio']:.3f}"
        sys.stderr.write(f"mission {rec['mission']}: flown {f if f is None else round(f, 1)} s, "
                         f"oracle {o if o is None else round(o, 1)} s (ratio {ratio}), predicted "
                         f"{rec['predicted_completion']:.1f} s [{rec['predicted_completion_p05']:.1f}, "
                         f"{rec['predicted_completion_p95']:.1f}]\n")

    state = run_campaign(truth, out, config, wm, ident_json, extra, basis, say)
    if not args.quiet:
        print(f"{len(state['missions'])} of {config.missions} missions in {out / 'campaign.json'}")
    return 0
