"""The estimator's wind latent in scenarios (sim/scenario.py, inference/control/simulator.py):
on by default in a site with wind, set or switched off by the estimator table, off (the
flight unchanged) in still air."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from hgm.cli import main
from hgm.errors import InputError
from hgm.inference.control.simulator import simulate
from hgm.inference.planning.planner import PlannerConfig
from hgm.sim.scenario import DEFAULT_WIND_SIGMA, Scenario, scenario_from_dict
from hgm.sim.site import make_site

MISSION = {"depot": [100.0, 100.0], "uavs": 2,
           "targets": [[400.0, 100.0], [400.0, 400.0], [100.0, 400.0], [250.0, 550.0]]}


def _scenario(estimator: Any = "gtsam", site: Any = None) -> Scenario:
    data: dict[str, Any] = {"horizon": 200.0, "dt": 1.0, "record_every": 1, "seed": 0,
                            "estimator": estimator, "mission": MISSION}
    if site is not None:
        data["site"] = site
    return scenario_from_dict(data)


@pytest.mark.parametrize("estimator, site, expected", [
    ("gtsam", None, 0.0),
    ("gtsam", {"kind": "calm", "seed": 1}, 0.0),
    ("gtsam", {"kind": "breezy", "seed": 3}, DEFAULT_WIND_SIGMA),
    ("kalman", {"kind": "gusty", "seed": 3}, DEFAULT_WIND_SIGMA),
    ("none", {"kind": "breezy", "seed": 3}, 0.0),
    ({"kind": "gtsam", "wind_sigma": 0.7}, {"kind": "breezy", "seed": 3}, 0.7),
    ({"kind": "gtsam", "wind_sigma": 0}, {"kind": "breezy", "seed": 3}, 0.0),
    ({"kind": "kalman", "wind_sigma": 0.4}, None, 0.4),
    ({"kind": "none"}, {"kind": "breezy", "seed": 3}, 0.0),
])
def test_the_wind_latent_default_and_its_overrides(estimator: Any, site: Any,
                                                   expected: float) -> None:
    """The default is DEFAULT_WIND_SIGMA with a site that has wind and an estimator, 0
    without a site, in a calm one or with estimator none; the table's wind_sigma wins."""
    assert _scenario(estimator, site).latent_wind_sigma == expected


def test_a_site_file_counts_as_windy_whatever_its_data(tmp_path: Any) -> None:
    """The default is decided on the scenario's words, not the truth: a site file whose
    wind is calm still gets the latent (the estimator cannot know the file is calm); the
    same site declared as { kind = "calm" } does not."""
    from hgm.sim.site import save_site

    path = tmp_path / "calm.nc"
    save_site(make_site("calm", 1), path)
    assert _scenario("gtsam", str(path)).latent_wind_sigma == DEFAULT_WIND_SIGMA
    assert _scenario("gtsam", {"kind": "calm", "seed": 1}).latent_wind_sigma == 0.0


@pytest.mark.parametrize("estimator, match", [
    ({"kind": "gtsam", "wind_sigma": -1.0}, "wind_sigma must be a finite number >= 0"),
    ({"kind": "gtsam", "wind_sigma": "big"}, "wind_sigma must be a finite number"),
    ({"kind": "gtsam", "wind_sigma": True}, "wind_sigma must be a finite number"),
    ({"kind": "gtsam", "sigma": 1.0}, "estimator table takes kind and wind_sigma"),
    ({"wind_sigma": 1.0}, "estimator table takes kind and wind_sigma"),
    ({"kind": "particle"}, "estimator must be one of"),
    ({"kind": "none", "wind_sigma": 1.0}, "needs kind kalman or gtsam"),
])
def test_bad_estimator_tables_are_one_line_errors(estimator: Any, match: str) -> None:
    """A negative, non-numeric or boolean wind_sigma, an unknown or missing key, an
    unknown kind, a wind latent without an estimator: one-line InputErrors."""
    with pytest.raises(InputError, match=match) as err:
        _scenario(estimator)
    assert "\n" not in str(err.value)


def test_cli_refuses_a_bad_estimator_table(aif_model_file: Any, tmp_path: Any,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """`hgm simulate` on a scenario with a negative wind_sigma: exit 2, one line, no output."""
    (tmp_path / "s.toml").write_text('[estimator]\nkind = "gtsam"\nwind_sigma = -2.0\n'
                                     '[mission]\nrandom = { seed = 4, targets = 6, uavs = 3 }\n')
    out = tmp_path / "run"
    assert main(["simulate", str(tmp_path / "s.toml"), "--model", str(aif_model_file), "-o",
                 str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "wind_sigma" in err[0] and not out.exists()


def test_estimator_none_on_the_command_line_drops_the_tables_wind_sigma(
        aif_model_file: Any, tmp_path: Any) -> None:
    """`hgm simulate --estimator none` on a scenario whose estimator table sets wind_sigma
    flies on GNSS fixes alone (exit 0, wind_sigma 0 in metrics.json), not a refusal."""
    import json

    (tmp_path / "s.toml").write_text('horizon = 60.0\n[estimator]\nkind = "gtsam"\n'
                                     'wind_sigma = 1.0\n'
                                     '[mission]\nrandom = { seed = 4, targets = 6, uavs = 3 }\n')
    out = tmp_path / "run"
    assert main(["simulate", str(tmp_path / "s.toml"), "--model", str(aif_model_file),
                 "--estimator", "none", "--no-figures", "--allow-unseen", "-o", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["wind_sigma"] == 0.0


def test_a_calm_site_flies_exactly_as_no_site(aif_model: Any) -> None:
    """A scenario in a calm site gives, array-equal, the true and estimated trajectories
    of the same scenario without a site (the wind latent stays off)."""
    planner = PlannerConfig(proposals=8, generations=1)
    bare = simulate(_scenario("kalman"), aif_model, planner)
    calm = simulate(replace(_scenario("kalman"), site=make_site("calm", 1), site_kind="calm"),
                    aif_model, planner)
    assert bare.wind_sigma == calm.wind_sigma == 0.0
    np.testing.assert_array_equal(calm.pos, bare.pos)
    np.testing.assert_array_equal(calm.est, bare.est)


def _rmse(res: Any) -> float:
    """Position RMSE (m) of the estimates against the truth over the airborne samples."""
    err = np.linalg.norm(res.est - res.pos, axis=-1)[res.airborne]
    return float(np.sqrt(np.mean(err**2)))


@pytest.mark.parametrize("estimator", ["kalman", "gtsam"])
def test_a_windy_site_flies_with_the_wind_latent_by_default(aif_model: Any, estimator: str
                                                            ) -> None:
    """In a breezy site (5-11 m/s) the default flight carries the wind latent (metrics
    report DEFAULT_WIND_SIGMA), reaches every target without a collision and estimates
    positions at least 4 x better than with wind_sigma = 0 (whose still-air model takes
    the air velocity flown for the ground velocity)."""
    planner = PlannerConfig(proposals=8, generations=1)
    site = {"kind": "breezy", "seed": 3}
    on = simulate(_scenario(estimator, site), aif_model, planner)
    off = simulate(_scenario({"kind": estimator, "wind_sigma": 0.0}, site), aif_model, planner)
    assert on.metrics()["wind_sigma"] == DEFAULT_WIND_SIGMA and off.metrics()["wind_sigma"] == 0.0
    m = on.metrics()
    assert m["all_reached"] and m["collisions"] == 0
    assert _rmse(on) < 0.25 * _rmse(off)
