"""Mid-flight re-plans against GA-RF re-solving from the same positions (issue 13).

On held-out missions planned by GA-RF (on the planner's leg prices: straight lines, or the
site level's predicted times with ``--prior-site``), the swarm is frozen where its plan
puts it at a fraction of the planned completion (0, 0.15, 0.3, 0.45, 0.6 in turn), and

- one UAV is lost (a different one in turn): the remaining targets are re-planned over
  the alive UAVs by ``replan_remaining`` (``--budget`` s), handed out by eqs. 6 + 8, and
  re-solved by GA-RF from its own initial population on the same start-node problem
  (300 generations of 20 children, in the same process);
- one new target appears (uniform in the area): eqs. 6 + 8 absorb it, GA-RF re-solves.

Prints the paired ratios to the re-solve (median with a 95 % bootstrap interval, worst)
and the median times (:mod:`hgm.inference.bench.replan_trial`).

    python experiments/bench_replan.py --model model.nc [--missions 20] [--prior-site]

The page is ``bench_replan`` (straight legs: a model without a site level),
``bench_replan_site`` (the model's site level) or ``bench_replan_prior_site``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse, record  # noqa: E402

from hgm.errors import InputError  # noqa: E402

FRACTIONS = (0.0, 0.15, 0.3, 0.45, 0.6)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    p.add_argument("--missions", type=int, default=20)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--budget", type=float, default=0.05, help="re-plan budget (s)")
    p.add_argument("--prior-site", action="store_true",
                   help="price legs with a prior-only site level over the mission area")
    p.add_argument("--quick", action="store_true", help="smoke run: 1 mission of 10 targets, 3 UAVs")
    a = parse(p, argv)
    if a.quick:
        a.missions, a.targets, a.uavs = 1, 10, 3
    try:
        wm = _model(a)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    # one page per pricing: straight legs, the model's site level, a prior-only one
    name = ("bench_replan" if wm.site is None else
            "bench_replan_prior_site" if a.prior_site else "bench_replan_site")
    return record(a, argv, __file__, "Mid-flight re-plans against a GA-RF re-solve",
                  lambda args: run(args, wm), name=name)


def _model(a: argparse.Namespace) -> Any:
    """The world model the run plans with (a prior-only site level with ``--prior-site``)."""
    if a.missions < 1 or a.uavs < 2 or a.targets < a.uavs or not a.budget > 0:
        raise InputError("need --missions >= 1, --targets >= --uavs >= 2, --budget > 0")
    from hgm import load_model

    wm = load_model(a.model)
    if a.prior_site:
        from hgm.inference.bench.bench import HELDOUT_SEED
        from hgm.sim.mission import random_mission
        from hgm.site_level import prior_site_level

        m0 = random_mission(HELDOUT_SEED + 80_000, a.targets, a.uavs)
        wm = replace(wm, site=prior_site_level(m0.area, m0.v_max))
    return wm


def run(a: argparse.Namespace, wm: Any) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        rows = _trials(a, wm)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    _report(a, wm, *rows)
    return 0


def _trials(a: argparse.Namespace, wm: object) -> tuple[list[dict], list[dict]]:
    """Per mission one loss and one new target (module docstring)."""
    from hgm.inference.bench.bench import HELDOUT_SEED
    from hgm.inference.bench.replan_trial import lost_uav_trial, midflight, new_target_trial
    from hgm.inference.planning.planner import tables_for
    from hgm.inference.planning.scoring import Weights
    from hgm.inference.planning.site_outcomes import predict_leg_times
    from hgm.sim.expert.garf import GARFConfig, solve
    from hgm.sim.mission import random_mission

    site = getattr(wm, "site", None)

    def node_costs(m):  # noqa: ANN001, ANN202
        return None if site is None else predict_leg_times(site, m).mean

    w = Weights()
    tabs = tables_for(wm, w.eps)  # type: ignore[arg-type]
    lost, new = [], []
    for s in range(a.missions):
        m = random_mission(HELDOUT_SEED + 80_000 + s, a.targets, a.uavs)
        cost = node_costs(m)
        leg_times = m.distance_matrix() / m.v_max if cost is None else cost
        routes = solve(m, GARFConfig.demo_default(), seed=s, cost=cost).routes
        f = FRACTIONS[s % len(FRACTIONS)]
        if s == 0:  # warm the compiled kernels and code paths once, untimed
            midflight(m, routes, leg_times, f)
            lost_uav_trial(m, wm, routes, leg_times, cost, f, 0, tabs, w, seed=s,  # type: ignore[arg-type]
                           budget_s=a.budget, resolve=GARFConfig(generations=1))
        lost.append(lost_uav_trial(m, wm, routes, leg_times, cost, f, s % a.uavs, tabs, w,  # type: ignore[arg-type]
                                   seed=s, budget_s=a.budget))
        target = np.random.default_rng([HELDOUT_SEED, s]).uniform([0.0, 0.0], m.area)
        new.append(new_target_trial(m, wm, routes, leg_times, cost, f, target, tabs, w,  # type: ignore[arg-type]
                                    seed=s))
    return lost, new


def _report(a: argparse.Namespace, wm: object, lost: list[dict], new: list[dict]) -> None:
    """The figures of the run."""
    from hgm.inference.bench.bench import bootstrap_median

    site = getattr(wm, "site", None)
    unit = "s, the site level's predicted times" if site is not None else "m, straight legs"
    print(f"missions={a.missions} N={a.targets} Q={a.uavs} budget={a.budget * 1e3:.0f} ms; "
          f"objective: longest remaining route ({unit})")
    print(f"loss fractions of the planned completion: {', '.join(map(str, FRACTIONS))} in turn")
    for key, what in (("replan", "replan_remaining"), ("handout", "hand-out (eqs. 6 + 8)")):
        x = np.array([r[key] / r["resolve"] for r in lost])
        med, lo, hi = bootstrap_median(x)
        print(f"lost UAV, {what} / re-solve: median {med:.4f} [{lo:.4f}, {hi:.4f}], "
              f"worst {x.max():.4f}, better than the re-solve on {np.mean(x < 1 - 1e-9):.0%}")
    mid = [r for r in lost if r["fraction"] > 0]
    if mid:
        x = np.array([r["replan"] / r["resolve"] for r in mid])
        print(f"  mid-flight losses only ({len(mid)}): replan / re-solve median "
              f"{np.median(x):.4f}, worst {x.max():.4f}")
    gap = max(abs(r["replan_check"] - r["replan"]) / r["replan"] for r in lost)
    print(f"  replan's predicted completion against its routes re-priced: max rel. gap {gap:.1e}")
    print(f"lost UAV times: replan median {1e3 * np.median([r['replan_seconds'] for r in lost]):.1f}"
          f" ms (max {1e3 * max(r['replan_seconds'] for r in lost):.1f}), hand-out "
          f"{1e3 * np.median([r['handout_seconds'] for r in lost]):.1f} ms, re-solve "
          f"{np.median([r['resolve_seconds'] for r in lost]):.2f} s")
    x = np.array([r["absorb"] / r["resolve"] for r in new])
    med, lo, hi = bootstrap_median(x)
    print(f"new target in flight, eqs. 6 + 8 / re-solve: median {med:.4f} [{lo:.4f}, {hi:.4f}], "
          f"worst {x.max():.4f}")
    print(f"new target times: absorb median {1e3 * np.median([r['absorb_seconds'] for r in new]):.2f}"
          f" ms (decision {1e3 * np.median([r['decision_seconds'] for r in new]):.2f} ms + the new "
          f"city's encoding and leg prices), re-solve {np.median([r['resolve_seconds'] for r in new]):.2f} s")


if __name__ == "__main__":
    sys.exit(main())
