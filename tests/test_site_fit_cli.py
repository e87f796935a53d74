"""The site level end to end: `hgm fit` stores it (arviz groups), `load_model` gives it back,
`hgm evaluate --model --site` compares predicted and flown tour times; bad input exits 2."""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from cli_errors import one_error_line

from hgm.cli import main
from hgm.sim.mission import random_mission, save_mission

DEMOS = ["--missions", "6", "--targets", "8", "--uavs", "2", "--obstacles", "1",
         "--workers", "1", "--quiet"]
#: small NUTS budgets: the fixture's two fits cost about 30 s of compilation on 2 cores
FIT = ["--samples", "8", "--chains", "1", "--warmup", "60", "--draws", "60", "--quiet",
       "--site-cells", "6", "--site-chains", "2", "--site-warmup", "80", "--site-samples", "80"]
#: flown / predicted tour time: measured 1.00-1.11 (median 1.05) over 20 tours of 10 random
#: 8-target missions with a model like the fixture's (the flight's take-off, landing and
#: potential-field turns are not in the straight-leg prediction)
TOUR_RTOL = 0.15


def _az():  # noqa: ANN202
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz as az
    return az


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A breezy site, 6 demonstrations flown in it (with logs), the model fitted by `hgm fit`,
    the same demonstrations without their log variables and its model, a mission and plan."""
    from hgm.sim.demos import LOG_VARIABLES, load_demos
    from hgm.sim.demos.schema import write_dataset

    d = tmp_path_factory.mktemp("sitefit")
    f = {k: d / n for k, n in (("site", "site.nc"), ("demos", "demos.nc"), ("model", "model.nc"),
                               ("nolog", "nolog.nc"), ("calm_model", "calm.nc"),
                               ("mission", "mission.json"), ("plan", "plan.json"))}
    assert main(["site", "make", "--kind", "breezy", "--seed", "1", "-o", str(f["site"])]) == 0
    assert main(["demos", *DEMOS, "--site", str(f["site"]), "-o", str(f["demos"])]) == 0
    assert main(["fit", str(f["demos"]), "-o", str(f["model"]), *FIT]) == 0
    ds = load_demos(f["demos"])
    write_dataset(ds.drop_vars(list(LOG_VARIABLES)), f["nolog"], dict(ds.attrs))
    assert main(["fit", str(f["nolog"]), "-o", str(f["calm_model"]), *FIT]) == 0
    save_mission(random_mission(101, n_targets=8, uavs=2), f["mission"])
    f["plan"].write_text(json.dumps({"routes": [[0, 1, 2, 3], [4, 5, 6, 7]]}))
    return f


def test_model_file_has_the_site_groups_and_az_summary_works(files):
    """The file has site_posterior (chain, draw) and site_operators; az.summary on the site
    group gives r_hat and ESS of every field cell; the config and area are in its attrs."""
    az = _az()
    idata = az.from_netcdf(files["model"])
    assert {"site_posterior", "site_operators"} <= set(idata.groups())
    summ = az.summary(idata, group="site_posterior", kind="diagnostics", round_to="none")
    assert sum(i.startswith("field[") for i in summ.index) == 6 * 6 * 2
    assert {"lengthscale", "obs_sd", "mean_wind[x]"} <= set(summ.index)
    assert np.all(np.isfinite(summ["r_hat"])) and np.all(summ["ess_bulk"] > 0)
    post = idata.site_posterior
    assert post["field"].dims[:2] == ("chain", "draw") and post.sizes["chain"] == 2
    assert (post.attrs["area_width"], post.attrs["area_height"]) == (1000.0, 1000.0)
    cfg = json.loads(post.attrs["site_fit_config"])
    assert (cfg["nx"], cfg["ny"], cfg["chains"], cfg["warmup"], cfg["samples"]) == (6, 6, 2, 80, 80)
    assert cfg["basis"] == 6  # --site-basis's default, stored
    assert idata.site_operators["letter_concentration"].shape == (6, 6, 8, 7)
    assert json.loads(idata.constant_data.attrs["info"])["demos_expert"] == "blind"


def test_loaded_site_level_predicts_leg_times_near_the_truth(files):
    """load_model(...).site predicts (S, n) leg times whose means lie within 5 % of the true
    times through the site's wind (sim.leg_times) for the median leg (measured 2 %; the worst
    of 20 legs 10 %, from 12 logs), and closer than still air on average."""
    import hgm
    from hgm.sim.leg_times import leg_times
    from hgm.sim.site import load_site, wind_at

    site = hgm.load_model(files["model"]).site
    assert site is not None and site.diagnostics is not None
    rng = np.random.default_rng(5)
    p0, p1 = rng.uniform(100, 900, (20, 2)), rng.uniform(100, 900, (20, 2))
    pred = site.leg_times(p0, p1)
    assert pred.shape == (min(site.predictive, 2 * 80), 20) and np.all(pred > 0)
    truth = leg_times(partial(wind_at, load_site(files["site"])), p0, p1, site.airspeed)
    err = np.abs(pred.mean(0) / truth - 1)
    still = np.abs(np.linalg.norm(p1 - p0, axis=1) / site.airspeed / truth - 1)
    assert np.median(err) < 0.05 and err.mean() < still.mean()


def test_demos_without_logs_give_no_site_level_and_the_same_other_groups(files):
    """The same demonstrations without log variables: no site groups, `site` None, and every
    other group equal (numbers and attrs, bar timings) to the model fitted with the site."""
    import hgm
    from hgm.arviz_io import read_netcdf

    a, b = read_netcdf(files["model"]), read_netcdf(files["calm_model"])
    assert hgm.load_model(files["calm_model"]).site is None
    assert b.groups() == [g for g in a.groups() if not g.startswith("site_")]
    for g in b.groups():
        assert a[g].drop_attrs().identical(b[g].drop_attrs()), g
        assert {k for k in a[g].attrs if a[g].attrs[k] != b[g].attrs.get(k)} <= {"info"}, g


def _evaluate(files, capsys, *extra: str) -> dict:  # noqa: ANN001
    assert main(["evaluate", str(files["mission"]), str(files["plan"]), *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_predicted_and_flown_tour_times(files, capsys):
    """`hgm evaluate --model --site` adds the documented keys, p05 <= mean <= p95, completion
    the max over UAVs, and flown tours within TOUR_RTOL of the predicted ones."""
    out = _evaluate(files, capsys, "--model", str(files["model"]), "--site", str(files["site"]),
                    "--seed", "2")
    pr, fl = out["predicted"], out["flown"]
    assert set(pr) == {"tour_times", "tour_times_p05", "tour_times_p95", "completion_time",
                       "completion_time_p05", "completion_time_p95"}
    lo, mid, hi = (np.array(pr[k]) for k in ("tour_times_p05", "tour_times", "tour_times_p95"))
    assert lo.shape == (2,) and np.all(lo <= mid) and np.all(mid <= hi) and np.all(lo < hi)
    assert pr["completion_time_p05"] <= pr["completion_time"] <= pr["completion_time_p95"]
    assert pr["completion_time"] >= mid.max() - 1e-9
    assert len(fl["tour_times"]) == 2 and fl["completion_time"] >= max(fl["tour_times"])
    np.testing.assert_allclose(fl["tour_times"], mid, rtol=TOUR_RTOL)
    assert out["total_distance"] == _evaluate(files, capsys)["total_distance"]


def test_predicted_completion_counts_the_take_off_schedule(files):
    """Predicted completion is the mean over samples of max_q (launch_q + tour_q), with the
    flight's take-off times (3 s apart, longest planned tour first), as flown completion is."""
    import hgm
    from hgm.sim.mission import load_mission
    from hgm.sim.motion import MotionConfig, launch_times
    from hgm.tour_prediction import predicted_tours

    mission = load_mission(files["mission"])
    routes = json.loads(Path(files["plan"]).read_text())["routes"]
    site = hgm.load_model(files["model"]).site
    pr = predicted_tours(site, mission, routes)
    tours = site.tour_times(mission.depot, mission.targets, routes)
    launch = launch_times(mission, routes, MotionConfig().launch_interval)
    assert sorted(launch.tolist()) == [0.0, 3.0]
    assert pr["completion_time"] == pytest.approx(float(np.mean(np.max(launch + tours, axis=1))))


