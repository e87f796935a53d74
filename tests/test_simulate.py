"""Online simulation: scenario validation, event handling (eqs. 6 + 8, the lost UAV's
re-plan), outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from experiment_scripts import load_script

from hgm.cli import main
from hgm.errors import InputError
from hgm.inference.control.simulator import simulate
from hgm.inference.planning.planner import PlannerConfig
from hgm.sim.scenario import load_scenario, scenario_from_dict

DATA = Path(__file__).resolve().parents[1] / "hgm" / "data"

BASE = {"horizon": 400.0, "dt": 1.0, "record_every": 2, "seed": 0,
        "mission": {"random": {"seed": 4, "targets": 9, "uavs": 3}}}


def _scn(events, **kw):  # noqa: ANN001, ANN003, ANN202
    return scenario_from_dict({**BASE, **kw, "events": events})


def test_example_scenarios_load():
    """Both shipped example scenarios validate."""
    files = sorted(DATA.glob("*.toml"))
    assert len(files) >= 2
    for f in files:
        assert load_scenario(f).events


@pytest.mark.parametrize("events, match", [
    ([{"time": 20.0, "kind": "uav_lost", "uav": 0}, {"time": 10.0, "kind": "uav_lost", "uav": 1}],
     "time order"),
    ([{"time": 5.0, "kind": "meteor"}], "unknown kind"),
    ([{"time": 500.0, "kind": "new_target", "position": [10.0, 10.0]}], "horizon"),
    ([{"time": 5.0, "kind": "new_target", "position": [2000.0, 10.0]}], "outside the area"),
    ([{"time": 5.0, "kind": "uav_lost", "uav": 7}], "uav must be"),
    ([{"time": 5.0, "kind": "obstacle", "center": [500.0, 500.0], "radius": 30.0}], "depot"),
])
def test_malformed_scenarios_are_rejected(events, match):
    """Out-of-order, unknown, out-of-horizon or impossible events raise a one-line error."""
    with pytest.raises(InputError, match=match) as info:
        _scn(events)
    assert "\n" not in str(info.value)


def test_new_target_and_lost_uav_are_absorbed(aif_model):
    """A new target is served and a lost UAV's targets are reassigned; surprise is recorded."""
    scn = _scn([{"time": 8.0, "kind": "new_target", "position": [120.0, 870.0]},
                {"time": 16.0, "kind": "uav_lost", "uav": 2}])  # UAV 2 has 5 targets left
    res = simulate(scn, aif_model, PlannerConfig(proposals=8, generations=1))
    assert res.mission.n_targets == 10
    assert np.isfinite(res.arrival).all(), "every target, the new one included, is reached"
    new, lost = res.events
    assert new["uav"] in range(3) and new["surprise"] > 0
    assert all(u != 2 for _, u in lost["reassigned"]) and len(lost["reassigned"]) == 5
    assert lost["decided_by"].startswith("replan_remaining")
    for c, u in lost["reassigned"]:
        assert c in lost["replanned_routes"][u] and c in res.routes[u]
    assert lost["replanned_routes"][2] == [] and lost["replan_seconds"] > 0
    assert np.isnan(res.done[2])
    assert res.surprise.sum() > 0 and res.surprise.shape == res.t.shape
    for k in ("mission", "route", "motion"):
        assert res.abnormality[k].shape == res.t.shape
    m = res.metrics()
    assert m["targets_reached"] == 10 and m["all_reached"]


