"""``hgm expert MISSION.json -o PLAN.json``: the GA-RF expert plan of one mission.

The plan file holds ``routes`` (one list of 0-based target indices per UAV), the
metrics of :func:`hgm.sim.metrics.plan_metrics` (``total_distance``,
``completion_time``, ``min_separation``, ...) and the solver's record (``solver``,
``seed``, ``generations``, ``objective``, ``cost``, ``penalty``, ``history``: best
cost at a few generations, ``config``). Without ``--time-limit`` the file is a
deterministic function of the mission, the options and ``--seed`` (byte-identical
across runs); wall-clock time is written only with ``--timing`` (field ``seconds``).

``--site SITE.nc`` makes the oracle (for benchmarks only): GA-RF on the true leg times
through the site's wind (:mod:`hgm.sim.expert.oracle`). Its plan file says so
(``"solver": "ga-rf-oracle"``, ``"oracle": {"site", "site_sha256", "makespan_seconds",
"total_seconds"}``, the objective's unit ``"cost_unit": "s"``); ``cost`` is then in
seconds, and the metrics (``total_distance``, ``completion_time``...) stay the
straight-line ones of every plan file.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from hgm.cli.common import MAX_WEIGHT, add_output, add_seed, int_range, non_negative_float, number
from hgm.fileio import check_distinct, check_writable, write_json_atomic
from hgm.sim.expert.config import OBJECTIVES, GARFConfig
from hgm.sim.metrics import plan_metrics
from hgm.sim.mission import Mission, load_mission

if TYPE_CHECKING:
    from hgm.sim.expert.garf import GARFResult

#: Upper limits of the options (larger values only exhaust memory or time).
MAX_GENERATIONS = 1_000_000
MAX_POPULATION = 10_000


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("expert", help="GA-RF expert plan of one mission",
                              description=__doc__.splitlines()[0])
    p.add_argument("mission", help="mission JSON file")
    add_output(p, help="plan JSON file to write")
    add_seed(p)
    p.add_argument("--time-limit", type=non_negative_float, default=None, metavar="SECONDS",
                   help="stop after this many seconds (makes the run machine-dependent)")
    d = GARFConfig()
    p.add_argument("--generations", type=int_range(0, MAX_GENERATIONS), default=d.generations,
                   help=f"generation budget, at most {MAX_GENERATIONS} (default {d.generations})")
    p.add_argument("--population", type=int_range(2, MAX_POPULATION), default=d.population,
                   help=f"population size (and children per generation), 2 to {MAX_POPULATION} "
                        f"(default {d.population})")
    p.add_argument("--objective", choices=OBJECTIVES, default=d.objective,
                   help="makespan (default: the last UAV back), total distance, or mixed")
    p.add_argument("--mix-weight", type=number(0.0, 1.0), default=d.mix_weight,
                   help=f"weight of the total distance in 'mixed' (default {d.mix_weight})")
    p.add_argument("--repulsion-weight", type=number(0.0, MAX_WEIGHT), default=d.repulsion_weight,
                   help=f"weight of the separation penalty (default {d.repulsion_weight})")
    p.add_argument("--allow-idle", action="store_true",
                   help="let some UAVs stay at the depot (default: every UAV flies)")
    p.add_argument("--site", metavar="SITE.nc", default=None,
                   help="the oracle: plan on the true leg times through this site's wind "
                        "(benchmarks only; the plan file says so)")
    p.add_argument("--timing", action="store_true",
                   help="also write the wall-clock 'seconds' (the file then differs per run)")
    p.set_defaults(run=run)


def plan_record(mission: Mission, result: GARFResult, config: GARFConfig, seed: int,
                timing: bool = False) -> dict:
    """The plan file's content for a GA-RF result (module docstring)."""
    plan: dict = {"routes": result.routes}
    plan.update(plan_metrics(mission, result.routes))
    plan.update(
        solver="ga-rf",
        seed=seed,
        objective=config.objective,
        cost=result.cost,
        penalty=result.penalty,
        generations=result.generations,
        history=result.history_summary(),
        config=config.to_json(),
    )
    if timing:
        plan["seconds"] = result.seconds
    return plan


def oracle_record(result: GARFResult, site_path: str, sha256: str) -> dict:
    """What the plan file of the oracle adds: the site, and the objective in seconds."""
    return {"solver": "ga-rf-oracle", "cost_unit": "s",
            "oracle": {"site": site_path, "site_sha256": sha256,
                       "makespan_seconds": result.makespan_length,
                       "total_seconds": result.total_length}}


def run(args: argparse.Namespace) -> int:
    check_distinct({"mission": args.mission, "site": args.site}, {"output": args.output})
    mission = load_mission(args.mission)
    out = check_writable(args.output, args.force)
    config = GARFConfig(
        objective=args.objective,
        mix_weight=args.mix_weight,
        population=args.population,
        offspring=args.population,
        generations=args.generations,
        time_limit=args.time_limit,
        use_all_uavs=not args.allow_idle,
        repulsion_weight=args.repulsion_weight,
    )
    from hgm.sim.expert.garf import solve  # loads the numba kernels: not at parser time

    if args.site is None:
        result = solve(mission, config, seed=args.seed)
        write_json_atomic(out, plan_record(mission, result, config, args.seed, args.timing))
        return 0
    from hgm.sim.demos.flight_log import DemoSite
    from hgm.sim.expert.oracle import solve_oracle
    from hgm.sim.site import check_covers, check_flyable

    site = DemoSite.load(args.site)
    check_covers(site.site, mission.points)
    check_flyable(site.site, mission.v_max, mission.area)
    result = solve_oracle(mission, site.site, config, seed=args.seed)
    plan = plan_record(mission, result, config, args.seed, args.timing)
    plan.update(oracle_record(result, args.site, site.sha256))
    write_json_atomic(out, plan)
    return 0
