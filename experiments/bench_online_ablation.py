"""Closed-loop ablation: does the learned world model change online outcomes?

Flies N seeded scenarios with ``hgm.inference.control.simulator.simulate`` (the online part of
the paper: motion words by eq. 9 under predicted threats, new targets absorbed by
eqs. 6 + 8, a UAV lost and its targets handed out, an obstacle appearing) with the
learned model and with the same model's uniform operators (``wm.uniform_like()``), on
the same scenario and seeds, and prints paired per-scenario comparisons.

Three arms per scenario:

- ``learned``: the learned model end to end (initial plan + online decisions);
- ``uniform``: uniform operators end to end (its own initial plan);
- ``uniform-online``: uniform operators online, but starting from the *learned* model's
  initial plan (``simulator.plan`` is patched in this process only), so ``learned`` vs
  ``uniform-online`` isolates the online decisions from the initial plan.

Scenarios (dense on purpose, so that safety is tested): 5-8 UAVs, 25-40 targets
(uniform or clustered, 50/50) in a 500-750 m square with an off-centre depot (the
mission parameters ``v_max``, ``d0``, ``d_min``, ``k_rep`` keep their defaults); 5-8
static obstacles (15-40 m) tried on segments between targets / the depot 150-450 m
apart (kept ``r + d0`` from every point, so every target stays reachable); 3-5 dynamic
obstacles (10-25 m, 3-12 m/s) crossing the area through its middle third and leaving
it (they never park); events at 5-40 s: two new targets, an obstacle (20-35 m)
appearing on such a segment, a UAV lost. Scenario ``i`` draws everything from
``SeedSequence([seed, i])``; the scenario (simulator) seed is ``seed * 1000 + i``, the
same for every arm. ``--uavs/--targets/--distribution`` change the ranges (e.g. ``--uavs
5 --targets 40-50 --distribution uniform`` stays in the only mission context the
5000-demonstration model has data for), ``--k-rep 3e6`` weakens the potential field
(a stress test in which the repulsive words matter more).

Completion time: the last landing of a UAV that was not lost (the horizon if one never
lands). Replanning time: wall time of the eqs. 6 + 8 decisions per event (median per
scenario). Mean abnormality is each run's own model's score: the learned and the uniform
operators are on different scales, so those rows are descriptive, not an outcome.

Safety metrics are recomputed from the recorded trajectories with the conventions of
``SimResult.metrics()`` (only airborne, not-yet-lost UAVs count; UAV pairs with either
UAV within ``d0`` of the depot are skipped; an appearing obstacle counts from its
appearance), but distances are minimised over the straight segment between
consecutive samples (dt = 0.5 s), not only at the samples, and close approaches
within ``d0`` are counted too. A collision is a UAV pair, or a
UAV-obstacle pair, that ever comes closer than ``d_min`` (to the boundary).

A counterfactual probe wraps ``choose_motion_words`` during the runs: at every eq. 9
decision it also asks the other model (same beliefs, same legs) and counts decisions
under threat and those where the two models disagree on the repulsive flag (the only
thing a motion word changes in the simulator's motion).

    python experiments/bench_online_ablation.py --model /work/runs/model5000.nc
    python experiments/bench_online_ablation.py --model /work/runs/model5000.nc --scenarios 20 \\
        --seed 0 --out online_ablation.json

Default run (20 scenarios x 3 arms, Kalman estimator): about 20-30 s on 2 cores (0.2-0.6 s
per simulate once the numba kernels are cached); 200 scenarios take about 3-6 min.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
from _results import parse, record

import hgm
import hgm.inference.control.simulator as simmod
from hgm.errors import InputError
from hgm.fileio import check_writable, write_json_atomic
from hgm.inference.planning.planner import tables_for
from hgm.sim.mission import random_mission
from hgm.sim.scenario import scenario_from_dict

ARMS = ("learned", "uniform", "uniform-online")


# --------------------------------------------------------------------------- scenarios
def _far_enough(c: np.ndarray, r: float, pts: np.ndarray, margin: float) -> bool:
    return bool(np.min(np.linalg.norm(pts - c, axis=1)) > r + margin)


def _on_segment_obstacle(rng: np.random.Generator, pts: np.ndarray, obstacles: list[tuple[Any, float]],
                         d0: float, radius: tuple[float, float], area: float) -> tuple[Any, float] | None:
    """A circle on (near) the segment between two of ``pts`` 150-450 m apart, kept
    ``r + d0`` from every point and ``d0`` from other obstacles' boundaries."""
    for _ in range(2000):
        i, j = rng.choice(len(pts), 2, replace=False)
        a, b = pts[i], pts[j]
        length = float(np.linalg.norm(b - a))
        if not 150.0 <= length <= 450.0:
            continue
        r = float(rng.uniform(*radius))
        u = (b - a) / length
        n = np.array([-u[1], u[0]])
        c = a + rng.uniform(0.35, 0.65) * (b - a) + rng.uniform(-0.5, 0.5) * r * n
        if not (r <= c[0] <= area - r and r <= c[1] <= area - r):
            continue
        if not _far_enough(c, r, pts, d0):
            continue
        if any(np.linalg.norm(c - np.asarray(oc)) < r + orad + d0 for oc, orad in obstacles):
            continue
        return (float(c[0]), float(c[1])), r
    return None


