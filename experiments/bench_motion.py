"""Benchmark: potential field alone against potential field plus GTSAM smoothing.

Scenarios are ``random_mission(seed, n_targets, uavs=Q, n_static_obstacles=10,
n_dynamic_obstacles=5)`` flown in closed loop (:func:`hgm.inference.control.guarded_motion.run_guarded`)
on noisy measurements; a draw that :func:`~hgm.inference.control.guarded_motion.check_scenario`
rejects (a dynamic obstacle parking on a target or the depot: infeasible) is replaced by
the next seed of its stream, and the number of replacements is reported. Routes come
from the expert planner (``--routes planner``, the default: GA-RF, :mod:`hgm.sim.expert`,
on each scenario's mission with the small seeded budget :data:`PLANNER_GA`; blind: it
prices legs in still air, as no site model is given to it here, and knows only the
mission's obstacles) or from the simple sector allocation (``--routes sector``: the
figure of the runs before the planner's routes).

Modes: ``raw`` (potential field acting on raw measurements: the baseline),
``smoothed`` (fixed-lag smoother estimates, collision prediction, the smoother's
corrected command and the safety filter), optionally ``truth`` (oracle states) and the
ablations ``smoothed-nofilter`` (no safety filter), ``smoothed-noplan`` (no plan step),
``smoothed-estonly`` (the smoother only estimates) and ``smoothed-noescape`` (the
safety filter without its escape look-ahead).

With ``--site KIND`` every scenario flies in ``make_site(KIND, seed)`` (true wind, OU
gusts, hidden obstacles sensed within range; a draw with a hidden obstacle within
``d0 / 2`` of the depot or a target is replaced like the others) and the smoother
carries the wind as a latent (``--wind-sigma``, m/s per sqrt(s)). Collisions count the
hidden obstacles too.

Reported per (Q, mode): collisions (UAV-UAV and UAV-obstacle below d_min, airborne),
minimum separation and clearance, total path length, log dimensionless jerk, position
RMSE of the controller's states over the measurement RMSE (``rmse/z``; ``lag/z``: the same
for the fixed-lag smoothed positions, the estimator's window - 1 steps back, which the
controller does not act on), smoothing-step time
(update + plan; median and max) and whole-step time, the latter also as a ratio to a
baseline step measured in the same process (one still-air potential-field step,
:func:`hgm.sim.motion.step`, of the same swarm), targets reached, GTSAM failures, and how
often each layer of the loop acted (:class:`hgm.inference.control.loop.Counts`);
then the smoothed/raw ratios measured in the same run.

    python experiments/bench_motion.py                 # quick: Q = 5, 10, 2 scenarios each
    python experiments/bench_motion.py --uavs 5,10,20,50 --scenarios 2 --dynamic exit
    python experiments/bench_motion.py --acceptance -o accept.json
        # the issue's target: 200 scenarios, Q = 10, 25 targets, gusty site with hidden
        # obstacles, mode smoothed; plus 2 scenarios at Q = 50 for the step time
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

# experiments/ on the path also when a test loads this file by its path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse, record  # noqa: E402

from hgm.errors import InputError  # noqa: E402
from hgm.fileio import check_writable, write_json_atomic  # noqa: E402
from hgm.inference.control.guarded_motion import (  # noqa: E402
    WORD_RULES,
    GuardConfig,
    check_scenario,
    flight_metrics,
    run_guarded,
    sector_routes,
)
from hgm.inference.control.world import truth_mission  # noqa: E402
from hgm.inference.estimation.estimator import EstimatorConfig  # noqa: E402
from hgm.inference.estimation.sensing import SensorConfig  # noqa: E402
from hgm.sim.expert.config import GARFConfig  # noqa: E402
from hgm.sim.mission import DynamicObstacle, Mission, random_mission  # noqa: E402
from hgm.sim.motion import MotionConfig, SwarmState  # noqa: E402
from hgm.sim.motion import step as field_step  # noqa: E402
from hgm.sim.scenario import DEFAULT_WIND_SIGMA  # noqa: E402
from hgm.sim.site import SITE_KINDS, Site, check_hidden_clear, make_site  # noqa: E402

#: GA-RF's budget for the benchmark's routes (``--routes planner``): about 0.05 s per
#: scenario at Q = 10 with 25 targets, so 200 scenarios stay affordable; seeded by the
#: scenario's mission seed.
PLANNER_GA = GARFConfig(population=10, offspring=10, generations=30, sweep_starts=4)

#: Layer counts of the loop reported per scenario (``GuardedFlight.extra["layers"]``).
LAYERS = ("word_switches", "repulsive_steps", "plan_corrections", "filtered", "escapes",
          "detours", "hidden_sensed", "launch_holds")


def _exit_area(o: DynamicObstacle, mission: Mission) -> DynamicObstacle:
    """The same obstacle, its course continued at the same speed until it is ``d0``
    beyond the area's border (it leaves instead of parking)."""
    (t0, x0, y0), (t1, x1, y1) = o.waypoints[-2], o.waypoints[-1]
    a, b = np.array([x0, y0]), np.array([x1, y1])
    step = b - a
    dur = t1 - t0
    if np.linalg.norm(step) == 0 or dur <= 0:
        return o
    w, h = mission.area
    pad = o.radius + mission.d0 + 1.0
    s_hi = []
    for k, (lo, hi) in enumerate(((-pad, w + pad), (-pad, h + pad))):
        if step[k] > 0:
            s_hi.append((hi - b[k]) / step[k])
        elif step[k] < 0:
            s_hi.append((lo - b[k]) / step[k])
    s = max(min(s_hi), 0.0)
    end = b + s * step
    return DynamicObstacle(o.radius, (*o.waypoints,
                                      (t1 + s * dur, float(end[0]), float(end[1]))))