def test_flown_tour_time_is_landing_minus_take_off(files):
    """sim.flown: tour = landing - take-off (launch_interval apart), completion the last
    landing (trajectory_metrics); an empty route's tour is 0; flown_flight returns that
    flight beside the same times."""
    from hgm.sim.flown import flown_flight, flown_tours
    from hgm.sim.mission import load_mission
    from hgm.sim.motion import MotionConfig, fly, launch_times
    from hgm.sim.site import load_site

    m, site, cfg = load_mission(files["mission"]), load_site(files["site"]), MotionConfig()
    routes = [[0, 1, 2, 3, 4, 5, 6, 7], []]
    out = flown_tours(m, routes, site, seed=1, config=cfg)
    flight = fly(m, routes, cfg, site=site, seed=1)
    launch = launch_times(m, routes, cfg.launch_interval, cfg.launch_order)
    assert out["tour_times"] == [pytest.approx(flight.done[0] - launch[0]), 0.0]
    assert out["completion_time"] == pytest.approx(np.nanmax(flight.done))
    same, again = flown_flight(m, routes, site, seed=1, config=cfg)
    assert again == out
    np.testing.assert_array_equal(same.pos, flight.pos)


@pytest.mark.parametrize("case, match", [
    ("no_site_level", "has no site level (fit it from demonstrations made with hgm demos --site)"),
    ("area", "reaches outside the area the site level was fitted on (1000 x 1000 m) by 200 m east"),
    ("small_site", "reaches outside the site grid [0, 500] x [0, 500] m by 500 m east"),
    ("missing_site", "not found"),
])
def test_evaluate_bad_input_exits_2_with_one_line(files, tmp_path, capsys, case, match):
    """A model without a site level, a mission area beyond the fitted area, a site that does
    not cover the mission, a missing site: exit 2, one line, nothing on stdout."""
    mission, argv = files["mission"], []
    if case == "no_site_level":
        argv = ["--model", str(files["calm_model"])]
    elif case == "area":
        mission = tmp_path / "wide.json"
        save_mission(random_mission(101, n_targets=8, uavs=2, area=(1200.0, 1000.0)), mission)
        argv = ["--model", str(files["model"])]
    elif case == "small_site":
        small = tmp_path / "small.nc"
        assert main(["site", "make", "--kind", "breezy", "--area", "500", "500", "-o", str(small)]) == 0
        capsys.readouterr()
        argv = ["--model", str(files["model"]), "--site", str(small)]
    else:
        argv = ["--site", str(tmp_path / "missing.nc")]
    assert main(["evaluate", str(mission), str(files["plan"]), *argv]) == 2
    assert match in one_error_line(capsys, quiet_stdout=True)


