"""What a campaign plans and learns with: the current model, its plans and its refits.

Everything here reads the mission, the world model and the campaign's own flight logs,
never the site's truth (this module does not import :mod:`hgm.sim.site`; the campaign
loop, :mod:`hgm.inference.bench.campaign`, holds the truth and flies the plans).

- :class:`CampaignModel`: the symbolic levels (a fitted :class:`~hgm.world_model.WorldModel`,
  or None) and the current site level.
- :func:`plan_mission`: with symbolic levels, the active-inference planner
  (:func:`hgm.inference.planning.planner.plan`, its site level replaced by the current one,
  ``lambda`` from the campaign). Without them (a campaign from the prior with no model
  file) there is no mission / route operator to sample proposals from (hgm has no
  prior-only symbolizer), so the plan is the planner's site path without the symbolic
  levels (:func:`site_plan`): GA-RF on the site level's predicted mean leg times from
  ``candidates`` seeds gives the starts, GA-RF's variation refines them into a population
  of ``population`` distinct plans (``generations`` rounds, as the planner refines its
  proposals), and the plan kept is the one of least expected free energy
  ``risk + beta * lambda * I_site`` over the posterior predictive samples (the planner's
  own terms: :func:`~hgm.inference.planning.site_outcomes.outcome_risk`,
  :func:`~hgm.inference.planning.site_outcomes.plan_information`; no abnormality term).
  (GA-RF's results from several seeds alone are one and the same plan on these missions,
  measured: nothing for lambda to choose between.)
- :func:`refit`: :func:`hgm.site_level.fit_site_level` on every log so far (the smoothed
  winds cached per log), with the flown routes for the per-leg overhead.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_integers
from hgm.errors import InputError
from hgm.flight_log import FlightLog
from hgm.inference.planning.scoring import Weights
from hgm.sim.mission import Mission
from hgm.sim.seeds import child_seeds
from hgm.site_level import SiteFitConfig, SiteLevel, fit_site_level, prior_site_level
from hgm.wind_smoother import SmoothedWind


class CampaignModel(NamedTuple):
    """The model a mission is planned with: ``wm`` the symbolic levels (None: the GA-RF
    path of :func:`site_plan`) and ``site`` the current site level."""

    wm: Any
    site: SiteLevel


class PlanOutcome(NamedTuple):
    """A campaign's plan: routes, the model's predicted completion (mean, 5 %, 95 %, s),
    the information (nats) its flight is expected to bring, and the planning seconds."""

    routes: list[list[int]]
    predicted: tuple[float, float, float]
    information_nats: float
    seconds: float


@dataclass(frozen=True)
class PlanSettings:
    """How a campaign plans: weights (``lam`` the information weight), GA-RF seeds of the
    no-model path's starts, the size of the population refined from them and its rounds,
    posterior predictive samples of the leg times."""

    weights: Weights
    candidates: int = 1
    site_samples: int = 32
    population: int = 12
    generations: int = 4

    def __post_init__(self) -> None:
        check_integers(self, "campaign", dict.fromkeys(
            ("candidates", "site_samples", "population", "generations"), (1, None)))


def site_plan(mission: Mission, site: SiteLevel, settings: PlanSettings, seed: int
              ) -> tuple[list[list[int]], float]:
    """The no-model path (module docstring): the routes of least ``risk + beta * lambda *
    I_site`` in GA-RF's refined population, and their I_site."""
    from hgm.inference.planning.planner import clearance_shortfall, mission_scale
    from hgm.inference.planning.site_outcomes import outcome_risk, plan_information, predict_leg_times
    from hgm.sim.expert.garf import GARFConfig, improve_plans, refinement_config, solve

    w = settings.weights
    legs = predict_leg_times(site, mission, settings.site_samples)
    *seeds, seed_refine = child_seeds(seed, settings.candidates + 1)
    starts = [solve(mission, GARFConfig(), seed=s, cost=legs.mean, leg_times=legs.mean).routes
              for s in seeds]
    refine = refinement_config(settings.population, settings.generations)
    population = improve_plans(mission, starts, refine, seed=seed_refine, cost=legs.mean,
                               leg_times=legs.mean)
    plans = [[[int(x) for x in r] for r in routes] for routes, _ in population]
    time_scale = mission_scale(mission) / mission.v_max
    scores, infos = [], []
    for routes in plans:
        risk, _ = outcome_risk(mission, routes, legs.samples, time_scale, w,
                               clearance_shortfall(mission, routes, legs.mean))
        infos.append(plan_information(site, mission, routes))
        scores.append(risk + w.beta * w.lam * infos[-1])
    k = int(np.argmin(scores))
    return plans[k], float(infos[k])