def site_seed(seed: int) -> int:
    """The site's seed for mission seed ``seed``: an independent stream (the same integer
    would correlate the site's hidden obstacles with the mission's targets)."""
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])


def make_scenario(seed: int, uavs: int, n_targets: int, dynamic: str = "reject",
                  site: str | None = None) -> tuple[Mission, Site | None, int, int]:
    """A feasible mission of seed stream ``seed``: (mission, site, seed used, rejected draws).

    ``dynamic="reject"``: the first draw that :func:`check_scenario` accepts;
    ``"exit"``: the first draw, with every dynamic obstacle continuing its course out of
    the area instead of parking (needed for many targets, where a parked obstacle
    almost always lands within ``d0`` of one). With ``site`` (a kind of
    :func:`make_site`) the draw also needs every hidden obstacle ``d0 / 2`` clear of the
    depot and the targets.
    """
    for j in range(1000):
        s = seed + 1_000_003 * j
        m = random_mission(s, n_targets=n_targets, uavs=uavs, n_static_obstacles=10,
                           n_dynamic_obstacles=5)
        if dynamic == "exit":
            m = m.replace(dynamic_obstacles=tuple(_exit_area(o, m)
                                                  for o in m.dynamic_obstacles))
        st = None if site is None else make_site(site, site_seed(s), area=m.area)
        try:
            check_scenario(m)
            if st is not None:
                check_hidden_clear(st, m.depot, m.targets, margin=0.5 * m.d0)
        except InputError:
            continue
        return m, st, s, j
    raise InputError(f"no feasible scenario in seed stream {seed}")


def baseline_step_ms(mission: Mission, repeats: int = 50) -> float:
    """Median wall time (ms) of one still-air potential-field step of the whole swarm
    (:func:`hgm.sim.motion.step`, every UAV flying, away from the depot): the baseline
    the loop's step time is reported against, measured in the same process."""
    q = mission.uavs
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.0, 1.0, (q, 2)) * np.asarray(mission.area)
    state = SwarmState(pos, np.zeros((q, 2)), 0.0)
    goals = mission.targets[np.arange(q) % mission.n_targets]
    fly, cfg = np.ones(q, dtype=bool), MotionConfig(dt=0.25)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        field_step(state, goals, mission, cfg, fly)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def scenario_routes(mission: Mission, kind: str, seed: int) -> list[list[int]]:
    """The routes the scenario flies: ``"planner"``, GA-RF (:data:`PLANNER_GA`, seeded by
    ``seed``, straight-line prices: blind to the site); ``"sector"``, :func:`sector_routes`."""
    if kind == "planner":
        from hgm.sim.expert.garf import solve

        return [list(r) for r in solve(mission, PLANNER_GA, seed=seed).routes]
    if kind == "sector":
        return sector_routes(mission)
    raise InputError(f"routes must be planner or sector, got {kind!r}")


