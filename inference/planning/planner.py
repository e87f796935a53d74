"""The hierarchical active-inference planner: eqs. 5, 7 and 9 combined by eq. 11.

``plan(mission, wm, config)`` runs the levels top-down and returns a :class:`Plan`:

1. **Division (eq. 5).** ``proposals`` divisions are sampled from the mission
   operator (:func:`~hgm.inference.planning.division.propose_divisions`); each UAV's subset
   gets a greedy route-level order (:func:`~hgm.inference.planning.route_kernel.build_orders`),
   and every proposal is scored by ``preference + beta * (A_msn + A_rte)``.
2. **Refinement.** The ``refine_top`` best proposals are improved by the expert's
   own variation: GA-RF's local search (relocation, exchange, 2-opt* between routes,
   2-opt and or-opt inside them) and ``generations`` rounds of its crossover and
   mutation, with its repulsion penalty on straight-leg separations below ``d_min``
   (:func:`hgm.sim.expert.garf.improve_plans`), starting from the model's proposals instead
   of GA-RF's own sweep and random starts. The plan kept is the best of the refined
   population on the expert's fitness (completion time + repulsion penalty); among
   plans equal on it, eq. 11's ``preference + beta * (A_msn + A_rte)`` decides. With a
   site level the variation runs on the predicted (mean) leg times and the plan kept
   is the one of least expected free energy over the posterior samples,
   ``risk + beta * (A_msn + A_rte + lambda * I_site)``
   (:mod:`~hgm.inference.planning.site_outcomes`).
   (Ranking the population by eq. 11 alone traded up to 0.5 % of completion time
   and straight-leg clearance for more expert-like words: see the README.) With no
   outcome preference at all (``time = distance = 0``: abnormality only) there is
   nothing for the expert's variation to improve, and the plan is the best proposal.
3. **Order (eq. 7).** For the chosen division each UAV chooses its order among the
   refined one, the greedy one and orders sampled from the route operator.
4. **Motion (eq. 9).** Each leg chooses its motion word, with the threat predicted
   from the planned straight-leg separations (timed at ``v_max``; the legs' times are
   the predicted ones with a site level).
5. **Total (eq. 11).** ``A_total = A_msn + A_rte + A_mot``, reported with its risk /
   information split and the preference beside it.

Each level's :class:`~hgm.inference.planning.choice.Choice` keeps the scores of its
alternatives; ``timing`` holds the seconds spent per level.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_fields, check_integers
from hgm.errors import InputError
from hgm.inference.planning.choice import Choice, choice_terms, merge_influence, term_influence
from hgm.inference.planning.division import choose_division, mission_score, propose_divisions
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.motion_words import choose_motion_words, is_repulsive
from hgm.inference.planning.ordering import choose_orders, route_score, tour_lengths
from hgm.inference.planning.route_kernel import build_orders
from hgm.inference.planning.scoring import LevelTables, Weights, level_tables, preference
from hgm.inference.planning.site_outcomes import (
    DEFAULT_SAMPLES,
    LegTimes,
    matrix_tour_costs,
    outcome_risk,
    plan_information,
    predict_leg_times,
)
from hgm.letters import MissionGeometry
from hgm.sim.expert.garf import GARFConfig, improve_plans
from hgm.sim.mission import Mission
from hgm.sim.routes import assignment_from_routes, pad_routes
from hgm.sim.seeds import child_seeds
from hgm.world_model import LEVELS


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings (validated).

    ``weights``: scoring weights (lambda, beta, outcome weights); ``proposals``:
    divisions sampled from the mission operator; ``refine_top``: best proposals
    refined (they form the refinement's population); ``generations`` and
    ``offspring``: rounds of the expert's crossover + mutation + local search on that
    population and children per round (0 generations: local search only);
    ``order_samples``: orders sampled per UAV at the order level; ``motion``: run the
    motion level; ``seed``: all randomness.

    ``refine``: refine at all (False: the plan is the best of the model's proposals as
    sampled and scored, the ablation isolating the world model as a proposal
    distribution).

    ``use_site``: plan on the model's site level when it has one (False: on straight
    legs at ``v_max``, as in still air); ``site_samples``: posterior predictive samples
    of the leg times (:mod:`~hgm.inference.planning.site_outcomes`).
    """

    weights: Weights = field(default_factory=Weights)
    proposals: int = 32
    refine_top: int = 12
    generations: int = 4
    offspring: int = 12
    order_samples: int = 4
    motion: bool = True
    seed: int = 0
    refine: bool = True
    use_site: bool = True
    site_samples: int = DEFAULT_SAMPLES

    def __post_init__(self) -> None:
        if not isinstance(self.weights, Weights):
            raise InputError("planner weights must be a Weights")
        check_fields(self, "planner", "flag", ("refine", "motion", "use_site"))
        check_integers(self, "planner", {"proposals": (1, None), "refine_top": (1, None),
                                         "generations": (0, None), "offspring": (1, None),
                                         "order_samples": (0, None), "seed": (0, None),
                                         "site_samples": (1, None)})


