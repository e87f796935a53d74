"""The learned hierarchical world model the planner queries (paper eq. 10, p_ref of eq. 4).

:class:`WorldModel` bundles the fitted :class:`~hgm.symbolizer.Symbolizer` (to encode
a new mission and candidate actions into (context, symbol) events) and one
:class:`Level` per dictionary (rows ``p(symbol | context)`` as posterior samples and
as closed-form Dirichlet posteriors). What the planner reads of it is the protocol
:class:`hgm.inference.planning.model_view.PlannerModel`; every encoder is vectorised
over candidates.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from hgm import dirichlet
from hgm.errors import InputError
from hgm.letters import MissionGeometry, city_letters, mission_geometry
from hgm.sim.routes import assignment_from_routes, pad_routes
from hgm.symbolizer import RouteState, Symbolizer, SymbolizerConfig

if TYPE_CHECKING:
    from hgm.site_level import SiteLevel

LEVELS = ("mission", "route", "motion")
#: Largest accepted deviation from 1 of a sampled operator row's sum (float32 samples).
ROW_SUM_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class Level:
    """One transition operator: C contexts x K symbols.

    counts (C, K); prior (C, K) posterior-mean pseudo-counts ``E[alpha] beta_c``;
    samples (S, C, K) float32.
    ``concentration = prior + counts`` is the closed-form Dirichlet posterior of each row.
    Construction checks the shapes, that counts are finite and non-negative, the prior
    finite and positive, and every sample row a probability vector (entries in [0, 1]
    summing to 1 within :data:`ROW_SUM_TOL`); InputError naming the variable otherwise.
    """

    name: str
    context_names: tuple[str, ...]
    context_shape: tuple[int, ...]
    symbols: tuple[str, ...]
    counts: np.ndarray
    prior: np.ndarray
    samples: np.ndarray

    def __post_init__(self) -> None:
        c, k = math.prod(self.context_shape), len(self.symbols)
        if self.counts.shape != (c, k):
            raise InputError(f"{self.name} counts have shape {self.counts.shape}, expected {(c, k)}")
        if not np.all((self.counts >= 0) & (self.counts < np.inf)):
            raise InputError(f"{self.name} counts (counts_{self.name}) must be finite and "
                             f"non-negative")
        if self.prior.shape != (c, k) or not np.all((self.prior > 0) & (self.prior < np.inf)):
            raise InputError(f"{self.name} prior (prior_{self.name}) must be ({c}, {k}) positive "
                             f"finite pseudo-counts")
        if self.samples.ndim != 3 or self.samples.shape[1:] != (c, k):
            raise InputError(f"{self.name} samples have shape {self.samples.shape}, "
                             f"expected (S, {c}, {k})")
        s = self.samples
        if not np.all((s >= 0) & (s <= 1)):  # also false for NaN
            what = "NaN" if np.isnan(s).any() else "values outside [0, 1]"
            raise InputError(f"{self.name} operator samples (theta_{self.name}) hold {what}")
        off = np.abs(s.sum(-1, dtype=np.float64) - 1.0) > ROW_SUM_TOL
        if off.any():
            i, row = (int(v) for v in np.argwhere(off)[0])
            raise InputError(f"{self.name} operator samples (theta_{self.name}): row {row} of "
                             f"sample {i} does not sum to 1")

    @property
    def n_contexts(self) -> int:
        return int(math.prod(self.context_shape))

    @property
    def n_symbols(self) -> int:
        return len(self.symbols)

    @functools.cached_property
    def concentration(self) -> np.ndarray:
        """(C, K) float32 Dirichlet posterior ``prior + counts``."""
        return np.asarray(self.prior + self.counts, dtype=np.float32)

    @functools.cached_property
    def mean(self) -> np.ndarray:
        """(C, K) float32 closed-form posterior mean of every row."""
        return np.asarray(dirichlet.mean(self.concentration), dtype=np.float32)

    @functools.cached_property
    def log_mean(self) -> np.ndarray:
        """(C, K) float32 log posterior-predictive probabilities."""
        return np.asarray(np.log(self.mean.astype(np.float64)), dtype=np.float32)

    def context_index(self, *factors: Any) -> np.ndarray:
        """Flat context index of the factor arrays (broadcast), see ``context_names``."""
        return np.ravel_multi_index(tuple(np.asarray(f) for f in factors), self.context_shape)

    def uniform(self) -> Level:
        """The same level with every row uniform (ablation)."""
        k = self.n_symbols
        s = np.full((1, self.n_contexts, k), 1.0 / k, dtype=np.float32)
        return Level(self.name, self.context_names, self.context_shape, self.symbols,
                     np.zeros_like(self.counts), np.ones((self.n_contexts, k)), s)


@dataclass(frozen=True, eq=False)
class WorldModel:
    """Symbolizer + the three levels ``mission``, ``route``, ``motion`` (+ file metadata),
    and the optional site level ``site`` (:class:`~hgm.site_level.SiteLevel`: predicted leg
    and tour times in the operating area's wind; None for a model fitted without flight
    logs). The planner reads only the three levels."""

    symbolizer: Symbolizer
    levels: Mapping[str, Level]
    metadata: Mapping[str, Any] = field(default_factory=dict)
    site: SiteLevel | None = None

    def __post_init__(self) -> None:
        missing = [lvl for lvl in LEVELS if lvl not in self.levels]
        if missing:
            raise InputError(f"world model lacks level {missing[0]!r}")
        shapes = self.symbolizer.context_shapes()
        ks = {"mission": self.symbolizer.config.k_mission,
              "route": self.symbolizer.config.k_route, "motion": self.symbolizer.config.k_motion}
        for lvl in LEVELS:
            L = self.levels[lvl]
            if tuple(L.context_shape) != tuple(shapes[lvl]) or L.n_symbols != ks[lvl]:
                raise InputError(f"world model level {lvl!r} does not match its symbolizer's "
                                 f"vocabulary ({L.context_shape} x {L.n_symbols} vs "
                                 f"{shapes[lvl]} x {ks[lvl]})")
        if self.site is not None and not callable(getattr(self.site, "tour_times", None)):
            raise InputError(f"world model site level must be a SiteLevel or None, got "
                             f"{type(self.site).__name__}")

    # ------------------------------------------------------------------ rows
    def p_ref(self, level: str, ctx: Any, samples: bool = False) -> np.ndarray:
        """Rows of ``level`` for contexts ``ctx``: (..., K) means or (S, ..., K) samples."""
        L = self._level(level)
        ctx = np.asarray(ctx)
        return L.samples[:, ctx] if samples else L.mean[ctx]

    def _level(self, level: str) -> Level:
        if level not in self.levels:
            raise InputError(f"unknown level {level!r}; expected one of {', '.join(LEVELS)}")
        return self.levels[level]

    def uniform_like(self) -> WorldModel:
        """A world model with the same symbolizer and uniform operators (the ablation)."""
        return replace(self, levels={k: v.uniform() for k, v in self.levels.items()},
                       metadata={**self.metadata, "uniform": True})

    def log_prob(self, events: Mapping[str, tuple[np.ndarray, np.ndarray]],
                 samples: bool = False) -> np.ndarray | float:
        """Sum of log p_ref over events ``{level: (ctx, sym)}``; (S,) per sample if ``samples``."""
        total: Any = 0.0
        for lvl, (ctx, sym) in events.items():
            L = self._level(lvl)
            ctx = np.asarray(ctx).ravel()
            sym = np.asarray(sym).ravel()
            if samples:
                total = total + np.log(np.maximum(L.samples[:, ctx, sym], 1e-30)).sum(-1)
            else:
                total = total + float(L.log_mean[ctx, sym].sum())
        return total

    # ------------------------------------------------------------------ encoders
    def geometry(self, mission: Any) -> MissionGeometry:
        """Per-mission precomputation for the encoders (cheap; reuse across candidates)."""
        return mission_geometry(mission)

    def letters(self, g: MissionGeometry) -> np.ndarray:
        """City letters (N,) of a single-mission geometry."""
        c = self.symbolizer.config
        return city_letters(g, c.n_sectors, c.ring_edges)[0]

    def mission_features(self, g: MissionGeometry, assignment: Any) -> np.ndarray:
        """(B, Q, 3) share, span, radial of each UAV's subset under ``assignment`` (B, N)."""
        from hgm.symbolizer import mission_features

        a = np.atleast_2d(np.asarray(assignment))
        f, _ = mission_features(g, np.zeros(a.shape[0], dtype=int), a, int(g.n_uavs[0]))
        return f

    def mission_events(self, g: MissionGeometry, assignment: Any
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ctx, sym, valid) each (B, Q) for divisions ``assignment`` (B, N) int in [0, Q)."""
        from hgm.symbolizer import mission_features

        a = np.atleast_2d(np.asarray(assignment))
        q = int(g.n_uavs[0])
        f, empty = mission_features(g, np.zeros(a.shape[0], dtype=int), a, q)
        sym = self.symbolizer.mission_words(f, empty)
        ctx = np.full(sym.shape, g.mission_context, dtype=np.int32)
        return ctx, sym, np.ones(sym.shape, dtype=bool)

    def route_events(self, g: MissionGeometry, orders: Any
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ctx, sym, valid) each (B, L) for visiting orders (B, L) (-1 padded, one UAV a row)."""
        o = np.atleast_2d(np.asarray(orders))
        return self.symbolizer.route_events(g, np.zeros(o.shape[0], dtype=int), o)

    def route_start(self, g: MissionGeometry, member: Any) -> RouteState:
        return self.symbolizer.route_start(g, np.atleast_2d(np.asarray(member, dtype=bool)))

    def next_symbols(self, g: MissionGeometry, st: RouteState) -> np.ndarray:
        return self.symbolizer.next_symbols(g, st)

    def route_context_of(self, st: RouteState) -> np.ndarray:
        return self.symbolizer.route_context_of(st)

    def route_advance(self, g: MissionGeometry, st: RouteState, city: Any, sym: Any) -> RouteState:
        return self.symbolizer.route_advance(g, st, np.asarray(city), np.asarray(sym))

    def motion_context(self, leg_symbol: Any, threat: Any, prev_letter: Any) -> np.ndarray:
        return self.symbolizer.motion_context(leg_symbol, threat, prev_letter)

    @property
    def config(self) -> SymbolizerConfig:
        """The symbolizer's configuration (bins, vocabulary sizes, threat radius)."""
        return self.symbolizer.config

    @property
    def share_edges(self) -> np.ndarray:
        """Mission-word share bin edges."""
        return self.symbolizer.share_edges

    @property
    def letter_repulsive(self) -> np.ndarray:
        """(K_mot,) bool: which motion letters are repulsive."""
        return self.symbolizer.letter_repulsive

    @property
    def letter_centroids(self) -> np.ndarray:
        """(K_mot, 4) motion letter centroids in feature units."""
        return self.symbolizer.letter_centroids

    def plan_events(self, mission: Any, routes: Sequence[Sequence[int]]
                    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Mission- and route-level (ctx, sym) 1-D events of a complete plan."""
        g = self.geometry(mission)
        mc, ms, _ = self.mission_events(g, assignment_from_routes(routes, g.targets.shape[1]))
        rc, rs, ok = self.route_events(g, pad_routes(routes))
        return {"mission": (mc.ravel(), ms.ravel()), "route": (rc[ok], rs[ok])}

    @functools.cached_property
    def summary(self) -> dict[str, Any]:
        """Sizes of every level (for printing)."""
        return {k: {"contexts": v.n_contexts, "symbols": v.n_symbols,
                    "samples": int(v.samples.shape[0]), "events": int(v.counts.sum())}
                for k, v in self.levels.items()}
