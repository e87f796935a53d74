"""Bad data in every input file: one-line InputErrors at load time, nothing left behind.

Missions (huge integers, physical bounds), scenarios (the ``random`` table, new
targets inside obstacles), model files (operator samples that are not probabilities),
demonstration files (contents, damaged chunks, failed runs) and ``hgm simulate``'s
check that the model covers the scenario's mission context.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from hgm.cli import main
from hgm.errors import InputError
from hgm.sim.demos import DemoConfig, check_demos, generate_demos, load_demos, parts_dir
from hgm.sim.expert.garf import GARFConfig
from hgm.sim.mission import load_mission, mission_from_dict
from hgm.sim.scenario import load_scenario, scenario_from_dict

MINIMAL = {"depot": [500, 500], "targets": [[100, 100], [900, 200], [400, 800]], "uavs": 2}
GARF = GARFConfig(population=8, offspring=8, generations=4, sweep_starts=2)


def tiny(**kw) -> DemoConfig:  # noqa: ANN003
    """Two-UAV, six-target demonstrations with a very short GA-RF."""
    return DemoConfig(**{"missions": 3, "targets": 6, "uavs": 2, "seed": 1, "obstacles": 1,
                         "chunk_size": 3, "garf": GARF, **kw})


def one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and msg
    return msg


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    """(demos file, model file): three demonstrations and a model fitted on them with the
    NUTS step replaced by fixed concentrations (the file layout is the real one)."""
    import hgm.fit as fit
    from hgm.model_file import save_model

    d = tmp_path_factory.mktemp("bad_data")
    generate_demos(d / "d.nc", tiny(), workers=1)

    def fixed_nuts(counts, config, seed, groups=None):  # noqa: ANN001, ANN202
        draws = {f"log_alpha_{lvl}": np.zeros((1, 2)) for lvl in counts}
        stats = {k: np.zeros((1, 2)) for k in ("diverging", "n_steps", "acceptance_rate", "energy")}
        base = {lvl: np.full(n.shape, 1.0 / n.shape[1]) for lvl, n in counts.items()}
        return fit.HyperPosterior(draws, stats, 0.0, base)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fit, "run_nuts", fixed_nuts)
        result = fit.fit_world_model(load_demos(d / "d.nc"),
                                     config=fit.FitConfig(samples=4, chains=1, warmup=1, draws=2))
    save_model(result, d / "m.nc")
    return d / "d.nc", d / "m.nc"


# ------------------------------------------------------------------ missions (B7, B8, F27)
@pytest.mark.parametrize(("change", "match"), [
    ({"targets": [[100, 10**400], [900, 200], [400, 800]]}, "'targets[0]' holds a number too large"),
    ({"depot": [10**400, 5]}, "'depot[0]' holds a number too large"),
    ({"v_max": 10**400}, "'v_max' holds a number too large"),
    ({"v_max": 1e-300}, "'v_max' must be in [0.1, 1000] m/s"),
    ({"v_max": 5000}, "'v_max' must be in"),
    ({"phi_max": 1e-300}, "'phi_max' must be in"),
    ({"d0": 1e300}, "'d0' must be in"),
    ({"k_rep": 1e308}, "'k_rep' must be in"),
    ({"area": [1e308, 1e308]}, "'area' (each side) must be in"),
    ({"area": [90000, 90000], "v_max": 0.5}, "at most 100000 s is supported"),
    ({"static_obstacles": [{"center": [300, 300], "radius": 1e308}]}, "static obstacle 0 radius"),
    ({"static_obstacles": [{"center": [3e7, 300], "radius": 10}]}, "static obstacle 0 centre"),
    ({"dynamic_obstacles": [{"radius": 10, "waypoints": [[0, 1e308, 1e308], [1, -1e308, 0]]}]},
     "dynamic obstacle 0: waypoint 0"),
    ({"dynamic_obstacles": [{"radius": 10, "waypoints": [[0, 1, 1], [1e300, 2, 2]]}]},
     "dynamic obstacle 0: waypoint 1"),
])
def test_mission_numbers_out_of_range(change, match):
    """Huge integers and values outside the supported physical ranges: one-line errors."""
    with pytest.raises(InputError) as info:
        mission_from_dict({**MINIMAL, **change})
    assert match in one_line(info)


def test_big_integer_mission_file_on_the_command_line(tmp_path, capsys):
    """A 400-digit coordinate in a mission file: exit 2 and one line, not an OverflowError."""
    path = tmp_path / "m.json"
    path.write_text(json.dumps(MINIMAL).replace("900", "9" * 400))
    with pytest.raises(InputError, match="too large"):
        load_mission(path)
    plan = tmp_path / "p.json"
    plan.write_text('{"routes": [[0], [1, 2]]}')
    assert main(["evaluate", str(path), str(plan)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too large" in err[0]


def test_generous_missions_still_load():
    """The bounds leave room: a 50 km area at 5 m/s, 300 m/s, a 1 km obstacle far outside."""
    mission_from_dict({**MINIMAL, "area": [50000, 50000], "v_max": 5})
    mission_from_dict({**MINIMAL, "v_max": 300, "phi_max": 0.01, "d0": 500, "d_min": 0,
                       "static_obstacles": [{"center": [-5e6, 3000], "radius": 1000}]})


# ------------------------------------------------------------------ scenarios (B5, C18, F28)
BASE = {"horizon": 300.0, "mission": {"random": {"seed": 1, "targets": 8, "uavs": 2}}}


@pytest.mark.parametrize(("random", "match"), [
    ({"seed": -1}, "'seed' must be an integer in 0..9223372036854775807, got -1"),
    ({"seed": "a"}, "'seed' must be an integer in 0..9223372036854775807, got 'a'"),
    ({"seed": 1.0}, "'seed' must be an integer"),
    ({"targets": 8.7}, "'targets' must be an integer in 1..10000, got 8.7"),
    ({"targets": True}, "'targets' must be an integer"),
    ({"uavs": 0}, "'uavs' must be an integer in 1..1000"),
    ({"static_obstacles": -2}, "'static_obstacles' must be an integer in 0..1000, got -2"),
    ({"dynamic_obstacles": 2.5}, "'dynamic_obstacles' must be an integer"),
    ({"targets": 10**400}, "got a huge integer"),
])
def test_scenario_random_table_is_checked(random, match):
    """Every integer of ``random = {...}``: type (not bool/float/str) and range, key named."""
    data = {**BASE, "mission": {"random": {**BASE["mission"]["random"], **random}}}
    with pytest.raises(InputError) as info:
        scenario_from_dict(data)
    assert match in one_line(info)


@pytest.mark.parametrize(("change", "match"), [
    ({"horizon": 1e12}, "horizon must be in (0, 100000] s"),
    ({"horizon": 1e5, "dt": 1e-5}, "steps; at most 10,000,000"),
    ({"seed": 2**70}, "seed must be an integer in 0..9223372036854775807"),
])
def test_scenario_horizon_steps_and_seed_are_bounded(change, match):
    """A scenario cannot ask for astronomically many steps or a seed beyond 64 bits."""
    with pytest.raises(InputError) as info:
        scenario_from_dict({**BASE, **change})
    assert match in one_line(info)


def test_scenario_huge_integers(tmp_path):
    """A 400-digit horizon is not finite; a 5000-digit one is not valid TOML: one line each."""
    with pytest.raises(InputError, match="horizon must be a finite number, got a huge integer"):
        scenario_from_dict({**BASE, "horizon": 10**400})
    path = tmp_path / "s.toml"
    path.write_text("horizon = 1" + "0" * 5000 + "\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_scenario(path)


def test_new_target_inside_an_obstacle_is_caught_at_load():
    """A new target inside a static obstacle of the mission, or inside one that appeared in
    an earlier event, is refused at load naming the event and the obstacle."""
    mission = {**MINIMAL, "static_obstacles": [{"center": [300, 300], "radius": 40}]}
    ev = {"time": 60.0, "kind": "new_target", "position": [310.0, 300.0]}
    with pytest.raises(InputError) as info:
        scenario_from_dict({"horizon": 300.0, "mission": mission, "events": [ev]})
    assert "event 0 (new_target at t = 60.0 s)" in one_line(info)
    assert "static obstacle 0 of the mission" in str(info.value)
    obstacle = {"time": 30.0, "kind": "obstacle", "center": [700.0, 700.0], "radius": 40.0}
    moved = {**ev, "position": [710.0, 700.0]}
    with pytest.raises(InputError) as info:
        scenario_from_dict({"horizon": 300.0, "mission": MINIMAL, "events": [obstacle, moved]})
    assert "event 1 (new_target at t = 60.0 s)" in one_line(info)
    assert "the obstacle of event 0 (t = 30.0 s)" in str(info.value)
    with pytest.raises(InputError, match="obstacle radius must be in"):
        scenario_from_dict({"horizon": 300.0, "mission": MINIMAL,
                            "events": [{**obstacle, "center": [10.0, 990.0], "radius": 2e5}]})
    # outside every obstacle: fine
    scenario_from_dict({"horizon": 300.0, "mission": MINIMAL,
                        "events": [obstacle, {**ev, "position": [760.0, 700.0]}]})


# ------------------------------------------------------------------ model files (C15)
def _poke(src, dst, group: str, var: str, fn) -> None:  # noqa: ANN001
    import h5py

    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        d = f[group][var]
        d[...] = fn(d[...])


def _nan_all(a):  # noqa: ANN001, ANN202
    return np.full_like(a, np.nan)


def _bump_first(a):  # noqa: ANN001, ANN202
    a.flat[0] += 0.5
    return a


def _negate(a):  # noqa: ANN001, ANN202
    return -np.abs(a) - 1


@pytest.mark.parametrize(("group", "var", "fn", "match"), [
    ("posterior_operators", "theta_route", _nan_all, "route operator samples (theta_route) hold NaN"),
    ("posterior_operators", "theta_mission", _negate, "theta_mission) hold values outside [0, 1]"),
    ("posterior_operators", "theta_motion", _bump_first, "theta_motion): row 0 of sample 0 does not sum"),
    ("prior_operators", "prior_route", _nan_all, "prior_route"),
    ("observed_data", "counts_motion", _negate, "counts_motion"),
    ("constant_data", "symbolizer_centroids", _nan_all, "symbolizer_centroids holds non-finite"),
])
def test_model_file_with_impossible_values(files, tmp_path, group, var, fn, match):
    """Non-probability operator samples, NaN priors, negative counts, NaN symbolizer
    arrays: load_model refuses the file naming the variable."""
    from hgm import load_model

    _, model = files
    bad = tmp_path / "bad.nc"
    _poke(model, bad, group, var, fn)
    with pytest.raises(InputError) as info:
        load_model(bad)
    assert match in one_line(info) and str(bad) in str(info.value)


# ------------------------------------------------------------------ demos files (C16)
def _set(name: str, index: tuple, value: float):  # noqa: ANN202
    def change(ds):  # noqa: ANN001, ANN202
        a = ds[name].values.copy()
        a[index] = value
        return ds.assign({name: ds[name].copy(data=a)})  # attributes (and digest) kept
    return change


@pytest.mark.parametrize(("change", "match"), [
    (_set("targets", (1, 0, 0), np.nan), "targets of mission 1 are not finite"),
    (_set("depot", (2, 1), np.inf), "depot of mission 2 is not finite"),
    (_set("n_targets", (0,), 99), "n_targets of mission 0 is 99, outside 1..6"),
    (_set("n_uavs", (1,), -1), "n_uavs of mission 1 is -1, outside"),
    (_set("n_obstacles", (0,), 5), "n_obstacles of mission 0 is 5"),
    (_set("motion_len", (0, 1), 0), "motion_len of mission 0 is not in 1.."),
    (_set("route", (2, 0, 0), 50), "route of mission 2 holds a target index outside"),
    (_set("route_len", (1, 0), 0), "route of mission 1 does not visit every target exactly once"),
    (_set("assignment", (0, 0), -1), "assignment of mission 0 disagrees with route"),
    (_set("v_max", (1,), 1e-300), "v_max of mission 1 is 1e-300, outside the supported range"),
    (_set("motion_pos", (0, 0, 0, 0), np.inf), "motion_pos of mission 0 is not finite"),
    (_set("motion_leg", (0, 0, 1), 99), "motion_leg of mission 0 is not in -1..route_len"),
    (lambda ds: ds.assign_attrs(dt="abc"), "attribute 'dt' must be a positive number"),
    (lambda ds: ds.assign_attrs(dt=-1.0), "attribute 'dt' must be a positive number"),
    (lambda ds: ds.isel(mission=slice(0, 0)), "holds no missions"),
    (lambda ds: ds.rename_dims(mission="case"), "has dimensions ('case'"),
])
def test_demos_contents_are_checked(files, change, match):
    """Impossible demonstration contents: one line naming the variable and the mission."""
    demos, _ = files
    ds = change(load_demos(demos))
    with pytest.raises(InputError) as info:
        check_demos(ds, "demos")
    assert match in one_line(info)


def test_load_demos_checks_contents_and_fit_refuses(files, tmp_path, capsys):
    """A NaN target written to a file: load_demos and `hgm fit` refuse it in one line."""
    demos, _ = files
    bad = tmp_path / "nan.nc"
    _set("targets", (0, 0, 0), np.nan)(load_demos(demos)).to_netcdf(bad, engine="h5netcdf")
    with pytest.raises(InputError, match="targets of mission 0 are not finite"):
        load_demos(bad)
    assert main(["fit", str(bad), "-o", str(tmp_path / "m.nc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "targets of mission 0" in err[0]
    assert not (tmp_path / "m.nc").exists()


# ------------------------------------------------------------------ demos runs (B14, F25)
def test_failed_run_leaves_no_unfinished_run(tmp_path):
    """A run failing before its first chunk (impossible obstacles, no Ray) leaves no parts
    directory; a regular file in its place is named and left alone."""
    out = tmp_path / "d.nc"
    with pytest.raises(InputError, match="could not place the static obstacles"):
        generate_demos(out, tiny(obstacles=500), workers=1)
    assert not parts_dir(out).exists() and not out.exists()
    try:
        import ray  # type: ignore[import-not-found]  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match="needs Ray"):
            generate_demos(out, tiny(), ray_address="auto")
        assert not parts_dir(out).exists()
    parts_dir(out).write_text("mine")
    for resume in (False, True):
        with pytest.raises(InputError, match="exists and is not a directory"):
            generate_demos(out, tiny(), workers=1, resume=resume, force=True)
    assert parts_dir(out).read_text() == "mine"


def test_resume_names_a_damaged_chunk(tmp_path):
    """An empty or truncated finished chunk: --resume names it before any work; once it is
    deleted, --resume regenerates it and completes the file."""
    out = tmp_path / "d.nc"
    config = tiny(missions=3, chunk_size=1)

    def stop(done, total):  # noqa: ANN001, ANN202
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_demos(out, config, workers=1, callback=stop)
    chunks = sorted(parts_dir(out).glob("chunk-*.nc"))
    assert len(chunks) == 2
    chunks[0].write_bytes(b"")
    good = chunks[1].read_bytes()
    chunks[1].write_bytes(good[: len(good) // 2])
    for chunk in chunks:
        with pytest.raises(InputError) as info:
            generate_demos(out, config, workers=1, resume=True)
        assert str(chunk) in one_line(info) and "delete it" in str(info.value)
        chunk.unlink()
    summary = generate_demos(out, config, workers=1, resume=True)
    assert summary.generated == 3 and load_demos(out).sizes["mission"] == 3


# ------------------------------------------------------------------ hgm simulate (C19)
def test_simulate_refuses_an_unseen_mission_context(files, tmp_path, capsys, monkeypatch):
    """A 3-UAV scenario for a model of 2-UAV demonstrations: exit 2 naming --allow-unseen,
    no output; with --allow-unseen the simulation starts."""
    import hgm.inference.control.simulator as simulator

    _, model = files
    scn = tmp_path / "s.toml"
    scn.write_text('horizon = 100.0\n[mission]\nrandom = { seed = 2, targets = 9, uavs = 3 }\n')
    out = tmp_path / "run"
    args = ["simulate", str(scn), "--model", str(model), "-o", str(out), "--no-figures"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-unseen" in err[0] and "3 UAVs" in err[0]
    assert not out.exists()

    def started(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise InputError("simulation started")

    monkeypatch.setattr(simulator, "simulate", started)
    assert main([*args, "--allow-unseen"]) == 2
    assert "simulation started" in capsys.readouterr().err