def run_scenario(job: dict[str, Any]) -> list[dict[str, Any]]:
    """Fly one scenario in every requested mode; one row of metrics per mode."""
    m, site, used, rejected = make_scenario(job["seed"], job["uavs"], job["targets"],
                                            job["dynamic"], job.get("site"))
    routes = scenario_routes(m, job["routes"], used)
    rows = []
    for mode in job["modes"]:
        base, _, variant = mode.partition("-")
        extra = {"": {}, "nofilter": {"safety_filter": False}, "noplan": {"use_plan": False},
                 "estonly": {"use_plan": False, "safety_filter": False},
                 "noescape": {"escape_horizon": 0.0}}
        if variant not in extra:
            raise InputError(f"unknown mode variant {variant!r} in {mode!r}")
        cfg = GuardConfig(mode=base, max_time=job["max_time"], **extra[variant],
                          word_rule=job.get("word_rule", "threshold"),
                          sensor=SensorConfig(sigma=job["sigma"]),
                          estimator=EstimatorConfig(sigma_meas=job["sigma"],
                                                    wind_sigma=job.get("wind_sigma", 0.0)))
        t0 = time.perf_counter()
        f = run_guarded(m, routes, cfg, seed=job["seed"], site=site)
        met = flight_metrics(truth_mission(m, site), f)
        met.update({k: int(f.extra["layers"][k]) for k in LAYERS})
        met.update(mode=mode, uavs=job["uavs"], seed=job["seed"], mission_seed=used,
                   rejected=rejected, wall_seconds=time.perf_counter() - t0,
                   step_ms_median=float(np.median(f.step_seconds) * 1e3),
                   step_ms_max=float(f.step_seconds.max() * 1e3),
                   detours=int(f.extra["detours"]), filtered=int(f.extra["filtered"]),
                   flight_time=float(f.t[-1]), baseline_ms=baseline_step_ms(m),
                   site=job.get("site") or "still air", routes=job["routes"])
        met["step_over_baseline"] = met["step_ms_median"] / met["baseline_ms"]
        rows.append(met)
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary row per (Q, mode)."""
    out = []
    keys = sorted({(r["uavs"], r["mode"]) for r in rows})
    for q, mode in keys:
        rs = [r for r in rows if r["uavs"] == q and r["mode"] == mode]
        reached = sum(r["targets_reached"] for r in rs)
        total = sum(r["n_targets"] for r in rs)
        out.append({
            "uavs": q, "mode": mode, "scenarios": len(rs),
            "rejected_draws": sum(r["rejected"] for r in rs),
            "uav_collisions": sum(r["uav_collisions"] for r in rs),
            "obstacle_collisions": sum(r["obstacle_collisions"] for r in rs),
            "scenarios_with_collision": sum(r["collisions"] > 0 for r in rs),
            "min_separation": min(r["min_separation"] for r in rs),
            "min_obstacle_clearance": min(r["min_obstacle_clearance"] for r in rs),
            "path_length_median": float(np.median([r["total_distance"] for r in rs])),
            "ldlj_median": float(np.nanmedian([r["log_dimensionless_jerk"] for r in rs])),
            "rmse_over_meas": float(np.mean([r["position_rmse"] / r["measurement_rmse"]
                                             for r in rs])),
            "smoothed_rmse_over_meas": _nanmean([r["smoothed_position_rmse"] / r["measurement_rmse"]
                                                 for r in rs]),
            "smoothing_ms_median": float(np.median([r["estimator_ms_median"] for r in rs])),
            "smoothing_ms_max": float(max(r["estimator_ms_max"] for r in rs)),
            "step_ms_median": float(np.median([r["step_ms_median"] for r in rs])),
            "targets_reached": reached / total,
            "failures": sum(r["failures"] for r in rs),
            "detours": sum(r["detours"] for r in rs),
            "filtered": sum(r["filtered"] for r in rs),
            "flight_time_median": float(np.median([r["flight_time"] for r in rs])),
            "baseline_ms_median": float(np.median([r["baseline_ms"] for r in rs])),
            "step_over_baseline": float(np.median([r["step_over_baseline"] for r in rs])),
            **{f"n_{k}": sum(r[k] for r in rs) for k in LAYERS},
        })
    return out


def _nanmean(values: list[float]) -> float:
    """The mean of the finite values (NaN when none: modes without a smoother)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _print(summary: list[dict[str, Any]]) -> None:
    cols = [("uavs", "Q", "{:>3}"), ("mode", "mode", "{:>17}"), ("scenarios", "n", "{:>4}"),
            ("uav_collisions", "c_uav", "{:>5}"), ("obstacle_collisions", "c_obs", "{:>5}"),
            ("min_separation", "min_sep", "{:>7.1f}"),
            ("min_obstacle_clearance", "min_clr", "{:>7.1f}"),
            ("path_length_median", "path_m", "{:>8.0f}"), ("ldlj_median", "ldlj", "{:>6.2f}"),
            ("rmse_over_meas", "rmse/z", "{:>6.3f}"), ("smoothed_rmse_over_meas", "lag/z", "{:>6.3f}"),
            ("smoothing_ms_median", "sm_ms", "{:>6.1f}"), ("smoothing_ms_max", "sm_max", "{:>7.1f}"),
            ("step_ms_median", "step_ms", "{:>7.1f}"), ("targets_reached", "reached", "{:>8.4f}"),
            ("failures", "fail", "{:>4}"), ("detours", "detour", "{:>6}"),
            ("filtered", "filter", "{:>6}"), ("flight_time_median", "t_fly", "{:>6.0f}")]
    print(" ".join(f"{h:>{len(fmt.format(summary[0][k]))}}" for k, h, fmt in cols))
    for row in summary:
        print(" ".join(fmt.format(row[k]) for k, _, fmt in cols))
    print("\nHow often each layer acted (totals over the scenarios; UAV-steps unless said):")
    lcols = [(f"n_{k}", k) for k in LAYERS]
    print(f"{'Q':>3} {'mode':>17} " + " ".join(f"{h:>16}" for _, h in lcols)
          + f" {'step_ms':>8} {'base_ms':>8} {'ratio':>7}")
    for row in summary:
        print(f"{row['uavs']:>3} {row['mode']:>17} " + " ".join(f"{row[k]:>16}" for k, _ in lcols)
              + f" {row['step_ms_median']:>8.2f} {row['baseline_ms_median']:>8.3f}"
              f" {row['step_over_baseline']:>7.1f}")
    by = {(r["uavs"], r["mode"]): r for r in summary}
    for q in sorted({r["uavs"] for r in summary}):
        a, b = by.get((q, "smoothed")), by.get((q, "raw"))
        if a and b:
            print(f"Q={q}: smoothed/raw path length {a['path_length_median'] / b['path_length_median']:.3f}, "
                  f"rmse {a['rmse_over_meas'] / b['rmse_over_meas']:.3f}, "
                  f"collisions {a['uav_collisions'] + a['obstacle_collisions']} vs "
                  f"{b['uav_collisions'] + b['obstacle_collisions']}, "
                  f"ldlj {a['ldlj_median'] - b['ldlj_median']:+.2f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uavs", default="5,10", help="comma-separated swarm sizes Q")
    p.add_argument("--scenarios", type=int, default=None,
                   help="scenarios per Q (default 2; 200 with --acceptance)")
    p.add_argument("--targets", type=int, default=0,
                   help="targets per mission (0: max(25, 2 Q))")
    p.add_argument("--modes", default="smoothed,raw")
    p.add_argument("--routes", choices=("planner", "sector"), default="planner",
                   help="the expert planner's routes (GA-RF, blind to the site; default) or "
                        "the simple sector allocation (the earlier runs' figure)")
    p.add_argument("--word-rule", choices=WORD_RULES, default="threshold",
                   help="how the loop chooses the motion word (GuardConfig.word_rule; default "
                        "threshold)")
    p.add_argument("--sigma", type=float, default=2.0, help="measurement noise (m)")
    p.add_argument("--max-time", type=float, default=None, help="cap of each flight (s)")
    p.add_argument("--dynamic", choices=("reject", "exit"), default="reject",
                   help="infeasible draws (an obstacle parking near a target): reject the "
                        "draw, or let every dynamic obstacle leave the area")
    p.add_argument("--site", choices=SITE_KINDS, default=None,
                   help="fly every scenario in make_site(KIND, seed) (default: still air)")
    p.add_argument("--wind-sigma", type=float, default=None,
                   help="the smoother's latent-wind random walk, m/s per sqrt(s) (default "
                        f"{DEFAULT_WIND_SIGMA:g} in a site with wind, as hgm simulate; 0 in "
                        "still air)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--acceptance", action="store_true",
                   help="the issue's target run: 200 scenarios, Q = 10, 25 targets, gusty "
                        "site, mode smoothed; then --big-scenarios at Q = 50 for the step time")
    p.add_argument("--big-scenarios", type=int, default=2,
                   help="with --acceptance: scenarios at Q = 50 (step time only matters)")
    p.add_argument("-o", "--output", default=None, help="write rows and summary as JSON")
    p.add_argument("--force", action="store_true")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 scenario, 2 UAVs, 4 targets, 15 s flights")
    a = parse(p, argv)
    if a.quick:
        a.uavs, a.scenarios, a.targets, a.max_time = "2", 1, 4, 15.0
    return record(a, argv, __file__,
                  "Motion layer: GTSAM smoothing against the potential field on raw measurements", run,
                  name="bench_motion_acceptance" if a.acceptance else None)


