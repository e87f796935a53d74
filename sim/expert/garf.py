"""GA-RF: the genetic algorithm with repulsion forces that makes the expert plans.

Paper section 3.1 and eq. 1: one chromosome encodes the allocation of targets to
UAVs and every UAV's visiting order (a giant tour plus its split into ``Q``
routes, :mod:`hgm.sim.expert.offspring`). GA-RF is a memetic algorithm:

- initial population: sweep splits at several start angles, the optimal split of
  a 2-opt single tour (both directions) and random tours, each improved by the
  local search of :mod:`hgm.sim.expert.localsearch`;
- every generation, ``offspring`` children from binary-tournament parents by
  order crossover + mutation + optimal split + local search, evaluated in one
  compiled batch call (:func:`hgm.sim.expert.offspring.make_children`);
- fitness = mission cost + ``repulsion_weight`` * repulsion penalty
  (:mod:`hgm.sim.expert.repulsion_penalty`: UAVs closer than ``d_min`` in time along
  their straight-leg paths at ``v_max``);
- (mu + lambda) survivor selection without clones; after
  ``restart_generations`` generations without improvement all but the ``elite``
  best are replaced by fresh random individuals; the run stops after
  ``generations`` generations, ``stall_generations`` without improvement, or
  ``time_limit`` seconds.

The cost (metres) is the longest tour (``"makespan"``: the completion time times
``v_max``, the last UAV back at the depot), the total distance (``"total"``) or
``(1 - mix_weight) * makespan + mix_weight * total`` (``"mixed"``). It never calls
another solver. With ``time_limit=None`` a run is a deterministic function of
``(mission, config, seed)``.

Any leg-cost matrix may replace the distances: :func:`solve` and
:func:`improve_plans` take ``cost`` ((N+1, N+1), node 0 the depot, target ``i``
node ``i + 1``; say the predicted flight times in a wind field, asymmetric
allowed), and the objective, the reported lengths and the fitness are then in the
cost's unit; every neighbourhood of the local search costs reversed segments
exactly on an asymmetric matrix. The repulsion penalty still times the straight
legs at ``v_max`` unless ``leg_times`` ((N+1, N+1) seconds) gives each leg's flight
time (:func:`hgm.sim.expert.repulsion_penalty.timed_separation_penalty`). With
neither, GA-RF is the straight-line solver above, bit for bit. A ``+inf`` leg in
``cost`` (one that cannot be flown, as :func:`hgm.sim.leg_times.leg_time_matrix`
marks them) is searched as a finite cost above that of any plan without such a leg,
so GA-RF avoids them whenever a plan can; a plan that cannot reports infinite
lengths.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.sim.expert.config import GARFConfig
from hgm.sim.expert.construction import sweep_order, tsp_tour
from hgm.sim.expert.localsearch import local_search, route_arrays, route_lists
from hgm.sim.expert.offspring import UNIFORMS, improve_giant, make_children
from hgm.sim.expert.repulsion_penalty import batch_penalty, timed_separation_penalty
from hgm.sim.metrics import check_cost_matrix, check_routes, route_costs, separation_step
from hgm.sim.mission import Mission

__all__ = ["GARFConfig", "GARFResult", "improve_plans", "refinement_config", "solve"]


@dataclass(frozen=True)
class GARFResult:
    """The best plan found. ``routes``: 0-based target indices per UAV; lengths in
    metres (in the cost matrix's unit when :func:`solve` was given one); ``penalty``:
    repulsion penalty (m^2 s, before weighting); ``min_separation``: on the straight
    legs at ``v_max`` or on the given leg times; ``cost``: the
    fitness (objective + weighted penalty); ``history``: best fitness after the
    initial population and after every generation; ``seconds``: wall-clock time."""

    routes: list[list[int]]
    makespan_length: float
    total_length: float
    penalty: float
    min_separation: float
    cost: float
    history: np.ndarray = field(repr=False)
    generations: int = 0
    seconds: float = 0.0

    def history_summary(self, points: int = 8) -> list[list[float]]:
        """``[generation, best cost]`` at up to ``points`` generations, first and last included."""
        h = self.history
        idx = np.unique(np.round(np.linspace(0, h.size - 1, min(points, h.size))).astype(int))
        return [[int(i), float(h[i])] for i in idx]


def _weights(config: GARFConfig) -> tuple[float, float]:
    if config.objective == "makespan":
        return 1.0, 0.0
    if config.objective == "total":
        return 0.0, 1.0
    return 1.0 - config.mix_weight, config.mix_weight


_Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class _Population:
    """Solutions as stacked arrays with their objective, penalty and fitness."""

    def __init__(self, R: np.ndarray, cnt: np.ndarray, L: np.ndarray, pen: np.ndarray,
                 wa: float, wb: float, weight: float) -> None:
        self.R, self.cnt, self.L, self.pen = R, cnt, L, pen
        self.obj = wa * L.max(axis=1) + wb * L.sum(axis=1)
        self.fit = self.obj + weight * pen
        self.tie = L.sum(axis=1) if wb == 0.0 else L.max(axis=1)

    def take(self, idx: np.ndarray) -> _Arrays:
        return self.R[idx], self.cnt[idx], self.L[idx], self.pen[idx]


def _select(R, cnt, L, pen, wa, wb, weight, size) -> _Population:  # noqa: ANN001
    """Best ``size`` distinct solutions (clones by fitness and secondary key removed)."""
    pop = _Population(R, cnt, L, pen, wa, wb, weight)
    order = np.lexsort((pop.tie, pop.fit))
    keep: list[int] = []
    last: tuple[float, float] | None = None
    for i in order:
        key = (round(float(pop.fit[i]), 6), round(float(pop.tie[i]), 6))
        if key == last:
            continue
        last = key
        keep.append(int(i))
        if len(keep) == size:
            break
    idx = np.asarray(keep)
    return _Population(*pop.take(idx), wa, wb, weight)


def _searchable(mission: Mission, cost: Any) -> tuple[np.ndarray, bool]:
    """The checked cost matrix with every ``+inf`` leg replaced by a cost above any plan
    that flies no such leg (at most N + Q legs of the largest finite cost); (matrix, any
    replaced)."""
    c = check_cost_matrix(mission, cost, allow_inf=True)
    inf = np.isinf(c)
    if not inf.any():
        return c, False
    top = float(c[~inf].max(initial=0.0))
    c[inf] = (mission.n_targets + mission.uavs + 1) * max(top, 1.0)
    return c, True


class _Problem:
    """A mission as GA-RF sees it: leg costs, weights and the repulsion penalty."""

    def __init__(self, mission: Mission, config: GARFConfig, cost: np.ndarray | None = None,
                 leg_times: np.ndarray | None = None) -> None:
        self.mission, self.config = mission, config
        self.D, self.forbidden = mission.distance_matrix(), False
        if cost is not None:
            self.D, self.forbidden = _searchable(mission, cost)
        self.times = np.zeros((0, 0)) if leg_times is None else check_cost_matrix(
            mission, leg_times, "leg times")
        self.pts = mission.points
        self.Q, self.N = mission.uavs, mission.n_targets
        self.wa, self.wb = _weights(config)
        self.allow_empty = not config.use_all_uavs
        self.dt = separation_step(mission)
        self.penalised = mission.d_min > 0 and config.repulsion_weight > 0 and self.Q > 1
        self.weight = config.repulsion_weight

    def penalties(self, R: np.ndarray, cnt: np.ndarray) -> np.ndarray:
        if not self.penalised:
            return np.zeros(R.shape[0])
        m = self.mission
        return batch_penalty(R, cnt, self.pts, self.times, m.v_max, m.d_min, m.d0, self.dt)

    def from_giants(self, giants: list[np.ndarray]) -> _Arrays:
        B = len(giants)
        R = np.zeros((B, self.Q, self.N), dtype=np.int64)
        cnt = np.zeros((B, self.Q), dtype=np.int64)
        L = np.zeros((B, self.Q))
        for b, g in enumerate(giants):
            improve_giant(np.ascontiguousarray(g, dtype=np.int64), self.D, self.wa, self.wb,
                          self.allow_empty, R[b], cnt[b], L[b])
        return R, cnt, L, self.penalties(R, cnt)

    def from_routes(self, plans: Sequence[Sequence[Sequence[int]]]) -> _Arrays:
        """Plans (0-based targets per UAV) improved by the local search."""
        B = len(plans)
        R = np.zeros((B, self.Q, self.N), dtype=np.int64)
        cnt = np.zeros((B, self.Q), dtype=np.int64)
        L = np.zeros((B, self.Q))
        for b, routes in enumerate(plans):
            R[b], cnt[b] = route_arrays(check_routes(self.mission, routes), self.N)
            local_search(R[b], cnt[b], L[b], self.D, self.wa, self.wb, self.allow_empty)
        return R, cnt, L, self.penalties(R, cnt)

    def random_giants(self, k: int, rng: np.random.Generator) -> list[np.ndarray]:
        return [rng.permutation(self.N) + 1 for _ in range(k)]

    def routes(self, pop: _Population, i: int) -> list[list[int]]:
        return route_lists(pop.R[i], pop.cnt[i])


def _evolve(prob: _Problem, pop: _Population, rng: np.random.Generator, t0: float,
            callback: Callable[[int, float], None] | None = None,
            ) -> tuple[_Population, list[float], int]:
    """GA-RF's generations from population ``pop``: (final population, best fitness
    after the start and every generation, generations run)."""
    config = prob.config
    wa, wb, weight = prob.wa, prob.wb, prob.weight
    history = [float(pop.fit[0])]
    best = float(pop.fit[0])
    since_best = 0
    gen = 0
    for gen in range(1, config.generations + 1):
        if config.time_limit is not None and time.perf_counter() - t0 > config.time_limit:
            gen -= 1
            break
        P = pop.fit.size
        # binary tournaments on rank (population is sorted best first)
        cand = rng.integers(0, P, size=(config.offspring, 2, 2))
        parents = cand.min(axis=2).astype(np.int64)
        cR, cC, cL = make_children(pop.R, pop.cnt, parents, prob.D, prob.pts, wa, wb,
                                   prob.allow_empty, config.mutation_rate,
                                   rng.random((config.offspring, UNIFORMS)))
        cP = prob.penalties(cR, cC)
        pop = _select(np.concatenate([pop.R, cR]), np.concatenate([pop.cnt, cC]),
                      np.concatenate([pop.L, cL]), np.concatenate([pop.pen, cP]),
                      wa, wb, weight, config.population)
        if pop.fit[0] < best - 1e-9:
            best = float(pop.fit[0])
            since_best = 0
        else:
            since_best += 1
        history.append(float(pop.fit[0]))
        if callback is not None:
            callback(gen, float(pop.fit[0]))
        if config.stall_generations is not None and since_best >= config.stall_generations:
            break
        if since_best > 0 and since_best % config.restart_generations == 0:
            e = config.elite
            fresh = prob.from_giants(prob.random_giants(config.population - e, rng))
            pop = _select(np.concatenate([pop.R[:e], fresh[0]]),
                          np.concatenate([pop.cnt[:e], fresh[1]]),
                          np.concatenate([pop.L[:e], fresh[2]]),
                          np.concatenate([pop.pen[:e], fresh[3]]),
                          wa, wb, weight, config.population)
    return pop, history, gen


def refinement_config(population: int, generations: int) -> GARFConfig:
    """The GA-RF settings that refine given start plans into ``population`` distinct plans
    over ``generations`` rounds (no restart, one elite): the campaign's plan search and
    the oracle that anchors it (:func:`hgm.sim.expert.oracle.refined_oracle`) use it."""
    return GARFConfig(population=population, offspring=population, generations=generations,
                      restart_generations=generations + 1, elite=1)


def improve_plans(mission: Mission, starts: Sequence[Sequence[Sequence[int]]],
                  config: GARFConfig, seed: int = 0, cost: np.ndarray | None = None,
                  leg_times: np.ndarray | None = None,
                  ) -> list[tuple[list[list[int]], float]]:
    """GA-RF's variation applied to given plans instead of its own initial population.

    Every start plan (0-based targets per UAV) is improved by the local search, the
    best ``config.population`` distinct ones form the population, and
    ``config.generations`` generations run as in :func:`solve`. Returns the final
    population as ``(routes, fitness)`` pairs, best first (fitness = objective +
    weighted repulsion penalty, in metres or the unit of ``cost``, a ``+inf`` leg
    counted at its finite stand-in); ``cost`` and ``leg_times`` as in :func:`solve`.
    Deterministic in ``seed``.
    """
    if not isinstance(mission, Mission):
        raise InputError("GA-RF needs a Mission")
    if not starts:
        raise InputError("improve_plans needs at least one start plan")
    t0 = time.perf_counter()
    prob = _Problem(mission, config, cost, leg_times)
    pop = _select(*prob.from_routes(starts), prob.wa, prob.wb, prob.weight, config.population)
    pop, _, _ = _evolve(prob, pop, np.random.default_rng(seed), t0)
    return [(prob.routes(pop, i), float(pop.fit[i])) for i in range(pop.fit.size)]


def solve(mission: Mission, config: GARFConfig | None = None, seed: int = 0,
          callback: Callable[[int, float], None] | None = None,
          cost: np.ndarray | None = None, leg_times: np.ndarray | None = None) -> GARFResult:
    """Run GA-RF on ``mission``; ``callback(generation, best_cost)`` after every generation.

    ``cost`` ((N+1, N+1), node 0 the depot; non-negative, zero diagonal, ``+inf`` for a
    leg that cannot be flown, asymmetric allowed) replaces the straight-line distances
    in the objective; ``leg_times`` ((N+1, N+1) finite seconds) times the legs of the
    repulsion penalty instead of ``v_max`` (module docstring). Both None: today's
    straight-line GA-RF."""
    if not isinstance(mission, Mission):
        raise InputError("GA-RF needs a Mission")
    config = GARFConfig() if config is None else config
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise InputError(f"GA-RF seed must be an integer, got {seed!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    prob = _Problem(mission, config, cost, leg_times)
    N, Q = prob.N, prob.Q
    D, pts = prob.D, prob.pts
    wa, wb, weight = prob.wa, prob.wb, prob.weight
    dt = prob.dt
    giants: list[np.ndarray] = []
    d = mission.targets - mission.depot
    base = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    for s in range(min(config.sweep_starts, N)):
        giants.append(sweep_order(mission, float(base[(s * N) // max(config.sweep_starts, 1)]
                                                 - 1e-9)))
    tour = tsp_tour(D)
    giants += [tour, tour[::-1].copy()]
    giants += prob.random_giants(max(0, config.population - len(giants)), rng)
    pop = _select(*prob.from_giants(giants), wa, wb, weight, config.population)
    pop, history, gen = _evolve(prob, pop, rng, t0, callback)
    R, cnt, L = pop.R[0], pop.cnt[0], pop.L[0]
    routes = route_lists(R, cnt)
    if prob.forbidden:  # the lengths on the given costs: inf where a plan flies such a leg
        L = route_costs(np.asarray(cost, dtype=np.float64), routes)
    if Q > 1:
        pen, min_sep = timed_separation_penalty(R, cnt, pts, prob.times, mission.v_max,
                                                mission.d_min, mission.d0, dt)
    else:
        pen, min_sep = 0.0, float("inf")
    return GARFResult(
        routes=routes,
        makespan_length=float(L.max()),
        total_length=float(L.sum()),
        penalty=float(pen),
        min_separation=float(min_sep),
        cost=float(pop.fit[0]),
        history=np.asarray(history),
        generations=gen,
        seconds=time.perf_counter() - t0,
    )