def _crossing(rng: np.random.Generator, area: float, depot: np.ndarray, d0: float) -> dict[str, Any]:
    """A dynamic obstacle crossing the area through its middle third and leaving it."""
    r = float(rng.uniform(10.0, 25.0))
    while True:
        ang = rng.uniform(0, 2 * math.pi)
        mid = rng.uniform(area / 3, 2 * area / 3, size=2)
        u = np.array([math.cos(ang), math.sin(ang)])
        half = area * 0.75 + r + d0  # from well outside the area to well outside it
        a, b = mid - half * u, mid + half * u
        speed = float(rng.uniform(3.0, 12.0))
        t_enter = float(rng.uniform(0.0, 40.0))  # when it passes the first point
        # start position at t = 0 must not cover the depot (it is far outside anyway)
        if np.linalg.norm(a - depot) > r + d0:
            break
    t_end = t_enter + 2 * half / speed
    return {"radius": r, "waypoints": [[t_enter, float(a[0]), float(a[1])],
                                       [t_end, float(b[0]), float(b[1])]]}


def build_scenario(seed: int, i: int, estimator: str = "kalman", horizon: float = 400.0,
                   k_rep: float | None = None, uavs_range: tuple[int, int] = (5, 8),
                   targets_range: tuple[int, int] = (25, 40), distribution: str = "mixed"
                   ) -> dict[str, Any]:
    """Scenario ``i`` as the dict :func:`scenario_from_dict` takes (module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
    area = float(rng.uniform(500.0, 750.0))
    n_targets = int(rng.integers(targets_range[0], targets_range[1] + 1))
    uavs = int(rng.integers(uavs_range[0], uavs_range[1] + 1))
    depot = rng.uniform(0.3 * area, 0.7 * area, size=2)
    mixed = "clustered" if rng.random() < 0.5 else "uniform"
    dist = mixed if distribution == "mixed" else distribution
    base = random_mission(rng, n_targets, uavs, area=(area, area), depot=tuple(depot.tolist()),
                          distribution=dist)
    while np.unique(base.targets, axis=0).shape[0] != n_targets:  # clipped clusters may collide
        base = random_mission(rng, n_targets, uavs, area=(area, area), depot=tuple(depot.tolist()),
                              distribution=dist)
    m = base.to_json()
    d0 = float(base.d0)
    # new targets first (the obstacles must not cover them either)
    new_targets: list[np.ndarray] = []
    while len(new_targets) < 2:
        p = rng.uniform(0.05 * area, 0.95 * area, size=2)
        if np.min(np.linalg.norm(base.targets - p, axis=1)) > 20.0:
            new_targets.append(p)
    pts = np.vstack([base.depot[None], base.targets, np.asarray(new_targets)])
    obstacles: list[tuple[Any, float]] = []
    n_static = int(rng.integers(5, 9))
    for _ in range(n_static):
        o = _on_segment_obstacle(rng, pts, obstacles, d0, (15.0, 40.0), area)
        if o is not None:
            obstacles.append(o)
    appear = _on_segment_obstacle(rng, pts, obstacles, d0, (20.0, 35.0), area)
    m["static_obstacles"] = [{"center": list(c), "radius": r} for c, r in obstacles]
    m["dynamic_obstacles"] = [_crossing(rng, area, base.depot, d0) for _ in range(int(rng.integers(3, 6)))]
    m["name"] = f"online-ablation-{seed}-{i}"
    if k_rep is not None:
        m["k_rep"] = float(k_rep)
    t_new = np.sort(rng.uniform(5.0, 40.0, size=2))
    events: list[dict[str, Any]] = [
        {"time": float(t_new[0]), "kind": "new_target", "position": new_targets[0].tolist()},
        {"time": float(t_new[1]), "kind": "new_target", "position": new_targets[1].tolist()},
        {"time": float(rng.uniform(10.0, 40.0)), "kind": "uav_lost", "uav": int(rng.integers(0, uavs))},
    ]
    if appear is not None:
        events.append({"time": float(rng.uniform(10.0, 40.0)), "kind": "obstacle",
                       "center": list(appear[0]), "radius": appear[1]})
    events.sort(key=lambda e: e["time"])
    return {"name": m["name"], "horizon": horizon, "dt": 0.5, "record_every": 1,
            "seed": seed * 1000 + i, "estimator": estimator, "mission": m, "events": events}


# --------------------------------------------------------------------------- metrics
def _seg_min(rel: np.ndarray) -> np.ndarray:
    """Min norm over the straight segments between consecutive samples of ``rel``
    (..., T, 2) -> (..., T - 1)."""
    a, b = rel[..., :-1, :], rel[..., 1:, :]
    d = b - a
    dd = np.sum(d * d, axis=-1)
    s = np.clip(-np.sum(a * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(a + s[..., None] * d, axis=-1)


def _min_dist(rel: np.ndarray, valid: np.ndarray) -> float:
    """Min norm of ``rel`` (T, 2) over the valid samples and over the segments between
    two consecutive valid samples; ``inf`` when no sample is valid."""
    if not valid.any():
        return math.inf
    d = float(np.linalg.norm(rel[valid], axis=-1).min())
    seg = valid[1:] & valid[:-1]
    if seg.any():
        d = min(d, float(_seg_min(rel)[seg].min()))
    return d


def safety(res: Any, scn: Any) -> dict[str, Any]:
    """Airborne-only UAV-UAV and UAV-obstacle safety (module docstring)."""
    m = res.mission
    t, pos, air = res.t, res.pos, res.airborne
    q = pos.shape[0]
    ok = air & ~(np.linalg.norm(pos - m.depot, axis=-1) < m.d0)
    min_sep, pair_coll, close = math.inf, 0, 0
    for a in range(q):
        for b in range(a + 1, q):
            d = _min_dist(pos[a] - pos[b], ok[a] & ok[b])
            if not math.isfinite(d):
                continue
            min_sep = min(min_sep, d)
            pair_coll += int(d < m.d_min)
            close += int(d < m.d0)
    # obstacles with their existence intervals
    appear = {tuple(e["center"]): e["time"] for e in res.events if e["kind"] == "obstacle"}
    cents, radii, since = [], [], []
    for o in m.static_obstacles:
        cents.append(np.broadcast_to(np.asarray(o.center, float), (t.size, 2)))
        radii.append(o.radius)
        since.append(appear.get(tuple(o.center), -math.inf))
    for o in m.dynamic_obstacles:
        cents.append(o.position(t))
        radii.append(o.radius)
        since.append(-math.inf)
    min_clear, obs_coll, obs_close, popped_on = math.inf, 0, 0, 0
    for c, r, t0 in zip(cents, radii, since, strict=True):
        exists = t >= t0 - 1e-9
        for u in range(q):
            d = _min_dist(pos[u] - c, air[u] & exists) - r
            if not math.isfinite(d):
                continue
            min_clear = min(min_clear, d)
            obs_coll += int(d < m.d_min)
            obs_close += int(d < m.d0)
            if np.isfinite(t0) and d < m.d_min:
                k = int(np.searchsorted(t, t0 - 1e-9))
                if k < t.size and air[u, k] and np.linalg.norm(pos[u, k] - c[k]) - r < m.d_min:
                    popped_on += 1  # the obstacle appeared on (or next to) the UAV
    return {"uav_collisions": pair_coll, "obstacle_collisions": obs_coll,
            "min_separation": min_sep if math.isfinite(min_sep) else None,
            "min_clearance": min_clear if math.isfinite(min_clear) else None,
            "close_pairs_d0": close, "close_obstacle_pairs_d0": obs_close,
            "obstacle_appeared_on_uav": popped_on}


def run_metrics(res: Any, scn: Any) -> dict[str, Any]:
    lost = np.zeros(res.pos.shape[0], bool)
    for e in res.events:
        if e["kind"] == "uav_lost":
            lost[e["uav"]] = True
    alive_done = res.done[~lost]
    landed_all = bool(np.isfinite(alive_done).all())
    completion = float(np.nanmax(alive_done)) if landed_all else float(scn.horizon)
    rt = [e["replan_seconds"] for e in res.events if e["kind"] in ("new_target", "uav_lost")]
    base = res.metrics()
    out = safety(res, scn)
    out.update(
        completion_time=completion, all_landed=landed_all,
        targets_reached=float(np.isfinite(res.arrival).mean()),
        repulsive_fraction=float(base["repulsive_fraction"]),
        replan_ms=1000.0 * float(np.median(rt)) if rt else None,
        replan_ms_max=1000.0 * float(np.max(rt)) if rt else None,
        abn_mission=base["abnormality_mean"]["mission"], abn_route=base["abnormality_mean"]["route"],
        abn_motion=base["abnormality_mean"]["motion"],
        repo_uav_collisions=int(base["uav_collisions"]),
        repo_obstacle_collisions=int(base["obstacle_collisions"]),
        routes_initial=res.routes_initial,
        event_choices=[[e["kind"], e.get("uav"), e.get("position_in_route"), e.get("reassigned")]
                       for e in res.events if e["kind"] != "obstacle"],
    )
    return out


# --------------------------------------------------------------------------- patches
class Probe:
    """Counterfactual eq. 9: the other model's choice on the same beliefs."""

    def __init__(self) -> None:
        self.reset(None)

    def reset(self, other: Any) -> None:
        self.other = other
        self.threat = self.ambiguous = self.disagree = self.rep_self = self.rep_other = 0


