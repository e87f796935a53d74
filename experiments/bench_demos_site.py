"""Cost of a demonstration in a site (flight logs) against one in still air, and file size.

Same process, one core, the same missions: ``demonstrate`` without a site (the
baseline), in a breezy site with the blind expert, and in it with the oracle expert
(GA-RF on the true leg times); interleaved mission by mission so a change in the
machine's load hits all three alike. Prints each mode's median seconds per mission and
its paired ratio to the baseline (median of per-mission ratios), then writes
``--size-missions`` missions with ``generate_demos`` with and without a site and prints
the file size per mission of each (the file's fixed overhead spread over them).

    python experiments/bench_demos_site.py               # 6 missions, N=50, Q=5
    python experiments/bench_demos_site.py --quick       # smoke run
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

from hgm.sim.demos import DemoConfig, DemoSite, demonstrate, generate_demos
from hgm.sim.expert.garf import GARFConfig
from hgm.sim.site import make_site, save_site


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=6)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size-missions", type=int, default=20,
                   help="missions of the files whose size is measured")
    p.add_argument("--quick", action="store_true", help="tiny smoke run")
    return record(parse(p, argv), argv, __file__,
                  "Demonstrations in a site: cost against still air, file size", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    garf = GARFConfig.demo_default()
    if args.quick:
        args.missions, args.targets, args.uavs, args.size_missions = 3, 12, 3, 3
        garf = GARFConfig(population=8, offspring=8, generations=10, sweep_starts=2)
    with tempfile.TemporaryDirectory() as tmp:
        site_path = Path(tmp) / "breezy.nc"
        save_site(make_site("breezy", args.seed), site_path)
        site = DemoSite.load(site_path)
        base = dict(missions=args.missions, targets=args.targets, uavs=args.uavs,
                    seed=args.seed, garf=garf, chunk_size=args.missions)
        configs = {"still air": DemoConfig(**base),
                   "site, blind": DemoConfig(**base, site=site),
                   "site, oracle": DemoConfig(**base, site=site, expert="oracle")}
        print(f"missions={args.missions} N={args.targets} Q={args.uavs} cores={os.cpu_count()} "
              f"load={os.getloadavg()[0]:.1f}")
        for c in configs.values():  # warm-up: numba caches, imports
            demonstrate(c, 0)
        times: dict[str, list[float]] = {k: [] for k in configs}
        for m in range(args.missions):
            for name, c in configs.items():
                t0 = time.perf_counter()
                demonstrate(c, m)
                times[name].append(time.perf_counter() - t0)
        ref = np.array(times["still air"])
        for name, t in times.items():
            ratio = np.median(np.array(t) / ref)
            print(f"{name:>13}: median {np.median(t):.3f} s/mission, paired ratio {ratio:.2f}")
        for name, extra in (("still air", {}), ("site, blind", {"site": site})):
            out = Path(tmp) / f"{name.replace(', ', '-').replace(' ', '-')}.nc"
            n = args.size_missions
            generate_demos(out, DemoConfig(**{**base, "missions": n, "chunk_size": n}, **extra),
                           workers=1)
            print(f"{name:>13}: file {out.stat().st_size / n / 1024:.1f} KiB/mission ({n} "
                  f"missions)")


if __name__ == "__main__":
    sys.exit(main())
