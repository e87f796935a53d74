"""``hgm campaign``: missions flown one after another in a site, the model learning from its logs.

Mission ``i`` of a campaign (drawn as the held-out missions of ``hgm bench --site`` are:
:func:`hgm.inference.bench.site_bench.held_out`, ``N`` targets, ``Q`` UAVs, seed
``HELDOUT_SEED + 1000 N + seed``) is

1. planned with the current model (:func:`~hgm.inference.bench.campaign_model.plan_mission`:
   the mission and the model only), which also predicts its completion (mean, 90 %);
2. flown in the true site on its day (:func:`hgm.sim.site.wind_of_day` with the mission's
   ``day`` stream, gusts from its ``gust`` stream) and logged as a real flight log: noisy
   GNSS fixes (``gnss_sigma`` m at ``gnss_rate`` Hz, the ``gnss`` stream) and the commanded
   air velocity (:func:`hgm.sim.demos.flight_log.flight_logs`), never the wind;
3. compared with the oracle: the campaign's own plan search given the day's true leg
   times (:func:`hgm.sim.expert.oracle.refined_oracle`: GA-RF from ``candidates`` seeds
   of the mission's ``garf`` stream, refined into ``population`` plans over
   ``generations`` rounds, the best on the true times kept), flown with the same gusts
   (benchmark anchor only; at least the search of the no-model plans, which it anchors);
4. and before mission ``i + 1`` the site level is refitted on every log so far (plus the
   given model's demonstrations' logs), NUTS with the campaign's small budget; mission 0
   is planned on the prior (:func:`hgm.site_level.prior_site_level`) without a model, on
   the model's own site level with one. With ``refit=False`` it never is: every mission
   is planned on mission 0's site level (the prior-only arm a campaign's learning is
   measured against).

Files in ``DIR``: ``logs/mission_NNN.json`` (the logs of mission NNN and the routes they
flew; written first) and ``campaign.json`` (the config and one record per completed
mission; rewritten after each mission), both atomically. A rerun with the same arguments
resumes after the last mission in ``campaign.json`` (its model is refitted from the saved
logs, deterministic in the seed: the files are those of an uninterrupted run, the
``*_seconds`` fields aside); a rerun with other arguments is refused with one line.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgm.checks import check_fields, check_integers
from hgm.errors import InputError
from hgm.fileio import dumps_json, read_json, write_json_atomic
from hgm.flight_log import FlightLog
from hgm.inference.bench.campaign_defaults import DEFAULT_LAMBDA, MAX_MISSIONS
from hgm.inference.bench.campaign_model import (
    CampaignModel,
    LogBook,
    PlanSettings,
    fit_config_like,
    plan_mission,
    prior_level,
    refit,
)
from hgm.inference.bench.site_bench import HeldOut, SiteBenchConfig, held_out
from hgm.inference.planning.scoring import Weights
from hgm.sim.demos.flight_log import DemoSite
from hgm.sim.mission import Mission
from hgm.sim.site import Site, check_covers, check_flyable, wind_of_day

#: Schema tag of campaign.json.
SCHEMA = "hgm-campaign-1"


@dataclass(frozen=True)
class CampaignConfig:
    """A campaign: missions, their size (targets, UAVs, static obstacles), ``lam`` (the
    information weight of expected free energy), seed; the refits' NUTS budget (chains,
    warmup, samples), grid cells per axis and HSGP basis functions (without a model); the
    no-model plan's GA-RF seeds, posterior predictive samples, refined population and its
    rounds; GNSS noise (m) and rate (Hz) of the logs; ``refit`` False: the site level is
    never refitted (every mission planned on mission 0's)."""

    missions: int = 30
    targets: int = 50
    uavs: int = 5
    obstacles: int = 3
    lam: float = DEFAULT_LAMBDA
    seed: int = 0
    chains: int = 1
    warmup: int = 150
    samples: int = 150
    cells: int = 10
    basis: int = 6
    candidates: int = 1
    site_samples: int = 32
    population: int = 12
    generations: int = 4
    gnss_sigma: float = 3.0
    gnss_rate: float = 1.0
    refit: bool = True

    def __post_init__(self) -> None:
        check_integers(self, "campaign", {
            "missions": (1, MAX_MISSIONS), "targets": (1, 10_000), "uavs": (1, 1000),
            "obstacles": (0, 1000), "seed": (0, 2**63 - 1), "chains": (1, 64),
            "warmup": (1, 100_000), "samples": (1, 100_000), "cells": (2, 100), "basis": (2, 64),
            "candidates": (1, 1000), "site_samples": (1, 10_000), "population": (1, 1000),
            "generations": (1, 1000)})
        check_fields(self, "campaign", "flag", ("refit",))
        if self.uavs > self.targets:
            raise InputError(f"campaign uavs ({self.uavs}) must not exceed targets ({self.targets})")
        if not (np.isfinite(self.lam) and abs(self.lam) <= 1e6):
            raise InputError(f"campaign lambda must be a finite number, got {self.lam!r}")
        from hgm.sim.demos.flight_log import check_gnss_sigma, fix_step
        from hgm.sim.motion import MotionConfig

        check_gnss_sigma(self.gnss_sigma)
        fix_step(MotionConfig().record_dt, self.gnss_rate)

    def settings(self) -> PlanSettings:
        """How every mission is planned."""
        return PlanSettings(Weights(lam=float(self.lam)), self.candidates, self.site_samples,
                            self.population, self.generations)


def campaign_missions(truth: DemoSite, config: CampaignConfig) -> list[HeldOut]:
    """The campaign's missions, drawn as ``hgm bench --site`` draws its held-out missions."""
    settings = {"seed": -1, "uavs": config.uavs, "obstacles": config.obstacles,
                "distribution": "uniform", "mission_params": {}}
    bench = SiteBenchConfig(sizes=(config.targets,), missions=config.missions, seed=config.seed)
    return held_out(truth, settings, config.targets, bench)


def check_campaign(site: Site, missions: Sequence[Mission], model_site: Any) -> None:
    """Refuse a site that does not cover the missions' area or is unflyable there, and a
    model site level fitted on another area than the missions' (one line)."""
    area = missions[0].area
    check_covers(site, area)
    check_flyable(site, missions[0].v_max, area)
    if model_site is not None:
        fitted = tuple(float(a) for a in model_site.grid.area)
        if not np.allclose(fitted, area):
            raise InputError(f"the model's site level was fitted on a {fitted[0]:g} x {fitted[1]:g} m "
                             f"area, the campaign's missions fly {area[0]:g} x {area[1]:g} m")


def flight_record(h: HeldOut, routes: Sequence[Sequence[int]], day: Site, config: CampaignConfig
                  ) -> tuple[float | None, dict[str, Any]]:
    """Fly ``routes`` on the day; the flown completion (s, None if a UAV never landed) and
    the flight's logs as JSON-ready lists: per UAV with two fixes or more, ``t``, ``gnss``
    and ``air`` (one interval fewer), and the route it flew."""
    from hgm.sim.demos.flight_log import fix_step, flight_logs, landing_samples
    from hgm.sim.demos.generate import mission_streams
    from hgm.sim.flown import flown_flight
    from hgm.sim.motion import MotionConfig

    motion = MotionConfig()
    flight, res = flown_flight(h.mission, routes, day, seed=h.gust, config=motion)
    rng = np.random.default_rng(mission_streams(h.seed, h.number).gnss)
    arr = flight_logs(flight, landing_samples(flight), fix_step(motion.record_dt, config.gnss_rate),
                      config.gnss_sigma, rng)
    logs = []
    for u, k in enumerate(int(x) for x in arr["log_len"]):
        if k >= 2:
            logs.append({"uav": u, "route": list(routes[u]), "t": arr["log_t"][u, :k].tolist(),
                         "gnss": arr["log_gnss"][u, :k].tolist(),
                         "air": arr["log_air"][u, : k - 1].tolist()})
    return res["completion_time"], {"mission": h.number, "gnss_sigma": config.gnss_sigma,
                                    "airspeed": h.mission.v_max, "logs": logs}


def book_entries(record: dict[str, Any], mission: Mission
                 ) -> tuple[list[FlightLog], list[tuple[np.ndarray, np.ndarray]]]:
    """The :class:`FlightLog` objects and the routes (depot, stops) of a logs record."""
    from hgm.site_demos import MIN_GNSS_SIGMA

    sigma = max(float(record["gnss_sigma"]), MIN_GNSS_SIGMA)
    logs, tours = [], []
    for lg in record["logs"]:
        logs.append(FlightLog(np.asarray(lg["t"], float), np.asarray(lg["gnss"], float),
                              np.asarray(lg["air"], float), sigma, float(record["airspeed"])))
        tours.append((np.asarray(mission.depot, float),
                      np.asarray(mission.targets[list(lg["route"])], float).reshape(-1, 2)))
    return logs, tours


def oracle_completion(h: HeldOut, day: Site, config: CampaignConfig) -> float | None:
    """Flown completion (s), with the mission's gusts, of the campaign's plan search run on
    the day's true leg times (:func:`hgm.sim.expert.oracle.refined_oracle`)."""
    from hgm.sim.demos.generate import mission_streams
    from hgm.sim.expert.oracle import refined_oracle
    from hgm.sim.flown import flown_tours

    routes = refined_oracle(h.mission, day, config.candidates, config.population, config.generations,
                            seed=mission_streams(h.seed, h.number).garf)
    return flown_tours(h.mission, routes, day, seed=h.gust)["completion_time"]


def load_state(out: Path, config_json: dict[str, Any]) -> list[dict[str, Any]]:
    """The completed missions of ``out/campaign.json`` (none when it does not exist);
    InputError when it was written with other arguments (naming the first that differs)."""
    path = out / "campaign.json"
    if not path.exists():
        return []
    state = read_json(path, "campaign file")
    if not isinstance(state, dict) or state.get("schema") != SCHEMA or "config" not in state:
        raise InputError(f"{path} is not a campaign file ({SCHEMA}); use another -o")
    old, mine = _flat(state["config"]), _flat(json.loads(dumps_json(config_json)))
    for key in sorted(set(old) | set(mine)):
        if not key.startswith("paths.") and old.get(key) != mine.get(key):
            raise InputError(f"{path} holds a campaign with other arguments ({key} {old.get(key)!r}, "
                             f"now {mine.get(key)!r}); rerun with the same arguments or use another -o")
    return list(state.get("missions", []))


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one dict of dotted keys (``campaign.lam``)."""
    if not isinstance(d, dict):
        return {prefix[:-1]: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def log_path(out: Path, number: int) -> Path:
    """Where the logs of mission ``number`` go."""
    return out / "logs" / f"mission_{number:03d}.json"


def _site_summary(site: Any) -> dict[str, Any]:
    """What the record says of the site level a mission was planned with."""
    mean = np.asarray(site.hyper["mean_wind"], float).reshape(-1, 2).mean(0)
    d = site.diagnostics
    return {"kind": str(site.kind), "mean_wind": [float(mean[0]), float(mean[1])],
            "r_hat_max": None if d is None else float(d.r_hat_max),
            "ess_bulk_min": None if d is None else float(d.ess_bulk_min),
            "divergences": None if d is None else int(d.divergences),
            "overhead": site.overhead is not None}


def mission_record(h: HeldOut, config: CampaignConfig, model: CampaignModel, fit_seconds: float | None,
                   truth: Site, out: Path) -> dict[str, Any]:
    """Plan, fly, log (file written) and compare mission ``h``: its campaign.json record."""
    from hgm.sim.demos.generate import mission_streams

    streams = mission_streams(h.seed, h.number)
    plan_seed = int(np.random.SeedSequence([config.seed, h.number, 7]).generate_state(1)[0])
    p = plan_mission(h.mission, model, config.settings(), plan_seed)
    day = wind_of_day(truth, streams.day)
    flown, logs = flight_record(h, p.routes, day, config)
    oracle = oracle_completion(h, day, config)
    path = log_path(out, h.number)
    path.parent.mkdir(exist_ok=True)
    write_json_atomic(path, logs)
    ratio = None if flown is None or oracle is None else flown / oracle
    return {"mission": h.number, "mission_seed": h.seed, "gust_seed": h.gust, "day_seed": streams.day,
            "routes": p.routes, "flown_completion": flown, "oracle_completion": oracle,
            "ratio": ratio, "predicted_completion": p.predicted[0],
            "predicted_completion_p05": p.predicted[1], "predicted_completion_p95": p.predicted[2],
            "information_nats": p.information_nats, "site_level": _site_summary(model.site),
            "logs": len(logs["logs"]), "plan_seconds": p.seconds, "fit_seconds": fit_seconds}


def start_model(wm: Any, missions: Sequence[HeldOut], config: CampaignConfig, basis: int
                ) -> tuple[CampaignModel, LogBook]:
    """Mission 0's model (the prior without ``wm``, ``wm``'s site level with it) and an
    empty log book with the refits' settings."""
    m = missions[0].mission
    fit_seed = int(np.random.SeedSequence([config.seed, 3]).generate_state(1)[0])
    base = None if wm is None else wm.site
    fit = fit_config_like(base, basis if wm is not None else config.basis, config.chains,
                          config.warmup, config.samples, config.cells, fit_seed)
    site = prior_level(m.area, m.v_max, fit) if wm is None else wm.site
    return CampaignModel(wm, site), LogBook(fit)