@contextlib.contextmanager
def patched(fixed_plan: Any | None, probe: Probe) -> Iterator[None]:
    """Patch ``simulator.plan`` (when ``fixed_plan``) and wrap ``choose_motion_words``."""
    orig_plan, orig_choose = simmod.plan, simmod.choose_motion_words

    def choose(wm: Any, legs: Any, p_thr: Any, **kw: Any) -> Any:
        out = orig_choose(wm, legs, p_thr, **kw)
        p_conf = kw.get("p_collision")
        p_conf = np.zeros(len(out)) if p_conf is None else np.asarray(p_conf, float)
        p_thr = np.asarray(p_thr, float)
        rep = np.asarray(wm.letter_repulsive, bool)
        threatened = (p_thr > 0) | (p_conf > 0)
        if probe.other is not None and threatened.any():
            kw2 = dict(kw, tables=tables_for(probe.other, kw["weights"].eps)["motion"])
            alt = orig_choose(probe.other, legs, p_thr, **kw2)
            for u in np.flatnonzero(threatened):
                a = bool(rep[np.asarray(out[u].chosen)].mean() > 0.5)
                b = bool(rep[np.asarray(alt[u].chosen)].mean() > 0.5)
                probe.threat += 1
                probe.ambiguous += int(0 < p_conf[u] < 1)
                probe.disagree += int(a != b)
                probe.rep_self += int(a)
                probe.rep_other += int(b)
        return out

    simmod.choose_motion_words = choose  # type: ignore[assignment]
    if fixed_plan is not None:
        simmod.plan = lambda mission, wm, cfg: fixed_plan  # type: ignore[assignment]
    try:
        yield
    finally:
        simmod.plan, simmod.choose_motion_words = orig_plan, orig_choose  # type: ignore[assignment]


