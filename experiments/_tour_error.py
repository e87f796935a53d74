"""The tour-time error of the site level against its floor, and where it comes from
(evaluation only: the site's truth is read here to score, never to predict).

- :func:`repeat_floor`: the error no predictor can beat. Each held-out plan is flown R
  times in the same site with different gust seeds; per tour and flight k, the relative
  difference of t_k from the mean of the other R - 1 flights, divided by
  ``sqrt(1 + 1 / (R - 1))`` (for R = 2: ``|t1 - t2| / t2 / sqrt 2``), is one flight's
  error against a perfect mean predictor (the other flights' mean carries its own noise,
  which the factor takes out for Gaussian noise); the median over tours and flights.
- :class:`TrueOverhead`: straight legs through the site's true mean wind plus the per-leg
  overhead (:mod:`hgm.leg_overhead`) fitted to the demonstrations' flown legs against
  those true straight times: the site level's own form with the wind known exactly.
- :func:`decompose`: the pooled level's signed errors as bias and spread (tours), and per
  leg (flown legs from the held-out flights' arrival times) the mean predicted - flown
  time by turn angle, by the true wind speed along the leg, and for a valley inside and
  outside its band (a leg inside: the true wind at its midpoint above half the site's peak).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hgm.flight_log import FlightLog
from hgm.flown_legs import leg_data, turn_angles
from hgm.leg_overhead import LegOverhead, fit_overhead
from hgm.sim.leg_times import leg_times
from hgm.sim.site import Site, wind_at
from hgm.site_grid import sum_by_route, tour_legs

#: Turn-angle bin edges (rad) and wind-speed bin edges (m/s) of :func:`decompose`.
TURN_EDGES = (0.5, 1.0, 1.5, 2.0, 2.5)
WIND_EDGES = (2.0, 4.0, 6.0, 8.0, 10.0)
#: Points along a leg whose mean true wind gives :meth:`TrueOverhead.leg_wind`.
WIND_POINTS = 32


def repeat_floor(flown: Sequence[np.ndarray]) -> float:
    """Median one-flight error against a perfect mean predictor (module docstring) of
    ``flown[i]`` (R, Q): plan i's Q tour times in R >= 2 flights."""
    rel = []
    for f in flown:
        f = np.asarray(f, dtype=np.float64)
        r = f.shape[0]
        if r < 2:
            raise ValueError(f"the floor needs two flights of a plan or more, got {r}")
        others = (f.sum(axis=0)[None] - f) / (r - 1)
        rel.append(np.abs(f / others - 1) / np.sqrt(1 + 1 / (r - 1)))
    return float(np.median(np.concatenate([x.ravel() for x in rel])))


