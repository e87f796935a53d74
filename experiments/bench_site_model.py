"""Benchmark of the site level on synthetic flight logs: held-out tour times.

    python experiments/bench_site_model.py [--quick] [--flights 10 30 100] [--missions 20]

Logs come from the seeded generator of ``tests/synthetic_logs.py`` (straight legs between
random waypoints at 20 m/s through an analytic breezy field: prevailing 5 m/s plus a
smooth swirl, at most about 11 m/s; GNSS 3 m at 1 Hz). Held-out missions: N targets
uniform in the area, a depot at the centre, Q = 5 routes by angular sweep; the flown tour
times integrate the true field. For each number of flights it prints the median absolute
relative tour-time error (predictive median against flown) and the share of flown tours
inside the 90 % predictive interval, for the pooled field, the free rows and still air,
plus the fit time as measured (the machine is shared: compare ratios).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _results import parse, record  # noqa: E402
from synthetic_logs import breezy, flown_leg_times, random_logs  # noqa: E402

from hgm.site_grid import tour_legs  # noqa: E402
from hgm.site_level import (  # noqa: E402
    SiteFitConfig,
    StillAir,
    fit_site_level,
    free_rows,
    smooth_logs,
)

AREA = (1000.0, 1000.0)


def missions(n_missions: int, n_targets: int, n_routes: int, seed: int):  # noqa: ANN201
    """Held-out missions: (depot, targets, routes by angular sweep) each."""
    rng = np.random.default_rng(seed)
    out = []
    depot = np.array([500.0, 500.0])
    for _ in range(n_missions):
        targets = rng.uniform(0, 1000, (n_targets, 2))
        ang = np.arctan2(*(targets - depot).T[::-1])
        order = np.argsort(ang)
        out.append((depot, targets, [list(r) for r in np.array_split(order, n_routes)]))
    return out


def flown_tours(wind, mission) -> np.ndarray:  # noqa: ANN001
    depot, targets, routes = mission
    p0, p1, owner = tour_legs(depot, targets, routes)
    return np.bincount(owner, flown_leg_times(wind, p0, p1), minlength=len(routes))


def score(model, tests, flown) -> tuple[float, float]:  # noqa: ANN001
    """(median |median prediction / flown - 1|, 90 % interval coverage) over all tours."""
    errs, cover = [], []
    for mission, f in zip(tests, flown, strict=True):
        pred = model.tour_times(*mission)
        errs.append(np.abs(np.median(pred, axis=0) / f - 1))
        lo, hi = np.percentile(pred, [5, 95], axis=0)
        cover.append((f >= lo) & (f <= hi))
    return float(np.median(np.concatenate(errs))), float(np.mean(np.concatenate(cover)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (smoke test)")
    ap.add_argument("--flights", type=int, nargs="+", default=[10, 30, 100])
    ap.add_argument("--missions", type=int, default=20)
    ap.add_argument("--targets", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    return record(parse(ap, argv), argv, __file__,
                  "Site level on synthetic logs: pooled field vs free rows vs still air", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its table."""
    config = SiteFitConfig(chains=4, warmup=300, samples=400, seed=args.seed)
    if args.quick:
        args.flights, args.missions, args.targets = [5], 3, 10
        config = SiteFitConfig(chains=1, warmup=40, samples=40, predictive=40, seed=args.seed)
    wind = breezy()
    tests = missions(args.missions, args.targets, 5, args.seed + 1000)
    flown = [flown_tours(wind, m) for m in tests]
    print(f"held-out: {args.missions} missions x 5 tours, N = {args.targets}; breezy field")
    print(f"{'flights':>7} {'pooled err':>10} {'cover90':>7} {'free err':>9} {'cover90':>7} "
          f"{'still err':>9} {'smooth s':>8} {'nuts s':>7} {'r_hat':>6} {'ess':>6} {'div':>4}")
    still = score(StillAir(20.0), tests, flown)
    for n in args.flights:
        logs, _, _ = random_logs(wind, n, seed=args.seed + n)
        t0 = time.perf_counter()
        smoothed = smooth_logs(logs, config)
        t_smooth = time.perf_counter() - t0
        site = fit_site_level(logs, AREA, config, smoothed=smoothed)
        rows = free_rows(logs, AREA, config, smoothed=smoothed)
        pooled, free = score(site, tests, flown), score(rows, tests, flown)
        d = site.diagnostics
        assert d is not None
        print(f"{n:>7} {pooled[0]:>10.4f} {pooled[1]:>7.2f} {free[0]:>9.4f} {free[1]:>7.2f} "
              f"{still[0]:>9.4f} {t_smooth:>8.1f} {d.nuts_seconds:>7.1f} {d.r_hat_max:>6.3f} "
              f"{d.ess_bulk_min:>6.0f} {d.divergences:>4}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
