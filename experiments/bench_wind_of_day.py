"""Wind of the day: online updating vs the frozen model vs the blind planner (issue 13, item 2).

Held-out missions fly on days whose strength differs from the site's mean by
``--min-deviation`` (20 %) or more, three ways in this process
(:mod:`hgm.inference.bench.wind_of_day`): ``online`` (the frozen plan flown with the
in-flight monitor: conjugate updates of the site posterior from the onboard wind
estimates, surprise, replans of the remaining mission from the mid-flight positions),
``replan`` (the same monitor with learning off: surprise replans on the frozen belief),
``frozen`` (the world model's plan, never updated) and ``blind`` (GA-RF in still air),
beside ``oracle`` (GA-RF on the day's true leg times, also started from the planned and
blind plans: the anchor, reads the truth). The monitors estimate the wind from the UAVs'
noisy GNSS fixes and air velocities only (a GTSAM smoother); their prior of the day's
variation is ``--daily-strength-sd`` / ``--daily-direction-sd`` (model-side defaults of
``hgm.site_online.DailyPrior``), never the site file's.
Printed: the paired ratios online / frozen, online / replan, frozen / blind, online /
blind and the arms against the oracle of flown completion times (median and geometric mean, each with a
95 % percentile-bootstrap interval, share below 1), replans
per mission, the surprise, and the learned against the true day multiplier. Target of
issue 13: online <= 0.97 x frozen.

Missions are drawn as the demonstrations were (``--demos``: their ``hgm demos``
settings, held-out seeds) or, without ``--demos``, by ``random_mission`` from held-out
seeds. ``--quick``: a breezy site made here, the model's site level replaced by the
prior-only one, 2 missions of 10 targets and 3 UAVs (a smoke run).

    python experiments/bench_wind_of_day.py --model breezy_model.nc --site breezy.nc \\
        --demos breezy_demos.nc --missions 40 --targets 40
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

# experiments/ on the path also when a test loads this file by its path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse, record  # noqa: E402

from hgm.errors import InputError  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file with a site level (hgm fit)")
    p.add_argument("--site", default=None, help="site file (the truth; needs daily variation)")
    p.add_argument("--demos", default=None, help="demonstrations whose mission settings to draw")
    p.add_argument("--missions", type=int, default=40)
    p.add_argument("--targets", type=int, default=40)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--min-deviation", type=float, default=0.2,
                   help="least |strength - 1| of a day")
    p.add_argument("--budget", type=float, default=1.0, help="seconds per replan")
    p.add_argument("--threshold", type=float, default=None, help="surprise threshold (nats per leg)")
    p.add_argument("--every", type=float, default=None, help="seconds between monitor calls")
    p.add_argument("--min-gain", type=float, default=None,
                   help="share of the predicted completion a replan must save to be flown")
    p.add_argument("--daily-strength-sd", type=float, default=None,
                   help="the monitor's prior sd of the day's log strength (default: DailyPrior's)")
    p.add_argument("--daily-direction-sd", type=float, default=None,
                   help="the monitor's prior sd of the day's rotation, degrees (default: DailyPrior's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help="smoke run: made breezy site, prior site level, 2 missions of 10 targets, 3 UAVs")
    a = parse(p, argv)
    if a.quick:
        a.missions, a.targets, a.uavs, a.budget = 2, 10, 3, 0.2
    elif a.site is None:
        p.error("--site is required (unless --quick)")
    return record(a, argv, __file__, "Wind of the day: online updating, frozen model, blind planner",
                  run)


def _setup(a: argparse.Namespace) -> tuple[Any, Any, list[tuple[Any, int, int]]]:
    """The world model, the site (truth) and the held-out (mission, gust seed, number)s."""
    from hgm import load_model
    from hgm.inference.bench.bench import HELDOUT_SEED
    from hgm.sim.mission import random_mission
    from hgm.sim.site import check_covers, load_site, make_site
    from hgm.site_level import prior_site_level

    if a.missions < 1 or a.uavs < 1 or a.targets < a.uavs:
        raise InputError("need --missions >= 1 and --targets >= --uavs >= 1")
    wm = load_model(a.model)
    site = make_site("breezy", a.seed) if a.quick else load_site(a.site)
    if a.quick:
        m0 = random_mission(HELDOUT_SEED + 80_000, a.targets, a.uavs)
        wm = replace(wm, site=prior_site_level(m0.area, m0.v_max))
    if getattr(wm, "site", None) is None:
        raise InputError(f"model {a.model} has no site level: fit it on demonstrations made "
                         f"with hgm demos --site")
    if a.demos is not None:
        from hgm.inference.bench.site_bench import SiteBenchConfig, demos_settings, held_out
        from hgm.sim.demos import load_demos
        from hgm.sim.demos.flight_log import DemoSite

        cfg = SiteBenchConfig(sizes=(a.targets,), missions=a.missions, seed=a.seed)
        hs = held_out(DemoSite.load(a.site), demos_settings(load_demos(a.demos)), a.targets, cfg)
        missions = [(h.mission, h.gust, h.number) for h in hs]
    else:
        missions = [(random_mission(HELDOUT_SEED + 80_000 + 1000 * a.seed + i, a.targets, a.uavs),
                     1_000 * a.seed + i, i) for i in range(a.missions)]
    for m, _, _ in missions:
        check_covers(site, m.area)
    return wm, site, missions


def run(a: argparse.Namespace) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        from hgm.inference.bench.wind_of_day import day_of, wind_of_day_trial
        from hgm.inference.control.online_flight import OnlineConfig
        from hgm.sim.seeds import child_seeds
        from hgm.site_online import DailyPrior

        wm, site, missions = _setup(a)
        given = {"threshold": a.threshold, "every": a.every, "min_gain": a.min_gain}
        prior = {"strength_sd": a.daily_strength_sd, "direction_sd_deg": a.daily_direction_sd}
        daily = DailyPrior(**{k: v for k, v in prior.items() if v is not None})
        cfg = OnlineConfig(budget_s=a.budget, daily=daily,
                           **{k: v for k, v in given.items() if v is not None})
        qs = sorted({m.uavs for m, _, _ in missions})  # --demos sets Q
        a.q_flown = str(qs[0]) if len(qs) == 1 else f"{qs[0]}-{qs[-1]}"
        a.daily = daily
        rows = []
        t0 = time.perf_counter()
        mon_seeds = child_seeds(a.seed, len(missions))
        for (m, gust, number), mon_seed in zip(missions, mon_seeds, strict=True):
            day_seed, mult = day_of(site, a.seed, number, a.min_deviation)
            r = wind_of_day_trial(m, wm, site, day_seed, gust, a.seed, cfg, monitor_seed=mon_seed)
            rows.append(r)
            f = r["flown"]
            print(f"mission {number:3d}: day x{abs(mult):.2f} {np.degrees(np.angle(mult)):+5.1f} deg, "
                  f"learned x{np.hypot(*r['m_learned']):.2f}; completion online "
                  f"{_fmt(f['online'])} replan {_fmt(f['replan'])} frozen {_fmt(f['frozen'])} "
                  f"blind {_fmt(f['blind'])} oracle {_fmt(f['oracle'])} s; "
                  f"replans {r['replans']} (flown {r['rerouted']})", file=sys.stderr, flush=True)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    report(a, rows, time.perf_counter() - t0)
    return 0


def geometric_mean_ratio(a: list[float | None], b: list[float | None], seed: int = 0,
                         n: int = 2000) -> tuple[float, float, float]:
    """Geometric mean of the paired ratios ``a_i / b_i`` and its 95 % percentile-bootstrap
    interval (pairs with a missing value dropped; informative where many ratios tie at 1)."""
    r = np.log([x / y for x, y in zip(a, b, strict=True) if x is not None and y is not None])
    if r.size == 0:
        return (float("nan"),) * 3
    boot = r[np.random.default_rng(seed).integers(0, r.size, (n, r.size))].mean(1)
    return (float(np.exp(r.mean())), float(np.exp(np.percentile(boot, 2.5))),
            float(np.exp(np.percentile(boot, 97.5))))


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.1f}"


def report(a: argparse.Namespace, rows: list[dict[str, Any]], seconds: float) -> None:
    """The page: setting, paired ratios with intervals, replans, surprise, learned days."""
    from hgm.inference.bench.bench import bootstrap_median
    from hgm.inference.bench.site_report import paired_ratio
    from hgm.inference.control.online_flight import OnlineConfig

    print(f"missions={len(rows)} N={a.targets} Q={a.q_flown} days |strength - 1| >= "
          f"{a.min_deviation:g}; replan budget {a.budget:g} s; seed {a.seed}; monitor "
          f"{OnlineConfig().every if a.every is None else a.every:g} s; daily prior "
          f"sd {a.daily.strength_sd:g} (log strength), {a.daily.direction_sd_deg:g} deg "
          f"(not the site's); {seconds:.0f} s in all\n")
    print("flown completion (s), median [95 % bootstrap]")
    for arm in ("online", "replan", "frozen", "blind", "oracle"):
        v = np.array([np.nan if r["flown"][arm] is None else r["flown"][arm] for r in rows])
        med = bootstrap_median(v, seed=a.seed)
        print(f"  {arm:7s} {med[0]:8.1f} [{med[1]:.1f}, {med[2]:.1f}]  not landed {int(np.isnan(v).sum())}")
    print("\npaired ratios of flown completion, median [95 % bootstrap], share < 1")
    for num, den in (("online", "frozen"), ("online", "replan"), ("replan", "frozen"),
                     ("frozen", "blind"), ("online", "blind"), ("frozen", "oracle"),
                     ("replan", "oracle"), ("online", "oracle"), ("blind", "oracle")):
        pr = paired_ratio([r["flown"][num] for r in rows], [r["flown"][den] for r in rows],
                          seed=a.seed)
        lo, mid, hi = pr["ratio"][1], pr["ratio"][0], pr["ratio"][2]
        gm = geometric_mean_ratio([r["flown"][num] for r in rows], [r["flown"][den] for r in rows],
                                  seed=a.seed)
        print(f"  {num} / {den}: {mid:.4f} [{lo:.4f}, {hi:.4f}]  below 1: {pr['below_1']:.2f}  "
              f"geometric mean {gm[0]:.4f} [{gm[1]:.4f}, {gm[2]:.4f}]  pairs {pr['pairs']}")
    for tag, sel in (("stronger", lambda r: np.hypot(*r["m_true"]) > 1), ("weaker",
                     lambda r: np.hypot(*r["m_true"]) < 1)):
        sub = [r for r in rows if sel(r)]
        if sub:
            pr = paired_ratio([r["flown"]["online"] for r in sub],
                              [r["flown"]["frozen"] for r in sub], seed=a.seed)
            print(f"  online / frozen on {tag} days ({len(sub)}): {pr['ratio'][0]:.4f} "
                  f"[{pr['ratio'][1]:.4f}, {pr['ratio'][2]:.4f}]")
    rep = np.array([r["replans"] for r in rows])
    flown = np.array([r["rerouted"] for r in rows])
    print(f"\nreplans per mission: mean {rep.mean():.2f} (flown {flown.mean():.2f}); missions with a "
          f"flown replan {np.mean(flown > 0):.2f}")
    rep0 = np.array([r["replans_no_learning"] for r in rows])
    flown0 = np.array([r["rerouted_no_learning"] for r in rows])
    print(f"replans per mission without learning: mean {rep0.mean():.2f} (flown "
          f"{flown0.mean():.2f}); missions with a flown replan {np.mean(flown0 > 0):.2f}")
    fs = np.array([r["first_surprise"] for r in rows])
    print(f"surprise at the first check with data: median {np.nanmedian(fs):.3f} nats per leg")
    err = [abs(np.hypot(*r["m_learned"]) - np.hypot(*r["m_true"])) / np.hypot(*r["m_true"])
           for r in rows]
    print(f"learned strength |m| vs the day's (relative to the learned mean field, so the "
          f"fit's own mean day sets the scale): median relative gap {np.median(err):.3f}")
    plan_s = np.median([r["seconds"]["plan"] for r in rows])
    fly_s = np.median([r["seconds"]["online_flight"] for r in rows])
    print(f"median seconds: plan {plan_s:.2f}, online flight (learning + replans) {fly_s:.2f}")


if __name__ == "__main__":
    sys.exit(main())
