"""``hgm plan MISSION.json --model model.nc -o PLAN.json``: one-shot hierarchical plan.

The plan file has the same fields as ``hgm expert``'s (``routes``: 0-based target
indices per UAV, and the metrics of :func:`hgm.sim.metrics.plan_metrics`), plus
``planner``, ``seed``, ``timing_seconds`` (time per level: mission, refine, route,
motion, total) and, for the active-inference planner, ``scores`` (risk,
information term and abnormality per level, eq. 11's total, the preference) and
``levels`` (each level's choice with the scores of its best alternatives), and
``context_extrapolated``: true when the mission has more UAVs than the model's
largest mission context and was planned in the nearest one (``context_uavs``,
``context_note``; one warning line on stderr). ``--no-refine`` and
``--refine-moves K`` are the proposal-only and move-capped ablations.

A model with a site level (fitted on demonstrations with flight logs) plans on the
leg times it predicts in the site's wind (``--site-samples`` posterior predictive
samples), and the plan's ``scores`` gain ``site``: the predicted completion time
(mean, 5 % and 95 %), the expected information gain about the site (nats) and the
risk; ``planned_on`` says which, ``decided`` what each term carried per level.
``--no-site`` plans on straight legs (the still-air ablation). A mission reaching
outside the area the site level was fitted on is refused.

``--planner qlearning`` is the modified Q-learning baseline: its Q-table is trained
on the fly from ``--demos`` (the demonstrations the model was fitted on) with
``--seed``, so the same files and seed give the same plan.
"""

from __future__ import annotations

import argparse
import time

from hgm.cli.common import MAX_WEIGHT, add_output, add_seed, int_range, number, weight
from hgm.errors import InputError
from hgm.fileio import check_distinct, check_writable, write_json_atomic

#: Upper limits of the options (larger values only exhaust memory or time).
MAX_PROPOSALS = 10_000
MAX_REFINE_TOP = 1_000
MAX_GENERATIONS = 10_000
MAX_EPISODES = 1_000_000
MAX_SITE_SAMPLES = 4_096


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("plan", help="active-inference plan of one mission",
                              description=__doc__.splitlines()[0])
    p.add_argument("mission", help="mission JSON file")
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    add_output(p, help="plan JSON file to write")
    add_seed(p)
    p.add_argument("--png", default=None, help="also draw the plan into this PNG file (*.png)")
    p.add_argument("--planner", choices=("aif", "qlearning"), default="aif",
                   help="active inference (default) or the Q-learning baseline")
    p.add_argument("--demos", default=None,
                   help="demonstrations to train the Q-learning baseline on (--planner qlearning)")
    p.add_argument("--episodes", type=int_range(0, MAX_EPISODES), default=60,
                   help=f"online Q-learning episodes, at most {MAX_EPISODES} (default 60)")
    p.add_argument("--lambda", dest="lam", type=weight, default=1.0,
                   help=f"information weight, |lambda| <= {MAX_WEIGHT:g}: +1 expected "
                        f"abnormality (default), -1 expected free energy, 0 plug-in")
    p.add_argument("--beta", type=number(0.0, MAX_WEIGHT), default=None,
                   help="weight of the abnormality against the outcome preference")
    p.add_argument("--proposals", type=int_range(1, MAX_PROPOSALS), default=32,
                   help=f"divisions sampled from the mission operator, at most {MAX_PROPOSALS} "
                        f"(default 32)")
    p.add_argument("--refine-top", type=int_range(1, MAX_REFINE_TOP), default=None,
                   help=f"best proposals refined (the refinement's population), at most "
                        f"{MAX_REFINE_TOP} (default 12)")
    p.add_argument("--generations", type=int_range(0, MAX_GENERATIONS), default=None,
                   help=f"rounds of crossover + mutation + local search on the refined "
                        f"proposals, at most {MAX_GENERATIONS} (default 4; 0: local search only)")
    p.add_argument("--no-refine", action="store_true",
                   help="ablation: no refinement; the best of the model's proposals")
    p.add_argument("--uniform", action="store_true",
                   help="ablation: uniform operators in place of the learned ones")
    p.add_argument("--no-site", action="store_true",
                   help="ablation: plan on straight legs, ignoring the model's site level")
    p.add_argument("--site-samples", type=int_range(1, MAX_SITE_SAMPLES), default=None,
                   help=f"posterior predictive samples of the leg times with a site level, "
                        f"at most {MAX_SITE_SAMPLES} (default 32)")
    p.add_argument("--allow-unseen", action="store_true",
                   help="plan missions whose context no demonstration had (prior only)")
    p.set_defaults(run=run)