def tour_turns(p0: np.ndarray, p1: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """(L,) heading change at the start of each leg of the concatenated tours."""
    theta = np.zeros(len(p0))
    for q in np.unique(owner):
        on = owner == q
        theta[on] = turn_angles(p0[on], p1[on])
    return theta


@dataclass(frozen=True)
class TrueOverhead:
    """Straight legs through the true wind (:func:`hgm.sim.leg_times.leg_times`) plus the
    overhead fitted against them (None: straight legs only, one sample)."""

    site: Site
    airspeed: float
    overhead: LegOverhead | None = None
    predictive: int = 200

    def leg_times(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """(1, n) true straight leg times (what :func:`hgm.flown_legs.leg_data` regresses on)."""
        return leg_times(lambda p: wind_at(self.site, p), p0, p1, self.airspeed)[None]

    def leg_wind(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """(n,) wind ratio of each leg in the true mean wind: the speed of its mean over
        :data:`WIND_POINTS` evenly spaced points along the leg, over the airspeed."""
        f = (np.arange(WIND_POINTS) + 0.5) / WIND_POINTS
        pts = p0[:, None, :] + f[None, :, None] * (p1 - p0)[:, None, :]
        w = np.asarray(wind_at(self.site, pts.reshape(-1, 2))).reshape(pts.shape)
        return np.linalg.norm(w.mean(axis=1), axis=1) / self.airspeed

    def tour_times(self, depot: np.ndarray, targets: np.ndarray, routes: list[list[int]]
                   ) -> np.ndarray:
        """(S, Q) tour times: the overhead's draws and noise on the true straight legs."""
        p0, p1, owner = tour_legs(depot, targets, routes)
        straight = self.leg_times(p0, p1)
        if self.overhead is not None:
            straight = self.overhead.apply(np.repeat(straight, self.predictive, axis=0),
                                           np.linalg.norm(p1 - p0, axis=1), tour_turns(p0, p1, owner),
                                           wind=self.leg_wind(p0, p1))
        return sum_by_route(straight, owner, len(routes))


def true_overhead(site: Site, airspeed: float, logs: Sequence[FlightLog],
                  tours: Sequence[tuple[np.ndarray, np.ndarray]], radius: float, seed: int = 0,
                  landing_radius: float = 0.0) -> TrueOverhead:
    """:class:`TrueOverhead` with the overhead fitted to ``logs`` flying ``tours``."""
    base = TrueOverhead(site, airspeed)
    legs = leg_data(base, logs, tours, radius, landing_radius)
    ov = fit_overhead(legs.straight, legs.flown, legs.theta, legs.tour, seed=seed, wind=legs.wind)
    return TrueOverhead(site, airspeed, ov)


def flown_leg_times(test: dict[str, Any]) -> np.ndarray:
    """(L,) flown leg times of a held-out flight, from launch, target arrivals and landing
    (the legs of :func:`hgm.site_grid.tour_legs` in order), averaged over its flights."""
    out = []
    for f in test["flights"]:
        legs = []
        for q, r in enumerate(test["routes"]):
            if len(r):
                b = np.concatenate([[0.0], f["arrival"][list(r)] - f["launch"][q], [f["done"][q]]])
                legs.append(np.diff(b))
        out.append(np.concatenate(legs))
    return np.mean(out, axis=0)


def _bins(name: str, x: np.ndarray, d: np.ndarray, edges: Sequence[float]) -> str:
    idx = np.digitize(x, edges)
    labels = [f"<{edges[0]:g}"] + [f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:], strict=True)] \
        + [f">{edges[-1]:g}"]
    parts = [f"{lab} {np.mean(d[idx == b]):+.2f} ({np.sum(idx == b)})"
             for b, lab in enumerate(labels) if np.any(idx == b)]
    return f"{name}: " + ", ".join(parts)


#: Leg residual models :func:`overhead_cv` compares: name -> design columns of (T, h, r,
#: L / v) (straight time, turn term, wind ratio, still-air time); the first is the form of
#: :mod:`hgm.leg_overhead` before its wind term, the second its form now.
OVERHEAD_MODELS = {
    "a T + b + c h": lambda t, h, r, s: [t, np.ones_like(t), h],
    "+ d r": lambda t, h, r, s: [t, np.ones_like(t), h, r],
    "+ d (T - L/v)": lambda t, h, r, s: [t, np.ones_like(t), h, t - s],
    "+ d h r": lambda t, h, r, s: [t, np.ones_like(t), h, h * r],
    "+ d r + e h r": lambda t, h, r, s: [t, np.ones_like(t), h, r, h * r],
}


def overhead_cv(level: Any, logs: Sequence[FlightLog], tours: Sequence[tuple[np.ndarray, np.ndarray]],
                mission: np.ndarray, radius: float, landing_radius: float = 0.0, folds: int = 5,
                seed: int = 0) -> dict[str, tuple[float, float]]:
    """Per leg residual model of :data:`OVERHEAD_MODELS`: (median tour-time error, mean of the
    last column's coefficient) by ``folds``-fold cross-validation over the missions
    (``mission[i]`` of log ``i``): weighted least squares of flown - T on the model's
    columns on the legs of the other folds' missions (``level``'s straight legs and wind
    ratios, its overhead's noise shape), each held-out log's tour predicted as the sum of
    its legs against its flown legs' sum (legs cut as :func:`hgm.flown_legs.leg_data` with
    ``radius`` and ``landing_radius``). Evaluation only: the logs are the demonstrations'."""
    from dataclasses import replace

    from hgm.leg_overhead import _noise_shape, turn_term

    ov = level.overhead
    legs = leg_data(replace(level, overhead=None), logs, tours, radius, landing_radius)
    t, y, h, r = legs.straight, legs.flown, turn_term(legs.theta), legs.wind
    still = legs.length / level.airspeed
    shape = _noise_shape(t, ov.noise_offset, ov.t_ref)
    ms = np.unique(mission)
    fold_of = dict(zip(ms, np.random.default_rng(seed).permutation(len(ms)) % folds, strict=True))
    leg_fold = np.array([fold_of[m] for m in np.asarray(mission)[legs.tour]])
    out = {}
    for name, cols in OVERHEAD_MODELS.items():
        x = np.column_stack(cols(t, h, r, still))
        errs, last = [], []
        for f in range(folds):
            test = leg_fold == f
            beta = np.linalg.lstsq(x[~test] / shape[~test, None], (y - t)[~test] / shape[~test],
                                   rcond=None)[0]
            ids, tour = np.unique(legs.tour[test], return_inverse=True)
            pred = np.bincount(tour, (t + x @ beta)[test], len(ids))
            flown = np.bincount(tour, y[test], len(ids))
            errs.append(np.abs(pred / flown - 1))
            last.append(beta[-1])
        out[name] = (float(np.median(np.concatenate(errs))), float(np.mean(last)))
    return out


def decompose(level: Any, site: Site, tests: Sequence[dict[str, Any]], kind: str) -> list[str]:
    """Lines of the pooled level's error decomposition (module docstring): tours' signed
    relative error (median, mean, sd, median |e - median|), then per leg the mean of
    (predictive mean - flown) in s by bin (legs in brackets)."""
    rel, d, turn, wind, inside = [], [], [], [], []
    peak = float(np.max(site.speed()))
    for t in tests:
        m = t["mission"]
        p0, p1, owner = tour_legs(m.depot, m.targets, [list(r) for r in t["routes"]])
        th = tour_turns(p0, p1, owner)
        pred = level.tour_times(m.depot, m.targets, t["routes"]).mean(axis=0)
        rel.append(pred / t["flown"] - 1)
        legs = level._leg_times(p0, p1, th).mean(axis=0)
        d.append(legs - flown_leg_times(t))
        pts = p0[:, None] + np.linspace(0, 1, 11)[None, :, None] * (p1 - p0)[:, None]
        wind.append(np.linalg.norm(wind_at(site, pts), axis=-1).mean(axis=1))
        inside.append(np.linalg.norm(wind_at(site, 0.5 * (p0 + p1)), axis=-1) > 0.5 * peak)
        turn.append(th)
    r, dd = np.concatenate(rel), np.concatenate(d)
    out = [f"{kind}: pooled tour error: bias (median) {np.median(r):+.4f}, mean {r.mean():+.4f}, "
           f"sd {r.std():.4f}, spread (median |e - bias|) {np.median(np.abs(r - np.median(r))):.4f}; "
           f"per leg predicted - flown (s): mean {dd.mean():+.3f} over {dd.size} legs",
           f"{kind}:   " + _bins("by turn (rad)", np.concatenate(turn), dd, TURN_EDGES),
           f"{kind}:   " + _bins("by true wind (m/s)", np.concatenate(wind), dd, WIND_EDGES)]
    if kind == "valley":
        ins = np.concatenate(inside)
        out.append(f"{kind}:   in the band {dd[ins].mean():+.3f} ({ins.sum()}), outside "
                   f"{dd[~ins].mean():+.3f} ({(~ins).sum()})")
    return out