def run(a: argparse.Namespace) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        big: list[dict[str, Any]] = []
        if a.acceptance:
            a.uavs, a.targets = "10", 25
            a.site = a.site or "gusty"
            a.modes = "smoothed" if a.modes == "smoothed,raw" else a.modes
            a.scenarios = 200 if a.scenarios is None else a.scenarios
        a.scenarios = 2 if a.scenarios is None else a.scenarios
        wind_sigma = a.wind_sigma if a.wind_sigma is not None else \
            (DEFAULT_WIND_SIGMA if a.site not in (None, "calm") else 0.0)
        if a.output:
            check_writable(a.output, a.force)
        sizes = [int(x) for x in a.uavs.split(",")]
        modes = a.modes.split(",")
        if a.scenarios < 1 or a.workers < 1 or any(q < 1 for q in sizes):
            raise InputError("--scenarios, --workers and --uavs must be positive")
        common = {"modes": modes, "routes": a.routes, "sigma": a.sigma, "dynamic": a.dynamic,
                  "site": a.site, "wind_sigma": wind_sigma, "word_rule": a.word_rule}
        jobs = [{"seed": a.seed + i, "uavs": q, "targets": a.targets or max(25, 2 * q),
                 "max_time": a.max_time, **common}
                for q in sizes for i in range(a.scenarios)]
        if a.acceptance:  # the step time at Q = 50 (100 targets, obstacles leaving the area)
            big = [{"seed": a.seed + i, "uavs": 50, "targets": 100, "max_time": 150.0,
                    **common, "dynamic": "exit"} for i in range(a.big_scenarios)]
        jobs += big
        print(f"site: {a.site or 'still air'}; smoother wind_sigma {wind_sigma:g} m/s per "
              f"sqrt(s); GNSS sigma {a.sigma:g} m; routes {a.routes}; word rule {a.word_rule}; "
              f"{a.scenarios} scenario(s) "
              f"per Q" + (f"; plus {len(big)} at Q = 50 (flights capped at 150 s: step time only)"
                          if big else ""))
        rows: list[dict[str, Any]] = []
        t0 = time.perf_counter()
        if a.workers > 1:
            with mp.get_context("spawn").Pool(a.workers) as pool:
                for i, rs in enumerate(pool.imap_unordered(run_scenario, jobs)):
                    rows.extend(rs)
                    _progress(i + 1, len(jobs), rs, t0)
        else:
            for i, job in enumerate(jobs):
                rs = run_scenario(job)
                rows.extend(rs)
                _progress(i + 1, len(jobs), rs, t0)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    summary = summarise(rows)
    _print(summary)
    if a.acceptance:
        _verdict(summary)
    if a.output:
        write_json_atomic(a.output, {"args": vars(a), "summary": summary, "rows": rows})
    return 0


