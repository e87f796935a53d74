"""``hgm quickstart``: a small end-to-end run with built-in defaults, in a breezy site.

The run is a list of :class:`Step` (see :data:`STEPS`); each step writes its files
into the output directory:

- ``site``: a synthetic breezy site (``make_site("breezy", seed)``) -> ``site.nc``, the
  truth: only the simulator reads it (the demonstrations' flights, the final flights);
- ``demos``: GA-RF demonstrations flown in the site, with flight logs -> ``demos.nc``;
- ``plot``: mission 0's expert plan and flight -> ``expert_plan.png``;
- ``fit``: the world model with its site level (the wind, from the logs) -> ``model.nc``;
- ``wind``: the learned wind map beside the true wind, and its RMSE -> ``site_wind.png``;
- ``plan``: a held-out mission planned on the model's predicted leg times and in still
  air (the same model, ``use_site=False``), both flown in the site -> ``plan.json``,
  ``plan.png``;
- ``simulate``: an online run with a new target and a lost UAV -> ``simulation/``.

This module makes the site and hands it to the flights; the fit and the planner get only
the demonstrations and the model.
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
from hgm.errors import InputError
from hgm.fileio import atomic_path, check_output_dir

#: The built-in mission set: small enough for about two minutes on 2 cores.
QUICK = {"missions": 20, "targets": 20, "uavs": 3, "obstacles": 3}
#: The site level's grid and NUTS (:class:`hgm.site_level.SiteFitConfig`): small, so the
#: fit stays within the budget; the learned map keeps its shape (its RMSE is reported).
SITE_FIT = {"nx": 10, "ny": 10, "chains": 2, "warmup": 150, "samples": 150}
#: The held-out mission planned and flown at the end (the size of ``hgm bench --site``):
#: at 20 targets the two plans often coincide or differ by less than the gusts (measured
#: on 4 held-out missions: flown ratio 0.93 to 1.02), at 50 the wind decides more (0.94-0.98).
HELD_OUT = {"targets": 50, "uavs": 5, "obstacles": 3}
#: The kind of the built-in site (:func:`hgm.sim.site.make_site`).
SITE_KIND = "breezy"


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


def _site(ctx: Context) -> str:
    import numpy as np

    from hgm.sim.site import make_site, save_site

    site = make_site(SITE_KIND, ctx.seed)
    path = ctx.out / "site.nc"
    save_site(site, path)
    ctx.results["site"] = path
    peak = float(np.hypot(site.u, site.v).max())
    return f"{SITE_KIND} site, wind up to {peak:.1f} m/s (the truth: only the flights read it) -> {path}"


def _demos(ctx: Context) -> str:
    from hgm.cli.demos import progress_bar
    from hgm.sim.demos import DemoConfig, generate_demos
    from hgm.sim.demos.flight_log import DemoSite

    config = DemoConfig(seed=ctx.seed, site=DemoSite.load(ctx.results["site"]), **QUICK)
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
    return (f"{summary.missions} demonstrations in the site with flight logs ({config.targets} "
            f"targets, {config.uavs} UAVs, {config.obstacles} obstacles) -> {summary.path}")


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
    from hgm.site_level import SiteFitConfig

    config = FitConfig(samples=100, chains=2, warmup=300, draws=300)
    f = SITE_FIT
    site_config = SiteFitConfig(nx=f["nx"], ny=f["ny"], chains=f["chains"], warmup=f["warmup"],
                                samples=f["samples"], seed=ctx.seed)
    result = fit_world_model(load_demos(ctx.results["demos"]), config=config, seed=ctx.seed,
                             site_config=site_config)
    path = ctx.out / "model.nc"
    save_model(result, path)
    ctx.results["model"] = path
    d = result.site.diagnostics if result.site is not None else None
    site = ("" if d is None else f", site level in {result.info['seconds_site']:.1f} s (r_hat max "
            f"{d.r_hat_max:.2f}, {d.divergences} divergences)")
    return (f"world model fitted on {result.info['n_missions']} demonstrations: word levels in "
            f"{result.info['seconds_total']:.1f} s{site} -> {path}")


def _wind(ctx: Context) -> str:
    from hgm.cli.quickstart_aif import load_quick_model
    from hgm.sim.site import load_site
    from hgm.site_diagnose import map_rmse, save_wind_map

    level = load_quick_model(ctx).site
    if level is None:
        raise InputError(f"quickstart: the model at {ctx.results['model']} has no site level")
    truth = load_site(ctx.results["site"])  # display and evaluation only
    path = ctx.out / "site_wind.png"
    m = save_wind_map(level, path, truth)
    rmse = map_rmse(m, truth)
    ctx.results["wind_rmse"] = rmse
    return (f"learned wind map beside the truth: RMSE {rmse:.2f} m/s over the cell centres "
            f"(mean learned speed {float(m.speed.mean()):.1f} m/s) -> {path}")


#: The quickstart pipeline, in order.
STEPS: list[Step] = [
    Step("site", ("site.nc",), _site),
    Step("demos", ("demos.nc",), _demos),
    Step("plot", ("expert_plan.png",), _plot),
    Step("fit", ("model.nc",), _fit),
    Step("wind", ("site_wind.png",), _wind),
    Step("plan", ("plan.json", "plan.png"), quickstart_aif.plan_step),
    Step("simulate", tuple(f"simulation/{name}" for name in quickstart_aif.SIMULATION_OUTPUTS),
         quickstart_aif.simulate_step, dirs=("simulation",)),
]


def add_parser(sub: Any) -> None:
    """Register ``hgm quickstart``."""
    p = sub.add_parser(
        "quickstart", help="small end-to-end run with built-in defaults",
        description=f"Run the pipeline on a small built-in mission set in a {SITE_KIND} site "
                    f"({QUICK['missions']} demonstrations with flight logs, {QUICK['targets']} "
                    f"targets, {QUICK['uavs']} UAVs): " + ", ".join(s.name for s in STEPS)
                    + ". Shows what the model learned: the learned wind map beside the true "
                      "wind (site_wind.png) and a held-out mission ("
                    + f"{HELD_OUT['targets']} targets, {HELD_OUT['uavs']} UAVs) planned on "
                      "the model's predicted flight times beside the still-air plan, both "
                      "flown in the site (plan.png, plan.json: both flown completion times and the "
                      "predicted one). Only the flights read the site file.")
    p.add_argument("-o", "--output", default="quickstart", help="output directory (default quickstart)")
    p.add_argument("--force", action="store_true", help="overwrite existing files in the directory")
    add_seed(p)
    add_workers(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run every step, printing one line per step (with its wall time)."""
    out = check_output_dir(args.output, [name for s in STEPS for name in s.outputs], args.force,
                           dirs=[name for s in STEPS for name in s.dirs])
    out.mkdir(exist_ok=True)
    ctx = Context(out=out, seed=args.seed, workers=args.workers, quiet=args.quiet, results={})
    t0 = time.perf_counter()
    for i, step in enumerate(STEPS, 1):
        t_step = time.perf_counter()
        summary = step.run(ctx)
        print(f"[{i}/{len(STEPS)}] {step.name}: {summary} [{time.perf_counter() - t_step:.1f} s]",
              flush=True)
    print(f"quickstart done in {time.perf_counter() - t0:.1f} s; files in {out}/")
    return 0
