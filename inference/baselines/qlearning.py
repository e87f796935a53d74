"""The modified Q-learning baseline (paper section 4), on the world model's route symbols.

States and actions are the world model's: a state is the route-level context
(span bin, remaining-count bin, previous transition symbol) of a UAV and an action
is the transition symbol ``(rank, turn, radial)`` of the next city. ``Q[c, k]`` is
learned from the same demonstrations as the world model:

1. *initialisation from expert transitions*: every expert route is replayed as a
   chain of (state, action, reward, next state) with reward ``-leg / scale``
   (the return leg closes the episode), for ``init_passes`` sweeps of the
   Q-learning update ``Q += alpha (r + gamma max Q' - Q)``;
2. *online episodes* on the demonstrations' missions: the swarm builds its plan
   with an epsilon-greedy policy and updates ``Q`` along the way.

The "modification" that makes tabular Q-learning a multi-UAV planner: the UAVs take
turns (the one with the shortest tour so far moves next) over a shared set of
remaining cities, an action (symbol) is mapped to the nearest remaining city
emitting it, and ties in ``Q`` are broken by the leg length. There is no division
level of its own: the division emerges from the turn-taking.

The Q-table is not stored in the model file (``hgm fit`` knows nothing of it):
``hgm plan --planner qlearning --demos DEMOS.nc --seed S`` trains it on the fly,
deterministically for a given seed and demonstrations file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_fields, check_integers
from hgm.errors import InputError
from hgm.inference.planning.model_view import PlannerModel
from hgm.sim.mission import Mission
from hgm.sim.routes import pad_routes


@dataclass(frozen=True)
class QLConfig:
    """Q-learning settings: learning rate, discount, exploration, sweeps and episodes."""

    alpha: float = 0.2
    gamma: float = 0.9
    epsilon: float = 0.1
    init_passes: int = 3
    episodes: int = 60
    seed: int = 0

    def __post_init__(self) -> None:
        check_fields(self, "Q-learning", "unit", ("alpha", "gamma", "epsilon"))
        check_integers(self, "Q-learning", dict.fromkeys(("init_passes", "episodes", "seed"),
                                                         (0, None)))


class QTable(NamedTuple):
    """Learned action values ``q`` (C, K) and visit counts (C, K)."""

    q: np.ndarray
    visits: np.ndarray


def _scale(mission: Mission) -> float:
    return float(2 * np.linalg.norm(mission.targets - mission.depot, axis=1).mean()) or 1.0


def _update(table: QTable, c: int, k: int, r: float, c_next: int | None, cfg: QLConfig) -> None:
    target = r if c_next is None else r + cfg.gamma * float(table.q[c_next].max())
    table.q[c, k] += cfg.alpha * (target - table.q[c, k])
    table.visits[c, k] += 1


def expert_transitions(wm: PlannerModel, mission: Mission, routes: list[list[int]]) -> list[tuple]:
    """(ctx, sym, reward, next ctx or None) along each expert route of ``mission``."""
    g = wm.geometry(mission)
    routes = [list(r) for r in routes if len(r)]
    if not routes:
        return []
    ctx, sym, valid = wm.route_events(g, pad_routes(routes))
    scale = _scale(mission)
    out = []
    for u, r in enumerate(routes):
        pts = np.vstack([mission.depot, mission.targets[r], mission.depot])
        legs = np.linalg.norm(np.diff(pts, axis=0), axis=1) / scale
        for i in range(len(r)):
            last = i == len(r) - 1
            reward = -legs[i] - (legs[i + 1] if last else 0.0)
            out.append((int(ctx[u, i]), int(sym[u, i]), float(reward),
                        None if last else int(ctx[u, i + 1])))
    return out


def rollout(wm: PlannerModel, mission: Mission, table: QTable, rng: np.random.Generator, epsilon: float,
            learn: QLConfig | None = None) -> list[list[int]]:
    """Build a plan with the (epsilon-greedy) Q policy; with ``learn`` update ``table``."""
    g = wm.geometry(mission)
    q, n = mission.uavs, mission.n_targets
    st = wm.route_start(g, np.ones((q, n), dtype=bool))
    routes: list[list[int]] = [[] for _ in range(q)]
    length = np.zeros(q)
    remaining = np.ones(n, dtype=bool)
    scale = _scale(mission)
    pts = mission.targets
    last_event: list[tuple[int, int, float] | None] = [None] * q
    for _ in range(n):
        u = int(np.argmin(length)) if q > 1 else 0
        st = st._replace(remaining=np.broadcast_to(remaining, (q, n)).copy())
        sym = wm.next_symbols(g, st)[u]
        ctx = int(wm.route_context_of(st)[u])
        cand = np.flatnonzero(sym >= 0)
        dist = np.linalg.norm(pts[cand] - st.pos[u], axis=1)
        if rng.random() < epsilon:
            j = int(rng.integers(cand.size))
        else:
            qv = table.q[ctx, sym[cand]]
            j = int(np.lexsort((dist, -qv))[0])
        city = int(cand[j])
        if learn is not None and last_event[u] is not None:
            c0, k0, r0 = last_event[u]  # type: ignore[misc]
            _update(table, c0, k0, r0, ctx, learn)
        last_event[u] = (ctx, int(sym[city]), -float(dist[j]) / scale)
        routes[u].append(city)
        length[u] += float(dist[j])
        remaining[city] = False
        new = wm.route_advance(g, st, np.full(q, city), np.full(q, sym[city]))
        keep = np.arange(q) != u
        st = type(st)(*(np.where(keep.reshape((q,) + (1,) * (np.ndim(a) - 1)), b, a)
                        for a, b in zip(new, st, strict=True)))
    if learn is not None:
        for u in range(q):
            if last_event[u] is not None and routes[u]:
                c0, k0, r0 = last_event[u]  # type: ignore[misc]
                back = float(np.linalg.norm(pts[routes[u][-1]] - mission.depot)) / scale
                _update(table, c0, k0, r0 - back, None, learn)
    return routes


def train(wm: PlannerModel, demos: list[tuple[Any, list[list[int]]]], config: QLConfig | None = None,
          callback: Any = None) -> QTable:
    """Q-table from ``demos`` [(mission, expert routes)] (module docstring)."""
    config = config or QLConfig()
    if not demos:
        raise InputError("Q-learning needs at least one demonstration")
    shape = wm.levels["route"].concentration.shape
    table = QTable(np.zeros(shape), np.zeros(shape))
    trans = [t for m, r in demos for t in expert_transitions(wm, m, r)]
    for _ in range(config.init_passes):
        for c, k, r, c2 in trans:
            _update(table, c, k, r, c2, config)
    rng = np.random.default_rng(config.seed)
    for ep in range(config.episodes):
        mission = demos[int(rng.integers(len(demos)))][0]
        rollout(wm, mission, table, rng, config.epsilon, learn=config)
        if callback is not None:
            callback(ep + 1, config.episodes)
    return table


def demos_from_file(path: str, limit: int | None = None) -> list[tuple[Any, list[list[int]]]]:
    """[(mission, expert routes)] of a demonstrations file (owner B's reader)."""
    from hgm.sim.demos import iter_demonstrations, load_demos

    out = []
    for i, d in enumerate(iter_demonstrations(load_demos(path))):
        if limit is not None and i >= limit:
            break
        out.append((d.mission, [list(map(int, r)) for r in d.routes]))
    return out


def plan(mission: Mission, wm: PlannerModel, table: QTable, seed: int = 0) -> list[list[int]]:
    """The greedy Q policy's plan of ``mission`` (0-based targets per UAV)."""
    return rollout(wm, mission, table, np.random.default_rng(seed), 0.0)