@dataclass
class Plan:
    """A plan: routes (0-based targets per UAV), the level choices, scores and timing."""

    routes: list[list[int]]
    division: Choice
    orders: list[Choice]
    motion: list[list[Choice]]
    scores: dict[str, dict[str, float]]
    timing: dict[str, float]
    info: dict[str, Any] = field(default_factory=dict)

    def to_json(self, limit: int = 5) -> dict[str, Any]:
        """Per-level choices (with up to ``limit`` alternatives), scores and timing."""
        words = [[{"word": np.asarray(c.chosen).tolist(), "repulsive_fraction":
                   float(np.asarray(c.extra["repulsive_fraction"])[c.index]),
                   "p_threat": c.extra["p_threat"]} for c in legs] for legs in self.motion]
        div = self.division.to_json(limit)
        for alt in div["alternatives"]:
            alt.pop("action", None)  # assignments are long; the chosen routes say it
        div.pop("chosen", None)
        return {
            "scores": self.scores,
            "timing_seconds": self.timing,
            "levels": {
                "mission": div,
                "route": [c.to_json(limit) for c in self.orders],
                "motion": words,
            },
            **self.info,
        }


def tables_for(wm: PlannerModel, eps: float) -> dict[str, LevelTables]:
    """Closed-form per-event tables of every level (about 2 ms for a fitted model; a
    caller that plans many times builds them once and passes them to :func:`plan`)."""
    return {lvl: level_tables(np.asarray(wm.levels[lvl].concentration, float), eps)
            for lvl in LEVELS}


def mission_scale(mission: Mission) -> float:
    """Length scale of a mission: twice the mean depot-target distance."""
    return float(2 * np.linalg.norm(mission.targets - mission.depot, axis=1).mean()) or 1.0


def model_geometry(mission: Mission, wm: PlannerModel) -> tuple[Any, dict[str, Any]]:
    """The mission's geometry with a mission context the model has, and a note.

    A mission with more UAVs than the model's largest ``q`` context is mapped to the
    nearest context (the encoder clips ``q``; if the clipped context has no
    demonstration, the nearest one that has, by ``|dq|`` then the other factors);
    the note says ``context_extrapolated`` and the UAV count the context stands for.
    """
    g = wm.geometry(mission)
    level = wm.levels["mission"]
    shape = tuple(int(x) for x in level.context_shape)
    max_q = shape[0]
    note: dict[str, Any] = {"context_extrapolated": False}
    if mission.uavs <= max_q:
        return g, note
    ctx = int(g.mission_context)
    counts = np.asarray(level.counts, float).sum(1)
    if counts[ctx] == 0.0 and counts.sum() > 0.0:
        here = np.array(np.unravel_index(ctx, shape))
        seen = np.flatnonzero(counts > 0)
        there = np.array(np.unravel_index(seen, shape)).T  # (S, factors)
        gap = np.abs(there - here[None])
        key = np.lexsort(tuple(gap[:, k] for k in range(gap.shape[1] - 1, -1, -1)))
        ctx = int(seen[key[0]])
        g = g._replace(context=np.full_like(g.context, ctx))
    q_ctx = int(np.unravel_index(ctx, shape)[0]) + 1
    note = {"context_extrapolated": True, "context_uavs": q_ctx,
            "context_note": f"{mission.uavs} UAVs exceed the model's largest context "
                            f"({max_q} UAVs): planned with the {q_ctx}-UAV mission context"}
    return g, note


