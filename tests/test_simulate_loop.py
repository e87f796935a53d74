"""``hgm simulate`` through the one closed loop (inference/control/loop.py): the controller
and the decide stage never get the truth, events are applied on the beliefs, a lost UAV's
targets are all flown after the re-plan, the layer counts are reported, a bad site in a
scenario is refused."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hgm.inference.control.loop as loop
from hgm.cli import main
from hgm.inference.control import world
from hgm.inference.control.simulator import simulate
from hgm.inference.planning.planner import PlannerConfig
from hgm.sim.scenario import Scenario, scenario_from_dict
from hgm.sim.site import Site, make_site, save_site

MISSION = {"depot": [100.0, 100.0], "uavs": 2,
           "targets": [[400.0, 100.0], [400.0, 400.0], [100.0, 400.0], [250.0, 550.0]]}
EVENTS = [{"time": 6.0, "kind": "new_target", "position": [600.0, 200.0]},
          {"time": 10.0, "kind": "obstacle", "center": [250.0, 420.0], "radius": 20.0}]


def _windy_site() -> Site:
    """1000 x 1000 m, uniform wind (2, -1) m/s with gusts, one hidden obstacle 40 m off
    the first leg."""
    x = np.arange(25.0, 1000.0, 50.0)
    return Site(x, x, np.full((x.size, x.size), 2.0), np.full((x.size, x.size), -1.0), 0.5, 10.0,
                np.array([[250.0, 160.0, 20.0]]))


def _scenario(estimator: str = "none", events: list[dict[str, Any]] | None = None) -> Scenario:
    scn = scenario_from_dict({"horizon": 300.0, "dt": 1.0, "record_every": 1, "seed": 0,
                              "estimator": estimator, "mission": MISSION,
                              "events": EVENTS if events is None else events})
    return replace(scn, site=_windy_site())


class _Poison:
    """A stand-in for the truth: any use raises."""

    def __getattr__(self, name: str) -> None:
        raise AssertionError(f"the loop read the truth outside its truth side ({name})")

    def __getitem__(self, key: object) -> None:
        raise AssertionError("the loop indexed the truth outside its truth side")


def _holds_truth(x: object, depth: int = 0) -> bool:
    """Whether ``x`` (NamedTuples and tuples walked) holds a Site or a Truth."""
    if isinstance(x, Site | world.Truth | _Poison):
        return True
    if depth < 4 and isinstance(x, tuple):
        return any(_holds_truth(v, depth + 1) for v in x)
    return False


def _poison_the_loop(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Every loop.step runs on a poisoned truth; only sense / score / act get the real
    one; control's and the decide stage's inputs are checked for a Site or Truth."""
    real: dict[str, world.Truth] = {}
    seen = [0, 0]
    step, control = loop.step, loop.control

    def poisoned_step(state: loop.LoopState, decide: Any = None) -> loop.LoopState:
        real["t"] = state.truth

        def checked(belief: Any, progress: Any, course: Any, k: int, t: float) -> Any:
            assert not _holds_truth((belief, progress, course)), "truth handed to decide"
            seen[1] += 1
            return decide(belief, progress, course, k, t)
        return step(state._replace(truth=_Poison()), None if decide is None else checked)

    def checked_control(*a: Any) -> Any:
        assert not _holds_truth(a[:5]), "truth handed to the controller"
        seen[0] += 1
        return control(*a)
    for name in ("sense", "score", "act"):
        fn = getattr(world, name)

        def wrapped(truth: object, *a: object, _fn: Any = fn) -> object:
            return _fn(real["t"] if isinstance(truth, _Poison) else truth, *a)
        monkeypatch.setattr(loop, name, wrapped)
    monkeypatch.setattr(loop, "step", poisoned_step)
    monkeypatch.setattr(loop, "control", checked_control)
    return seen


def test_a_scenario_flies_without_handing_the_truth_to_the_controller(aif_model, monkeypatch):
    """In a windy, gusty site with a hidden obstacle, a scenario with a new target and an
    obstacle runs with the truth poisoned outside the loop's truth side (sense, score, act)
    and gives the same true and estimated trajectories as the plain run; the controller's
    and the decide stage's inputs never hold a Site or the truth; the hidden obstacle is
    sensed, both events applied and every target (the new one too) reached."""
    plain = simulate(_scenario(), aif_model, PlannerConfig(proposals=8, generations=1))
    seen = _poison_the_loop(monkeypatch)
    res = simulate(_scenario(), aif_model, PlannerConfig(proposals=8, generations=1))
    assert seen[0] == seen[1] == res.t.size > 20
    np.testing.assert_array_equal(res.pos, plain.pos)
    np.testing.assert_array_equal(res.est, plain.est)
    assert res.est is not None and not np.allclose(res.est[res.airborne], res.pos[res.airborne])
    assert [e["kind"] for e in res.events] == ["new_target", "obstacle"]
    assert res.mission.n_targets == 5 and len(res.mission.static_obstacles) == 1
    m = res.metrics()
    assert m["all_reached"] and m["targets_reached"] == 5
    assert m["layers"]["hidden_sensed"] == 1 and m["layers"]["events"] == 2
    assert m["collisions"] == 0, "hidden obstacle and event obstacle kept clear (true positions)"


