"""``hgm bench --site``: planners on held-out missions in a site, flown in its true wind.

Every plan of every held-out mission is flown in the true site
(:func:`hgm.sim.flown.flown_tours`, the mission's own gust seed, the same for every
method: paired) and its flown completion time recorded. Methods:

- ``aif``: active inference with the given world model (``plan(mission, wm)``, whatever
  the planner does with ``wm.site``);
- ``aif-prior``: the same planner with the site level replaced by the prior-only one
  (:func:`hgm.site_level.prior_site_level`, no logs: the ablation);
- ``ga-rf-blind``: GA-RF in still air (the paper's expert);
- ``ga-rf-oracle``: GA-RF on the true leg times (:func:`hgm.sim.expert.oracle.solve_oracle`;
  reads the truth: benchmark anchor only);
- ``ortools``: OR-Tools on the true leg-time matrix (reads the truth; skipped with a stated
  reason when not installed or at 0 s);
- ``qlearning``: the Q-learning baseline trained on the demonstrations.

Held-out missions are drawn as ``hgm demos`` draws its missions (same UAVs, obstacles,
distribution, redrawn off the site's hidden obstacles) from a seed of their own,
``HELDOUT_SEED + 1000 N + seed``, refused if it is the demonstrations' seed. The summary:
per N the median flown completion per method (95 % bootstrap interval), the paired
per-mission ratios :data:`RATIOS` (median ratio, 95 % percentile-bootstrap interval,
seeded), and the learning curve: for each extra model (fitted on more or fewer logged
demonstrations, ``metadata["info"]["n_missions"]``), ``aif``'s median ratio to the oracle.

The truth (:class:`hgm.sim.site.Site`) is read here by the simulator, the oracle and
OR-Tools only; the planners receive the mission and the world model, nothing else.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_integers
from hgm.errors import InputError
from hgm.inference.bench.bench import HELDOUT_SEED
from hgm.sim.demos.flight_log import DemoSite
from hgm.sim.expert.garf import GARFConfig
from hgm.sim.mission import Mission
from hgm.sim.site import Site, check_covers

#: Methods in table order.
METHODS = ("aif", "aif-prior", "ga-rf-blind", "ga-rf-oracle", "ortools", "qlearning")
#: Paired ratios of flown completion times: (name, numerator, denominator).
RATIOS = (("aif / ga-rf-blind", "aif", "ga-rf-blind"), ("aif / ga-rf-oracle", "aif", "ga-rf-oracle"),
          ("aif / ortools", "aif", "ortools"), ("aif-prior / aif", "aif-prior", "aif"))


@dataclass(frozen=True)
class SiteBenchConfig:
    """Sizes N, held-out missions per size, OR-Tools seconds (0 = skip), the seed of every
    interval and of the planners, Q-learning episodes, GA-RF settings (blind and oracle)."""

    sizes: tuple[int, ...] = (50, 40)
    missions: int = 20
    ortools_seconds: float = 10.0
    seed: int = 0
    ql_episodes: int = 60
    garf: GARFConfig = field(default_factory=GARFConfig)

    def __post_init__(self) -> None:
        if not self.sizes or any(isinstance(n, bool) or int(n) != n or n < 1 for n in self.sizes):
            raise InputError(f"site bench sizes must be positive integers, got {self.sizes!r}")
        check_integers(self, "site bench", {"missions": (1, None), "seed": (0, None),
                                            "ql_episodes": (0, None)})
        if not 0 <= self.ortools_seconds < float("inf"):  # also refuses NaN
            raise InputError(f"OR-Tools time limit must be a finite number >= 0, "
                             f"got {self.ortools_seconds!r}")


class HeldOut(NamedTuple):
    """One held-out mission: the mission, its draw's seed and number, its gust seed."""

    mission: Mission
    seed: int
    number: int
    gust: int


def load_truth(path: str | Path) -> DemoSite:
    """The site file (the truth), read and hashed; one-line InputError if unreadable."""
    return DemoSite.load(path)


def demos_settings(ds: Any) -> dict[str, Any]:
    """How ``hgm demos`` drew the missions of the demonstrations ``ds``: its seed, UAVs,
    obstacles, distribution and other mission parameters (InputError without them)."""
    try:
        cfg = json.loads(ds.attrs["config"])
        return {k: cfg[k] for k in ("seed", "uavs", "obstacles", "distribution", "mission_params")}
    except (KeyError, TypeError, ValueError):
        raise InputError("the demonstrations file does not say how its missions were drawn "
                         "(attribute 'config'); make it with hgm demos") from None


