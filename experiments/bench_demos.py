"""Throughput of ``hgm demos``: missions per second with motion, and what 5000 would take.

Baseline (same process, one core): the GA-RF expert alone on each mission. Then the
potential-field flight of the expert's routes (timed separately; ratio against the
baseline), its safety on a fine record grid (every integration step: minimum
UAV-UAV separation and obstacle clearance, collisions below d_min), and finally a
real chunked, parallel ``generate_demos`` run whose wall time gives missions/s,
the projection to 5000 missions and the file size per mission.

    python experiments/bench_demos.py                  # 20 missions, N=50, Q=5, 2 workers
    python experiments/bench_demos.py --quick          # smoke run (seconds)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import parse, record

from hgm.sim.demos import (
    DemoConfig,
    _write,
    generate_demos,
    load_demos,
    make_mission,
    mission_seeds,
)
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.metrics import trajectory_metrics
from hgm.sim.motion import MotionConfig, fly


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=20)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--obstacles", type=int, default=3)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--project", type=int, default=5000, help="missions to project to")
    p.add_argument("--quick", action="store_true", help="tiny smoke run")
    return record(parse(p, argv), argv, __file__,
                  "Throughput of hgm demos (GA-RF expert + motion)", run)


def run(args: argparse.Namespace) -> None:
    """The benchmark (module docstring); prints its figures."""
    garf = GARFConfig.demo_default()
    if args.quick:
        args.missions, args.targets, args.uavs = 4, 12, 3
        garf = GARFConfig(population=8, offspring=8, generations=10, sweep_starts=2)
    config = DemoConfig(missions=args.missions, targets=args.targets, uavs=args.uavs,
                        seed=args.seed, obstacles=args.obstacles, chunk_size=10, garf=garf)
    print(f"missions={args.missions} N={args.targets} Q={args.uavs} K={args.obstacles} "
          f"workers={args.workers} cores={os.cpu_count()} load={os.getloadavg()[0]:.1f}")

    # warm-up: numba caches, imports
    solve(make_mission(config, 0), garf, seed=0)

    ga_s, fly_s, seps, clears, coll, unreached, samples = [], [], [], [], 0, 0, []
    fine = MotionConfig(record_every=1)
    for m in range(args.missions):
        mission = make_mission(config, m)
        t0 = time.process_time()
        result = solve(mission, garf, seed=mission_seeds(config.seed, m)[1])
        t1 = time.process_time()
        flight = fly(mission, result.routes, config.motion)
        t2 = time.process_time()
        ga_s.append(t1 - t0)
        fly_s.append(t2 - t1)
        samples.append(flight.t.size)
        unreached += flight.n_unreached
        f = fly(mission, result.routes, fine)
        met = trajectory_metrics(mission, f.t, f.pos, f.done)
        seps.append(met["min_separation"] if met["min_separation"] is not None else np.inf)
        clears.append(met["min_obstacle_clearance"] if met["min_obstacle_clearance"] is not None
                      else np.inf)
        coll += met["collisions"]
    ga, mo = float(np.mean(ga_s)), float(np.mean(fly_s))
    print("per-mission costs are CPU seconds of this process (time.process_time), so other "
          "load on the machine inflates them less than wall time")
    print(f"baseline GA-RF alone: {ga:.3f} s/mission (one core)")
    print(f"motion (fly):         {mo:.3f} s/mission, max {max(fly_s):.3f} s "
          f"-> ratio motion/GA-RF = {mo / ga:.3f}; {np.mean(samples):.0f} samples/UAV")
    print(f"safety on the dt grid: min UAV separation {min(seps):.1f} m, min obstacle clearance "
          f"{min(clears):.1f} m, collisions below d_min {coll}, unreached targets {unreached}")
    serial_rate = 1.0 / (ga + mo)
    print(f"serial demos rate:    {serial_rate:.3f} missions/s per core; ideal with "
          f"{args.workers} workers {serial_rate * args.workers:.3f} missions/s")

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demos.nc"
        t0 = time.perf_counter()
        generate_demos(path, config, workers=args.workers)
        wall = time.perf_counter() - t0
        size = path.stat().st_size
        half = Path(tmp) / "half.nc"
        ds = load_demos(path)
        _write(ds.isel(mission=slice(0, args.missions // 2)), half, dict(ds.attrs))
        slope = (size - half.stat().st_size) / (args.missions - args.missions // 2)
    rate = args.missions / wall
    print(f"generate_demos:       {wall:.1f} s wall for {args.missions} missions = "
          f"{rate:.3f} missions/s (ratio to ideal {rate / (serial_rate * args.workers):.2f})")
    per_core = ga + mo
    print(f"projection {args.project} missions: {args.project / rate / 60:.1f} min at the measured "
          f"rate; {args.project * per_core / args.workers / 60:.1f} min from per-mission cost "
          f"/ {args.workers} workers (target 90 min)")
    print(f"file: {size / 1024:.0f} KiB for {args.missions} missions "
          f"({size / args.missions / 1024:.1f} KiB/mission with the fixed overhead); marginal "
          f"{slope / 1024:.1f} KiB/mission -> {(size + slope * (args.project - args.missions)) / 2**20:.0f}"
          f" MiB for {args.project} missions")


if __name__ == "__main__":
    sys.exit(main())
