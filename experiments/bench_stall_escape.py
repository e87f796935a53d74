"""The motion layer's stall escape: demonstrations' routes flown with and without it.

Every demonstration of each ``--demos`` file is flown again with the expert's routes
in its own mission, site and gust seed (the ones ``hgm demos`` used), twice in the same
process: with the stall escape of :mod:`hgm.sim.motion` and with it switched off
(``STALL_SECONDS`` infinite). Prints per file the UAVs that never land either way, the
flights that differ (every other flight must be the same, sample for sample) and, for
those, the completion times both ways.

    python experiments/bench_stall_escape.py --demos breezy_demos.nc valley_demos.nc [--missions 150]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from _results import parse, record

import hgm.sim.motion as motion
from hgm.inference.bench.site_bench import demos_settings
from hgm.sim.demos import load_demos
from hgm.sim.demos.flight_log import DemoSite
from hgm.sim.demos.generate import DemoConfig, day_site, make_mission, mission_streams


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demos", nargs="+", required=True, help="demonstrations files (hgm demos)")
    p.add_argument("--missions", type=int, default=None, help="first missions of each file (default all)")
    p.add_argument("--quick", action="store_true", help="smoke run: the first 2 missions")
    return record(parse(p, argv), argv, __file__, "Stall escape: demonstrations flown with and without it",
                  run)


def demo_config(ds: object) -> DemoConfig:
    """The DemoConfig a demonstrations file was made with: how its missions were drawn
    (:func:`hgm.inference.bench.site_bench.demos_settings`), their number and size, and
    its site (the ``config`` attribute)."""
    settings = demos_settings(ds)
    cfg = json.loads(ds.attrs["config"])  # type: ignore[attr-defined]
    site = DemoSite.load(cfg["site"]["path"]) if cfg.get("site") else None
    return DemoConfig(missions=cfg["missions"], targets=cfg["targets"], uavs=int(settings["uavs"]),
                      seed=int(settings["seed"]), obstacles=int(settings["obstacles"]),
                      distribution=settings["distribution"],
                      mission_params=dict(settings["mission_params"]), site=site)


def flights(config: DemoConfig, routes: list[list[int]], index: int) -> tuple[motion.Flight, ...]:
    """Mission ``index`` flown with its routes: with the stall escape, then without."""
    mission, site = make_mission(config, index), day_site(config, index)
    seed = mission_streams(config.seed, index).gust
    out = []
    for stall in (motion.STALL_SECONDS, float("inf")):
        keep, motion.STALL_SECONDS = motion.STALL_SECONDS, stall
        try:
            out.append(motion.fly(mission, routes, motion.MotionConfig(), site=site, seed=seed))
        finally:
            motion.STALL_SECONDS = keep
    return tuple(out)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    n_max = 2 if args.quick else args.missions
    for path in args.demos:
        ds = load_demos(path)
        config = demo_config(ds)
        route, rl = ds["route"].values, ds["route_len"].values
        n = config.missions if n_max is None else min(n_max, config.missions)
        stuck, changed = [0, 0], []
        for i in range(n):
            routes = [[int(x) for x in route[i, q, : int(rl[i, q])]] for q in range(config.uavs)]
            on, off = flights(config, routes, i)
            stuck[0] += int(np.sum(~np.isfinite(on.done)))
            stuck[1] += int(np.sum(~np.isfinite(off.done)))
            if on.pos.shape != off.pos.shape or not np.array_equal(on.pos, off.pos):
                changed.append((i, np.nanmax(np.where(np.isfinite(on.done), on.done, np.inf)),
                                np.nanmax(np.where(np.isfinite(off.done), off.done, np.inf))))
        print(f"{Path(path).name}: {n} missions, {config.uavs} UAVs each; UAVs never landed: "
              f"{stuck[0]} with the escape, {stuck[1]} without; flights that differ: {len(changed)}")
        for i, a, b in changed:
            print(f"  mission {i}: last landing {a:.1f} s with the escape, {b:.1f} s without "
                  f"(inf: a UAV never landed)")


if __name__ == "__main__":
    raise SystemExit(main())
