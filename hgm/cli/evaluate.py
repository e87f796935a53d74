"""``hgm evaluate MISSION.json PLAN.json``: the metrics of any plan, as JSON on stdout.

The plan is a JSON object with ``routes`` (one list of 0-based target indices per
UAV, every target exactly once), from any solver; other keys are ignored. The
metrics are recomputed by :func:`hgm.sim.metrics.plan_metrics` (straight legs at
``v_max``), whatever the plan file claims.
"""

from __future__ import annotations

import argparse
import sys

from hgm.errors import InputError
from hgm.fileio import dumps_json, read_json
from hgm.sim.metrics import plan_metrics
from hgm.sim.mission import load_mission


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("evaluate", help="recompute the metrics of a plan",
                              description=__doc__.splitlines()[0])
    p.add_argument("mission", help="mission JSON file")
    p.add_argument("plan", help="plan JSON file ({'routes': [[target index, ...], ...]})")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    plan = read_json(args.plan, "plan file")
    if not isinstance(plan, dict) or "routes" not in plan:
        raise InputError(f"plan file {args.plan} must be a JSON object with a 'routes' list")
    metrics = plan_metrics(mission, plan["routes"])
    sys.stdout.write(dumps_json(metrics) + "\n")
    return 0
