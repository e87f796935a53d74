"""Mid-flight re-plans against a GA-RF re-solve from the same positions (issue 13).

A held-out mission is planned by GA-RF on the planner's leg prices; at a fraction of its
planned completion the swarm is frozen where the plan puts it (:func:`midflight`: each UAV
along its legs at the predicted leg times, take-offs ``launch_interval`` apart). Then

- **a UAV is lost** (:func:`lost_uav_trial`): its remaining targets and the others' are
  re-planned by :func:`~hgm.inference.planning.replan.replan_remaining`, handed out by
  eqs. 6 + 8 (:func:`~hgm.inference.control.simulator.hand_out`), and re-solved by GA-RF
  from its own initial population on the same start-node problem with a generous budget
  (:func:`hgm.sim.expert.start_nodes.solve_from_starts`);
- **a target appears** (:func:`new_target_trial`): it is absorbed by eqs. 6 + 8 (the
  simulator's path: legs read from a table priced once per event) and the mission
  re-solved from the same positions the same way.

Every plan is priced on the same start-node matrix (the remaining flight from the
positions: predicted seconds with a site level, metres in still air), so the ratios
measure the search, not the model.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hgm.inference.control.simulator import hand_out
from hgm.inference.planning.leg_table import new_city_pricing
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.planner import mission_scale
from hgm.inference.planning.replan import replan_problem, replan_remaining, start_plan
from hgm.inference.planning.scoring import LevelTables, Weights
from hgm.inference.planning.site_outcomes import leg_pricing
from hgm.sim.expert.config import GARFConfig
from hgm.sim.expert.start_nodes import plan_cost, solve_from_starts
from hgm.sim.mission import Mission
from hgm.sim.motion import launch_times

#: GA-RF's re-solve from the same positions: a generous budget (seconds, not milliseconds).
RESOLVE_GA = GARFConfig(population=20, offspring=20, generations=300, stall_generations=100)


def midflight(mission: Mission, routes: list[list[int]], leg_times: np.ndarray, fraction: float,
              launch_interval: float = 3.0) -> tuple[np.ndarray, list[int], float]:
    """Where the plan puts the swarm at ``fraction`` of its planned completion: positions
    (Q, 2) (the depot before take-off and after landing), targets visited per UAV and the
    time (s). ``leg_times`` (N+1, N+1) s between the mission's nodes."""
    launch = launch_times(mission, routes, launch_interval)
    nodes = [np.concatenate([[0], np.asarray(r, dtype=np.int64) + 1, [0]]) for r in routes]
    legs = [leg_times[n[:-1], n[1:]] for n in nodes]
    t = fraction * max(launch[q] + legs[q].sum() for q in range(len(routes)))
    pts = mission.points
    pos = np.repeat(mission.depot[None], len(routes), 0).astype(float)
    ptr = []
    for q, (n, lg) in enumerate(zip(nodes, legs, strict=True)):
        clock = np.concatenate([[0.0], np.cumsum(lg)])
        s = t - launch[q]
        k = int(np.searchsorted(clock, s, side="right") - 1) if s > 0 else 0
        k = min(k, len(routes[q]))
        ptr.append(k)
        if 0 < s < clock[-1]:
            a = (s - clock[k]) / max(lg[k], 1e-12)
            pos[q] = pts[n[k]] + a * (pts[n[k + 1]] - pts[n[k]])
    return pos, ptr, float(t)


