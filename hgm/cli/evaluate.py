"""``hgm evaluate MISSION.json PLAN.json``: the metrics of any plan, as JSON on stdout.

The plan is a JSON object with ``routes`` (one list of 0-based target indices per
UAV, every target exactly once), from any solver; other keys are ignored. The
metrics are recomputed by :func:`hgm.sim.metrics.plan_metrics` (straight legs at
``v_max``), whatever the plan file claims. ``--model MODEL`` adds ``predicted``: the
tour and completion times the model's site level predicts (mean, 5 % and 95 %
quantiles; :mod:`hgm.tour_prediction`); ``--site SITE`` adds ``flown``: the tour and
completion times of the plan flown in that site's wind (:mod:`hgm.sim.flown`, gusts
seeded by ``--seed``).
"""

from __future__ import annotations

import argparse
import sys

from hgm.cli.common import MAX_SEED, int_range
from hgm.errors import InputError
from hgm.fileio import dumps_json, read_json
from hgm.sim.metrics import check_routes, plan_metrics
from hgm.sim.mission import load_mission


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("evaluate", help="recompute the metrics of a plan",
                              description=__doc__.splitlines()[0])
    p.add_argument("mission", help="mission JSON file")
    p.add_argument("plan", help="plan JSON file ({'routes': [[target index, ...], ...]})")
    p.add_argument("--model", help="model file with a site level (hgm fit on demonstrations "
                                   "made with hgm demos --site): adds the predicted tour times")
    p.add_argument("--site", help="site netCDF file (hgm site make): adds the tour times of the "
                                  "plan flown in its wind")
    p.add_argument("--seed", type=int_range(0, MAX_SEED), default=0,
                   help="seed of the flight's gusts with --site (default 0)")
    p.set_defaults(run=run)


def _site_level(path: str) -> object:
    from hgm.model_file import load_model

    site = load_model(path).site
    if site is None:
        raise InputError(f"model {path} has no site level (fit it from demonstrations made with "
                         f"hgm demos --site)")
    return site


def run(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    plan = read_json(args.plan, "plan file")
    if not isinstance(plan, dict) or "routes" not in plan:
        raise InputError(f"plan file {args.plan} must be a JSON object with a 'routes' list")
    routes = check_routes(mission, plan["routes"])
    metrics = plan_metrics(mission, routes)
    site = None
    if args.site is not None:  # every input is checked before anything is flown or printed
        from hgm.sim.site import check_covers, load_site

        site = load_site(args.site)
        check_covers(site, mission.area)
    if args.model is not None:
        from hgm.tour_prediction import predicted_tours

        metrics["predicted"] = predicted_tours(_site_level(args.model), mission, routes)
    if site is not None:
        from hgm.sim.flown import flown_tours

        metrics["flown"] = flown_tours(mission, routes, site, args.seed)
    sys.stdout.write(dumps_json(metrics) + "\n")
    return 0
