"""Predicted outcomes of candidate plans from the site level, and their expected free energy.

Where the world model has a site level (:class:`~hgm.site_level.SiteLevel`, learned from
flight logs), the planner does not read straight-line distances: every ordered pair of
the mission's nodes gets a predicted leg time under each of S posterior predictive
samples (:func:`predict_leg_times`, asymmetric: the wind helps one way and hinders the
other). The search (GA-RF's variation) runs on the mean matrix; a candidate plan's
outcomes are its per-sample tour and completion times (:func:`tour_time_samples`), the
take-off schedule included as a flight measures it.

Expected free energy of a plan ``pi`` (DESIGN.md, "The site"), in its risk + epistemic
form with outcomes observed directly (no ambiguity term):

    G(pi) = E_{q(o | pi)}[C(o)]  +  lambda * I_site(pi)

``C(o)`` is the outcome preference (:func:`~hgm.inference.planning.scoring.preference`:
completion time with the take-off schedule, total flight time and clearance shortfall,
dimensionless by the mission's time scale; ``p(o | C)`` proportional to ``exp(-C(o) /
tau)``), its expectation taken over the S samples; ``I_site`` is the expected information
gain about the site, ``E_o KL(q(theta | o) || q(theta))`` in nats
(:func:`hgm.site_information.information_gain`). The planner scores
``risk + beta * (A + lambda * I_site)``: quantities in nats (the paper's abnormality ``A``
and ``I_site``) are weighed against the dimensionless preference by the same ``beta``
(eq. 11), i.e. the preference's temperature is ``tau = 1 / beta`` nats. ``lambda`` has
the sign convention of eq. 4's information term: ``+1`` (the default) makes poorly known
legs cost, ``-1`` makes them attract (expected free energy's epistemic value), ``0``
ignores them.

What straight lines still decide: the greedy proposal orders of the route kernel and the
orders eq. 7 samples are built on the targets' coordinates (they are candidates, scored on
predicted times), and the motion level's threat is timed along straight legs at ``v_max``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import fields, replace
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.inference.planning.scoring import Weights
from hgm.sim.mission import Mission
from hgm.tour_prediction import check_area

#: Posterior predictive samples the planner draws per mission (a 51 x 51 matrix costs about
#: 3 ms per sample; the mean over 32 has a relative standard error below 1 % of a leg's spread).
DEFAULT_SAMPLES = 32


#: Legs priced per call of the site level (its segment tables take about 1.3 kB per leg).
LEG_BLOCK = 20_000


class LegTimes(NamedTuple):
    """Predicted leg times (s) between a mission's nodes (node 0 the depot, target ``i``
    node ``i + 1``): ``samples`` (S, N+1, N+1), their ``mean`` (N+1, N+1)."""

    samples: np.ndarray
    mean: np.ndarray


def predict_leg_times(site: Any, mission: Mission, samples: int = DEFAULT_SAMPLES) -> LegTimes:
    """:class:`LegTimes` of every ordered node pair of ``mission`` under ``samples``
    posterior predictive samples of ``site`` at the mission's airspeed ``v_max``."""
    check_area(site, mission)
    level = _planning_level(site, mission, samples)
    pts = mission.points
    n = len(pts)
    i, j = (x.ravel() for x in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    off = np.flatnonzero(i != j)
    noisy = getattr(level, "overhead", None) is not None
    rows = _rows(level)
    check_budget(rows, n)
    # the overhead's per-leg noise drawn once per (sample, node pair), so blocks and calls
    # agree; the mean matrix (search and pricing) is the noise-free expectation
    eps = np.random.default_rng([int(getattr(level, "seed", 0)), 11]).standard_normal((rows, n * n))
    times = np.zeros((rows, n * n))
    expected = np.zeros((rows, n * n))
    for lo in range(0, len(off), LEG_BLOCK):  # blocks bound the segment tables' memory
        k = off[lo:lo + LEG_BLOCK]
        if noisy:
            times[:, k] = level.leg_times(pts[i[k]], pts[j[k]], eps=eps[:, k])
            expected[:, k] = level.leg_times(pts[i[k]], pts[j[k]], eps=np.zeros((rows, len(k))))
        else:
            times[:, k] = level.leg_times(pts[i[k]], pts[j[k]])
    if not noisy:
        expected = times
    cube = times.reshape(-1, n, n)
    if not np.all(np.isfinite(cube)) or np.any(cube < 0):
        raise InputError("site level predicts non-finite or negative leg times for this mission")
    return LegTimes(cube, expected.reshape(-1, n, n).mean(0))


#: Largest predicted leg-time stack the planner builds (samples x (N+1)^2 floats: 1.6 GB).
MAX_STACK = 200_000_000


def check_budget(samples: int, nodes: int) -> None:
    """InputError when ``samples`` leg-time matrices of ``nodes`` nodes exceed :data:`MAX_STACK`."""
    if samples * nodes * nodes > MAX_STACK:
        raise InputError(f"{samples} site samples of a {nodes - 1}-target mission need "
                         f"{samples * nodes * nodes * 8 / 2**30:.1f} GiB of leg times; use at most "
                         f"{max(1, MAX_STACK // (nodes * nodes))} samples")


def matrix_tour_costs(cost: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """(R,) closed tour cost of each order (R, L) (target indices, -1 padded) on the leg
    matrix ``cost`` (N+1, N+1) (or (S, R) on a stack of matrices (S, N+1, N+1)): padding
    stands at the depot and its depot-to-depot steps cost nothing."""
    orders = np.asarray(orders, dtype=np.int64)
    nodes = np.where(orders >= 0, orders + 1, 0)
    zero = np.zeros((len(nodes), 1), dtype=np.int64)
    seq = np.concatenate([zero, nodes, zero], axis=1)
    a, b = seq[:, :-1], seq[:, 1:]
    return np.where((a == 0) & (b == 0), 0.0, cost[..., a, b]).sum(-1)


def _planning_level(site: Any, mission: Mission, samples: int) -> Any:
    """The site level at the mission's airspeed with ``samples`` predictive samples."""
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 1:
        raise InputError(f"site samples must be a positive integer, got {samples!r}")
    changes: dict[str, Any] = {"airspeed": float(mission.v_max)}
    if "predictive" in {f.name for f in fields(site)}:
        changes["predictive"] = int(samples)
    return replace(site, **changes)


def tour_time_samples(times: np.ndarray, routes: Sequence[Sequence[int]]) -> np.ndarray:
    """(S, Q) closed tour times depot -> targets -> depot of ``routes`` under each sample
    matrix ``times`` (S, N+1, N+1)."""
    from hgm.sim.routes import pad_routes

    return matrix_tour_costs(times, pad_routes([list(r) for r in routes]))


def completion_samples(mission: Mission, routes: Sequence[Sequence[int]], tours: np.ndarray,
                       launch_interval: float | None = None) -> np.ndarray:
    """(S,) completion time per sample: the last return ``max_q (launch_q + tour_sq)``,
    take-offs as the flight schedules them (:func:`hgm.tour_prediction.completion_times`)."""
    from hgm.sim.motion import MotionConfig
    from hgm.tour_prediction import completion_times

    motion = MotionConfig() if launch_interval is None else replace(
        MotionConfig(), launch_interval=launch_interval)
    return completion_times(mission, routes, tours, motion)


def outcome_risk(mission: Mission, routes: Sequence[Sequence[int]], times: np.ndarray,
                 time_scale: float, weights: Weights, shortfall: float = 0.0) -> tuple[float, np.ndarray]:
    """Expected preference cost ``E_s[-log p(o_s | C)]`` of a plan over the sample
    matrices ``times`` (module docstring) and the (S,) completion times it averaged."""
    tours = tour_time_samples(times, routes)
    done = completion_samples(mission, routes, tours)
    q = max(len(routes), 1)
    cost = (weights.time * done / time_scale + weights.distance * tours.sum(1) / (q * time_scale))
    return float(cost.mean() + weights.clearance * shortfall / (time_scale * mission.v_max)), done


def plan_information(site: Any, mission: Mission, routes: Sequence[Sequence[int]]) -> float:
    """Expected information gain (nats) about the site from flying ``routes`` once."""
    from hgm.site_grid import tour_legs
    from hgm.site_information import information_gain

    p0, p1, _ = tour_legs(mission.depot, mission.targets, [list(r) for r in routes])
    if len(p0) == 0:
        return 0.0
    return information_gain(site, p0, p1)


def site_leg_cost(site: Any, mission: Mission, samples: int = DEFAULT_SAMPLES
                  ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """A leg pricer for eqs. 6 and 8 between any points (mid-flight positions included):
    the mean over ``samples`` posterior predictive samples of the site level's expected leg
    times (s) at the mission's airspeed (the overhead without its noise, so a leg's price
    is the leg's, wherever it stands in a call)."""
    check_area(site, mission)
    level = _planning_level(site, mission, samples)
    rows = _rows(level) if getattr(level, "overhead", None) is not None else 0

    def cost(p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
        a, b = np.asarray(p_from, float), np.asarray(p_to, float)
        if rows == 0:
            return np.asarray(level.leg_times(a, b)).mean(0)
        return np.asarray(level.leg_times(a, b, eps=np.zeros((rows, len(a))))).mean(0)

    return cost


def _rows(level: Any) -> int:
    """Samples the site level returns per leg."""
    return int(np.asarray(level.leg_times(np.zeros((1, 2)), np.zeros((1, 2)))).shape[0])


def leg_pricing(wm: Any, mission: Mission, scale: float, use_site: bool = True
                ) -> tuple[Callable[[np.ndarray, np.ndarray], np.ndarray] | None, float]:
    """What eqs. 6 and 8 price legs with, and the preference's scale in that unit: the site
    level's predicted leg times against ``scale / v_max`` when the model has one (and
    ``use_site``), else straight lengths (None) against ``scale``."""
    site = getattr(wm, "site", None) if use_site else None
    if site is None:
        return None, scale
    return site_leg_cost(site, mission), scale / mission.v_max