def lost_uav_trial(mission: Mission, wm: PlannerModel, routes: list[list[int]],
                   leg_times: np.ndarray, node_costs: np.ndarray | None, fraction: float,
                   lost: int, tabs: dict[str, LevelTables], w: Weights, seed: int,
                   budget_s: float = 0.05, resolve: GARFConfig = RESOLVE_GA) -> dict[str, Any]:
    """UAV ``lost`` lost at ``fraction`` of the planned completion (module docstring): the
    re-plan's, the hand-out's and the re-solve's objectives and seconds."""
    pos, ptr, t = midflight(mission, routes, leg_times, fraction)
    remaining = [r[p:] for r, p in zip(routes, ptr, strict=True)]
    alive = np.ones(mission.uavs, bool)
    alive[lost] = False
    prob = replan_problem(mission, wm, pos, remaining, alive, node_costs=node_costs)
    res = replan_remaining(mission, wm, pos, remaining, alive, seed=seed, budget_s=budget_s,
                           node_costs=node_costs)
    check = float(plan_cost(prob.D, start_plan(prob, res.routes)).max())
    r = [list(x) for x in routes]
    orphans, r[lost] = r[lost][ptr[lost]:], r[lost][:ptr[lost]]
    _, _, ho_seconds = hand_out(wm, wm.geometry(mission), mission, r, list(ptr), orphans, alive,
                                pos, tabs, w)
    handed = [x[p:] for x, p in zip(r, ptr, strict=True)]
    t0 = time.perf_counter()
    _, ref = solve_from_starts(prob.D, prob.pts, int(alive.sum()), resolve, seed=seed)
    return {"time": t, "fraction": fraction, "remaining": int(prob.targets.size),
            "orphans": len(orphans), "replan": res.predicted_completion, "replan_check": check,
            "replan_seconds": res.seconds,
            "handout": float(plan_cost(prob.D, start_plan(prob, handed)).max()),
            "handout_seconds": ho_seconds, "resolve": ref,
            "resolve_seconds": time.perf_counter() - t0}


def new_target_trial(mission: Mission, wm: PlannerModel, routes: list[list[int]],
                     leg_times: np.ndarray, node_costs: np.ndarray | None, fraction: float,
                     target: np.ndarray, tabs: dict[str, LevelTables], w: Weights, seed: int,
                     resolve: GARFConfig = RESOLVE_GA) -> dict[str, Any]:
    """A target at ``target`` appears at ``fraction`` of the planned completion: eqs. 6 + 8
    absorb it from the mid-flight positions as the simulator does (the new city's encoding
    and leg prices, :func:`~hgm.inference.planning.leg_table.new_city_pricing`, timed with
    the decision); its objective and seconds against the re-solve's. ``node_costs``: the
    leg prices between ``mission``'s nodes (None in still air)."""
    pos, ptr, t = midflight(mission, routes, leg_times, fraction)
    m2 = mission.replace(targets=np.vstack([mission.targets, [target]]))
    city = m2.n_targets - 1
    price = None if node_costs is None else leg_pricing(wm, mission, mission_scale(mission))[0]
    heads = np.array([r[p] + 1 if p < len(r) else 0 for r, p in zip(routes, ptr, strict=True)])
    t0 = time.perf_counter()  # the simulator's pricer and cached node prices exist by now
    g2 = wm.geometry(m2)
    pricing, grown = new_city_pricing(wm, m2, pos, node_costs, heads, price=price)
    encode = time.perf_counter() - t0
    r = [list(x) for x in routes]
    alive = np.ones(mission.uavs, bool)
    _, given, seconds = hand_out(wm, g2, m2, r, list(ptr), [city], alive, pos, tabs, w,
                                 pricing=pricing)
    absorbed = [x[p:] for x, p in zip(r, ptr, strict=True)]
    prob = replan_problem(m2, wm, pos, absorbed, alive, node_costs=grown)
    t1 = time.perf_counter()
    _, ref = solve_from_starts(prob.D, prob.pts, mission.uavs, resolve, seed=seed)
    return {"time": t, "fraction": fraction, "uav": int(given[0][1]),
            "absorb": float(plan_cost(prob.D, start_plan(prob, absorbed)).max()),
            "absorb_seconds": seconds + encode, "decision_seconds": seconds, "resolve": ref,
            "resolve_seconds": time.perf_counter() - t1}