def held_out(site: DemoSite, settings: dict[str, Any], n: int, config: SiteBenchConfig
             ) -> list[HeldOut]:
    """``config.missions`` missions of ``n`` targets drawn as the demonstrations were, from
    the held-out seed ``HELDOUT_SEED + 1000 n + config.seed``."""
    from hgm.sim.demos.generate import DemoConfig, make_mission, mission_streams

    seed = HELDOUT_SEED + 1000 * n + config.seed
    if seed == int(settings["seed"]):
        raise InputError(f"held-out seed {seed} is the demonstrations' seed; pass another --seed")
    dc = DemoConfig(missions=config.missions, targets=n, uavs=int(settings["uavs"]), seed=seed,
                    obstacles=int(settings["obstacles"]), distribution=settings["distribution"],
                    mission_params=dict(settings["mission_params"]), site=site)
    return [HeldOut(make_mission(dc, i), seed, i, mission_streams(seed, i).gust)
            for i in range(config.missions)]


def check_model(wm: Any, site: Site, missions: Sequence[Mission], what: str = "model") -> None:
    """Refuse a model without a site level, a mission outside the area its site level was
    fitted on, or a site that does not cover a mission (one-line InputError)."""
    from hgm.tour_prediction import check_area

    if getattr(wm, "site", None) is None:
        raise InputError(f"{what} has no site level: fit it with hgm fit on demonstrations "
                         f"made with hgm demos --site")
    for m in missions:
        check_covers(site, m.area)
        try:
            check_area(wm.site, m)
        except InputError as exc:
            raise InputError(f"{what}: {exc}") from None


def model_basis(path: str | Path, default: int = 6) -> int:
    """HSGP basis functions per axis the model file's site level was fitted with (its
    ``site_fit_config``; ``default`` when the file does not say)."""
    from hgm.model_file import read_idata

    idata = read_idata(path)
    try:
        return int(json.loads(idata.site_posterior.attrs.get("site_fit_config", "{}"))["basis"])
    except (AttributeError, KeyError, TypeError, ValueError):
        return default


def prior_like(wm: Any, basis: int = 6) -> Any:
    """``wm`` with its site level replaced by the prior-only one (no logs) on the same grid,
    letters, airspeed, number of draws, predictive samples and seed (the ablation)."""
    from hgm.site_level import SiteFitConfig, prior_site_level

    s = wm.site
    g = s.grid
    cfg = SiteFitConfig(nx=g.nx, ny=g.ny, sectors=g.sectors, letters=g.letters,
                        letter_range=tuple(g.letter_range), basis=basis, chains=1,
                        samples=int(np.prod(s.field.shape[:2])), predictive=s.predictive,
                        seed=s.seed)
    return replace(wm, site=prior_site_level(g.area, s.airspeed, cfg))


def flown(h: HeldOut, routes: Sequence[Sequence[int]], site: Site) -> float | None:
    """Flown completion time (s) of ``routes`` in the true site (None: a UAV never landed)."""
    from hgm.sim.flown import flown_tours

    return flown_tours(h.mission, routes, site, seed=h.gust)["completion_time"]


def _timed(fn: Callable[[], list[list[int]]]) -> tuple[list[list[int]], float]:
    t0 = time.perf_counter()
    routes = fn()
    return [[int(x) for x in r] for r in routes], time.perf_counter() - t0


def plan_all(h: HeldOut, models: dict[str, Any], site: Site, table: Any, config: SiteBenchConfig
             ) -> dict[str, dict[str, Any]]:
    """Every method's plan of ``h``, flown in ``site``: routes, plan seconds, flown
    completion, and for the model's plans the model's predicted completion (mean, 90 %)."""
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.planning.planner import PlannerConfig, plan
    from hgm.sim.baselines import ortools_mtsp
    from hgm.sim.demos.generate import mission_streams
    from hgm.sim.expert.garf import solve
    from hgm.sim.expert.oracle import oracle_cost, solve_oracle
    from hgm.tour_prediction import predicted_tours

    m, gseed = h.mission, mission_streams(h.seed, h.number).garf

    def planner(wm: Any) -> Callable[[], list[list[int]]]:
        return lambda: plan(m, wm, PlannerConfig(seed=config.seed)).routes

    jobs = {name: planner(wm) for name, wm in models.items()}
    jobs["ga-rf-blind"] = lambda: solve(m, config.garf, seed=gseed).routes
    jobs["ga-rf-oracle"] = lambda: solve_oracle(m, site, config.garf, seed=gseed).routes
    if config.ortools_seconds > 0 and ortools_mtsp.available():
        jobs["ortools"] = lambda: ortools_mtsp.solve(m, config.ortools_seconds,
                                                     cost=oracle_cost(m, site))
    jobs["qlearning"] = lambda: ql.plan(m, models["aif"], table, seed=config.seed)
    out: dict[str, dict[str, Any]] = {}
    for name, job in jobs.items():
        routes, seconds = _timed(job)
        out[name] = {"routes": routes, "plan_seconds": seconds, "flown": flown(h, routes, site)}
        if name in models:
            p = predicted_tours(models[name].site, m, routes)
            out[name]["predicted"] = [p["completion_time"], p["completion_time_p05"],
                                      p["completion_time_p95"]]
    return out