@pytest.mark.parametrize("estimator", ["kalman", "gtsam"])
def test_a_lost_uavs_targets_are_all_flown_after_the_replan(aif_model, estimator):
    """UAV 1 is lost at 15 s with targets left: the re-plan (from the estimates) gives
    them to UAV 0, which reaches each after the loss; UAV 1 never lands, every target is
    reached, no collision, no estimator failure."""
    scn = _scenario(estimator, [{"time": 15.0, "kind": "uav_lost", "uav": 1}])
    res = simulate(scn, aif_model, PlannerConfig(proposals=8, generations=1))
    (lost,) = res.events
    orphans = [c for c, _ in lost["reassigned"]]
    assert orphans and {u for _, u in lost["reassigned"]} == {0}
    assert all(c in res.routes[0] for c in orphans)
    assert np.all(res.arrival[orphans] > 15.0), "flown after the re-plan"
    assert np.isfinite(res.arrival).all() and np.isnan(res.done[1]) and np.isfinite(res.done[0])
    lost_at = int(np.searchsorted(res.t, 15.0))
    assert not res.airborne[1, lost_at:].any() and np.ptp(res.pos[1, lost_at:], axis=0).max() == 0
    layers = res.metrics()["layers"]
    assert layers["events"] == 1 and layers["failures"] == 0
    assert res.metrics()["collisions"] == 0


def test_cli_simulate_reports_the_layer_counts(aif_model_file, tmp_path):
    """metrics.json of `hgm simulate` holds how often each layer acted (the loop's
    counts, obstacles sensed split into hidden and appeared ones, plus the decide stage's
    events and world-model words), as integers."""
    scn = tmp_path / "s.toml"
    scn.write_text('horizon = 300.0\ndt = 1.0\nestimator = "gtsam"\nsite = { kind = "breezy", seed = 2 }\n'
                   '[mission]\nrandom = { seed = 4, targets = 6, uavs = 3 }\n[[events]]\n'
                   'time = 10.0\nkind = "new_target"\nposition = [900.0, 900.0]\n')
    out = tmp_path / "run"
    assert main(["simulate", str(scn), "--model", str(aif_model_file), "-o", str(out),
                 "--no-figures"]) == 0
    layers = json.loads((out / "metrics.json").read_text())["layers"]
    assert set(layers) == {*loop.Counts._fields, "world_model_repulsive_steps", "events",
                           "event_obstacles_sensed"}
    assert all(isinstance(v, int) and v >= 0 for v in layers.values())
    assert layers["events"] == 1


@pytest.mark.parametrize("site, match", [
    ('"missing.nc"', "not found"),
    ('{ kind = "meteor" }', "site kind must be one of"),
    ('{ kind = "breezy", seed = -1 }', "site seed"),
    ('"small.nc"', "reaches outside the site grid"),
    ('3', "site must be a file name"),
])
def test_cli_simulate_refuses_a_bad_site(aif_model_file, tmp_path, capsys, site, match):
    """A missing or unreadable site file, an unknown kind, a bad seed, a site that does
    not cover the mission area: one line, exit 2, no output directory."""
    save_site(make_site("breezy", 0, area=(300.0, 300.0)), tmp_path / "small.nc")
    (tmp_path / "s.toml").write_text(f'site = {site}\n[mission]\n'
                                     'random = { seed = 4, targets = 6, uavs = 3 }\n')
    out = tmp_path / "run"
    assert main(["simulate", str(tmp_path / "s.toml"), "--model", str(aif_model_file), "-o",
                 str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert not out.exists()


def test_shipped_scenarios_still_load():
    """The shipped scenarios name no site: they load with site None (still air)."""
    for f in sorted((Path(__file__).resolve().parents[1] / "hgm" / "data").glob("*.toml")):
        from hgm.sim.scenario import load_scenario

        assert load_scenario(f).site is None