def plan_mission(mission: Mission, model: CampaignModel, settings: PlanSettings, seed: int
                 ) -> PlanOutcome:
    """Plan ``mission`` with ``model`` (module docstring) and predict its completion."""
    from hgm.inference.planning.planner import PlannerConfig, plan
    from hgm.inference.planning.site_outcomes import plan_information
    from hgm.tour_prediction import predicted_tours

    t0 = time.perf_counter()
    if model.wm is None:
        routes, info = site_plan(mission, model.site, settings, seed)
    else:
        wm = replace(model.wm, site=model.site)
        p = plan(mission, wm, PlannerConfig(weights=settings.weights, seed=seed,
                                            site_samples=settings.site_samples))
        routes = [[int(x) for x in r] for r in p.routes]
        info = plan_information(model.site, mission, routes)
    seconds = time.perf_counter() - t0
    pred = predicted_tours(model.site, mission, routes)
    return PlanOutcome(routes, (pred["completion_time"], pred["completion_time_p05"],
                                pred["completion_time_p95"]), float(info), seconds)


def fit_config_like(site: SiteLevel | None, basis: int, chains: int, warmup: int, samples: int,
                    cells: int, seed: int) -> SiteFitConfig:
    """The refits' settings: the given model's grid (cells, sectors, letters) when there is
    one, else ``cells`` x ``cells``; the NUTS budget and seed of the campaign."""
    if site is None:
        return SiteFitConfig(nx=cells, ny=cells, basis=basis, chains=chains, warmup=warmup,
                             samples=samples, seed=seed)
    g = site.grid
    return SiteFitConfig(nx=g.nx, ny=g.ny, sectors=g.sectors, letters=g.letters,
                         letter_range=(float(g.letter_range[0]), float(g.letter_range[1])),
                         basis=basis, chains=chains,
                         warmup=warmup, samples=samples, predictive=site.predictive, seed=seed)


def prior_level(area: tuple[float, float], airspeed: float, config: SiteFitConfig) -> SiteLevel:
    """The site level of a campaign from the prior (no logs yet)."""
    return prior_site_level(area, airspeed, config)


class LogBook:
    """The flight logs a campaign has flown (plus the given model's), their routes and
    their smoothed winds (each log smoothed once, :func:`hgm.site_level.smooth_logs`)."""

    def __init__(self, config: SiteFitConfig) -> None:
        self.config = config
        self.logs: list[FlightLog] = []
        self.tours: list[tuple[np.ndarray, np.ndarray]] = []
        self.smoothed: list[SmoothedWind] = []

    def add(self, logs: Sequence[FlightLog], tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
        """Append ``logs`` (flying ``tours``, one per log) and smooth them."""
        from hgm.site_level import smooth_logs

        if len(logs) != len(tours):
            raise InputError(f"campaign: {len(logs)} logs but {len(tours)} routes")
        if logs:
            self.smoothed.extend(smooth_logs(logs, self.config))
        self.logs.extend(logs)
        self.tours.extend(tours)


def refit(book: LogBook, area: tuple[float, float]) -> tuple[SiteLevel, float]:
    """The site level fitted on every log of ``book`` (NUTS with ``book.config``) and the
    seconds the fit took (the smoothing was done as the logs arrived)."""
    if not book.logs:
        raise InputError("campaign: no flight log to fit the site level on")
    t0 = time.perf_counter()
    site = fit_site_level(book.logs, area, book.config, smoothed=book.smoothed, tours=book.tours)
    return site, time.perf_counter() - t0
