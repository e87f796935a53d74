"""``hgm bench --model model.nc --demos demos.nc -o DIR``: planners on held-out missions.

Active inference (with ablations: uniform operators, KL only, lambda = 0 and -1,
proposals only without local search and a move-capped local search, each with
learned and with uniform operators),
GA-RF, the Q-learning baseline and OR-Tools (when installed) plan the same
held-out random missions (``--seeds`` per size in ``--sizes``) and, with
``--mtsplib DIR``, the public min-max MTSP instances (gap to the best known
longest tour). DIR receives ``bench.md`` and ``bench.csv`` (medians with 95 %
bootstrap intervals), ``raw.json`` (every plan's metrics) and bar charts
``completion_time.png`` and ``total_distance.png``. See :mod:`hgm.inference.bench.bench`.

With ``--site SITE.nc`` (issue 11): held-out missions drawn as the demonstrations'
(``--missions`` per size in ``--sizes``, default 50 40) are planned by active inference
(the model, and the same with a prior-only site level), GA-RF blind and oracle, OR-Tools
on the true leg times and Q-learning, and every plan is flown in the true site; DIR
receives ``bench_site.md``, ``bench_site.json`` and ``bench_site.png`` (medians, paired
ratios with 95 % intervals, the learning curve over ``--models``). See
:mod:`hgm.inference.bench.site_bench`.
"""

from __future__ import annotations

import argparse

from hgm.cli.common import MAX_TARGETS, MAX_UAVS, add_seed, int_range, non_negative_float
from hgm.fileio import (
    check_distinct,
    check_output_dir,
    new_output_dir,
    write_json_atomic,
    write_text_atomic,
)