# --------------------------------------------------------------------------- statistics
# metric -> (label, direction: -1 lower is better, +1 higher is better, 0 no direction)
METRICS = [
    ("uav_collisions", "UAV-UAV collisions (pairs < d_min)", -1),
    ("obstacle_collisions", "UAV-obstacle collisions (pairs < d_min)", -1),
    ("min_separation", "min UAV-UAV separation (m)", +1),
    ("min_clearance", "min obstacle clearance (m)", +1),
    ("close_pairs_d0", "UAV pairs closer than d0", -1),
    ("completion_time", "completion time (s)", -1),
    ("targets_reached", "targets reached (fraction)", +1),
    ("repulsive_fraction", "repulsive-word fraction (airborne)", 0),
    ("replan_ms", "replanning time, eqs. 6+8 (ms, median/event)", -1),
    ("abn_mission", "mean abnormality: mission", 0),
    ("abn_route", "mean abnormality: route", 0),
    ("abn_motion", "mean abnormality: motion", 0),
]


def median_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int = 2000) -> tuple[float, float, float]:
    """Median with a 95 % percentile-bootstrap interval."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    boots = np.median(rng.choice(x, size=(n_boot, x.size), replace=True), axis=1)
    return float(np.median(x)), float(np.quantile(boots, 0.025)), float(np.quantile(boots, 0.975))


def sign_test(better: int, worse: int) -> float:
    """Two-sided exact binomial sign test p-value (ties dropped)."""
    n = better + worse
    if n == 0:
        return 1.0
    k = min(better, worse)
    p = sum(math.comb(n, j) for j in range(k + 1)) / 2**n
    return min(1.0, 2 * p)


def compare(rows: list[dict[str, Any]], a: str, b: str, rng: np.random.Generator) -> list[dict[str, Any]]:
    out = []
    for key, label, direction in METRICS:
        xa = np.array([np.nan if r[a][key] is None else r[a][key] for r in rows], float)
        xb = np.array([np.nan if r[b][key] is None else r[b][key] for r in rows], float)
        ok = np.isfinite(xa) & np.isfinite(xb)
        diff = xa[ok] - xb[ok]
        tol = 1e-9 * np.maximum(1.0, np.abs(xb[ok]))
        hi, lo = int(np.sum(diff > tol)), int(np.sum(diff < -tol))
        if direction == 0:
            better, worse = math.nan, math.nan
            p = sign_test(hi, lo)
        else:
            better, worse = (hi, lo) if direction > 0 else (lo, hi)
            p = sign_test(better, worse)
        out.append({"metric": key, "label": label, "n": int(ok.sum()),
                    a: median_ci(xa[ok], rng), b: median_ci(xb[ok], rng),
                    "diff": median_ci(diff, rng), "mean_diff": float(diff.mean()) if diff.size else math.nan,
                    "higher": hi, "lower": lo, "better": better, "worse": worse, "sign_p": p})
    return out


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "-"
    if v == 0:
        return "0"
    if abs(v) >= 100:
        return f"{v:.0f}"
    if abs(v) >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def _ci(t: tuple[float, float, float]) -> str:
    return f"{_fmt(t[0])} [{_fmt(t[1])}, {_fmt(t[2])}]"


def _triple(row: dict[str, Any], key: str) -> str:
    return "/".join(_fmt(math.nan if row[a][key] is None else float(row[a][key])) for a in ARMS)


def print_table(cmp: list[dict[str, Any]], a: str, b: str, n: int) -> None:
    print(f"\n### {a} vs {b} (paired over {n} scenarios; medians [95 % bootstrap])\n")
    print(f"| metric | {a} | {b} | diff {a} - {b} | {a} better / worse / tie | sign p |")
    print("|---|---|---|---|---|---|")
    for c in cmp:
        if math.isnan(c["better"]):
            bw = f"higher {c['higher']} / lower {c['lower']} / tie {c['n'] - c['higher'] - c['lower']}"
        else:
            bw = f"{c['better']} / {c['worse']} / {c['n'] - c['better'] - c['worse']}"
        print(f"| {c['label']} | {_ci(c[a])} | {_ci(c[b])} | {_ci(c['diff'])} | {bw} | "
              f"{c['sign_p']:.3g} |")


# --------------------------------------------------------------------------- main
def _range(text: str, what: str) -> tuple[int, int]:
    try:
        lo, _, hi = text.partition("-")
        a, b = int(lo), int(hi or lo)
    except ValueError:
        raise InputError(f"{what} must be lo-hi (integers), got {text!r}") from None
    if a > b:
        raise InputError(f"{what}: lo > hi in {text!r}")
    return a, b


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="fitted world model (hgm fit output)")
    p.add_argument("--scenarios", type=int, default=20, help="number of scenarios (default 20)")
    p.add_argument("--seed", type=int, default=0, help="master seed (scenarios, simulator, bootstrap)")
    p.add_argument("--estimator", choices=("none", "kalman", "gtsam"), default="kalman",
                   help="estimator feeding the collision prediction (default kalman)")
    p.add_argument("--horizon", type=float, default=400.0, help="simulation horizon (s)")
    p.add_argument("--k-rep", type=float, default=None,
                   help="override the missions' repulsive gain (stress test: e.g. 3e6 instead of 3e7)")
    p.add_argument("--uavs", default="5-8", help="UAV count range lo-hi (default 5-8)")
    p.add_argument("--targets", default="25-40", help="target count range lo-hi (default 25-40)")
    p.add_argument("--distribution", choices=("mixed", "uniform", "clustered"), default="mixed",
                   help="targets: uniform or clustered, or a 50/50 mix per scenario (default)")
    p.add_argument("--out", default=None, help="optional JSON with every run's metrics")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 scenario, 3 UAVs, 10 targets, 60 s horizon")
    args = parse(p, argv)
    if args.quick:
        args.scenarios, args.uavs, args.targets, args.horizon = 1, "3-3", "10-10", 60.0
    return record(args, argv, __file__, "Closed-loop ablation: learned against uniform operators online",
                  run, fence=False)


def run(args: argparse.Namespace) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        if args.scenarios < 1 or args.seed < 0:
            raise InputError("--scenarios must be >= 1 and --seed >= 0")
        uavs_range, targets_range = _range(args.uavs, "--uavs"), _range(args.targets, "--targets")
        if uavs_range[0] < 1 or uavs_range[0] > targets_range[0]:
            raise InputError("need 1 <= UAVs <= targets")
        if args.out:
            check_writable(args.out, args.force)
        wm = hgm.load_model(args.model)
    except InputError as exc:
        print(f"bench_online_ablation: {exc}", file=sys.stderr)
        return 2
    wu = wm.uniform_like()
    models = {"learned": wm, "uniform": wu, "uniform-online": wu}
    other = {"learned": wu, "uniform": wm, "uniform-online": wm}
    probe = Probe()
    rows: list[dict[str, Any]] = []
    probes: dict[str, dict[str, int]] = {a: {} for a in ARMS}
    t_all = time.perf_counter()
    for i in range(args.scenarios):
        data = build_scenario(args.seed, i, args.estimator, args.horizon, args.k_rep, uavs_range,
                              targets_range, args.distribution)
        scn = scenario_from_dict(data)
        row: dict[str, Any] = {"scenario": i, "uavs": scn.mission.uavs, "targets": scn.mission.n_targets,
                               "area": scn.mission.area[0], "static": len(scn.mission.static_obstacles),
                               "dynamic": len(scn.mission.dynamic_obstacles),
                               "events": [e.to_json() for e in scn.events]}
        learned_plan: Any = None
        for arm in ARMS:
            probe.reset(other[arm])
            fixed = learned_plan if arm == "uniform-online" else None
            t0 = time.perf_counter()
            captured: dict[str, Any] = {}
            orig_plan = simmod.plan

            def capture(mission: Any, model: Any, cfg: Any, _orig: Any = orig_plan,
                        _cap: dict[str, Any] = captured) -> Any:
                _cap["plan"] = _orig(mission, model, cfg)
                return _cap["plan"]

            if arm == "learned":
                simmod.plan = capture  # type: ignore[assignment]
            try:
                with patched(fixed, probe):
                    res = simmod.simulate(scn, models[arm])
            finally:
                simmod.plan = orig_plan  # type: ignore[assignment]
            if arm == "learned":
                learned_plan = captured["plan"]
            row[arm] = run_metrics(res, scn)
            row[arm]["sim_seconds"] = time.perf_counter() - t0
            row[arm]["probe"] = {k: getattr(probe, k) for k in
                                 ("threat", "ambiguous", "disagree", "rep_self", "rep_other")}
            for k, v in row[arm]["probe"].items():
                probes[arm][k] = probes[arm].get(k, 0) + v
        same_plan = row["learned"]["routes_initial"] == row["uniform"]["routes_initial"]
        row["same_initial_routes_relabelled"] = (sorted(row["learned"]["routes_initial"])
                                                 == sorted(row["uniform"]["routes_initial"]))
        same_events = row["learned"]["event_choices"] == row["uniform-online"]["event_choices"]
        row["same_initial_plan"] = same_plan
        row["same_event_choices_online"] = same_events
        rows.append(row)
        print(f"[{i:2d}] Q={row['uavs']} N={row['targets']} area={row['area']:.0f} "
              f"obst={row['static']}+{row['dynamic']}  L/U/O: sep {_triple(row, 'min_separation')}  "
              f"clear {_triple(row, 'min_clearance')}  coll {_triple(row, 'uav_collisions')} + "
              f"{_triple(row, 'obstacle_collisions')}  T {_triple(row, 'completion_time')}  "
              f"same plan {same_plan}, same eqs. 6/8 {same_events}  "
              f"({_triple(row, 'sim_seconds')} s)", flush=True)
    wall = time.perf_counter() - t_all
    tables = _report(rows, probes, args.seed, wall)
    if args.out:
        write_json_atomic(args.out, {"args": vars(args), "rows": rows, "tables": tables,
                                     "probes": probes, "wall_seconds": wall})
    return 0


def _report(rows: list[dict[str, Any]], probes: dict[str, dict[str, int]], seed: int,
            wall: float) -> dict[str, Any]:
    """Print the paired tables, the sanity lines and the eq. 9 probe; return the tables."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 10**6]))
    n = len(rows)
    tables = {}
    for a, b in (("learned", "uniform"), ("learned", "uniform-online")):
        tables[f"{a}|{b}"] = cmp = compare(rows, a, b, rng)
        print_table(cmp, a, b, n)
    print("\nSanity (all arms): scenarios with a UAV pair closer than d0 = "
          f"{sum(any(r[a]['close_pairs_d0'] > 0 for a in ARMS) for r in rows)}/{n}; "
          f"with a UAV closer than d0 to an obstacle = "
          f"{sum(any(r[a]['close_obstacle_pairs_d0'] > 0 for a in ARMS) for r in rows)}/{n}; "
          f"obstacle appeared on a UAV: {sum(r[a]['obstacle_appeared_on_uav'] for r in rows for a in ARMS)} "
          f"runs; not all alive UAVs landed by the horizon: "
          + ", ".join(f"{a} {sum(not r[a]['all_landed'] for r in rows)}" for a in ARMS))
    print(f"Initial plan identical learned vs uniform: {sum(r['same_initial_plan'] for r in rows)}/{n} "
          f"(same routes up to UAV labels: {sum(r['same_initial_routes_relabelled'] for r in rows)}/{n}); "
          f"eq. 6/8 event decisions identical learned vs uniform-online: "
          f"{sum(r['same_event_choices_online'] for r in rows)}/{n}")
    print("SimResult.metrics() collisions (UAV-UAV + UAV-obstacle, at the samples) vs "
          "the segment-wise recount: " + ", ".join(
              f"{a} {sum(r[a]['repo_uav_collisions'] for r in rows)} + "
              f"{sum(r[a]['repo_obstacle_collisions'] for r in rows)} vs "
              f"{sum(r[a]['uav_collisions'] for r in rows)} + "
              f"{sum(r[a]['obstacle_collisions'] for r in rows)}"
              for a in ARMS))
    for a in ARMS:
        pr = probes[a]
        print(f"eq. 9 probe, {a} run: {pr['threat']} decisions under threat (p_threat or p_collision > 0), "
              f"{pr['ambiguous']} with 0 < p_collision < 1; repulsive chosen {pr['rep_self']}, "
              f"other model would choose repulsive {pr['rep_other']}; disagree on the repulsive flag "
              f"{pr['disagree']}")
    print(f"\nwall {wall:.0f} s for {n} scenarios x {len(ARMS)} arms")
    return tables


if __name__ == "__main__":
    sys.exit(main())
