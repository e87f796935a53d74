"""Benchmarks: active inference vs GA-RF, Q-learning and OR-Tools, with ablations.

On held-out random missions (seeds disjoint from any demonstration seed) and on the
public min-max MTSP instances, every planner plans every mission; the table holds
medians with 95 % bootstrap intervals of completion time, total distance, minimum
separation, collisions and planning time, per-mission ratios against GA-RF, and the
share of missions where active inference beats Q-learning on both completion time
and distance. Ablations show what the world model contributes:

- ``aif``: the full planner (lambda = +1);
- ``aif-uniform``: the same with uniform operators in place of the learned ones;
- ``aif-kl-only`` / ``aif-uniform-kl-only``: abnormality only (no outcome
  preference), against the learned / a uniform reference (what the model alone
  knows of the expert's plans);
- ``aif-lam0`` / ``aif-lam-1``: plug-in KL / information seeking (lambda = -1);
- ``aif-proposal`` / ``aif-uniform-proposal``: no refinement at all, the plan is
  the best of the proposals sampled from the learned / uniform operators and scored
  (what the model contributes as a proposal distribution);
- ``aif-budget`` / ``aif-uniform-budget``: refinement cut to the local search of the
  ``BenchConfig.budget_starts`` best proposals (no crossover rounds);
- ``ga-rf-matched``: GA-RF from its own starts (sweeps, tour splits, random tours)
  with the planner's population, children and generations: the same compute as the
  planner's refinement without the world model's proposals;
- ``sweep-2opt``: a simple baseline as many candidates as the model-alone planner
  scores (``aif-kl-only``: ``proposals`` of them): the best of as many sweep splits, each
  route polished by 2-opt and or-opt (:func:`hgm.sim.expert.construction.sweep_baseline`;
  the polish is more than the model-alone planner gets).
  Uniform operators fly the targets in index order, so they are no baseline for it.

Each learned/uniform pair gets a paired per-mission ratio (learned / uniform
completion time, median with its 95 % interval) and the shares of missions where
the learned operators give a shorter / longer completion time.

Missions with more UAVs than the model's largest mission context (mtsplib m10,
m20) are planned in the nearest context (``context_extrapolated`` in the rows).

Replanning: after the plan, one new target appears at t = 0; active inference
absorbs it by eqs. 6 + 8 (timed), and its completion time is compared with
re-solving the whole N + 1 mission from scratch with GA-RF.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.fileio import read_json
from hgm.inference.planning.model_view import PlannerModel
from hgm.sim.metrics import plan_metrics
from hgm.sim.mission import Mission, load_mission, random_mission

#: First mission seed of the held-out sets (demonstrations use small seeds).
HELDOUT_SEED = 900_000
METRICS = ("completion_time", "total_distance", "min_separation", "collisions", "plan_seconds")


@dataclass(frozen=True)
class BenchConfig:
    """What to run: sizes, seeds, UAVs, OR-Tools time limit (0 = skip), ablations."""

    sizes: tuple[int, ...] = (40, 50)
    seeds: int = 20
    uavs: int = 5
    ortools_seconds: float = 10.0
    ablations: bool = True
    replan: bool = True
    ql_episodes: int = 60
    budget_starts: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.seeds < 1 or self.uavs < 1 or not self.sizes:
            raise InputError("bench needs at least one size, one seed and one UAV")
        if any(n < self.uavs for n in self.sizes):
            raise InputError("bench sizes must be at least the number of UAVs")
        if not 0 <= self.ortools_seconds < float("inf"):  # also refuses NaN
            raise InputError(f"OR-Tools time limit must be a finite number >= 0, "
                             f"got {self.ortools_seconds!r}")
        if isinstance(self.budget_starts, bool) or self.budget_starts < 1:
            raise InputError(f"bench budget_starts must be an integer >= 1, got {self.budget_starts!r}")


#: (learned, uniform) variant pairs compared per mission.
PAIRS = (("aif", "aif-uniform"), ("aif-kl-only", "aif-uniform-kl-only"),
         ("aif-proposal", "aif-uniform-proposal"),
         ("aif-budget", "aif-uniform-budget"), ("aif", "ga-rf-matched"),
         ("aif-kl-only", "sweep-2opt"))


def _variants(ablations: bool, budget_starts: int = 2) -> dict[str, dict[str, Any]]:
    """Planner variants: PlannerConfig keyword arguments, plus ``uniform`` (operators)."""
    from hgm.inference.planning.scoring import Weights

    out: dict[str, dict[str, Any]] = {"aif": {}}
    if ablations:
        out["aif-uniform"] = {"uniform": True}
        kl_only = Weights(time=0.0, distance=0.0, clearance=0.0, beta=1.0)
        out["aif-kl-only"] = {"weights": kl_only}
        out["aif-uniform-kl-only"] = {"uniform": True, "weights": kl_only}
        out["aif-lam0"] = {"weights": Weights(lam=0.0)}
        out["aif-lam-1"] = {"weights": Weights(lam=-1.0)}
        out["aif-proposal"] = {"refine": False}
        out["aif-uniform-proposal"] = {"uniform": True, "refine": False}
        out["aif-budget"] = {"refine_top": budget_starts, "generations": 0}
        out["aif-uniform-budget"] = {"uniform": True, "refine_top": budget_starts, "generations": 0}
    return out


def run_planners(mission: Mission, wm: PlannerModel, wm_uniform: PlannerModel, table: Any,
                 config: BenchConfig, seed: int) -> dict[str, dict[str, Any]]:
    """Plan ``mission`` with every planner; metrics per planner."""
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.planning.planner import PlannerConfig, plan
    from hgm.sim.baselines import ortools_mtsp
    from hgm.sim.expert.garf import GARFConfig, solve

    out: dict[str, dict[str, Any]] = {}

    def record(name: str, routes: list[list[int]], seconds: float, **extra: Any) -> None:
        m = plan_metrics(mission, routes)
        out[name] = {"completion_time": m["completion_time"], "total_distance": m["total_distance"],
                     "min_separation": m["min_separation"], "collisions": m["collisions"],
                     "plan_seconds": seconds, "routes": routes, **extra}

    for name, kw in _variants(config.ablations, config.budget_starts).items():
        model = wm_uniform if kw.get("uniform") else wm
        pc = PlannerConfig(seed=seed, **{k: v for k, v in kw.items() if k != "uniform"})
        t0 = time.perf_counter()
        p = plan(mission, model, pc)
        record(name, p.routes, time.perf_counter() - t0,
               timing={k: float(v) for k, v in p.timing.items()},
               context_extrapolated=bool(p.info.get("context_extrapolated", False)))
    t0 = time.perf_counter()
    g = solve(mission, GARFConfig(), seed=seed)
    record("ga-rf", g.routes, time.perf_counter() - t0)
    if config.ablations:
        d = PlannerConfig()
        matched = GARFConfig(population=d.refine_top, offspring=d.offspring,
                             generations=d.generations, restart_generations=d.generations + 1,
                             elite=1, sweep_starts=min(8, d.refine_top))
        t0 = time.perf_counter()
        g = solve(mission, matched, seed=seed)
        record("ga-rf-matched", g.routes, time.perf_counter() - t0)
        from hgm.sim.expert.construction import sweep_baseline

        t0 = time.perf_counter()
        record("sweep-2opt", sweep_baseline(mission, starts=d.proposals), time.perf_counter() - t0)
    t0 = time.perf_counter()
    r = ql.plan(mission, wm, table, seed=seed)
    record("qlearning", r, time.perf_counter() - t0)
    if config.ortools_seconds > 0 and ortools_mtsp.available():
        t0 = time.perf_counter()
        r = ortools_mtsp.solve(mission, config.ortools_seconds)
        record("ortools", r, time.perf_counter() - t0)
    return out


def replan_trial(mission: Mission, wm: PlannerModel, routes: list[list[int]], seed: int) -> dict[str, Any]:
    """One new target at t = 0 absorbed by eqs. 6 + 8 vs GA-RF on the N + 1 mission."""
    from hgm.inference.planning.division import new_city_uav
    from hgm.inference.planning.ordering import insertion_position
    from hgm.inference.planning.planner import mission_scale, tables_for
    from hgm.inference.planning.scoring import Weights
    from hgm.sim.expert.garf import GARFConfig, solve

    rng = np.random.default_rng(seed + 17)
    new = rng.uniform([0, 0], mission.area)
    m2 = mission.replace(targets=np.vstack([mission.targets, new]))
    w = Weights()
    tabs = tables_for(wm, w.eps)
    # warm the code paths once, then time
    for rep in range(2):
        t0 = time.perf_counter()
        c0 = time.process_time()
        g = wm.geometry(m2)
        scale = mission_scale(m2)
        r = [list(x) for x in routes]
        city = m2.n_targets - 1
        c6 = new_city_uav(wm, g, m2, r, city, tables=tabs["mission"], weights=w, scale=scale)
        u = int(c6.chosen)
        lens = np.array([plan_metrics_length(m2, x) for x in r])
        c8 = insertion_position(wm, g, m2, r[u], city, tables=tabs["route"], weights=w,
                                scale=scale, other_lengths=np.delete(lens, u))
        r[u].insert(int(c8.chosen), city)
        seconds = time.perf_counter() - t0
        cpu = time.process_time() - c0
        del rep
    ct = plan_metrics(m2, r)["completion_time"]
    gr = solve(m2, GARFConfig(), seed=seed)
    ct_g = plan_metrics(m2, gr.routes)["completion_time"]
    return {"absorb_seconds": seconds, "absorb_cpu_seconds": cpu, "completion_time": ct,
            "garf_resolve_completion": ct_g, "ratio": ct / ct_g}


def plan_metrics_length(mission: Mission, route: list[int]) -> float:
    """Closed tour length of one route."""
    if not route:
        return 0.0
    pts = np.vstack([mission.depot, mission.targets[route], mission.depot])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def bootstrap_median(x: np.ndarray, seed: int = 0, n: int = 2000) -> tuple[float, float, float]:
    """Median and its 95 % percentile-bootstrap interval."""
    x = np.asarray([v for v in x if v is not None and np.isfinite(v)], dtype=float)
    if x.size == 0:
        return (float("nan"),) * 3  # type: ignore[return-value]
    rng = np.random.default_rng(seed)
    meds = np.median(x[rng.integers(0, x.size, size=(n, x.size))], axis=1)
    return float(np.median(x)), float(np.percentile(meds, 2.5)), float(np.percentile(meds, 97.5))


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per group and planner: (median, lo, hi) of each metric, ratios vs GA-RF and OR-Tools,
    and the share of missions where aif beats Q-learning on time and on distance."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r)
    out: dict[str, Any] = {}
    for gname, rs in groups.items():
        planners = list(rs[0]["planners"])
        tab: dict[str, Any] = {}
        for p in planners:
            ent: dict[str, Any] = {}
            for m in METRICS:
                ent[m] = bootstrap_median(np.array([r["planners"][p][m] if r["planners"][p][m]
                                                    is not None else np.nan for r in rs]))
            for base in ("ga-rf", "ortools"):
                if base in rs[0]["planners"]:
                    ent[f"time_ratio_vs_{base}"] = bootstrap_median(np.array(
                        [r["planners"][p]["completion_time"] / r["planners"][base]["completion_time"]
                         for r in rs]))
            if "gap_to_best" in rs[0]:
                ent["gap_to_best"] = bootstrap_median(np.array(
                    [r["planners"][p]["max_tour_length"] / r["best"] - 1.0 for r in rs]))
            tab[p] = ent
        if "qlearning" in planners:
            wins_t = np.mean([r["planners"]["aif"]["completion_time"]
                              < r["planners"]["qlearning"]["completion_time"] for r in rs])
            wins_d = np.mean([r["planners"]["aif"]["total_distance"]
                              < r["planners"]["qlearning"]["total_distance"] for r in rs])
            wins_b = np.mean([(r["planners"]["aif"]["completion_time"]
                               < r["planners"]["qlearning"]["completion_time"])
                              and (r["planners"]["aif"]["total_distance"]
                                   < r["planners"]["qlearning"]["total_distance"]) for r in rs])
            tab["_aif_vs_ql"] = {"time": float(wins_t), "distance": float(wins_d),
                                 "both": float(wins_b)}
        pairs = {}
        for learned, uniform in PAIRS:
            if learned in planners and uniform in planners:
                ratio = np.array([r["planners"][learned]["completion_time"]
                                  / r["planners"][uniform]["completion_time"] for r in rs])
                pairs[f"{learned} / {uniform}"] = {
                    "ratio": bootstrap_median(ratio),
                    "better": float(np.mean(ratio < 1 - 1e-9)),
                    "worse": float(np.mean(ratio > 1 + 1e-9))}
        if pairs:
            tab["_learned_vs_uniform"] = pairs
        rep = [r["replan"] for r in rs if "replan" in r]
        if rep:
            tab["_replan"] = {
                "absorb_seconds": bootstrap_median(np.array([x["absorb_seconds"] for x in rep])),
                "absorb_cpu_seconds": bootstrap_median(np.array([x["absorb_cpu_seconds"]
                                                                 for x in rep])),
                "ratio_vs_garf_resolve": bootstrap_median(np.array([x["ratio"] for x in rep])),
            }
        tab["_n"] = len(rs)
        out[gname] = tab
    return out


def markdown(summary: dict[str, Any]) -> str:
    """The summary as markdown tables."""
    lines = []
    for gname, tab in summary.items():
        lines.append(f"### {gname} ({tab['_n']} missions)\n")
        cols = ["completion_time", "total_distance", "min_separation", "collisions",
                "plan_seconds", "time_ratio_vs_ga-rf", "time_ratio_vs_ortools", "gap_to_best"]
        planners = [p for p in tab if not p.startswith("_")]
        cols = [c for c in cols if any(c in tab[p] for p in planners)]
        lines.append("| planner | " + " | ".join(cols) + " |")
        lines.append("|---|" + "---|" * len(cols))
        for p in planners:
            cells = []
            for c in cols:
                v = tab[p].get(c)
                cells.append("" if v is None else f"{v[0]:.4g} [{v[1]:.4g}, {v[2]:.4g}]")
            lines.append(f"| {p} | " + " | ".join(cells) + " |")
        if "_aif_vs_ql" in tab:
            w = tab["_aif_vs_ql"]
            lines.append(f"\naif better than Q-learning: completion time {w['time']:.0%}, "
                         f"distance {w['distance']:.0%}, both {w['both']:.0%} of missions.")
        for pair, v in tab.get("_learned_vs_uniform", {}).items():
            lo, hi = v["ratio"][1], v["ratio"][2]
            lines.append(f"Completion time {pair}: median ratio {v['ratio'][0]:.4f} "
                         f"[{lo:.4f}, {hi:.4f}]; first shorter on {v['better']:.0%}, "
                         f"longer on {v['worse']:.0%} of missions.")
        if "_replan" in tab:
            r = tab["_replan"]
            lines.append(f"New target absorbed (eqs. 6 + 8) in {r['absorb_seconds'][0] * 1e3:.2f} ms "
                         f"median wall ({r['absorb_cpu_seconds'][0] * 1e3:.2f} ms CPU); "
                         f"completion time / GA-RF re-solve: "
                         f"{r['ratio_vs_garf_resolve'][0]:.3f} "
                         f"[{r['ratio_vs_garf_resolve'][1]:.3f}, {r['ratio_vs_garf_resolve'][2]:.3f}].")
        lines.append("")
    return "\n".join(lines)


def csv_text(summary: dict[str, Any]) -> str:
    """The summary as CSV: group, planner, metric, median, lo, hi."""
    lines = ["group,planner,metric,median,lo,hi"]
    for gname, tab in summary.items():
        for p, ent in tab.items():
            if p.startswith("_"):
                continue
            for m, v in ent.items():
                lines.append(f"{gname},{p},{m},{v[0]:.6g},{v[1]:.6g},{v[2]:.6g}")
    return "\n".join(lines) + "\n"


def mtsplib_missions(directory: str | Path) -> list[tuple[str, Mission, float]]:
    """(name, mission, best known longest tour) of the benchmark instances in ``directory``.

    ``best.json`` maps each instance name to an object with ``best`` (the best known
    longest tour); the instance itself is the mission file ``<name>.json``. Every file
    is read and validated here, so a broken directory fails before any planning, with
    one line naming the file.
    """
    d = Path(directory)
    if not d.is_dir():
        raise InputError(f"mtsplib directory {d} " + ("is not a directory" if d.exists()
                                                      else "not found"))
    best_file = d / "best.json"
    best = read_json(best_file, "mtsplib file")
    if not isinstance(best, dict) or not best:
        raise InputError(f"mtsplib file {best_file} must be a non-empty JSON object "
                         f"(instance name -> {{\"best\": length}})")
    out = []
    for name in sorted(best):
        entry = best[name]
        if not name or name.startswith(".") or Path(name).name != name:
            raise InputError(f"mtsplib file {best_file}: {name!r} is not an instance name")
        length = entry.get("best") if isinstance(entry, dict) else None
        if (isinstance(length, bool) or not isinstance(length, int | float)
                or not 0 < length < float("inf")):
            raise InputError(f"mtsplib file {best_file}: instance {name!r} needs 'best', the "
                             f"best known longest tour (a positive number)")
        path = d / f"{name}.json"
        try:
            mission = load_mission(path, "mtsplib instance")
        except InputError as exc:
            msg = str(exc)
            raise InputError(msg if str(path) in msg else f"mtsplib instance {path}: {msg}") from None
        out.append((name, mission, float(length)))
    return out


def run_bench(wm: PlannerModel, demos: list[tuple[Any, list[list[int]]]], config: BenchConfig,
              mtsplib: str | Path | Sequence[tuple[str, Mission, float]] | None = None,
              progress: Callable[[str], None] | None = None) -> tuple[list[dict], dict]:
    """Run everything; return raw rows and the summary. ``mtsplib``: the instance
    directory, or its instances as loaded by :func:`mtsplib_missions`."""
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.planning.planner import plan

    say = progress or (lambda _m: None)
    # load the instances before any planning: a broken directory fails at once
    instances = mtsplib_missions(mtsplib) if isinstance(mtsplib, str | Path) else mtsplib
    table = ql.train(wm, demos, ql.QLConfig(episodes=config.ql_episodes, seed=config.seed))
    wm_u = wm.uniform_like()
    # warm-up (numba, caches)
    warm = random_mission(HELDOUT_SEED - 1, config.sizes[0], config.uavs)
    plan(warm, wm)
    plan(warm, wm_u)
    rows: list[dict[str, Any]] = []
    for n in config.sizes:
        for s in range(config.seeds):
            seed = HELDOUT_SEED + 1000 * n + s
            m = random_mission(seed, n, config.uavs)
            res = run_planners(m, wm, wm_u, table, config, config.seed)
            row: dict[str, Any] = {"group": f"random N={n} Q={config.uavs}", "mission_seed": seed,
                                   "planners": res}
            if config.replan:
                row["replan"] = replan_trial(m, wm, res["aif"]["routes"], seed)
            rows.append(row)
            say(f"N={n} seed {s}: aif {res['aif']['completion_time']:.1f} s, ga-rf "
                f"{res['ga-rf']['completion_time']:.1f} s, ql {res['qlearning']['completion_time']:.1f} s")
    if instances is not None:
        cfg = replace(config, ablations=False)
        from hgm.inference.planning.planner import model_geometry

        for name, m, best in instances:
            note = model_geometry(m, wm)[1]
            if note["context_extrapolated"]:
                say(f"{name}: warning: {note['context_note']}")
            res = run_planners(m, wm, wm_u, table, cfg, config.seed)
            for p in res.values():
                p["max_tour_length"] = p["completion_time"] * m.v_max
            rows.append({"group": "mtsplib", "mission": name, "best": best, "gap_to_best": True,
                         "planners": res})
            say(f"{name}: aif gap {res['aif']['max_tour_length'] / best - 1:.3f}, ga-rf gap "
                f"{res['ga-rf']['max_tour_length'] / best - 1:.3f}")
    return rows, summarise(rows)