OUTPUTS = ("bench.md", "bench.csv", "raw.json", "completion_time.png", "total_distance.png")
SITE_OUTPUTS = ("bench_site.md", "bench_site.json", "bench_site.png")
#: Upper limits of the options (larger values only exhaust memory or time).
MAX_SEEDS = 10_000
MAX_STARTS = 1_000


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="benchmark planners on held-out missions",
                              description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    p.add_argument("--demos", required=True, help="demonstrations (trains the Q-learning baseline)")
    p.add_argument("-o", "--output", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    add_seed(p)
    p.add_argument("--sizes", type=int_range(1, MAX_TARGETS), nargs="+", default=None,
                   help=f"numbers of targets, each at most {MAX_TARGETS} (default 40 50; "
                        f"50 40 with --site)")
    p.add_argument("--seeds", type=int_range(1, MAX_SEEDS), default=20,
                   help=f"missions per size, at most {MAX_SEEDS} (default 20)")
    p.add_argument("--uavs", type=int_range(1, MAX_UAVS), default=5,
                   help=f"UAVs, at most {MAX_UAVS} (default 5; with --site the demonstrations' Q)")
    p.add_argument("--ortools-seconds", type=non_negative_float, default=10.0,
                   help="OR-Tools time limit per mission (finite), 0 to skip (default 10)")
    p.add_argument("--no-ablations", action="store_true", help="skip the ablation variants")
    p.add_argument("--budget-starts", type=int_range(1, MAX_STARTS), default=2,
                   help=f"proposals locally searched in the budget-limited ablation, at most "
                        f"{MAX_STARTS} (default 2)")
    p.add_argument("--no-replan", action="store_true", help="skip the new-target trial")
    p.add_argument("--mtsplib", default=None, help="directory of the public MTSP instances")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    g = p.add_argument_group("in a site (flown in its true wind)")
    g.add_argument("--site", metavar="SITE.nc", default=None,
                   help="the site the held-out missions are flown in (read by the simulator, "
                        "the oracle and OR-Tools on true times only)")
    g.add_argument("--models", nargs="+", default=None, metavar="MODEL",
                   help="models fitted on other numbers of logged demonstrations: the "
                        "learning curve of active inference / oracle")
    g.add_argument("--missions", type=int_range(1, MAX_SEEDS), default=None,
                   help=f"held-out missions per size, at most {MAX_SEEDS} (default --seeds)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import sys

    if args.site is not None:
        return run_site(args)
    given = [o for o, v in (("--models", args.models), ("--missions", args.missions)) if v is not None]
    if given:
        from hgm.errors import InputError

        raise InputError(f"{given[0]} needs --site SITE.nc (the calm bench takes --seeds missions "
                         f"per size and has no learning curve)")
    args.sizes = args.sizes or [40, 50]
    from hgm.inference.bench.bench import BenchConfig, csv_text, markdown, mtsplib_missions, run_bench

    out = check_output_dir(args.output, OUTPUTS, args.force)
    check_distinct({"model": args.model, "demonstrations": args.demos},
                   [out / name for name in OUTPUTS])
    config = BenchConfig(sizes=tuple(args.sizes), seeds=args.seeds, uavs=args.uavs,
                         ortools_seconds=args.ortools_seconds, ablations=not args.no_ablations,
                         replan=not args.no_replan, budget_starts=args.budget_starts,
                         seed=args.seed)
    mtsplib = mtsplib_missions(args.mtsplib) if args.mtsplib is not None else None
    from hgm import load_model
    from hgm.inference.baselines import qlearning as ql

    wm = load_model(args.model)
    demos = ql.demos_from_file(args.demos)

    def say(msg: str) -> None:
        if not args.quiet:
            sys.stderr.write(msg + "\n")

    rows, summary = run_bench(wm, demos, config, mtsplib=mtsplib, progress=say)
    # built beside DIR and swapped in whole: DIR never holds a partial or mixed run
    with new_output_dir(out, owned=OUTPUTS) as stage:
        for r in rows:
            for p in r["planners"].values():
                p.pop("routes", None)
        write_json_atomic(stage / "raw.json", {"config": vars(config) if hasattr(config, "__dict__")
                                             else {}, "rows": rows, "summary": summary})
        write_text_atomic(stage / "bench.md", markdown(summary))
        write_text_atomic(stage / "bench.csv", csv_text(summary))
        from hgm.inference.figures import bar_chart

        for metric, label in (("completion_time", "completion time (s)"),
                              ("total_distance", "total distance (m)")):
            table = {g: {p: tab[p][metric] for p in tab if not p.startswith("_")}
                     for g, tab in summary.items() if g != "mtsplib"}
            if table:
                bar_chart(table, metric, stage / f"{metric}.png", label)
    return 0


def run_site(args: argparse.Namespace) -> int:
    """``hgm bench --site``: every input checked before any planning, outputs swapped in whole."""
    import sys

    from hgm import load_model
    from hgm.errors import InputError
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.bench import site_bench, site_report
    from hgm.sim.demos import load_demos

    if args.mtsplib is not None:
        raise InputError("--mtsplib and --site are two benchmarks: run them apart")
    ignored = [flag for flag, on in (("--uavs", args.uavs != 5), ("--no-ablations", args.no_ablations),
                                     ("--budget-starts", args.budget_starts != 2),
                                     ("--no-replan", args.no_replan)) if on]
    if ignored:
        raise InputError(f"{ignored[0]} has no effect with --site (the missions take the "
                         f"demonstrations' UAVs; the site bench has no ablation variants)")
    out = check_output_dir(args.output, SITE_OUTPUTS, args.force)
    models = list(args.models or [])
    check_distinct({"site": args.site, "model": args.model, "demonstrations": args.demos,
                    **{f"model {m}": m for m in models}}, [out / name for name in SITE_OUTPUTS])
    config = site_bench.SiteBenchConfig(
        sizes=tuple(args.sizes or (50, 40)), missions=args.missions or args.seeds,
        ortools_seconds=args.ortools_seconds, seed=args.seed)
    truth = site_bench.load_truth(args.site)
    wm = load_model(args.model)
    site_bench.check_model(wm, truth.site, [], what=f"model {args.model}")
    curve = [(m, load_model(m)) for m in models]
    for m, other in curve:
        site_bench.check_model(other, truth.site, [], what=f"model {m}")
    ds = load_demos(args.demos)
    flown_in = ds.attrs.get("site_sha256")
    if flown_in and flown_in != truth.sha256:
        raise InputError(f"demonstrations {args.demos} were flown in another site (sha256 "
                         f"{str(flown_in)[:12]}...), not in {args.site} ({truth.sha256[:12]}...)")
    settings = site_bench.demos_settings(ds)
    demos = ql.demos_from_file(args.demos)
    prior = site_bench.prior_like(wm, site_bench.model_basis(args.model))

    def say(msg: str) -> None:
        if not args.quiet:
            sys.stderr.write(msg + "\n")

    result = site_bench.run_site_bench(wm, prior, truth, demos, settings, config, curve, say)
    result["config"] = {"site": truth.to_json(), "model": args.model, "models": models,
                        "demos": args.demos, "sizes": list(config.sizes),
                        "missions": config.missions, "ortools_seconds": config.ortools_seconds,
                        "seed": config.seed}
    with new_output_dir(out, owned=SITE_OUTPUTS) as stage:
        write_json_atomic(stage / "bench_site.json", result)
        write_text_atomic(stage / "bench_site.md", site_report.markdown(result))
        site_report.plot(result, stage / "bench_site.png")
    if not args.quiet:
        print(site_report.markdown(result), end="")
    return 0