def test_damaged_site_groups_are_refused_on_load(files, tmp_path):
    """A model file with site_posterior but no site_operators, or with a negative letter row,
    is refused by load_model with a one-line InputError."""
    import hgm
    from hgm import arviz_io
    from hgm.errors import InputError

    groups = arviz_io.read_netcdf(files["model"])
    partial_file, bad_rows = tmp_path / "partial.nc", tmp_path / "rows.nc"
    arviz_io.write_netcdf(arviz_io.build({k: v for k, v in groups.items() if k != "site_operators"}),
                          partial_file)
    ops = groups["site_operators"].copy(deep=True)
    ops["letter_concentration"][0, 0, 0, 0] = -1.0
    arviz_io.write_netcdf(arviz_io.build({**groups, "site_operators": ops}), bad_rows)
    for path, match in ((partial_file, "partial site level"), (bad_rows, "positive and finite")):
        with pytest.raises(InputError, match=match) as info:
            hgm.load_model(path)
        assert "\n" not in str(info.value)


def test_overhead_is_stored_and_old_files_load_without_it(files, tmp_path):
    """The model file holds site_overhead (az.summary works on it); the loaded site level's
    leg times are its straight legs plus that overhead; a file without the group (written
    before it existed) loads with no overhead and predicts the straight legs; the group
    without the site level, or with a negative noise sd, is one-line InputError."""
    from dataclasses import replace

    import hgm
    from hgm import arviz_io
    from hgm.errors import InputError

    az = _az()
    summ = az.summary(az.from_netcdf(files["model"]), group="site_overhead", kind="stats")
    assert {"overhead_scale", "overhead_constant", "overhead_turn", "overhead_wind",
            "noise_sd"} <= set(summ.index)
    site = hgm.load_model(files["model"]).site
    assert site.overhead is not None and site.overhead.n_legs >= 10 and site.overhead.n_tours >= 2
    groups = arviz_io.read_netcdf(files["model"])
    old = tmp_path / "old.nc"
    arviz_io.write_netcdf(arviz_io.build({k: v for k, v in groups.items() if k != "site_overhead"}), old)
    straight = hgm.load_model(old).site
    assert straight.overhead is None
    p0, p1 = np.array([[100.0, 100.0], [800.0, 200.0]]), np.array([[700.0, 600.0], [300.0, 900.0]])
    np.testing.assert_array_equal(site.leg_times(p0, p1),
                                  replace(straight, overhead=site.overhead).leg_times(p0, p1))
    assert not np.array_equal(site.leg_times(p0, p1), straight.leg_times(p0, p1))
    # an overhead written before its wind term (schema 1: no overhead_wind, no
    # mean_wind_ratio) loads through either reader with d = 0 and its other draws as stored
    from hgm.model_file import read_idata, site_from_idata

    ov1 = groups["site_overhead"].drop_vars("overhead_wind")
    ov1.attrs = ({k: v for k, v in ov1.attrs.items() if k != "mean_wind_ratio"}
                 | {"schema": "hgm-leg-overhead-1"})
    older = tmp_path / "older.nc"
    arviz_io.write_netcdf(arviz_io.build({**groups, "site_overhead": ov1}), older)
    for level in (hgm.load_model(older).site, site_from_idata(read_idata(older))):
        assert level.overhead is not None and np.all(level.overhead.coef[:, 3] == 0)
        np.testing.assert_array_equal(level.overhead.coef[:, :3], site.overhead.coef[:, :3])
        assert level.overhead.mean_wind_ratio == 0.0
    lone, bad = tmp_path / "lone.nc", tmp_path / "bad.nc"
    arviz_io.write_netcdf(arviz_io.build({k: v for k, v in groups.items()
                                          if k not in ("site_posterior", "site_operators")}), lone)
    ov = groups["site_overhead"].copy(deep=True)
    ov["noise_sd"][0, 0] = -1.0
    arviz_io.write_netcdf(arviz_io.build({**groups, "site_overhead": ov}), bad)
    for path, match in ((lone, "partial site level"), (bad, "noise_sd")):
        with pytest.raises(InputError, match=match) as info:
            hgm.load_model(path)
        assert "\n" not in str(info.value)