def test_cli_simulate_writes_outputs_and_refuses_overwrite(aif_model_file, tmp_path):
    """`hgm simulate` writes metrics, trajectories, CSV, PNGs and a GIF; rerun without --force
    exits 2 and leaves the files alone."""
    scn = tmp_path / "s.toml"
    scn.write_text('horizon = 300.0\ndt = 1.0\n[mission]\nrandom = { seed = 5, targets = 8, '
                   'uavs = 2 }\n[[events]]\ntime = 10.0\nkind = "new_target"\n'
                   'position = [900.0, 900.0]\n')
    out = tmp_path / "run"
    args = ["simulate", str(scn), "--model", str(aif_model_file), "-o", str(out),
            "--allow-unseen"]  # 2 UAVs: a mission context the 3-UAV test model never saw
    assert main(args) == 0
    for name in ("metrics.json", "trajectories.npz", "abnormality.csv", "trajectories.png",
                 "abnormality.png", "animation.gif"):
        assert (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    assert m["targets"] == 9 and m["events"][0]["kind"] == "new_target"
    before = (out / "metrics.json").read_bytes()
    assert main(args) == 2
    assert (out / "metrics.json").read_bytes() == before


def test_cli_simulate_rejects_malformed_scenario(aif_model_file, tmp_path, capsys):
    """A scenario with an unknown event kind: one line, exit 2, no output directory."""
    scn = tmp_path / "bad.toml"
    scn.write_text('[mission]\nrandom = { seed = 5, targets = 8, uavs = 2 }\n'
                   '[[events]]\ntime = 1.0\nkind = "meteor"\n')
    out = tmp_path / "run"
    assert main(["simulate", str(scn), "--model", str(aif_model_file), "-o", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not out.exists()


def _fixed_plan(monkeypatch, routes):  # noqa: ANN001, ANN202
    """Make ``simulate`` start from ``routes`` (the event handling under test, not the planner)."""
    from types import SimpleNamespace

    import hgm.inference.control.simulator as simulator

    monkeypatch.setattr(simulator, "plan", lambda *a, **k: SimpleNamespace(
        routes=[list(r) for r in routes], timing={}))


def test_lost_uav_targets_relaunch_a_landed_uav(aif_model, monkeypatch):
    """UAV 0 flies a 1-target route next to the depot and lands within seconds; UAV 1 is lost
    later with all its targets. The re-plan can only give them to UAV 0 (the only other UAV),
    which must take off again, as for a new target, so that every target is reached."""
    mission = {"depot": [100.0, 100.0], "uavs": 2,
               "targets": [[100.0, 170.0], [400.0, 100.0], [400.0, 400.0], [100.0, 400.0]]}
    _fixed_plan(monkeypatch, [[0], [1, 2, 3]])
    # the loop launches the longest tour first: UAV 1 at 0 s, UAV 0 at 3 s, back by ~15 s
    scn = scenario_from_dict({"horizon": 200.0, "dt": 1.0, "record_every": 1, "seed": 0,
                              "mission": mission,
                              "events": [{"time": 20.0, "kind": "uav_lost", "uav": 1}]})
    res = simulate(scn, aif_model)
    (lost,) = res.events
    k = int(np.searchsorted(res.t, 20.0))
    assert res.arrival[0] < 20.0 and not res.airborne[0, k - 1], "UAV 0 had landed at the loss"
    left = [c for c in (1, 2, 3) if not res.arrival[c] <= 20.0]  # UAV 1's, unvisited
    assert len(left) >= 2 and [c for c, _ in lost["reassigned"]] == left
    assert {u for _, u in lost["reassigned"]} == {0}, "the landed UAV got the targets"
    m = res.metrics()
    assert m["all_reached"] and m["targets_reached"] == 4
    assert res.airborne[0, k:].any(), "UAV 0 took off again"
    assert np.isfinite(res.done[0]) and np.isnan(res.done[1])


def test_obstacle_counts_only_from_its_appearance(aif_model, monkeypatch):
    """An obstacle appearing at t = 20 s on a point the UAV flew through at t ~ 8 s is no
    collision: it is measured only from its event time (then the UAV is far from it)."""
    mission = {"depot": [100.0, 100.0], "uavs": 1, "targets": [[400.0, 100.0], [400.0, 400.0]]}
    _fixed_plan(monkeypatch, [[0, 1]])
    centre, radius = np.array([250.0, 100.0]), 20.0
    scn = scenario_from_dict({"horizon": 150.0, "dt": 1.0, "record_every": 1, "seed": 0,
                              "mission": mission,
                              "events": [{"time": 20.0, "kind": "obstacle",
                                          "center": centre.tolist(), "radius": radius}]})
    res = simulate(scn, aif_model)
    before = res.t < 20.0
    assert np.linalg.norm(res.pos[0, before] - centre, axis=-1).min() < radius, "flew through"
    m = res.metrics()
    assert m["all_reached"]
    assert m["obstacle_collisions"] == 0 and m["collisions"] == m["uav_collisions"] == 0
    assert m["min_obstacle_clearance"] is not None and m["min_obstacle_clearance"] > 50.0


def test_grounded_and_lost_uavs_do_not_collide(aif_model, monkeypatch):
    """An obstacle appears 5 m from the depot (d_min = 10 m) at t = 12 s, after all launches:
    UAV 0 has landed and sits on the ground at the depot, UAV 1 flies far away and is lost
    there at t = 24 s (its route done, nothing to hand out). Neither is a collision: only
    airborne UAVs count, a lost one only until it was lost."""
    mission = {"depot": [100.0, 100.0], "uavs": 2, "targets": [[100.0, 40.0], [400.0, 100.0]]}
    _fixed_plan(monkeypatch, [[0], [1]])
    scn = scenario_from_dict({"horizon": 100.0, "dt": 1.0, "record_every": 1, "seed": 0,
                              "mission": mission,
                              "events": [{"time": 12.0, "kind": "obstacle", "center": [100.0, 135.0],
                                          "radius": 30.0},
                                         {"time": 24.0, "kind": "uav_lost", "uav": 1}]})
    res = simulate(scn, aif_model)
    assert res.done[0] < 12.0 and res.arrival[1] < 24.0 and res.events[1]["reassigned"] == []
    grounded = res.t >= 12.0
    assert not res.airborne[0, grounded].any()
    # the loop lands a UAV where it switches past the depot (within the acceptance radius)
    assert np.all(np.linalg.norm(res.pos[0, grounded] - res.mission.depot, axis=1) <= 10.0 + 5.0)
    assert np.ptp(res.pos[0, grounded], axis=0).max() == 0.0, "UAV 0 waits on the ground"
    m = res.metrics()
    assert m["all_reached"] and m["collisions"] == 0 and m["obstacle_collisions"] == 0
    assert m["min_obstacle_clearance"] > 100.0, "UAV 1, measured while airborne and present"


def test_hand_out_orders_and_the_lost_uav_script(aif_model, aif_model_file, capsys):
    """hand_out keeps the route order on request, refuses an unknown order, and
    experiments/bench_lost_uav.py runs end to end on a tiny case."""
    from hgm.inference.control.simulator import hand_out
    from hgm.inference.planning.planner import tables_for
    from hgm.inference.planning.scoring import Weights
    from hgm.sim.mission import random_mission

    m = random_mission(5, 10, 3)
    routes = [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]
    w = Weights()
    args = (aif_model, aif_model.geometry(m), m)
    r = [list(x) for x in routes]
    r[0] = []
    avail = np.array([False, True, True])
    pos = np.repeat(m.depot[None], 3, 0)
    _, given, _ = hand_out(*args, r, [0, 0, 0], routes[0], avail, pos,
                                 tables_for(aif_model, w.eps), w, order="route")
    assert [c for c, _ in given] == routes[0]
    assert sorted(c for x in r for c in x) == list(range(10)) and not r[0]
    with pytest.raises(InputError, match="hand-out order"):
        hand_out(*args, r, [0, 0, 0], [], avail, pos, tables_for(aif_model, w.eps), w,
                 order="random")
    mod = load_script("bench_lost_uav")
    assert mod.main(["--model", str(aif_model_file), "--missions", "1", "--targets", "10",
                     "--uavs", "3"]) == 0
    assert "farthest first / route order" in capsys.readouterr().out


def test_a_relaunched_uav_takes_off_through_the_launch_gate():
    """A landed UAV given a city again is handed back to the loop's launch gate (not flying,
    not launched): its take-off then waits like any other, here for a UAV 5 m from the depot."""
    from hgm.inference.control import loop
    from hgm.inference.control.guarded_motion import GuardConfig
    from hgm.inference.control.simulator import _relaunch
    from hgm.inference.estimation.estimator import Estimate
    from hgm.sim.mission import random_mission

    m = random_mission(5, n_targets=4, uavs=2)
    state = loop.init(m, [[0, 1], [2, 3]], GuardConfig(), 0)
    progress = state.progress._replace(launched=np.array([True, True]), landed=np.array([True, False]),
                                       done=np.array([30.0, np.nan]), last_launch=3.0)
    _relaunch(0, progress)
    assert not progress.launched[0] and not progress.landed[0] and np.isnan(progress.done[0])
    mean = np.zeros((2, 4))
    mean[:, :2] = m.depot
    mean[1, :2] += [5.0, 0.0]
    belief = state.belief._replace(est=Estimate(mean, np.tile(np.eye(4), (2, 1, 1)), 40.0))
    held, waited = loop._launch(progress, belief, state.course, 40.0)
    assert waited and not held.launched[0]
    mean[1, :2] += [200.0, 0.0]
    gone, waited = loop._launch(held, belief._replace(est=Estimate(mean, belief.est.cov, 40.25)),
                                state.course, 40.25)
    assert not waited and gone.launched[0]
