"""``hgm simulate SCENARIO.toml --model model.nc -o DIR``: online flight with events.

The swarm flies its active-inference plan through the one closed loop (the controller
acts on the estimates; the scenario's site, if any, is the truth it flies in), senses,
and handles the scenario's events (new targets, obstacles appearing, a UAV lost):
the surprise is measured and the plan revised through eqs. 6 and 8 or the lost UAV's
re-plan without rerunning the expert (see :mod:`hgm.inference.control.simulator`;
scenario format in :mod:`hgm.sim.scenario`). DIR receives ``metrics.json`` (trajectory
metrics, events with their decisions, surprise and replanning time, ``layers``: how
often each layer of the loop acted), ``trajectories.npz``
(t, pos, airborne, repulsive, estimates), ``abnormality.csv`` (per-step
abnormality per level and surprise), ``trajectories.png``, ``abnormality.png`` and
``animation.gif``. Nothing in DIR is overwritten without ``--force``. As ``hgm plan``,
it refuses a mission whose context no demonstration of the model had, unless
``--allow-unseen``.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

from hgm.cli.common import MAX_SEED, int_range
from hgm.fileio import (
    atomic_path,
    check_distinct,
    check_output_dir,
    new_output_dir,
    write_json_atomic,
    write_text_atomic,
)

OUTPUTS = ("metrics.json", "trajectories.npz", "abnormality.csv", "trajectories.png",
           "abnormality.png", "animation.gif")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("simulate", help="online simulation of a scenario with events",
                              description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    p.add_argument("-o", "--output", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--seed", type=int_range(0, MAX_SEED), default=None,
                   help="random seed, 0 to 2**63 - 1 (default: the scenario's seed)")
    p.add_argument("--estimator", choices=("none", "kalman", "gtsam"), default=None,
                   help="override the scenario's estimator")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG and GIF outputs")
    p.add_argument("--allow-unseen", action="store_true",
                   help="fly missions whose context no demonstration had (prior only)")
    p.set_defaults(run=run)


def check_outputs(out: Path, force: bool, figures: bool) -> None:
    """The output directory exists or can be made; no output exists unless ``force``."""
    check_output_dir(out, OUTPUTS if figures else OUTPUTS[:3], force)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from hgm.sim.scenario import load_scenario

    scn = load_scenario(args.scenario)
    out = Path(args.output)
    check_outputs(out, args.force, not args.no_figures)
    check_distinct({"scenario": args.scenario, "model": args.model},
                   [out / name for name in OUTPUTS])
    if args.seed is not None:
        scn = replace(scn, seed=args.seed)
    if args.estimator is not None:  # estimator none carries no wind: the table's is dropped
        scn = replace(scn, estimator=args.estimator,
                      wind_sigma=None if args.estimator == "none" else scn.wind_sigma)
    from hgm import load_model
    from hgm.inference.control.simulator import simulate
    from hgm.inference.planning.planner import PlannerConfig, check_fits

    wm = load_model(args.model)
    # as in hgm plan: refuse a mission context the demonstrations never had
    check_fits(scn.mission, wm, allow_unseen=args.allow_unseen)
    res = simulate(scn, wm, PlannerConfig(seed=scn.seed))
    # built beside DIR and swapped in whole: DIR never holds a partial or mixed run
    with new_output_dir(out, owned=OUTPUTS) as stage:
        metrics = res.metrics()
        metrics.update(scenario=str(args.scenario), seed=scn.seed, estimator=scn.estimator,
                       routes_initial=res.routes_initial, routes=res.routes,
                       mission=res.mission.to_json())
        write_json_atomic(stage / "metrics.json", metrics)
        buf = io.BytesIO()
        arrays = {"t": res.t, "pos": res.pos, "airborne": res.airborne, "repulsive": res.repulsive}
        if res.est is not None:
            arrays["est"] = res.est
        np.savez_compressed(buf, **arrays)
        with atomic_path(stage / "trajectories.npz", suffix=".npz") as tmp:
            tmp.write_bytes(buf.getvalue())
        lines = ["t,mission,route,motion,surprise"]
        for i in range(res.t.size):
            lines.append(f"{res.t[i]:.2f},{res.abnormality['mission'][i]:.6g},"
                         f"{res.abnormality['route'][i]:.6g},{res.abnormality['motion'][i]:.6g},"
                         f"{res.surprise[i]:.6g}")
        write_text_atomic(stage / "abnormality.csv", "\n".join(lines) + "\n")
        if not args.no_figures:
            from hgm.inference.figures import save_run_figures

            save_run_figures(res, stage)
    replans = [e for e in res.events if "replan_seconds" in e]
    replan = (f", {len(replans)} replanning event(s), slowest "
              f"{max(e['replan_seconds'] for e in replans) * 1e3:.1f} ms" if replans else "")
    print(f"wrote {out}/: {metrics['targets_reached']}/{metrics['targets']} targets reached, "
          f"completion {metrics['completion_time']:.0f} s, collisions {metrics['collisions']}"
          f"{replan}")
    return 0