def planner_config(args: argparse.Namespace) -> object:
    """The PlannerConfig of the options."""
    from hgm.inference.planning.planner import PlannerConfig
    from hgm.inference.planning.scoring import Weights

    w = Weights(lam=args.lam) if args.beta is None else Weights(lam=args.lam, beta=args.beta)
    kw = {"weights": w, "proposals": args.proposals, "seed": args.seed,
          "refine": not args.no_refine, "use_site": not getattr(args, "no_site", False)}
    for key in ("refine_top", "generations", "site_samples"):
        if getattr(args, key, None) is not None:
            kw[key] = getattr(args, key)
    return PlannerConfig(**kw)


def run(args: argparse.Namespace) -> int:
    from hgm.sim.metrics import plan_metrics
    from hgm.sim.mission import load_mission

    check_distinct({"mission": args.mission, "model": args.model, "demonstrations": args.demos},
                   {"output": args.output, "--png output": args.png})
    if args.png and not args.png.lower().endswith(".png"):
        raise InputError(f"--png {args.png} must be a file name ending in .png")
    mission = load_mission(args.mission)
    out = check_writable(args.output, args.force)
    png = check_writable(args.png, args.force) if args.png else None
    if args.planner == "qlearning" and not args.demos:
        raise InputError("--planner qlearning needs --demos DEMOS.nc to train its Q-table on")
    config = planner_config(args) if args.planner == "aif" else None
    from hgm import load_model
    from hgm.inference.planning.planner import check_fits, model_geometry

    wm = load_model(args.model)
    if args.site_samples is not None and (args.no_site or wm.site is None or args.planner != "aif"):
        why = ("--no-site" if args.no_site else f"model {args.model} has no site level"
               if wm.site is None else "--planner qlearning reads no site level")
        raise InputError(f"--site-samples has no effect: {why}")
    # the fit check asks the learned model which contexts its demonstrations cover
    check_fits(mission, wm, allow_unseen=args.allow_unseen)
    _, context_note = model_geometry(mission, wm)
    if args.uniform:
        wm = wm.uniform_like()
    if context_note["context_extrapolated"]:
        import sys

        sys.stderr.write(f"hgm: warning: {context_note['context_note']}\n")
    record: dict = {}
    if args.planner == "aif":
        from hgm.inference.planning.planner import plan

        result = plan(mission, wm, config)  # type: ignore[arg-type]
        routes = result.routes
        record = {"routes": routes, **plan_metrics(mission, routes), "planner": "aif",
                  "seed": args.seed, **result.to_json()}
    else:
        from hgm.inference.baselines import qlearning as ql

        t0 = time.perf_counter()
        table = ql.train(wm, ql.demos_from_file(args.demos),
                         ql.QLConfig(episodes=args.episodes, seed=args.seed))
        t1 = time.perf_counter()
        routes = ql.plan(mission, wm, table, seed=args.seed)
        t2 = time.perf_counter()
        record = {"routes": routes, **plan_metrics(mission, routes), "planner": "qlearning",
                  "seed": args.seed, "timing_seconds": {"train": t1 - t0, "total": t2 - t1},
                  **context_note}
    if png is not None:
        from hgm.inference.figures import save_plan_png

        save_plan_png(mission, routes, png, title=f"{args.planner}: completion "
                      f"{record['completion_time']:.0f} s, distance {record['total_distance']:.0f} m")
    write_json_atomic(out, record)
    return 0