def test_fit_help_shows_the_site_fit_config_defaults():
    """The site options' defaults written out in hgm.cli.fit are SiteFitConfig's."""
    from hgm.cli.fit import SITE_DEFAULTS
    from hgm.site_level import SiteFitConfig

    cfg = asdict(SiteFitConfig())
    assert SITE_DEFAULTS == {k: cfg[k] for k in SITE_DEFAULTS}


def test_planner_reads_the_site_level_and_no_site_is_the_still_air_plan(files, tmp_path):
    """`hgm plan --no-site` on the model with a site level writes the plan it writes on the
    model without one (same levels); without ``--no-site`` the plan is made on the site
    level's predicted leg times and reports its predicted completion."""
    plans = []
    for name, extra in (("model", ["--no-site"]), ("calm_model", []), ("model", [])):
        out = tmp_path / f"{name}{len(plans)}.json"
        assert main(["plan", str(files["mission"]), "--model", str(files[name]), "-o", str(out),
                     "--proposals", "4", "--allow-unseen", *extra]) == 0
        plan = json.loads(out.read_text())
        plan.pop("timing_seconds")
        plans.append(plan)
    assert plans[0] == plans[1] and plans[0]["planned_on"] == "straight legs at v_max"
    assert plans[2]["planned_on"].startswith("site level (posterior")
    assert plans[2]["scores"]["site"]["predicted_completion"] > 0


def test_missions_of_different_areas_are_refused_for_the_site_level(files, tmp_path, capsys):
    """`hgm fit` on logs whose missions have different areas: one line naming the first odd
    mission, exit 2, no model file."""
    from hgm.sim.demos import load_demos
    from hgm.sim.demos.schema import write_dataset

    ds = load_demos(files["demos"])
    w = ds["area_w"].values.copy()
    w[3] = 1100.0
    odd = tmp_path / "odd.nc"
    write_dataset(ds.assign(area_w=("mission", w)), odd, dict(ds.attrs))
    out = tmp_path / "m.nc"
    assert main(["fit", str(odd), "-o", str(out), *FIT]) == 2
    err = one_error_line(capsys, quiet_stdout=True)
    assert "mission 0 has 1000 x 1000 m, mission 3 has 1100 x 1000 m" in err
    assert not out.exists()


def test_loaded_site_level_is_the_stored_field_and_deterministic(files):
    """load_model(...).site holds the file's field draws bit for bit (cells row-major over
    (y, x)), and two loads predict identical leg times (the predictive draws are seeded)."""
    import hgm
    from hgm.arviz_io import read_netcdf

    fld = read_netcdf(files["model"]).site_posterior["field"].values
    a, b = hgm.load_model(files["model"]).site, hgm.load_model(files["model"]).site
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.field, fld.reshape(fld.shape[0], fld.shape[1], -1, 2))
    p0, p1 = np.array([[100.0, 100.0], [900.0, 500.0]]), np.array([[800.0, 900.0], [50.0, 500.0]])
    np.testing.assert_array_equal(a.leg_times(p0, p1), b.leg_times(p0, p1))