def _verdict(summary: list[dict[str, Any]]) -> None:
    """The issue's acceptance targets against the figures of this run."""
    by = {(r["uavs"], r["mode"]): r for r in summary}
    a, big = by.get((10, "smoothed")), by.get((50, "smoothed"))
    if a is None:
        return
    print(f"\nAcceptance (Q = 10, {a['scenarios']} scenarios): UAV-UAV collisions "
          f"{a['uav_collisions']} (target 0), UAV-obstacle {a['obstacle_collisions']} (target 0, "
          f"hidden included); targets reached {100 * a['targets_reached']:.2f} % (target >= 99); "
          f"position RMSE / GNSS noise {a['rmse_over_meas']:.3f} (target <= 0.5; the filtered "
          f"estimates the controller acts on; fixed-lag smoothed, window - 1 steps back, "
          f"{a['smoothed_rmse_over_meas']:.3f}); median step "
          f"{a['step_ms_median']:.1f} ms (target 20) = {a['step_over_baseline']:.0f} x the "
          f"baseline step")
    if big is not None:
        print(f"Q = 50 ({big['scenarios']} scenarios): median step {big['step_ms_median']:.1f} ms "
              f"(target 150) = {big['step_over_baseline']:.0f} x the baseline step")


def _progress(i: int, n: int, rows: list[dict[str, Any]], t0: float) -> None:
    brief = ", ".join(f"{r['mode']}: c={r['collisions']} reached={r['targets_reached']}/"
                      f"{r['n_targets']}" for r in rows)
    print(f"[{i}/{n} {time.perf_counter() - t0:.0f}s] Q={rows[0]['uavs']} seed={rows[0]['seed']} "
          f"{brief}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