def run_campaign(truth: DemoSite, out: str | Path, config: CampaignConfig, wm: Any = None,
                 config_json: dict[str, Any] | None = None,
                 extra: tuple[Sequence[FlightLog], Sequence[tuple[np.ndarray, np.ndarray]]] = ((), ()),
                 basis: int = 6, progress: Callable[[dict[str, Any]], None] | None = None
                 ) -> dict[str, Any]:
    """Run (or resume) the campaign into ``out`` (module docstring); its final state.
    ``wm``: a world model with a site level (None: from the prior); ``extra``: the logs and
    routes of the model's demonstrations, joining every refit; ``basis``: the model's HSGP
    basis; ``config_json``: what identifies the run (default: ``config`` and the site), to which the
    refits' :class:`~hgm.site_level.SiteFitConfig` is added."""
    out = Path(out)
    missions = campaign_missions(truth, config)
    check_campaign(truth.site, [h.mission for h in missions], None if wm is None else wm.site)
    model, book = start_model(wm, missions, config, basis)
    cfg = config_json if config_json is not None else {"campaign": asdict(config),
                                                       "site_sha256": truth.sha256}
    # the refits' settings as used (grid, basis, NUTS, smoother, radii: the model's and the
    # code's defaults too), so that a resume never mixes logs fitted two ways
    cfg = {**cfg, "site_fit": asdict(book.config)}
    done = load_state(out, cfg)
    out.mkdir(parents=True, exist_ok=True)  # every input checked: nothing written before
    book.add(*extra)
    for rec in done:
        book.add(*book_entries(read_json(log_path(out, int(rec["mission"])), "campaign log"),
                               missions[int(rec["mission"])].mission))
    records = list(done)
    area = missions[0].mission.area
    for h in missions[len(done):]:
        fit_seconds = None
        if records and config.refit:  # mission 0 flies on the prior or the model's own site level
            site, fit_seconds = refit(book, area)
            model = model._replace(site=site)
        rec = mission_record(h, config, model, fit_seconds, truth.site, out)
        book.add(*book_entries(read_json(log_path(out, h.number), "campaign log"), h.mission))
        records.append(rec)
        state = {"schema": SCHEMA, "config": cfg, "missions": records}
        write_json_atomic(out / "campaign.json", state)
        if progress is not None:
            progress(rec)
    return {"schema": SCHEMA, "config": cfg, "missions": records}
