"""``hgm quickstart``: a small end-to-end run with built-in defaults.

The run is a list of :class:`Step` (see :data:`STEPS`); each step writes its
files into the output directory. Later stages of the pipeline (fit, plan,
simulate) are added by appending steps.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hgm.cli import quickstart_aif
from hgm.cli.common import add_seed, add_workers
from hgm.fileio import atomic_path, check_output_dir

#: The built-in mission set: small enough for about a minute on 2 cores.
QUICK = {"missions": 20, "targets": 20, "uavs": 3, "obstacles": 3}


@dataclass
class Context:
    """What the steps share: output directory, options and results of earlier steps."""

    out: Path
    seed: int
    workers: int | None
    quiet: bool
    results: dict[str, Any]


@dataclass(frozen=True)
class Step:
    """One stage: ``name``, the files it writes (relative to the output directory),
    ``run(ctx) -> one-line summary`` and the sub-directories it makes (``dirs``)."""

    name: str
    outputs: tuple[str, ...]
    run: Callable[[Context], str]
    dirs: tuple[str, ...] = ()


def _demos(ctx: Context) -> str:
    from hgm.cli.demos import progress_bar
    from hgm.sim.demos import DemoConfig, generate_demos

    config = DemoConfig(seed=ctx.seed, **QUICK)
    bar = progress_bar(config.missions, ctx.quiet, "demos")

    def callback(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        # outputs were checked up front; force=True replaces a stale unfinished run
        summary = generate_demos(ctx.out / "demos.nc", config, workers=ctx.workers, force=True,
                                 callback=callback)
    finally:
        bar.close()
    ctx.results["demos"] = summary.path
    return (f"{summary.missions} demonstrations ({config.targets} targets, {config.uavs} UAVs, "
            f"{config.obstacles} obstacles) -> {summary.path} in {summary.seconds:.1f} s")


def _plot(ctx: Context) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgm.sim.demos import iter_demonstrations, load_demos
    from hgm.sim.metrics import trajectory_metrics
    from hgm.sim.plot import plot_plan

    demo = next(iter_demonstrations(load_demos(ctx.results["demos"])))
    metrics = trajectory_metrics(demo.mission, demo.flight.t, demo.flight.pos, demo.flight.done)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    sep = metrics["min_separation"]
    plot_plan(demo.mission, demo.routes, demo.flight, ax=ax,
              title=f"mission 0: GA-RF plan (dashed) and flown trajectories\n"
                    f"makespan {demo.expert_makespan:.0f} m, min separation "
                    f"{'n/a' if sep is None else f'{sep:.1f} m'}, "
                    f"collisions {metrics['collisions']}")
    path = ctx.out / "expert_plan.png"
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return f"plot of mission 0's expert plan and flight -> {path}"


def _fit(ctx: Context) -> str:
    import os

    import numpyro

    # before the first JAX computation of this process: one host device per chain
    numpyro.set_host_device_count(max(2, os.cpu_count() or 1))
    from hgm.fit import FitConfig, fit_world_model
    from hgm.model_file import save_model
    from hgm.sim.demos import load_demos

    config = FitConfig(samples=100, chains=2, warmup=300, draws=300)
    result = fit_world_model(load_demos(ctx.results["demos"]), config=config, seed=ctx.seed)
    path = ctx.out / "model.nc"
    save_model(result, path)
    ctx.results["model"] = path
    return (f"world model fitted on {result.info['n_missions']} demonstrations in "
            f"{result.info['seconds_total']:.1f} s -> {path}")


#: The quickstart pipeline, in order.
STEPS: list[Step] = [
    Step("demos", ("demos.nc",), _demos),
    Step("plot", ("expert_plan.png",), _plot),
    Step("fit", ("model.nc",), _fit),
    Step("plan", ("plan.json", "plan.png"), quickstart_aif.plan_step),
    Step("simulate", tuple(f"simulation/{name}" for name in quickstart_aif.SIMULATION_OUTPUTS),
         quickstart_aif.simulate_step, dirs=("simulation",)),
]


def add_parser(sub: Any) -> None:
    """Register ``hgm quickstart``."""
    p = sub.add_parser(
        "quickstart", help="small end-to-end run with built-in defaults",
        description=f"Run the pipeline on a small built-in mission set ({QUICK['missions']} "
                    f"missions, {QUICK['targets']} targets, {QUICK['uavs']} UAVs): "
                    + ", ".join(s.name for s in STEPS) + ".")
    p.add_argument("-o", "--output", default="quickstart", help="output directory (default quickstart)")
    p.add_argument("--force", action="store_true", help="overwrite existing files in the directory")
    add_seed(p)
    add_workers(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run every step, printing one line per step."""
    out = check_output_dir(args.output, [name for s in STEPS for name in s.outputs], args.force,
                           dirs=[name for s in STEPS for name in s.dirs])
    out.mkdir(exist_ok=True)
    ctx = Context(out=out, seed=args.seed, workers=args.workers, quiet=args.quiet, results={})
    t0 = time.perf_counter()
    for i, step in enumerate(STEPS, 1):
        print(f"[{i}/{len(STEPS)}] {step.name}: {step.run(ctx)}", flush=True)
    print(f"quickstart done in {time.perf_counter() - t0:.1f} s; files in {out}/")
    return 0
