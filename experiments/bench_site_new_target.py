"""A new target in a site: eqs. 6 + 8 on predicted leg times against a GA-RF re-solve.

On held-out missions planned by the site-level planner, one new target appears at
t = 0 and is absorbed by eqs. 6 + 8 pricing legs with the model's predicted leg times
(:mod:`hgm.inference.bench.site_replan`). Prints the ratio of its predicted completion to
GA-RF re-solving the N + 1 mission on the same predicted times (median, 95 % bootstrap
interval), and the absorb's time (median wall and CPU ms) beside the re-solve's.

    python experiments/bench_site_new_target.py --model breezy_model.nc [--missions 20]

``--prior-site`` replaces the model's site level by a prior-only one over the mission
area (for a model without one: the smoke run).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse, record  # noqa: E402

from hgm.errors import InputError  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file with a site level (hgm fit)")
    p.add_argument("--missions", type=int, default=20)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--prior-site", action="store_true",
                   help="use a prior-only site level (a model without one)")
    p.add_argument("--quick", action="store_true", help="smoke run: 1 mission of 10 targets, 3 UAVs")
    a = parse(p, argv)
    if a.quick:
        a.missions, a.targets, a.uavs = 1, 10, 3
    return record(a, argv, __file__, "A new target in a site: eqs. 6 + 8 against a re-solve", run)


def run(a: argparse.Namespace) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        if a.missions < 1 or a.targets < a.uavs or a.uavs < 1:
            raise InputError("need --missions >= 1 and --targets >= --uavs >= 1")
        from hgm import load_model
        from hgm.inference.bench.bench import HELDOUT_SEED, bootstrap_median
        from hgm.inference.bench.site_replan import site_replan_trial
        from hgm.sim.mission import random_mission
        from hgm.site_level import prior_site_level

        wm = load_model(a.model)
        if a.prior_site:
            m0 = random_mission(HELDOUT_SEED + 70_000, a.targets, a.uavs)
            wm = replace(wm, site=prior_site_level(m0.area, m0.v_max))
        if wm.site is None:
            raise InputError(f"model {a.model} has no site level (pass --prior-site for a prior one)")
        rows = []
        for s in range(a.missions):
            m = random_mission(HELDOUT_SEED + 70_000 + s, a.targets, a.uavs)
            t0 = time.perf_counter()
            rows.append(site_replan_trial(m, wm, seed=s))
            rows[-1]["trial_seconds"] = time.perf_counter() - t0
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    ratio = bootstrap_median(np.array([r["ratio"] for r in rows]))
    wall = np.median([r["absorb_seconds"] for r in rows]) * 1e3
    cpu = np.median([r["absorb_cpu_seconds"] for r in rows]) * 1e3
    print(f"missions={a.missions} N={a.targets} Q={a.uavs} site={wm.site.kind}")
    print(f"absorbed / re-solve predicted completion: median {ratio[0]:.4f} "
          f"[{ratio[1]:.4f}, {ratio[2]:.4f}]; worst {max(r['ratio'] for r in rows):.4f}")
    print(f"absorb: median {wall:.2f} ms wall, {cpu:.2f} ms CPU (eqs. 6 + 8 with the site's leg prices)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
