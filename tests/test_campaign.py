"""hgm campaign (issue 13, item 3): missions in a site, the model refitted on its own logs.

Tiny campaigns (3 missions of 8 targets, 2 UAVs, NUTS 1 chain 20/20) in a
seeded breezy site; every run through the command line as a user types it, except where
a library hook is needed (an interruption, the poisoned truth).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_errors import one_error_line

from hgm.cli import main
from hgm.errors import InputError
from hgm.inference.bench import campaign
from hgm.sim.site import make_site, save_site, wind_at, wind_of_day

ARGS = ["--missions", "3", "--targets", "8", "--uavs", "2", "--warmup", "20", "--samples", "20",
        "--seed", "4", "--lam", "-1"]


@pytest.fixture(scope="module")
def site_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A seeded breezy site over the default 1000 x 1000 m area."""
    path = tmp_path_factory.mktemp("campaign_site") / "breezy.nc"
    save_site(make_site("breezy", 2), path)
    return path


@pytest.fixture(scope="module")
def full_run(site_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted 3-mission campaign from the prior."""
    out = tmp_path_factory.mktemp("campaign_full") / "run"
    assert main(["campaign", str(site_file), *ARGS, "--quiet", "-o", str(out)]) == 0
    return out


def _code(argv: list[str]) -> int:
    """``hgm argv``'s exit code (argparse's usage errors exit through SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _state(out: Path) -> dict[str, Any]:
    return json.loads((out / "campaign.json").read_text())


def _without_seconds(state: dict[str, Any]) -> dict[str, Any]:
    """campaign.json with the wall-clock fields removed (the only ones that may differ)."""
    return {**state, "missions": [{k: v for k, v in m.items() if not k.endswith("_seconds")}
                                  for m in state["missions"]]}


def test_campaign_json_holds_every_field(full_run: Path) -> None:
    """campaign.json holds the config and per mission the flown and oracle completion, their
    ratio, the predicted completion inside its 5-95 % interval and the plan / fit times."""
    state = _state(full_run)
    assert state["schema"] == campaign.SCHEMA
    assert state["config"]["campaign"]["missions"] == 3 and state["config"]["campaign"]["lam"] == -1.0
    recs = state["missions"]
    assert [r["mission"] for r in recs] == [0, 1, 2]
    for r in recs:
        assert r["flown_completion"] > 0 and r["oracle_completion"] > 0
        assert r["ratio"] == pytest.approx(r["flown_completion"] / r["oracle_completion"], rel=1e-12)
        assert r["predicted_completion_p05"] <= r["predicted_completion"] <= r["predicted_completion_p95"]
        assert r["plan_seconds"] > 0
        assert sorted(x for route in r["routes"] for x in route) == list(range(8))
    assert recs[0]["fit_seconds"] is None and all(r["fit_seconds"] > 0 for r in recs[1:])


def test_logs_hold_fixes_and_air_velocity_only(full_run: Path) -> None:
    """Each mission's log file holds per UAV the GNSS fixes, the commanded air velocity (one
    interval fewer) and the route: no wind, no gusts."""
    for i in range(3):
        rec = json.loads((full_run / "logs" / f"mission_{i:03d}.json").read_text())
        assert set(rec) == {"mission", "gnss_sigma", "airspeed", "logs"} and rec["mission"] == i
        for lg in rec["logs"]:
            assert set(lg) == {"uav", "route", "t", "gnss", "air"}
            assert len(lg["air"]) == len(lg["t"]) - 1 and len(lg["gnss"]) == len(lg["t"])


def test_the_site_level_learns_after_a_mission(full_run: Path, site_file: Path) -> None:
    """Mission 0 flies on the prior; after it the refitted site level's mean wind is less than
    0.3 times as far from the day's true area-mean wind as the prior's (a tiny NUTS budget:
    the field's mean parameter, not its area mean), and the predicted 90 % interval of
    mission 1 is narrower than mission 0's."""
    from hgm.sim.site import load_site

    recs = _state(full_run)["missions"]
    assert recs[0]["site_level"]["kind"] == "prior" and recs[1]["site_level"]["kind"] == "posterior"
    day = wind_of_day(load_site(site_file), recs[0]["day_seed"])
    g = np.stack(np.meshgrid(np.linspace(0, 1000, 21), np.linspace(0, 1000, 21)), -1).reshape(-1, 2)
    truth = wind_at(day, g).mean(0)
    prior_gap = np.linalg.norm(np.asarray(recs[0]["site_level"]["mean_wind"]) - truth)
    learned_gap = np.linalg.norm(np.asarray(recs[1]["site_level"]["mean_wind"]) - truth)
    assert learned_gap < 0.3 * prior_gap, (prior_gap, learned_gap)

    def width(r: dict[str, Any]) -> float:
        return r["predicted_completion_p95"] - r["predicted_completion_p05"]

    assert width(recs[1]) < width(recs[0])


def test_resume_after_an_interruption_gives_the_uninterrupted_files(
        full_run: Path, site_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Interrupted during mission 1, the campaign keeps mission 0; rerun with the same
    arguments it resumes there and ends with the uninterrupted run's campaign.json (wall-clock
    fields aside) and byte-identical log files."""
    out = tmp_path / "run"
    real = campaign.mission_record
    calls = []

    def interrupted(*a: Any, **k: Any) -> dict[str, Any]:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(campaign, "mission_record", interrupted)
    assert main(["campaign", str(site_file), *ARGS, "--quiet", "-o", str(out)]) == 130
    assert [r["mission"] for r in _state(out)["missions"]] == [0]
    monkeypatch.setattr(campaign, "mission_record", real)
    assert main(["campaign", str(site_file), *ARGS, "--quiet", "-o", str(out)]) == 0
    assert _without_seconds(_state(out)) == _without_seconds(_state(full_run))
    for i in range(3):
        name = f"logs/mission_{i:03d}.json"
        assert (out / name).read_bytes() == (full_run / name).read_bytes()


def test_changed_arguments_are_refused(full_run: Path, site_file: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A rerun into a campaign's directory with another lambda exits 2 with one line naming
    it, and campaign.json is left as it was."""
    out = tmp_path / "run"
    shutil.copytree(full_run, out)
    before = (out / "campaign.json").read_bytes()
    args = [a if a != "-1" else "0" for a in ARGS]
    assert main(["campaign", str(site_file), *args, "--quiet", "-o", str(out)]) == 2
    assert "campaign.lam" in one_error_line(capsys)
    assert (out / "campaign.json").read_bytes() == before


def test_other_site_fit_settings_are_refused(full_run: Path, site_file: Path, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """The refits' settings as used are part of a campaign's identity, those no argument
    names too (here the pass radius, as another version's default would change it): a
    rerun that would fit the logs another way exits 2 naming the setting, and
    campaign.json is left as it was."""
    import dataclasses

    out = tmp_path / "run"
    shutil.copytree(full_run, out)
    before = (out / "campaign.json").read_bytes()
    assert _state(out)["config"]["site_fit"]["pass_radius"] == 60.0
    real = campaign.fit_config_like
    monkeypatch.setattr(campaign, "fit_config_like",
                        lambda *a, **k: dataclasses.replace(real(*a, **k), pass_radius=45.0))
    assert main(["campaign", str(site_file), *ARGS, "--quiet", "-o", str(out)]) == 2
    assert "site_fit.pass_radius" in one_error_line(capsys)
    assert (out / "campaign.json").read_bytes() == before


@pytest.mark.parametrize("extra, needle", [
    (["--missions", "0"], "--missions"),
    (["--lam", "nan"], "--lam"),
    (["--gnss-sigma", "-1"], "--gnss-sigma"),
    (["--uavs", "9"], "must not exceed targets"),
    (["--demos", "x.nc"], "--demos needs --model"),
])
def test_impossible_numbers_exit_2_with_one_line(site_file: Path, tmp_path: Path, extra: list[str],
                                                 needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Impossible options exit 2 with one line and write nothing."""
    out = tmp_path / "run"
    assert _code(["campaign", str(site_file), *ARGS, *extra, "--quiet", "-o", str(out)]) == 2
    assert needle in one_error_line(capsys)
    assert not out.exists()


def test_a_site_that_does_not_cover_the_missions_exits_2(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A site over 500 x 500 m for missions over 1000 x 1000 m: exit 2, one line, nothing written."""
    small = tmp_path / "small.nc"
    save_site(make_site("breezy", 2, area=(500.0, 500.0)), small)
    out = tmp_path / "run"
    assert main(["campaign", str(small), *ARGS, "--quiet", "-o", str(out)]) == 2
    assert "outside" in one_error_line(capsys)
    assert not out.exists()


def test_a_model_site_level_of_another_area_is_refused(site_file: Path) -> None:
    """A site level fitted on 2000 x 2000 m given to a campaign over 1000 x 1000 m: one line."""
    from hgm.sim.demos.flight_log import DemoSite
    from hgm.site_level import SiteFitConfig, prior_site_level

    truth = DemoSite.load(site_file)
    cfg = campaign.CampaignConfig(missions=1, targets=8, uavs=2)
    missions = [h.mission for h in campaign.campaign_missions(truth, cfg)]
    other = prior_site_level((2000.0, 2000.0), 20.0, SiteFitConfig(chains=1, samples=10))
    with pytest.raises(InputError, match="fitted on a 2000 x 2000 m area"):
        campaign.check_campaign(truth.site, missions, other)
    campaign.check_campaign(truth.site, missions, None)  # the same site without the model: fine


def _poisoned(fn: Any, truth: Any, seen: list[str]) -> Any:
    """``fn`` run with the truth's wind replaced by NaN and the true-leg-time routes raising;
    refuses any argument that is the truth itself."""
    import hgm.sim.expert.oracle as oracle
    import hgm.sim.leg_times as leg_times
    from hgm.sim.site import Site

    def boom(*_a: Any, **_k: Any) -> Any:
        raise AssertionError("the truth was read")

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        flat = list(args) + list(kwargs.values())
        flat += [x for a in flat if isinstance(a, tuple) for x in a]
        assert not any(isinstance(a, Site) for a in flat), "the truth was passed in"
        saved = truth.u, truth.v
        patch = pytest.MonkeyPatch()
        object.__setattr__(truth, "u", np.full_like(saved[0], np.nan))
        object.__setattr__(truth, "v", np.full_like(saved[1], np.nan))
        for mod in (oracle, leg_times):
            patch.setattr(mod, "leg_time_matrix", boom)
        try:
            seen.append(fn.__name__)
            return fn(*args, **kwargs)
        finally:
            patch.undo()
            object.__setattr__(truth, "u", saved[0])
            object.__setattr__(truth, "v", saved[1])

    return wrapped


def test_planner_and_refits_never_read_the_truth(site_file: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """With the true wind NaN and the true leg times raising while the campaign plans and
    refits, a 2-mission campaign still completes with finite predictions (the planner and
    the fits never reach the truth); the same poison makes the oracle fail (it can fail)."""
    from hgm.sim.demos.flight_log import DemoSite

    truth = DemoSite.load(site_file)
    seen: list[str] = []
    monkeypatch.setattr(campaign, "plan_mission", _poisoned(campaign.plan_mission, truth.site, seen))
    monkeypatch.setattr(campaign, "refit", _poisoned(campaign.refit, truth.site, seen))
    cfg = campaign.CampaignConfig(missions=2, targets=8, uavs=2, warmup=20, samples=20, seed=4)
    state = campaign.run_campaign(truth, tmp_path / "run", cfg)
    assert seen == ["plan_mission", "refit", "plan_mission"]
    assert all(np.isfinite(r["predicted_completion"]) and r["flown_completion"] > 0
               for r in state["missions"])
    h = campaign.campaign_missions(truth, cfg)[0]
    control = _poisoned(lambda: campaign.oracle_completion(h, truth.site, cfg), truth.site, [])
    with pytest.raises(AssertionError, match="the truth was read"):
        control()


def test_with_a_model_the_active_inference_planner_plans(site_file: Path, tmp_path: Path,
                                                         aif_model: Any) -> None:
    """Given a world model (the session's tiny one with a prior site level on the missions'
    area), every mission is planned by the active-inference planner on the current site
    level: mission 0 on the model's own, mission 1 on the refit over the model's grid."""
    from dataclasses import replace

    from hgm.sim.demos.flight_log import DemoSite
    from hgm.site_level import SiteFitConfig, prior_site_level

    grid = SiteFitConfig(nx=6, ny=6, chains=1, samples=40, seed=1)
    wm = replace(aif_model, site=prior_site_level((1000.0, 1000.0), 20.0, grid))
    cfg = campaign.CampaignConfig(missions=2, targets=8, uavs=2, warmup=20, samples=20, seed=4)
    calls: list[int] = []
    from hgm.inference.planning import planner

    real_plan = planner.plan

    def counted(*a: Any, **k: Any) -> Any:
        calls.append(1)
        return real_plan(*a, **k)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(planner, "plan", counted)
        state = campaign.run_campaign(DemoSite.load(site_file), tmp_path / "run", cfg, wm)
    recs = state["missions"]
    assert len(calls) == 2 and [r["site_level"]["kind"] for r in recs] == ["prior", "posterior"]
    assert all(r["flown_completion"] > 0 and r["oracle_completion"] > 0 for r in recs)
    assert sorted(x for route in recs[1]["routes"] for x in route) == list(range(8))


def test_a_killed_campaign_resumes_to_the_uninterrupted_files(full_run: Path, site_file: Path,
                                                              tmp_path: Path) -> None:
    """``hgm campaign`` killed (SIGKILL) once mission 0 is in campaign.json keeps it; rerun
    with the same arguments it ends with the uninterrupted run's campaign.json (wall-clock
    fields aside) and no temporary file left."""
    import os
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    env = dict(os.environ, JAX_PLATFORMS="cpu", MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "hgm", "campaign", str(site_file), *ARGS, "--quiet",
                          "-o", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600
    try:
        while not (out / "campaign.json").exists():
            assert p.poll() is None, p.communicate()[1]
            assert time.monotonic() < deadline, "no campaign.json within 600 s"
            time.sleep(0.05)
    finally:
        p.kill()
        p.communicate()
    kept = _state(out)["missions"]
    assert 1 <= len(kept) <= 3
    assert main(["campaign", str(site_file), *ARGS, "--quiet", "-o", str(out)]) == 0
    assert _without_seconds(_state(out)) == _without_seconds(_state(full_run))
    assert not [f for f in out.rglob("*") if f.name.endswith(".tmp")]


def test_no_refit_plans_every_mission_on_the_prior(full_run: Path, site_file: Path, tmp_path: Path) -> None:
    """``--no-refit`` (the prior-only arm) plans every mission on the prior, never fits, and
    flies the same missions, days and oracle as the refitted run: mission 0 identical, the
    refitted run's later missions on a posterior (control)."""
    out = tmp_path / "prior"
    assert main(["campaign", str(site_file), *ARGS, "--no-refit", "--quiet", "-o", str(out)]) == 0
    prior, fitted = _state(out)["missions"], _state(full_run)["missions"]
    assert _state(out)["config"]["campaign"]["refit"] is False
    assert [r["site_level"]["kind"] for r in prior] == ["prior"] * 3
    assert all(r["fit_seconds"] is None for r in prior)
    assert [r["site_level"]["kind"] for r in fitted] == ["prior", "posterior", "posterior"]
    for key in ("routes", "flown_completion", "predicted_completion"):
        assert prior[0][key] == fitted[0][key]
    for key in ("mission_seed", "day_seed", "gust_seed", "oracle_completion"):
        assert [r[key] for r in prior] == [r[key] for r in fitted]


def test_a_refit_flag_that_is_not_a_bool_is_refused() -> None:
    """CampaignConfig(refit=...) takes only True or False (one line)."""
    with pytest.raises(InputError, match="refit must be true or false"):
        campaign.CampaignConfig(refit=1)  # type: ignore[arg-type]


def test_the_oracle_is_at_least_the_search_it_anchors(site_file: Path) -> None:
    """The refined oracle's true completion is the least over its GA-RF starts and their
    refined population, recomputed here from the same seeds, and never above the former
    oracle's (one GA-RF run on the true leg times, the first start); deterministic."""
    from hgm.sim.demos.flight_log import DemoSite
    from hgm.sim.demos.generate import mission_streams
    from hgm.sim.expert.garf import GARFConfig, improve_plans, refinement_config
    from hgm.sim.expert.oracle import oracle_cost, refined_oracle, solve_oracle
    from hgm.sim.metrics import route_costs
    from hgm.sim.seeds import child_seeds

    truth = DemoSite.load(site_file)
    cfg = campaign.CampaignConfig(missions=2, targets=8, uavs=2, seed=4)
    for h in campaign.campaign_missions(truth, cfg):
        day = wind_of_day(truth.site, mission_streams(h.seed, h.number).day)
        cost = oracle_cost(h.mission, day)

        def t(routes: Any, cost: np.ndarray = cost) -> float:
            return float(np.max(route_costs(cost, routes)))

        best = refined_oracle(h.mission, day, candidates=2, population=6, generations=2, seed=11)
        assert best == refined_oracle(h.mission, day, candidates=2, population=6, generations=2, seed=11)
        *seeds, s_refine = child_seeds(11, 3)
        starts = [solve_oracle(h.mission, day, GARFConfig(), seed=s).routes for s in seeds]
        pop = improve_plans(h.mission, starts, refinement_config(6, 2), seed=s_refine, cost=cost)
        every = [t(r) for r in starts] + [t(r) for r, _ in pop]
        assert t(best) == pytest.approx(min(every), rel=1e-12)
        assert t(best) <= t(starts[0]) + 1e-9
        assert sorted(x for r in best for x in r) == list(range(8))


def test_landing_samples_end_at_each_landing() -> None:
    """landing_samples counts each UAV's samples up to the first at or after its landing time
    (the one before is earlier), and all samples for a UAV that never landed."""
    from types import SimpleNamespace

    from hgm.sim.demos.flight_log import landing_samples

    t = np.arange(0.0, 10.01, 0.5)
    flight = SimpleNamespace(t=t, done=np.array([3.2, 4.0, np.inf, 10.0]))
    lens = landing_samples(flight)  # type: ignore[arg-type]
    assert lens.tolist() == [8, 9, t.size, t.size]
    for k, done in zip(lens[:2], flight.done[:2], strict=True):
        assert t[k - 1] >= done > t[k - 2]