def check_fits(mission: Mission, wm: PlannerModel, allow_unseen: bool = True) -> None:
    """InputError when the mission cannot be encoded (no target or no UAV) or, unless
    ``allow_unseen``, its mission context ``D`` (Q, N/Q, spread), after the mapping of
    :func:`model_geometry`, has no example in the demonstrations."""
    if mission.uavs < 1 or mission.n_targets < 1:
        raise InputError(f"cannot plan a mission with {mission.uavs} UAVs and "
                         f"{mission.n_targets} targets: it needs at least one of each")
    if not allow_unseen:
        g, _ = model_geometry(mission, wm)
        if float(np.asarray(wm.levels["mission"].counts)[g.mission_context].sum()) == 0.0:
            raise InputError(
                f"the model was not built for missions like this one ({mission.uavs} UAVs, "
                f"{mission.n_targets} targets): no demonstration has its mission context; "
                f"pass --allow-unseen to plan with the prior alone")


def plan_straight_threat(mission: Mission, routes: list[list[int]], radius: float | tuple[float, ...],
                         dt: float = 1.0) -> list[np.ndarray] | list[list[np.ndarray]]:
    """Per UAV, per leg (targets then the return): 1.0 when another UAV (flying its
    straight legs at v_max) or an obstacle comes within ``radius`` during the leg.
    With a tuple of radii, one such list per radius (the positions are sampled once)."""
    from hgm.sim.metrics import sample_routes

    radii = radius if isinstance(radius, tuple) else (radius,)
    t, pos = sample_routes(mission, routes, dt)
    q = len(routes)
    near_depot = np.linalg.norm(pos - mission.depot, axis=-1) < mission.d0
    sep = np.linalg.norm(pos[:, None] - pos[None], axis=-1)  # (Q, Q, T)
    sep = np.where(near_depot[:, None] | near_depot[None, :], np.inf, sep)
    sep[np.arange(q), np.arange(q)] = np.inf
    nearest = sep.min(1)  # (Q, T)
    circles = mission.obstacle_circles(0.0)
    if circles.shape[0]:
        clear = (np.linalg.norm(pos[:, None] - circles[None, :, None, :2], axis=-1)
                 - circles[None, :, None, 2]).min(1)
        nearest = np.minimum(nearest, clear)
    legs_of = []
    for r in routes:
        pts = np.vstack([mission.depot, mission.targets[list(r)], mission.depot])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        leg = np.searchsorted(arc, np.minimum(t * mission.v_max, arc[-1]), side="right") - 1
        legs_of.append(np.clip(leg, 0, len(r)))
    outs = []
    for rad in radii:
        out = []
        for a, r in enumerate(routes):
            hit = nearest[a] < rad
            legs = np.zeros(len(r) + 1)
            np.maximum.at(legs, legs_of[a], hit.astype(float))
            out.append(legs)
        outs.append(out)
    return outs if isinstance(radius, tuple) else outs[0]


class _Setting(NamedTuple):
    """What every level of one :func:`plan` call reads."""

    mission: Mission
    wm: PlannerModel
    g: MissionGeometry
    tabs: dict[str, LevelTables]
    w: Weights
    scale: float
    legs: LegTimes | None  #: predicted leg times when the model's site level plans


