"""Online simulation: scenario validation, event handling (eqs. 6 + 8), outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hgm.cli import main
from hgm.errors import InputError
from hgm.inference.planner import PlannerConfig
from hgm.inference.simulator import simulate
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
                {"time": 16.0, "kind": "uav_lost", "uav": 1}])
    res = simulate(scn, aif_model, PlannerConfig(proposals=8, generations=1))
    assert res.mission.n_targets == 10
    assert np.isfinite(res.arrival).all(), "every target, the new one included, is reached"
    new, lost = res.events
    assert new["uav"] in range(3) and new["surprise"] > 0 and new["replan_seconds"] < 0.5
    assert all(u != 1 for _, u in lost["reassigned"])
    assert np.isnan(res.done[1])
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
    args = ["simulate", str(scn), "--model", str(aif_model_file), "-o", str(out)]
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