def test_site_level_reads_alike_through_h5py_and_xarray(files):
    """The site level built from the h5py reading (what load_model does) equals the one built
    from xarray's (read_idata): grid, airspeed, kind, seed, field and hyperparameter draws
    bit for bit, and the same predicted leg times."""
    from hgm.model_file import read_groups, read_idata, site_from_idata

    a, b = site_from_idata(read_groups(files["model"])), site_from_idata(read_idata(files["model"]))
    assert a is not None and b is not None
    assert (a.grid, a.airspeed, a.kind, a.predictive, a.seed) == (b.grid, b.airspeed, b.kind,
                                                                  b.predictive, b.seed)
    np.testing.assert_array_equal(a.field, b.field)
    assert a.hyper.keys() == b.hyper.keys()
    for k in a.hyper:
        np.testing.assert_array_equal(a.hyper[k], b.hyper[k])
    p0, p1 = np.array([[100.0, 100.0], [900.0, 500.0]]), np.array([[800.0, 900.0], [50.0, 500.0]])
    np.testing.assert_array_equal(a.leg_times(p0, p1), b.leg_times(p0, p1))


def test_loading_a_site_model_imports_no_xarray_or_gtsam(files):
    """A fresh interpreter that loads a model with a site level has imported neither xarray
    nor gtsam (nor pandas, JAX, numpyro): the site groups are read with h5py and the
    smoother's gtsam is imported only where a flight log is smoothed."""
    import subprocess
    import sys

    code = (f"import sys, json; from hgm import load_model; s = load_model({str(files['model'])!r}).site;"
            "assert s is not None; print(json.dumps(sorted(m for m in ('xarray', 'gtsam', 'pandas', "
            "'jax', 'numpyro', 'arviz') if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         timeout=300)
    assert json.loads(out.stdout) == []


def test_campaign_from_a_fitted_model_and_its_demonstrations(files, tmp_path):
    """`hgm campaign SITE --model MODEL --demos DEMOS` end to end: both files are recorded by
    their hashes; mission 0 flies on the model's own (posterior) site level; the refit after
    it is over the demonstrations' logs too, so its learned mean wind differs from the
    same campaign's refit without --demos (same seeds, same mission 0)."""
    args = ["campaign", str(files["site"]), "--model", str(files["model"]), "--missions", "2",
            "--targets", "8", "--uavs", "2", "--warmup", "20", "--samples", "20", "--seed", "3",
            "--quiet"]
    runs = {}
    for name, extra in (("with", ["--demos", str(files["demos"])]), ("without", [])):
        out = tmp_path / name
        assert main([*args, *extra, "-o", str(out)]) == 0
        runs[name] = json.loads((out / "campaign.json").read_text())
    ident = runs["with"]["config"]
    flat = json.dumps(ident)
    assert "model_sha256" in flat and "demos_sha256" in flat
    assert "demos_sha256" not in json.dumps(runs["without"]["config"])
    recs = runs["with"]["missions"]
    assert [r["site_level"]["kind"] for r in recs] == ["posterior", "posterior"]
    assert all(r["flown_completion"] > 0 and r["oracle_completion"] > 0 for r in recs)
    assert recs[0]["routes"] == runs["without"]["missions"][0]["routes"]
    wind = [np.asarray(r["missions"][1]["site_level"]["mean_wind"]) for r in runs.values()]
    assert not np.allclose(wind[0], wind[1], atol=1e-6), wind


def test_site_options_reach_the_site_fit_config(capsys):
    """--site-cells and --site-basis set the grid and the HSGP basis of the fitted level
    (the fixture's model file stores the default basis); a basis out of range is refused
    with one line, exit 2; the range is hgm campaign's."""
    from hgm.cli import build_parser
    from hgm.cli.fit import BASIS_RANGE, _site_config
    from hgm.errors import InputError
    from hgm.inference.bench.campaign import CampaignConfig

    args = build_parser().parse_args(["fit", "d.nc", "-o", "m.nc", "--site-cells", "16x12",
                                      "--site-basis", "10"])
    cfg = _site_config(args)
    assert (cfg.nx, cfg.ny, cfg.basis) == (16, 12, 10)
    assert _site_config(build_parser().parse_args(["fit", "d.nc", "-o", "m.nc"])).basis == 6
    for bad in ("1", "65", "x"):
        capsys.readouterr()
        with pytest.raises(SystemExit) as info:
            build_parser().parse_args(["fit", "d.nc", "-o", "m.nc", "--site-basis", bad])
        assert info.value.code == 2
        assert "--site-basis" in one_error_line(capsys)
    lo, hi = BASIS_RANGE
    CampaignConfig(basis=lo)
    CampaignConfig(basis=hi)
    for bad in (lo - 1, hi + 1):
        with pytest.raises(InputError):
            CampaignConfig(basis=bad)
