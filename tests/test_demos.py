"""Demonstration files: round trip, schema check, reproducibility, chunked resume."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import xarray as xr

from hgm.errors import InputError
from hgm.sim.demos import (
    SCHEMA_VERSION,
    DemoConfig,
    generate_demos,
    iter_demonstrations,
    load_demos,
    make_mission,
    mission_seeds,
    parts_dir,
)
from hgm.sim.expert.garf import GARFConfig, solve
from hgm.sim.motion import fly

#: A tiny but real GA-RF budget so that the tests stay fast.
TINY_GARF = GARFConfig(population=8, offspring=8, generations=8, sweep_starts=2)


def tiny(missions: int = 5, chunk_size: int = 2, seed: int = 3, **kw) -> DemoConfig:
    """A small demos configuration: 8 targets, 2 UAVs, 2 obstacles per mission."""
    return DemoConfig(missions=missions, targets=8, uavs=2, seed=seed, obstacles=2,
                      chunk_size=chunk_size, garf=TINY_GARF, **kw)


def content(path) -> xr.Dataset:
    """A file's dataset without the wall-clock timing (the one non-reproducible value)."""
    return load_demos(path).drop_vars("expert_seconds")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run of tiny(): (config, path)."""
    path = tmp_path_factory.mktemp("ref") / "demos.nc"
    config = tiny()
    generate_demos(path, config, workers=1)
    return config, path


def test_round_trip_write_read(reference):
    """Every demonstration read back equals the mission, GA-RF routes and flight computed directly."""
    config, path = reference
    ds = load_demos(path)
    assert ds.attrs["schema_version"] == SCHEMA_VERSION and ds.sizes["mission"] == 5
    assert json.loads(ds.attrs["config"]) == config.to_json()
    assert not parts_dir(path).exists()
    demos = list(iter_demonstrations(ds))
    assert [d.index for d in demos] == list(range(5))
    for d in demos:
        mission = make_mission(config, d.index)
        result = solve(mission, config.garf, seed=mission_seeds(config.seed, d.index)[1])
        flight = fly(mission, result.routes, config.motion)
        assert d.mission.to_json() == mission.to_json()  # float64 coordinates: exact
        assert d.routes == result.routes
        assert d.expert_makespan == result.makespan_length
        np.testing.assert_array_equal(d.assignment[result.routes[1]], 1)
        np.testing.assert_allclose(d.flight.t, flight.t, rtol=0, atol=1e-9)
        for name in ("pos", "vel", "u_att", "u_rep"):  # stored as float32
            np.testing.assert_allclose(getattr(d.flight, name), getattr(flight, name),
                                       rtol=1e-6, atol=1e-3)
        for name in ("leg", "done", "reached", "arrival"):
            np.testing.assert_array_equal(getattr(d.flight, name), getattr(flight, name))


def test_file_has_padded_ragged_arrays_and_lengths(reference):
    """Padding: route -1 beyond route_len, motion NaN beyond motion_len, lengths consistent."""
    _, path = reference
    ds = load_demos(path)
    route, lens = ds["route"].values, ds["route_len"].values
    assert route.dtype.kind == "i" and ds["motion_pos"].dtype == np.float32
    for m in range(ds.sizes["mission"]):
        assert lens[m].sum() == ds["n_targets"].values[m]
        for q in range(ds["n_uavs"].values[m]):
            assert np.all(route[m, q, lens[m, q]:] == -1) and np.all(route[m, q, : lens[m, q]] >= 0)
            n = ds["motion_len"].values[m, q]
            assert np.all(np.isnan(ds["motion_pos"].values[m, q, n:]))
            assert not np.any(np.isnan(ds["motion_pos"].values[m, q, :n]))
            assert ds["motion_leg"].values[m, q, n - 1] == -1  # the landing sample
    assert np.any(ds["motion_u_rep"].values > 0)  # obstacles/UAVs were felt somewhere


def test_schema_checks(tmp_path, reference):
    """Wrong schema name or version, a non-netCDF file and a missing file raise InputError."""
    _, path = reference
    ds = load_demos(path)
    for attrs, match in (({"schema_version": SCHEMA_VERSION + 1}, "schema version"),
                         ({"schema": "something-else"}, "not an hgm demos file")):
        bad = tmp_path / f"bad-{len(match)}.nc"
        ds.assign_attrs(attrs).to_netcdf(bad, engine="h5netcdf")
        with pytest.raises(InputError, match=match):
            load_demos(bad)
    text = tmp_path / "text.nc"
    text.write_text("not netcdf")
    with pytest.raises(InputError, match="not a readable netCDF"):
        load_demos(text)
    with pytest.raises(InputError, match="not found"):
        load_demos(tmp_path / "missing.nc")


def test_resume_after_interruption_equals_uninterrupted_run(tmp_path, reference):
    """Interrupting after 3 missions keeps 1 chunk; --resume completes an identical file."""
    config, ref_path = reference
    path = tmp_path / "demos.nc"

    def stop_after_three(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_demos(path, config, workers=1, callback=stop_after_three)
    assert not path.exists()
    chunks = sorted(p.name for p in parts_dir(path).glob("chunk-*.nc"))
    assert chunks == ["chunk-000000.nc"]  # the chunk in flight (missions 2-3) was lost
    summary = generate_demos(path, config, workers=1, resume=True)
    assert summary.resumed_chunks == 1 and summary.generated == 3
    assert content(path).identical(content(ref_path))
    assert not parts_dir(path).exists()


def test_resume_refuses_a_different_configuration(tmp_path):
    """Resuming with another seed (or chunk size) is refused with the differing key named."""
    path = tmp_path / "demos.nc"

    def stop(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_demos(path, tiny(), workers=1, callback=stop)
    with pytest.raises(InputError, match="seed=3, this run seed=4"):
        generate_demos(path, tiny(seed=4), workers=1, resume=True)
    with pytest.raises(InputError, match="chunk_size"):
        generate_demos(path, tiny(chunk_size=3), workers=1, resume=True)
    with pytest.raises(InputError, match="--resume"):
        generate_demos(path, tiny(), workers=1)  # neither resume nor force
    with pytest.raises(InputError, match="nothing to resume"):
        generate_demos(tmp_path / "other.nc", tiny(), workers=1, resume=True)


def test_same_seed_same_file_independent_of_workers_and_chunks(tmp_path, reference):
    """Same seed: 2 worker processes and chunks of 3 give the in-process file; another seed differs."""
    config, ref_path = reference
    path = tmp_path / "pool.nc"
    generate_demos(path, tiny(chunk_size=3), workers=2)
    assert content(path).identical(content(ref_path))
    other = tmp_path / "other.nc"
    generate_demos(other, tiny(missions=2, seed=4), workers=1)
    assert not np.array_equal(load_demos(other)["targets"].values,
                              load_demos(ref_path)["targets"].values[:2])


def test_existing_output_is_not_overwritten(tmp_path, reference):
    """Without force an existing output raises InputError and stays byte-identical."""
    path = tmp_path / "demos.nc"
    path.write_bytes(b"keep me")
    with pytest.raises(InputError, match="--force"):
        generate_demos(path, tiny(missions=1), workers=1)
    assert path.read_bytes() == b"keep me" and not parts_dir(path).exists()
    generate_demos(path, tiny(missions=1), workers=1, force=True)
    assert load_demos(path).sizes["mission"] == 1


@pytest.mark.parametrize("bad", [{"missions": 0}, {"uavs": 9}, {"distribution": "ring"},
                                 {"seed": -1}, {"chunk_size": 0}])
def test_demo_config_rejects_bad_values(bad):
    """Invalid DemoConfig values raise InputError."""
    with pytest.raises(InputError):
        DemoConfig(**{"missions": 5, "targets": 8, "uavs": 2, **bad})


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_ray_missing_gives_clear_error(tmp_path):
    """--ray without the ray package raises a one-line InputError naming the extra."""
    with pytest.raises(InputError, match=r"hgm\[ray\]"):
        generate_demos(tmp_path / "demos.nc", tiny(missions=1), ray_address="auto")


def test_every_variable_is_checksummed_and_the_attributes_digested(reference, tmp_path):
    """Each data variable of a demos file carries HDF5's fletcher32 filter; editing an
    attribute (here the seed) without updating the digest is refused as corrupted."""
    import h5py

    from hgm.sim.demos import VARIABLES

    _, path = reference
    with h5py.File(path, "r") as f:
        assert {n for n in VARIABLES if f[n].fletcher32} == set(VARIABLES)
    edited = tmp_path / "edited.nc"
    load_demos(path).assign_attrs(seed=99).to_netcdf(edited, engine="h5netcdf")
    with pytest.raises(InputError, match="do not match their checksum"):
        load_demos(edited)
