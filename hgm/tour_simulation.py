"""Tour times by flying the plan in the learned wind: the site level's field as a site.

The straight-leg predictor (:meth:`hgm.site_level.SiteLevel.tour_times`: the wind triangle
along each segment plus a per-leg overhead regression) cannot see what the flight does
between targets: the potential field's slow-down and the turn under the heading-rate
limit as they interact with the wind, the UAVs' mutual repulsion after staggered
take-offs, a target passed wide and flown back to. The controller and the mission are
the operator's own (:func:`hgm.sim.motion.fly` is that controller); only the wind is
unknown. So a plan's tours are predicted by flying it, without gusts, in a site whose
wind is a draw of the learned field (:func:`field_site`: the cell winds on the cell
centres, bilinear, held at the edge value outside them, exactly as
:meth:`hgm.site_grid.SiteGrid.bilinear` interpolates them). The site's truth is never
read: the field comes from the logs.

What flying without gusts leaves out (the gusts' mean cost, the field's error along a
plan) is calibrated on the demonstrations' own flights (:func:`calibrate`): each logged
tour's flown time ``y`` (from its log: :func:`hgm.flown_legs.flown_legs` with the
controller's landing radius, so the log's tour ends where a flight's does) against the
same plan flown in the posterior mean field, ``x``: the log ratios ``r = log(y / x)``
have a location ``mu`` with the reference posterior of a normal mean (``mu | s^2 ~
N(rbar, s^2 / n)``, ``s^2 ~ Inv-chi^2(n - 1, sample variance)``: BDA3 section 3.2, exact
draws) and a shape kept as it is: the centred residuals ``r - rbar`` (measured: the
ratios are right-skewed, a few tours fly much longer than their plan in the mean field,
e.g. a target passed wide and flown back to; the mean log ratio exceeds the median by
0.3-1 %, so a normal shape would misplace the predictive median). A prediction
(:func:`simulated_tours`) flies the plan in K posterior field draws (the field's
uncertainty) and multiplies each by ``exp(mu_j + e_k)``, ``mu_j`` a location draw and
``e_k`` a centred residual drawn at random, for S / K draws per field draw (the
flight-to-flight noise and the calibration's uncertainty): (S, Q) samples, S a multiple of K.

Measured by ``experiments/bench_site_pipeline.py`` (docs/results/bench_site_pipeline.md,
column ``sim``) against the straight-leg level, still air and the repeat-flight floor;
the error left in the valley is the learned field's error in the band. The calibration
compares the logs with the mean-field flight while a prediction flies field draws, and
a tour's time is convex in the wind, so the draws could count the field's uncertainty
twice; centring the draws' flights on the mean-field flight was measured (the
same command and seeds) and moved the ``sim`` error and bias by at most 0.2 % of the
tour (8 held-out missions: breezy 1.85 -> 1.87 %, valley 3.40 -> 3.35 %, valley bias
+2.1 % either way), so it was left out. That bias was the 8 missions' sample: over 24
the valley's is +0.1 to +0.5 %.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hgm.errors import InputError


class IncompleteFlight(InputError):
    """A plan flown in the learned field does not complete (a UAV never lands)."""


#: Posterior field draws flown per prediction (each a full flight of the plan).
FIELD_DRAWS = 8
#: Fewest calibration tours (a mean and a spread need a few).
MIN_TOURS = 3


def field_site(level: Any, draw: int | None = None) -> Any:
    """The site level's field as a :class:`hgm.sim.site.Site` without gusts: the posterior
    mean cell winds (``draw=None``) or draw ``draw`` of the flattened (chain, draw) axis."""
    from hgm.sim.site import Site

    grid = level.grid
    flat = level.field.reshape((-1,) + level.field.shape[2:])
    if draw is None:
        wind = flat.mean(axis=0)
    elif not 0 <= int(draw) < len(flat):
        raise InputError(f"field draw {draw} outside 0..{len(flat) - 1}")
    else:
        wind = flat[int(draw)]
    c = grid.centres()
    xs, ys = c[: grid.nx, 0], c[:: grid.nx, 1]
    if grid.nx < 2 or grid.ny < 2:
        raise InputError(f"a flight in the learned field needs at least 2 x 2 cells, got "
                         f"{grid.nx} x {grid.ny}")
    return Site(xs, ys, wind[:, 0].reshape(grid.ny, grid.nx), wind[:, 1].reshape(grid.ny, grid.nx))


def fly_tours(site: Any, mission: Any, routes: Sequence[Sequence[int]], motion: Any = None,
              incomplete: str = "raise") -> np.ndarray:
    """(Q,) tour times (landing - take-off, s) of ``routes`` flown in ``site`` without gusts
    (0 for an empty route). A flight that does not complete (a UAV that never lands, e.g.
    held in a potential-field minimum by an obstacle in a wind the true flight did not
    meet): :class:`IncompleteFlight` with ``incomplete="raise"``, NaN for the tours not
    completed with ``incomplete="nan"``."""
    from hgm.sim.motion import MotionConfig, fly, launch_times

    if incomplete not in ("raise", "nan"):
        raise InputError(f"fly_tours: incomplete must be 'raise' or 'nan', got {incomplete!r}")
    motion = motion or MotionConfig()
    rs = [list(r) for r in routes]
    flight = fly(mission, rs, motion, site=site, seed=0)
    if not flight.completed and incomplete == "raise":
        raise IncompleteFlight("the plan does not complete when flown in the learned wind field")
    launch = launch_times(mission, rs, motion.launch_interval, motion.launch_order)
    # done is NaN for a UAV that never landed (it lands only after its last target)
    return np.where([len(r) > 0 for r in rs], flight.done - launch, 0.0)


@dataclass(frozen=True)
class TourCalibration:
    """The calibration of ``log(flown / simulated)`` per tour (module docstring): ``mu``
    (D,) draws of its location, ``residuals`` (n,) the centred log ratios of the n tours
    it was fitted on (mean 0); ``left_out``: logged tours that could not be used (their
    plan did not complete in the mean field: :func:`calibrate`)."""

    mu: np.ndarray
    residuals: np.ndarray
    left_out: int = 0

    def __post_init__(self) -> None:
        mu, res = (np.asarray(getattr(self, k), dtype=np.float64).reshape(-1)
                   for k in ("mu", "residuals"))
        if mu.size < 1 or res.size < MIN_TOURS:
            raise InputError(f"tour calibration: need mu draws and at least {MIN_TOURS} residuals, "
                             f"got {mu.size}, {res.size}")
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(res))):
            raise InputError("tour calibration: mu and residuals must be finite")
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "residuals", res)

    @property
    def n_tours(self) -> int:
        return int(self.residuals.size)


def fit_calibration(flown: np.ndarray, simulated: np.ndarray, draws: int = 1000, seed: int = 0
                    ) -> TourCalibration:
    """The calibration of n tours: exact posterior draws of the location of ``r =
    log(flown / simulated)`` under the reference prior ``p(mu, s^2) ~ 1 / s^2`` (``s^2 =
    (n - 1) v / chi^2_{n-1}``, ``mu ~ N(rbar, s^2 / n)``: BDA3 section 3.2) and the
    centred residuals ``r - rbar``."""
    y, x = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (flown, simulated))
    if y.shape != x.shape:
        raise InputError(f"tour calibration: flown {y.shape} and simulated {x.shape} differ")
    if y.size < MIN_TOURS:
        raise InputError(f"tour calibration: {y.size} tours, at least {MIN_TOURS} needed")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(x)) and np.all(y > 0) and np.all(x > 0)):
        raise InputError("tour calibration: tour times must be positive and finite")
    r = np.log(y / x)
    n, v = r.size, float(np.var(r, ddof=1))
    rng = np.random.default_rng([seed, 13])
    s2 = (n - 1) * max(v, 1e-12) / rng.chisquare(n - 1, size=int(draws))
    mu = r.mean() + np.sqrt(s2 / n) * rng.standard_normal(int(draws))
    return TourCalibration(mu, r - r.mean())


def calibrate(level: Any, flights: Sequence[tuple[Any, Sequence[Sequence[int]], np.ndarray]],
              motion: Any = None, draws: int = 1000, seed: int = 0) -> TourCalibration:
    """:func:`fit_calibration` on ``flights[i] = (mission, routes, flown tours (Q,))`` (the
    flown tours from the logs; NaN or 0 where a UAV has no logged tour), each plan flown
    once in the posterior mean field; a tour that does not complete there is left out
    (it has no simulated time to compare with) and counted in ``left_out``: such tours
    are likely the slow ones, so many of them bias the location low."""
    site = field_site(level)
    ys, xs, left_out = [], [], 0
    for mission, routes, flown in flights:
        sim = fly_tours(site, mission, routes, motion, incomplete="nan")
        f = np.asarray(flown, dtype=np.float64)
        logged = np.isfinite(f) & (f > 0)
        ok = logged & np.isfinite(sim) & (sim > 0)
        left_out += int(np.sum(logged & ~np.isfinite(sim)))
        ys.append(f[ok])
        xs.append(sim[ok])
    cal = fit_calibration(np.concatenate(ys), np.concatenate(xs), draws, seed)
    return replace(cal, left_out=left_out)


def simulated_tours(level: Any, calibration: TourCalibration, mission: Any,
                    routes: Sequence[Sequence[int]], motion: Any = None, samples: int = 200,
                    field_draws: int = FIELD_DRAWS, seed: int = 0) -> np.ndarray:
    """(S, Q) predictive tour times (module docstring): the plan flown in ``field_draws``
    posterior field draws (evenly spaced over the draws), each times ``exp(mu + e)`` for
    ``samples // field_draws`` calibration draws (``S = field_draws * (samples //
    field_draws)``; ``samples >= field_draws``)."""
    if not (int(field_draws) == field_draws and field_draws >= 1 and samples >= field_draws):
        raise InputError(f"simulated tours: need 1 <= field_draws <= samples, got {field_draws}, "
                         f"{samples}")
    n_flat = int(np.prod(level.field.shape[:2]))
    picks = np.linspace(0, n_flat - 1, int(field_draws)).round().astype(int)
    per = int(samples) // int(field_draws)
    rng = np.random.default_rng([seed, 17])
    out = []
    for d in picks:
        sim = fly_tours(field_site(level, int(d)), mission, routes, motion)
        j = rng.integers(0, calibration.mu.size, size=(per, 1))
        k = rng.integers(0, calibration.n_tours, size=(per, len(sim)))  # independent per tour
        out.append(sim[None] * np.exp(calibration.mu[j] + calibration.residuals[k]))
    return np.concatenate(out)