def plan(mission: Mission, wm: PlannerModel, config: PlannerConfig | None = None,
         tables: dict[str, LevelTables] | None = None) -> Plan:
    """Plan ``mission`` with world model ``wm`` (module docstring); ``tables``: the
    model's :func:`tables_for` at ``config.weights.eps`` when the caller has them."""
    config = config or PlannerConfig()
    check_fits(mission, wm)
    w = config.weights
    # one stream for the model's proposals and orders, one for the expert's variation
    seed_levels, seed_refine = child_seeds(config.seed, 2)
    rng = np.random.default_rng(seed_levels)
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    tabs = tables if tables is not None else tables_for(wm, w.eps)
    g, context_note = model_geometry(mission, wm)
    site = wm.site if config.use_site else None
    legs = None if site is None else predict_leg_times(site, mission, config.site_samples)
    timing["site"] = time.perf_counter() - t0
    st = _Setting(mission, wm, g, tabs, w, mission_scale(mission), legs)
    division, orders = _mission_level(st, config.proposals, rng)
    timing["mission"] = time.perf_counter() - t0 - timing["site"]
    t1 = time.perf_counter()
    routes, refined = _refine(st, config, division, orders, seed_refine)
    timing["refine"] = time.perf_counter() - t1
    # ---- route level (eq. 7) per UAV
    t2 = time.perf_counter()
    order_choices = choose_orders(wm, g, mission, routes, tables=tabs["route"], weights=w,
                                  scale=st.scale, n_samples=config.order_samples, rng=rng,
                                  cost=None if legs is None else legs.mean)
    routes = [[int(x) for x in c.chosen] for c in order_choices]
    timing["route"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    motion_choices: list[list[Choice]] = []
    a_mot = np.zeros(3)
    if config.motion:
        motion_choices, a_mot = _motion_level(st, routes)
    timing["motion"] = time.perf_counter() - t3
    timing["total"] = time.perf_counter() - t0
    scores = _final_scores(st, routes, a_mot)
    n_rep = sum(is_repulsive(wm, c.chosen) for legs in motion_choices for c in legs)
    info = {"refined": refined, "repulsive_legs": int(n_rep), **context_note,
            "planned_on": "straight legs at v_max" if legs is None else
            f"site level ({site_kind(site)}, {legs.samples.shape[0]} predictive samples)",
            "decided": _decided(division, refined, order_choices, motion_choices, w)}
    return Plan(routes, division, order_choices, motion_choices, scores, timing, info)


def site_kind(site: Any) -> str:
    """A site level's kind for the plan file (``posterior``: fitted to logs, ``prior``)."""
    return str(getattr(site, "kind", type(site).__name__))


def _decided(division: Choice, refined: dict[str, Any], orders: list[Choice],
             motion: list[list[Choice]], w: Weights) -> dict[str, Any]:
    """Per level, what each term of the score carried in the choice (:func:`~hgm.inference.
    planning.choice.term_influence`): the pairs of candidates it reordered and whether
    it was decisive. The refinement's entry covers the choice among the refined plans."""
    b, lam = w.beta, w.lam
    out: dict[str, Any] = {"mission": term_influence(choice_terms(division, b, lam))}
    if "terms" in refined:
        t = refined["terms"]
        out["refinement"] = term_influence({k: np.asarray(t[k]) for k in
                                            ("risk", "abnormality", "information")})
    elif "population_fitness" in refined:
        out["refinement"] = {"note": "the expert's fitness decides; abnormality breaks ties",
                             "tied": refined.get("tied", 1)}
    out["route"] = merge_influence([term_influence(choice_terms(c, b, lam)) for c in orders])
    out["motion"] = merge_influence([term_influence(choice_terms(c, b, lam))
                                     for legs in motion for c in legs])
    return out


def _mission_level(st: _Setting, proposals: int, rng: np.random.Generator
                   ) -> tuple[Choice, np.ndarray]:
    """Eq. 5: ``proposals`` divisions from the operator, each UAV's greedy order, scored
    by ``preference + beta * (A_msn + A_rte)``; the choice and the orders (B * Q, L)."""
    mission, wm, g, tabs, w, scale, legs = st
    q, n = mission.uavs, mission.n_targets
    assign = propose_divisions(wm, g, mission, proposals, rng)
    members = (assign[:, None, :] == np.arange(q)[None, :, None]).reshape(-1, n)
    orders, octx, osym = build_orders(wm, g, members, tables=tabs["route"], weights=w,
                                      scale=scale)
    a_rte = tabs["route"].score(octx, osym, orders >= 0, w.lam).abnormality.reshape(-1, q).sum(1)
    if legs is None:
        pref = preference(tour_lengths(mission.targets, mission.depot, orders).reshape(-1, q),
                          scale, w)
    else:  # predicted (mean) tour times against the mission's time scale
        pref = preference(matrix_tour_costs(legs.mean, orders).reshape(-1, q),
                          scale / mission.v_max, w)
    division = choose_division(wm, g, assign, pref + w.beta * a_rte, tables=tabs["mission"],
                               weights=w)
    return division, orders


def _refine(st: _Setting, config: PlannerConfig, division: Choice, orders: np.ndarray,
            seed: int) -> tuple[list[list[int]], dict[str, Any]]:
    """The expert's variation on the model's best proposals (module docstring, step 2):
    the routes kept and what the refinement did (empty when it did not run)."""
    mission, wm, g, tabs, w, scale, legs = st
    q = mission.uavs
    if not (config.refine and (w.time > 0 or w.distance > 0)):
        # no refinement (or no outcome preference to refine on): the best proposal as
        # the world model built it and eq. 5 chose it
        b = int(division.index)
        return [[int(c) for c in row if c >= 0] for row in orders[b * q:(b + 1) * q]], {}
    top = np.argsort(division.total, kind="stable")[: config.refine_top]
    starts = [[[int(c) for c in row if c >= 0] for row in orders[b * q:(b + 1) * q]]
              for b in top]
    # the expert's objective that matches the preference: completion time (total
    # distance breaking ties) unless only the distance is preferred
    objective = "makespan" if w.time > 0 else "total"
    gcfg = GARFConfig(objective=objective, population=len(starts), offspring=config.offspring,
                      generations=config.generations,
                      restart_generations=config.generations + 1, elite=1)
    cost = None if legs is None else legs.mean
    population = improve_plans(mission, starts, gcfg, seed=seed, cost=cost, leg_times=cost)
    fit = np.array([f for _, f in population])
    refined: dict[str, Any] = {"starts": [int(b) for b in top],
                               "start_totals": [float(division.total[b]) for b in top],
                               "population_fitness": [float(f) for f in fit]}
    if legs is not None:
        k, terms = _choose_by_free_energy(st, [r for r, _ in population])
        refined.update(chosen=k, terms=terms)
        return population[k][0], refined
    # the expert's fitness (completion time + repulsion penalty) first; among plans
    # equal on it, eq. 11's score (the world model's abnormality) decides
    tied = np.flatnonzero(fit <= fit.min() + 1e-6 * max(abs(fit.min()), 1.0))
    totals = [_plan_total(wm, g, mission, population[i][0], tabs, w, scale) for i in tied]
    k = int(tied[int(np.argmin(totals))])
    refined.update(tied=len(tied), chosen=k, chosen_total=float(min(totals)))
    return population[k][0], refined


def _choose_by_free_energy(st: _Setting, plans: list[list[list[int]]]
                           ) -> tuple[int, dict[str, list[float]]]:
    """Among the refined plans, the one of least expected free energy over the site
    level's samples, ``risk + beta * (A + lambda * I_site)``
    (:mod:`~hgm.inference.planning.site_outcomes`); the index and every plan's terms."""
    mission, wm, g, tabs, w, scale, legs = st
    assert legs is not None and wm.site is not None
    time_scale = scale / mission.v_max
    risk, abn, info, done = [], [], [], []
    for routes in plans:
        r, completion = outcome_risk(mission, routes, legs.samples, time_scale, w,
                                     clearance_shortfall(mission, routes, legs.mean))
        risk.append(r)
        done.append(float(completion.mean()))
        abn.append(_plan_abnormality(wm, g, mission, routes, tabs, w.lam))
        info.append(plan_information(wm.site, mission, routes))
    total = np.asarray(risk) + w.beta * (np.asarray(abn) + w.lam * np.asarray(info))
    k = int(np.argmin(total))
    terms = {"risk": risk, "abnormality": [w.beta * a for a in abn],
             "information": [w.beta * w.lam * i for i in info], "total": total.tolist(),
             "information_nats": info, "predicted_completion": done}
    return k, terms


def _motion_level(st: _Setting, routes: list[list[int]]
                  ) -> tuple[list[list[Choice]], np.ndarray]:
    """Eq. 9 on every leg (targets then the return), the threat predicted from the
    planned straight legs; per-UAV choices and the summed (risk, info, abnormality)."""
    mission, wm, g, tabs, w, scale, legs = st
    threat, conflict = plan_straight_threat(
        mission, routes, (wm.config.threat_radius * mission.d0, mission.d0))
    _, sym, _ = wm.route_events(g, pad_routes(routes))
    k_rte = wm.config.k_route
    leg_sym: list[int] = []
    p_thr: list[float] = []
    p_col: list[float] = []
    leg_t: list[float] = []
    owner: list[int] = []
    for u, r in enumerate(routes):
        if not r:
            continue
        nodes = np.concatenate([[0], np.asarray(r) + 1, [0]])
        if legs is None:
            pts = mission.points[nodes]
            leg_t.extend(np.linalg.norm(np.diff(pts, axis=0), axis=1) / mission.v_max)
        else:
            leg_t.extend(legs.mean[nodes[:-1], nodes[1:]])
        leg_sym.extend([int(x) for x in sym[u, : len(r)]] + [k_rte])
        p_thr.extend(threat[u])
        p_col.extend(conflict[u])
        owner.extend([u] * (len(r) + 1))
    chosen = choose_motion_words(wm, np.asarray(leg_sym), np.asarray(p_thr),
                                 tables=tabs["motion"], weights=w,
                                 leg_time=np.asarray(leg_t), time_scale=scale / mission.v_max,
                                 p_collision=np.asarray(p_col))
    motion_choices: list[list[Choice]] = [[] for _ in range(mission.uavs)]
    a_mot = np.zeros(3)
    for u, c in zip(owner, chosen, strict=True):
        motion_choices[u].append(c)
        i = c.index
        a_mot += [c.risk[i], c.info[i], c.abnormality[i]]
    return motion_choices, a_mot


def _final_scores(st: _Setting, routes: list[list[int]], a_mot: np.ndarray
                  ) -> dict[str, dict[str, float]]:
    """Eq. 11: every level's risk / information / abnormality of the final plan, their
    total and the preference beside it."""
    mission, wm, g, tabs, w, scale, legs = st
    ms = mission_score(wm, g, assignment_from_routes(routes, mission.n_targets)[None],
                       tabs["mission"], w.lam)
    rs = route_score(wm, g, pad_routes(routes), tabs["route"], w.lam)
    final_len = tour_lengths(mission.targets, mission.depot, pad_routes(routes))
    pref_final = float(preference(final_len[None], scale, w)[0])
    site: dict[str, float] = {}
    if legs is not None and wm.site is not None:
        pref_final, done = outcome_risk(mission, routes, legs.samples, scale / mission.v_max, w,
                                        clearance_shortfall(mission, routes, legs.mean))
        nats = plan_information(wm.site, mission, routes)
        lo, hi = np.quantile(done, (0.05, 0.95))
        site = {"risk": pref_final, "information_nats": nats, "information": w.lam * nats,
                "predicted_completion": float(done.mean()), "predicted_completion_p05": float(lo),
                "predicted_completion_p95": float(hi)}
    scores = {
        "mission": {"risk": float(ms.risk[0]), "info": float(ms.info[0]),
                    "abnormality": float(ms.abnormality[0])},
        "route": {"risk": float(rs.risk.sum()), "info": float(rs.info.sum()),
                  "abnormality": float(rs.abnormality.sum())},
        "motion": {"risk": float(a_mot[0]), "info": float(a_mot[1]), "abnormality": float(a_mot[2])},
    }
    a_total = sum(v["abnormality"] for v in scores.values())
    if site:
        scores["site"] = site
    scores["total"] = {"abnormality": a_total, "preference": pref_final,
                       "score": pref_final + w.beta * (a_total + site.get("information", 0.0)),
                       "lambda": w.lam, "beta": w.beta}
    return scores


def _plan_abnormality(wm: PlannerModel, g: MissionGeometry, mission: Mission,
                      routes: list[list[int]], tabs: dict[str, LevelTables], lam: float) -> float:
    """``A_msn + A_rte`` of a complete plan (eq. 4 summed over its mission and route events)."""
    assignment = assignment_from_routes(routes, mission.n_targets)
    a = mission_score(wm, g, assignment[None], tabs["mission"], lam).abnormality[0]
    return float(a + route_score(wm, g, pad_routes(routes), tabs["route"], lam).abnormality.sum())


def _plan_total(wm: PlannerModel, g: MissionGeometry, mission: Mission, routes: list[list[int]],
                tabs: dict[str, LevelTables], w: Weights, scale: float) -> float:
    """Exact ``preference + beta * (A_msn + A_rte)`` of a complete plan (eq. 11 without
    the motion level); the preference's clearance term is the shortfall of the
    straight-leg separation below ``d_min`` (:func:`clearance_shortfall`)."""
    a = _plan_abnormality(wm, g, mission, routes, tabs, w.lam)
    lengths = tour_lengths(mission.targets, mission.depot, pad_routes(routes))
    short = clearance_shortfall(mission, routes)
    return float(preference(lengths[None], scale, w, short)[0] + w.beta * a)


def clearance_shortfall(mission: Mission, routes: list[list[int]],
                        leg_times: np.ndarray | None = None) -> float:
    """Metres by which the closest approach of two UAVs flying their straight legs at
    ``v_max`` (or timed by ``leg_times`` (N+1, N+1) s) falls below ``d_min`` (0 when it
    does not; near the depot, inside ``d0``, separations do not count, as in GA-RF's
    repulsion penalty)."""
    from hgm.sim.expert.repulsion_penalty import plan_penalty

    if mission.uavs < 2 or mission.d_min <= 0:
        return 0.0
    _, min_sep = plan_penalty(mission, routes, leg_times)
    return float(max(0.0, mission.d_min - min_sep))
