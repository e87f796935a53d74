"""The site level on the real pipeline: predicted against flown tour times in a site.

    python experiments/bench_site_pipeline.py [--kinds breezy valley] [--sizes 10 30 100]
        [--targets 50] [--uavs 5] [--missions 24] [--repeats 2] [--cells 10] [--basis 6]
        [--workers 1] [--quick]

For each site kind (``make_site(kind, seed)``): ``max(--sizes)`` demonstrations in the
site (GA-RF blind, flight logs at the default GNSS 3 m / 1 Hz, :func:`generate_demos`);
every log smoothed once (:func:`smooth_wind`, per-log time measured); for each size n the
first n demonstrations' logs fit the pooled site level (:func:`fit_site_level`, with the
per-leg overhead from the logs' flown legs of the demonstrations' routes) and the
free rows (:func:`free_rows`). Held-out missions (another seed, so none is in the
demonstrations) are planned by GA-RF and flown in the true site
(:func:`fly` with ``site=``); a UAV's flown tour time is landing - take-off. Printed per
size: median |predictive mean - flown| / flown over all held-out tours and the share of
flown tours inside the 90 % predictive interval (5-95 %) for the pooled level, the free
rows and still air (error only: a point prediction), the pooled level's median 90 %
interval width and bias (median signed relative error), its error, coverage and bias
without the overhead (``strt``: the straight legs of the same field), the overhead's
posterior means, the same error for straight legs
through the true wind (the floor of any straight-leg prediction) and for those legs plus
the overhead fitted against them (``t+oh``: the site level's form with the wind known
exactly; error and bias), the repeat-flight ``floor`` (every held-out plan flown
``--repeats`` times with other gust seeds: one flight's error against a perfect mean
predictor, :func:`_tour_error.repeat_floor`; the error and coverage columns score the
first flight), ``sim``: the same plans flown (:func:`hgm.sim.motion.fly`, no gusts) in
draws of the pooled level's learned field, calibrated on the demonstrations' logged tours
(:mod:`hgm.tour_simulation`; error, coverage, width, bias, and ``p50 err``: the error of
the predictive median, the point forecast of an absolute error), then the pooled error's
decomposition (bias and spread; per leg by turn angle, true wind speed and, in a valley,
inside or outside the band: :func:`_tour_error.decompose`), the wind RMSE along
the flown paths of the smoothed log winds against the truth (``wind_at`` at the smoothed
interval midpoints, evaluation only) and of the pooled posterior mean field at the
held-out flights' positions, the fit time (smoothing of those logs + NUTS) and NUTS r_hat / bulk ESS /
divergences. A learning-curve plot goes beside the result page
(``bench_site_pipeline.png``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from _results import Recorder, add_args, fenced, finish
from _tour_error import decompose, overhead_cv, repeat_floor, true_overhead

from hgm.errors import InputError
from hgm.fileio import atomic_path
from hgm.flight_log import FlightLog
from hgm.flown_legs import flown_legs
from hgm.sim.demos import DemoConfig, generate_demos, iter_flight_logs, load_demos
from hgm.sim.demos.flight_log import DemoSite
from hgm.sim.demos.generate import make_mission, mission_streams
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.leg_times import leg_times
from hgm.sim.motion import MotionConfig, fly, launch_times
from hgm.sim.site import Site, make_site, save_site, wind_at
from hgm.site_demos import demos_tours
from hgm.site_grid import sum_by_route, tour_legs
from hgm.site_level import SiteFitConfig, StillAir, fit_site_level, free_rows
from hgm.tour_simulation import IncompleteFlight, calibrate, simulated_tours
from hgm.wind_smoother import smooth_wind

#: Offset of the held-out missions' seed from the demonstrations' seed.
HELD_OUT_SEED = 10_000
#: Demonstrations whose plans the ``sim`` predictor's calibration flies in the learned field
#: (the first ones: one flight each, about 1 s on this machine).
CALIBRATION_FLIGHTS = 200
#: Columns of the table (predictor error / coverage, RMSEs, times, NUTS).
HEAD = (f"{'kind':>6} {'demos':>5} {'logs':>5} {'pool err':>8} {'cov90':>5} {'width':>6} {'bias':>7} "
        f"{'sim err':>7} {'cov90':>5} {'width':>6} {'bias':>7} {'p50 err':>7} "
        f"{'strt err':>8} {'cov90':>5} {'bias':>7} "
        f"{'free err':>8} {'cov90':>5} {'still err':>9} {'true err':>8} {'t+oh err':>8} {'bias':>7} "
        f"{'floor':>6} {'log rmse':>8} "
        f"{'map rmse':>8} {'smooth s':>8} {'nuts s':>7} {'r_hat':>6} {'ess':>6} {'div':>4}")


def held_out(config: DemoConfig, site: Site, n: int, repeats: int = 2) -> list[dict[str, Any]]:
    """``n`` missions of ``config`` (its seed: not the demonstrations'), GA-RF plans flown
    in ``site`` ``repeats`` times, the first with the mission's gust seed, the others with
    seeds derived from it (same wind field, other gusts): mission, routes, the first
    flight's tour times ``flown`` (Q,) and positions, every flight's tour times
    ``flown_all`` (R, Q) and per flight the launch, arrival and landing times."""
    out = []
    for i in range(n):
        mission = make_mission(config, i)
        streams = mission_streams(config.seed, i)
        routes = solve(mission, config.garf, seed=streams.garf).routes
        launch = launch_times(mission, routes, config.motion.launch_interval,
                              config.motion.launch_order)
        flights, pos = [], None
        for k in range(repeats):
            gust = streams.gust if k == 0 else int(
                np.random.SeedSequence([streams.gust, k]).generate_state(1)[0])
            flight = fly(mission, routes, config.motion, site=site, seed=gust)
            if not flight.completed:
                raise RuntimeError(f"held-out mission {i}, flight {k}: the flight did not complete")
            pos = flight.pos[flight.leg >= 0] if k == 0 else pos
            flights.append({"done": flight.done - launch, "arrival": flight.arrival, "launch": launch})
        out.append({"mission": mission, "routes": routes, "flown": flights[0]["done"], "pos": pos,
                    "flown_all": np.array([f["done"] for f in flights]), "flights": flights})
    return out


class TrueStraight:
    """The floor of any straight-leg predictor (evaluation only): straight legs through
    the site's true mean wind (:func:`hgm.sim.leg_times.leg_times`), one sample."""

    def __init__(self, site: Site, airspeed: float) -> None:
        self.site, self.airspeed = site, airspeed

    def tour_times(self, depot: np.ndarray, targets: np.ndarray, routes: list[list[int]]
                   ) -> np.ndarray:
        p0, p1, owner = tour_legs(depot, targets, routes)
        legs = leg_times(lambda p: wind_at(self.site, p), p0, p1, self.airspeed)
        return sum_by_route(legs[None], owner, len(routes))


def score(model: Any, tests: list[dict[str, Any]],
          predict: Callable[[dict[str, Any]], np.ndarray | None] | None = None
          ) -> tuple[float, float, float, float, float]:
    """(median |mean prediction / flown - 1|, share of flown tours in the 90 % interval,
    median signed mean prediction / flown - 1: the bias, median interval width / flown,
    median |predictive median / flown - 1|) of ``model.tour_times`` (or of
    ``predict(test)`` (S, Q) when given; a test it returns None for is left out)."""
    rel, cover, width, rel50 = [], [], [], []
    for t in tests:
        pred = (model.tour_times(t["mission"].depot, t["mission"].targets, t["routes"])
                if predict is None else predict(t))
        if pred is None:  # the predictor could not predict this plan (it says so itself)
            continue
        rel.append(pred.mean(axis=0) / t["flown"] - 1)
        lo, mid, hi = np.percentile(pred, [5, 50, 95], axis=0)
        rel50.append(mid / t["flown"] - 1)
        cover.append((t["flown"] >= lo) & (t["flown"] <= hi))
        width.append((hi - lo) / t["flown"])
    if not rel:  # no test predicted
        return (float("nan"),) * 5
    r = np.concatenate(rel)
    return (float(np.median(np.abs(r))), float(np.mean(np.concatenate(cover))),
            float(np.median(r)), float(np.median(np.concatenate(width))),
            float(np.median(np.abs(np.concatenate(rel50)))))


def map_rmse(level: Any, site: Site, tests: list[dict[str, Any]]) -> float:
    """RMSE (m/s) of the posterior mean cell field, bilinear, at the held-out flights'
    positions against the true wind there."""
    mean = level.field.mean(axis=(0, 1))  # (C, 2)
    pos = np.concatenate([t["pos"] for t in tests])
    cells, weights = level.grid.bilinear(pos)
    est = np.einsum("nk,nkd->nd", weights, mean[cells])
    return float(np.sqrt(np.mean(np.sum((est - wind_at(site, pos)) ** 2, axis=1))))


Tour = tuple[np.ndarray, np.ndarray]
#: A demonstration's routes (target indices) and its UAVs' logged tour times (Q,).
Plan = tuple[list[list[int]], np.ndarray]


def train_logs(config: DemoConfig, path: Path, workers: int
               ) -> tuple[list[list[FlightLog]], list[list[Tour]], list[Plan]]:
    """The demonstrations of ``config`` generated into ``path``; their logs per mission,
    the route (depot, stops) each log flew, and per mission its routes (target indices)
    with each UAV's flown tour time from its log (:func:`flown_legs`, ending on the
    controller's landing circle; NaN without one)."""
    def progress(done: int, total: int) -> None:
        if done % 10 == 0 or done == total:
            print(f"  demonstrations {done}/{total}", file=sys.stderr, flush=True)

    generate_demos(path, config, workers=workers, force=True, callback=progress)
    per: list[list[FlightLog]] = [[] for _ in range(config.missions)]
    routes: list[list[Tour]] = [[] for _ in range(config.missions)]
    ds = load_demos(path)
    route, route_len = ds["route"].values, ds["route_len"].values
    plans: list[Plan] = [([[int(x) for x in route[m, q, : int(route_len[m, q])]]
                           for q in range(route.shape[1]) if q < int(ds["n_uavs"].values[m])],
                          np.full(int(ds["n_uavs"].values[m]), np.nan))
                         for m in range(config.missions)]
    for a, tour in zip(iter_flight_logs(ds), demos_tours(ds), strict=True):
        log = FlightLog(a.t, a.gnss, a.air, a.gnss_sigma, a.airspeed)
        per[a.mission].append(log)
        routes[a.mission].append(tour)
        try:
            plans[a.mission][1][a.uav] = flown_legs(
                log, *tour, landing_radius=config.motion.acceptance_radius).flown.sum()
        except InputError:
            pass  # the log does not fly its route: no calibration tour
    return per, routes, plans


def sim_score(level: Any, cal_flights: list[Any], tests: list[dict[str, Any]], motion: MotionConfig,
              seed: int) -> tuple[float, float, float, float, float]:
    """:func:`score` of the plans flown in the learned field (:mod:`hgm.tour_simulation`),
    calibrated on ``cal_flights`` (mission, routes, logged tours)."""
    cal = calibrate(level, cal_flights, motion, seed=seed)
    failed = []

    def predict(t: dict[str, Any]) -> np.ndarray | None:
        try:
            return simulated_tours(level, cal, t["mission"], t["routes"], motion, seed=seed)
        except IncompleteFlight:  # a flight in a field draw that does not complete
            failed.append(t)
            return None

    out = score(None, tests, predict)
    if failed or cal.left_out:
        print(f"sim: {len(failed)} of {len(tests)} held-out plans not predicted (a flight in a "
              f"learned field draw does not complete; the sim column is scored on the others); "
              f"{cal.left_out} logged tours left out of the calibration (same reason)", flush=True)
    return out


def run_kind(kind: str, args: argparse.Namespace, fit: SiteFitConfig, garf: GARFConfig,
             work: Path) -> list[dict[str, Any]]:
    """Every size of the learning curve for one site kind; prints a row per size."""
    site = make_site(kind, args.seed)
    save_site(site, work / f"{kind}.nc")
    base = dict(targets=args.targets, uavs=args.uavs, garf=garf, motion=MotionConfig(),
                site=DemoSite.load(work / f"{kind}.nc"))
    t0 = time.perf_counter()
    train = DemoConfig(missions=max(args.sizes), seed=args.seed, **base)
    per, routes, plans = train_logs(train, work / f"{kind}-demos.nc", args.workers)
    t_demos = time.perf_counter() - t0
    tests = held_out(DemoConfig(missions=args.missions, seed=args.seed + HELD_OUT_SEED, **base),
                     site, args.missions, args.repeats)
    print(f"{kind}: {max(args.sizes)} demonstrations in {t_demos:.0f} s; held-out "
          f"{args.missions} missions x {args.uavs} tours flown", flush=True)
    smoothed, seconds = [], []
    for logs in per:
        for lg in logs:
            t1 = time.perf_counter()
            smoothed.append(smooth_wind(lg, fit.smoother))
            seconds.append(time.perf_counter() - t1)
    area = (float(tests[0]["mission"].area[0]), float(tests[0]["mission"].area[1]))
    v = float(tests[0]["mission"].v_max)
    still, truth = score(StillAir(v), tests), score(TrueStraight(site, v), tests)
    floor = repeat_floor([t["flown_all"] for t in tests])
    print(f"{kind}: floor {floor:.4f} (each plan flown {args.repeats} times, other gusts: one "
          f"flight against the mean of the others / sqrt(1 + 1/(R - 1)), median over tours)",
          flush=True)
    print(f"{kind}: straight legs through the true wind: error {truth[0]:.4f}, bias "
          f"{truth[2]:+.4f} (the floor of a straight-leg prediction); still air: error "
          f"{still[0]:.4f}, bias {still[2]:+.4f}; gust sd {site.gust_sd:g} m/s per component "
          f"(an exact estimate of wind + gust is {np.sqrt(2) * site.gust_sd:.2f} m/s from the "
          f"mean field the log rmse compares with)", flush=True)
    rows = []
    for n in args.sizes:
        k = sum(len(p) for p in per[:n])
        logs = [lg for p in per[:n] for lg in p]
        level = fit_site_level(logs, area, fit, smoothed=smoothed[:k],
                               tours=[r for p in routes[:n] for r in p])
        lo = level.overhead
        free = free_rows(logs, area, fit, smoothed=smoothed[:k])
        d = level.diagnostics
        assert d is not None
        sw = smoothed[:k]
        mids = np.concatenate([s.midpoint for s in sw])
        err = np.concatenate([s.wind for s in sw]) - wind_at(site, mids)
        t_oh = score(true_overhead(site, v, logs, [r for p in routes[:n] for r in p],
                                   fit.pass_radius, fit.seed, fit.landing_radius), tests)
        cal = [(make_mission(train, i), *plans[i]) for i in range(min(n, CALIBRATION_FLIGHTS))]
        row = {"kind": kind, "demos": n, "logs": k, "pooled": score(level, tests),
               "sim": sim_score(level, cal, tests, base["motion"], fit.seed),
               "straight": score(replace(level, overhead=None), tests),
               "overhead": None if lo is None else (*lo.coef.mean(axis=0), float(lo.noise_sd.mean()),
                                                    lo.noise_offset),
               "free": score(free, tests), "still": still[0], "truth": truth[0],
               "true_oh": t_oh, "floor": floor,
               "log_rmse": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
               "map_rmse": map_rmse(level, site, tests), "smooth_s": float(np.sum(seconds[:k])),
               "nuts_s": d.nuts_seconds, "r_hat": d.r_hat_max, "ess": d.ess_bulk_min,
               "div": d.divergences}
        rows.append(row)
        print(line(row), flush=True)
        for text in decompose(level, site, tests, kind):
            print(text, flush=True)
        if row["overhead"] is None:
            print(f"{kind}: no overhead (fewer flown legs than it needs)", flush=True)
            continue
        print("{}: overhead a {:+.4f}, b {:+.3f} s, c {:+.3f} s/rad, d {:+.3f} s, noise sd {:.3f} s, "
              "t0 {:g} s".format(kind, *row["overhead"]), flush=True)
        mission = np.repeat(np.arange(n), [len(p) for p in per[:n]])
        cv = overhead_cv(level, logs, [r for p in routes[:n] for r in p], mission, fit.pass_radius,
                         fit.landing_radius, seed=fit.seed)
        print(f"{kind}: leg residual models, 5-fold cross-validation over the {n} missions (median "
              f"error of the logs' tours; last coefficient): "
              + "; ".join(f"{k} {e:.4f} ({c:+.3f})" for k, (e, c) in cv.items()), flush=True)
    return rows


def line(r: dict[str, Any]) -> str:
    """One table row."""
    return (f"{r['kind']:>6} {r['demos']:>5} {r['logs']:>5} {r['pooled'][0]:>8.4f} "
            f"{r['pooled'][1]:>5.2f} {r['pooled'][3]:>6.4f} {r['pooled'][2]:>+7.4f} "
            f"{r['sim'][0]:>7.4f} {r['sim'][1]:>5.2f} {r['sim'][3]:>6.4f} {r['sim'][2]:>+7.4f} "
            f"{r['sim'][4]:>7.4f} "
            f"{r['straight'][0]:>8.4f} {r['straight'][1]:>5.2f} {r['straight'][2]:>+7.4f} "
            f"{r['free'][0]:>8.4f} "
            f"{r['free'][1]:>5.2f} {r['still']:>9.4f} {r['truth']:>8.4f} {r['true_oh'][0]:>8.4f} "
            f"{r['true_oh'][2]:>+7.4f} {r['floor']:>6.4f} {r['log_rmse']:>8.2f} "
            f"{r['map_rmse']:>8.2f} {r['smooth_s']:>8.1f} {r['nuts_s']:>7.1f} {r['r_hat']:>6.3f} "
            f"{r['ess']:>6.0f} {r['div']:>4}")


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Learning curves: tour-time error and 90 % coverage against demonstrations."""
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
    for kind, style in zip(dict.fromkeys(r["kind"] for r in rows), ("-", "--"), strict=False):
        rs = [r for r in rows if r["kind"] == kind]
        n = [r["demos"] for r in rs]
        ax0.plot(n, [100 * r["pooled"][0] for r in rs], "o" + style, c="C0", label=f"pooled {kind}")
        ax0.plot(n, [100 * r["free"][0] for r in rs], "s" + style, c="C1", label=f"free rows {kind}")
        ax0.plot(n, [100 * r["sim"][0] for r in rs], "^" + style, c="C5", label=f"flown in the field {kind}")
        ax0.plot(n, [100 * r["still"] for r in rs], style, c="C2", label=f"still air {kind}")
        ax0.plot(n, [100 * r["truth"] for r in rs], style, c="C3", label=f"true wind, straight {kind}")
        ax0.plot(n, [100 * r["true_oh"][0] for r in rs], style, c="C4",
                 label=f"true wind + overhead {kind}")
        ax0.plot(n, [100 * r["floor"] for r in rs], style, c="k", label=f"repeat-flight floor {kind}")
        ax1.plot(n, [100 * r["pooled"][1] for r in rs], "o" + style, c="C0", label=f"pooled {kind}")
        ax1.plot(n, [100 * r["free"][1] for r in rs], "s" + style, c="C1", label=f"free rows {kind}")
        ax1.plot(n, [100 * r["sim"][1] for r in rs], "^" + style, c="C5", label=f"flown in the field {kind}")
    ax0.axhline(2, c="k", lw=0.8, ls=":")
    ax1.axhspan(85, 95, color="0.9")
    for ax, lab in ((ax0, "median tour-time error (%)"), (ax1, "90 % interval coverage (%)")):
        ax.set_xscale("log")
        ax.set_xlabel("demonstrations")
        ax.set_ylabel(lab)
        ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kinds", nargs="+", default=["breezy", "valley"], choices=["breezy", "valley"])
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 30, 100])
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--missions", type=int, default=24,
                   help="held-out missions per kind (8 left a median bias of +2 %% in the "
                        "valley that 24 do not: +0.1 to +0.5 %%)")
    p.add_argument("--workers", type=int, default=1, help="processes of the demos run")
    p.add_argument("--cells", type=int, default=10, help="cells per side of the site level's grid")
    p.add_argument("--basis", type=int, default=SiteFitConfig.basis,
                   help="HSGP basis functions per axis of the site level's field")
    p.add_argument("--repeats", type=int, default=2,
                   help="flights of each held-out plan (other gust seeds) for the floor; at least 2")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help="a tiny run (smoke test): its own sizes and fit (4 x 4 cells, 3 basis functions)")
    add_args(p)
    args = p.parse_args(argv)
    if args.repeats < 2:
        p.error("--repeats must be at least 2 (the floor compares flights of one plan)")
    if args.cells < 2:
        p.error("--cells must be at least 2 (a flight in the learned field needs 2 x 2 cells)")
    if args.basis < 1:
        p.error("--basis must be at least 1")
    fit = SiteFitConfig(nx=args.cells, ny=args.cells, basis=args.basis, chains=4, warmup=500,
                        samples=500, seed=args.seed)
    garf = GARFConfig.demo_default()
    if args.quick:
        args.sizes, args.targets, args.uavs, args.missions = [2], 8, 2, 1
        fit = SiteFitConfig(nx=4, ny=4, basis=3, chains=2, warmup=50, samples=50, predictive=50,
                            seed=args.seed)
        garf = GARFConfig(generations=5, population=8, offspring=8)
    args.sizes = sorted(set(args.sizes))
    with Recorder() as rec, tempfile.TemporaryDirectory() as tmp:
        print(f"N = {args.targets}, Q = {args.uavs}; fit {fit.nx} x {fit.ny} cells, {fit.basis} "
              f"basis functions per axis, {fit.chains} "
              f"chains x {fit.warmup} warmup + {fit.samples} draws; errors are fractions of the "
              f"flown tour; rmse in m/s; times in s (shared machine)")
        rows = []
        for kind in args.kinds:
            rows += run_kind(kind, args, fit, garf, Path(tmp))
        print(HEAD)
        for r in rows:
            print(line(r))
    out = finish(args, __file__, "Site level on the real pipeline: predicted vs flown tour times",
                 fenced(rec.text) + "\n![learning curve](bench_site_pipeline.png)\n", argv)
    if out is not None:
        plot(rows, out.parent / "bench_site_pipeline.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