def ortools_note(config: SiteBenchConfig) -> str | None:
    """Why OR-Tools is not in the table (None when it is)."""
    from hgm.sim.baselines import ortools_mtsp

    if config.ortools_seconds <= 0:
        return "OR-Tools skipped: --ortools-seconds 0"
    if not ortools_mtsp.available():
        return "OR-Tools skipped: ortools is not installed (pip install 'hgm[bench]')"
    return None


def n_demos(wm: Any) -> int | None:
    """Demonstrations the model was fitted on (``hgm fit``'s ``info["n_missions"]``)."""
    info = dict(getattr(wm, "metadata", {}) or {}).get("info", {})
    n = info.get("n_missions") if isinstance(info, dict) else None
    return int(n) if isinstance(n, int | np.integer) else None


def curve_point(label: str, wm: Any, held: dict[int, list[HeldOut]], rows: list[dict[str, Any]],
                site: Site, config: SiteBenchConfig, given: bool = False) -> dict[str, Any]:
    """One learning-curve point: ``wm`` plans every held-out mission, flown in ``site``
    (``given``: the plans of ``rows``' ``aif``); per N the paired ratio (median, 95 %
    interval, pairs) of its flown completion to the oracle's in ``rows``."""
    from hgm.inference.bench.site_report import paired_ratio
    from hgm.inference.planning.planner import PlannerConfig, plan

    point: dict[str, Any] = {"model": label, "demos": n_demos(wm), "ratio_vs_oracle": {}}
    for n, hs in held.items():
        rs = [r for r in rows if r["n"] == n]
        if given:
            mine = [r["methods"]["aif"]["flown"] for r in rs]
        else:
            mine = [flown(h, plan(h.mission, wm, PlannerConfig(seed=config.seed)).routes, site)
                    for h in hs]
        oracle = [r["methods"]["ga-rf-oracle"]["flown"] for r in rs]
        point["ratio_vs_oracle"][str(n)] = paired_ratio(mine, oracle, config.seed)
    return point


def run_site_bench(wm: Any, wm_prior: Any, truth: DemoSite, demos: list[tuple[Any, Any]],
                   settings: dict[str, Any], config: SiteBenchConfig,
                   curve: Sequence[tuple[str, Any]] = (),
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Everything: rows (one per held-out mission), the summary and the learning curve
    (``curve``: (label, world model) pairs; the given model is its first point)."""
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.bench.site_report import summarise
    from hgm.inference.planning.planner import PlannerConfig, plan

    say = progress or (lambda _m: None)
    site = truth.site
    held = {n: held_out(truth, settings, n, config) for n in config.sizes}
    every = [h.mission for hs in held.values() for h in hs]
    check_model(wm, site, every)
    for label, other in curve:
        check_model(other, site, every, what=f"model {label}")
    table = ql.train(wm, demos, ql.QLConfig(episodes=config.ql_episodes, seed=config.seed))
    models = {"aif": wm, "aif-prior": wm_prior}
    warm = held[config.sizes[0]][0].mission  # compile caches once, outside the timings
    for model in (wm, wm_prior):
        plan(warm, model, PlannerConfig(seed=config.seed))
    rows: list[dict[str, Any]] = []
    for n, hs in held.items():
        for h in hs:
            res = plan_all(h, models, site, table, config)
            rows.append({"n": n, "mission_seed": h.seed, "mission_number": h.number,
                         "gust_seed": h.gust, "methods": res})
            say(f"N={n} mission {h.number}: " + ", ".join(
                f"{k} {v['flown']:.0f} s" if v["flown"] is not None else f"{k} not landed"
                for k, v in res.items()))
    points = [curve_point("given model", wm, held, rows, site, config, given=True)]
    points += [curve_point(label, other, held, rows, site, config) for label, other in curve]
    return {"rows": rows, "summary": summarise(rows, config.seed), "curve": points,
            "notes": [x for x in (ortools_note(config),) if x]}
