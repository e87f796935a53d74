"""What the planner reads of the world model: a typed interface.

:class:`PlannerModel` lists exactly the attributes and encoders the levels'
choosers (:mod:`~hgm.inference.planning`), the online simulator and the Q-learning
baseline use; :class:`hgm.world_model.WorldModel` satisfies it (checked by mypy at
every call site and by ``tests/test_layering.py``). Anything else of the model
(its symbolizer's vocabularies, the fit's metadata) stays behind it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from hgm.letters import MissionGeometry
from hgm.sim.mission import Mission
from hgm.symbolizer import RouteState, SymbolizerConfig


class LevelView(Protocol):
    """One transition operator as the planner reads it (C contexts x K symbols)."""

    @property
    def symbols(self) -> tuple[str, ...]:
        """The K symbol names."""

    @property
    def context_shape(self) -> tuple[int, ...]:
        """Shape of the context factors (C = their product)."""

    @property
    def counts(self) -> np.ndarray:
        """(C, K) demonstration counts."""

    @property
    def samples(self) -> np.ndarray:
        """(S, C, K) posterior samples of every row."""

    @property
    def concentration(self) -> np.ndarray:
        """(C, K) Dirichlet posterior of every row."""


class SiteView(Protocol):
    """The site level as the planner reads it: predicted leg times per posterior sample."""

    @property
    def airspeed(self) -> float:
        """Airspeed (m/s) the leg times are predicted at."""

    @property
    def grid(self) -> Any:
        """The site grid (``area`` (W, H) m, cells)."""

    def leg_times(self, points_from: np.ndarray, points_to: np.ndarray) -> np.ndarray:
        """(S, n) predicted flown times (s) of the legs ``points_from[i] -> points_to[i]``
        (through the learned wind, with the learned per-leg overhead where there is one)."""


class PlannerModel(Protocol):
    """The world model as the planner queries it (the encoders of paper eq. 10)."""

    @property
    def levels(self) -> Mapping[str, LevelView]:
        """The three levels ``mission``, ``route``, ``motion``."""

    @property
    def config(self) -> SymbolizerConfig:
        """The symbolizer's bins and vocabulary sizes."""

    @property
    def share_edges(self) -> np.ndarray:
        """Mission-word share bin edges (to turn a sampled word into target counts)."""

    @property
    def letter_repulsive(self) -> np.ndarray:
        """(K_mot,) bool: which motion letters are repulsive."""

    @property
    def letter_centroids(self) -> np.ndarray:
        """(K_mot, 4) motion letter centroids in feature units."""

    @property
    def site(self) -> SiteView | None:
        """The site level (predicted leg times in the operating area's wind), or None."""

    def geometry(self, mission: Mission) -> MissionGeometry:
        """Per-mission precomputation for the encoders."""

    def mission_events(self, g: MissionGeometry, assignment: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ctx, sym, valid) each (B, Q) of divisions (B, N)."""

    def route_events(self, g: MissionGeometry, orders: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ctx, sym, valid) each (B, L) of visiting orders (B, L), -1 padded."""

    def route_start(self, g: MissionGeometry, member: np.ndarray) -> RouteState:
        """Initial route-construction state of subsets (B, N)."""

    def next_symbols(self, g: MissionGeometry, st: RouteState) -> np.ndarray:
        """(B, N) symbol each remaining city would emit next; -1 otherwise."""

    def route_context_of(self, st: RouteState) -> np.ndarray:
        """(B,) route context of the next transition."""

    def route_advance(self, g: MissionGeometry, st: RouteState, city: np.ndarray,
                      sym: np.ndarray) -> RouteState:
        """State after visiting ``city`` (B,) that emitted ``sym`` (B,)."""

    def motion_context(self, leg_symbol: np.ndarray, threat: np.ndarray,
                       prev_letter: np.ndarray) -> np.ndarray:
        """Flat motion context of (leg symbol, threat flag, previous letter)."""

    def uniform_like(self) -> PlannerModel:
        """The same model with uniform operators (the ablation)."""


if TYPE_CHECKING:  # mypy proves that the fitted world model satisfies the protocol
    from hgm.world_model import WorldModel

    def _world_model_is_a_planner_model(wm: WorldModel) -> PlannerModel:
        return wm
