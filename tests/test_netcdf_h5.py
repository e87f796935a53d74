"""hgm.netcdf_h5: netCDF4 groups read through h5py give exactly what xarray gives, and
every stored chunk is checksum-verified (the oracle is xarray + h5netcdf itself)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from hgm.errors import InputError
from hgm.netcdf_h5 import read_groups


def _same_value(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return type(a) is type(b) and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def _assert_like_xarray(path: Path, names: list[str]) -> int:
    """Every group of ``names``: the same attributes (types too), variables, data variables,
    dimensions, dtypes and values as xarray's reading; returns the variables compared."""
    fast = read_groups(path)
    assert fast.groups() == names
    n = 0
    for g in names:
        with xr.open_dataset(path, group=g, engine="h5netcdf") as ds:
            ref = ds.load()
        mine = fast[g]
        assert mine.attrs.keys() == ref.attrs.keys(), g
        for k in ref.attrs:
            assert _same_value(mine.attrs[k], ref.attrs[k]), (g, k, mine.attrs[k], ref.attrs[k])
        assert list(mine.variables) == list(ref.variables), g
        assert mine.data_vars == list(ref.data_vars), g
        for v in ref.variables:
            a, b = mine[v], ref[v]
            assert a.dims == b.dims and a.values.dtype == b.values.dtype, (g, v, a.dims, b.dims)
            assert np.array_equal(a.values, b.values, equal_nan=b.values.dtype.kind == "f"), (g, v)
            n += 1
    return n


def test_model_file_reads_as_xarray_reads_it(aif_model_file):
    """On a model file written by hgm fit, every group, attribute and variable (data,
    coordinates, char-array strings, the bool diverging flags) equals xarray's reading."""
    import h5py

    with h5py.File(aif_model_file, "r") as f:
        names = list(f)
    assert {"posterior", "posterior_operators", "log_likelihood", "constant_data"} <= set(names)
    assert _assert_like_xarray(aif_model_file, names) > 40


def test_cf_encodings_decode_as_in_xarray(tmp_path):
    """A file xarray writes with a non-NaN float _FillValue (masked to NaN), a bool
    variable, strings (char arrays), a non-dimension coordinate and list/int/str
    attributes reads as xarray reads it back."""
    ds = xr.Dataset(
        {"x": (("t", "k"), np.array([[1.5, -9.0], [-9.0, 2.0]])),
         "flag": (("t",), np.array([True, False])),
         "word": (("t",), np.array(["ab", "c"])),
         "n": (("t",), np.array([3, 4], dtype=np.int32))},
        coords={"t": [10, 20], "label": ("t", [0.5, 0.25])},
        attrs={"schema": "s", "version": 3, "pair": [1.0, 2.0]})
    ds["x"].attrs["units"] = "m"
    path = tmp_path / "f.nc"
    enc = {"x": {"_FillValue": -9.0, "fletcher32": True}, "word": {"dtype": "S1"}}
    ds.to_netcdf(path, group="g", engine="h5netcdf", encoding=enc)
    assert _assert_like_xarray(path, ["g"]) == 6
    g = read_groups(path).g
    assert np.isnan(g["x"].values).sum() == 2 and g["flag"].values.dtype == bool
    assert list(g["word"].values) == ["ab", "c"] and g.data_vars == ["x", "flag", "word", "n"]


def _largest_chunk(path: Path, group: str) -> tuple[str, int, int]:
    """(variable, byte offset, size) of the largest stored chunk of ``group``."""
    import h5py

    best = ("", 0, -1)
    with h5py.File(path, "r") as f:
        for name, d in f[group].items():
            for i in range(d.id.get_num_chunks() if d.chunks else 0):
                info = d.id.get_chunk_info(i)
                if info.size > best[2]:
                    best = (name, int(info.byte_offset), int(info.size))
    return best


@pytest.mark.parametrize("group", ["log_likelihood", "sample_stats", "posterior_operators"])
def test_flipped_byte_in_any_group_is_refused(aif_model_file, tmp_path, group):
    """A flipped byte in the largest chunk of a group the planner never uses (the
    log-likelihood, the NUTS statistics) is refused by load_model like one in the operator
    samples it does use: every chunk of the file is read and checksum-verified."""
    from hgm import load_model

    name, start, size = _largest_chunk(aif_model_file, group)
    assert size > 0, f"{group} has no stored chunk"
    raw = bytearray(aif_model_file.read_bytes())
    raw[start + size // 2] ^= 0xFF
    bad = tmp_path / "bad.nc"
    bad.write_bytes(bytes(raw))
    with pytest.raises(InputError) as info:
        load_model(bad)
    msg = str(info.value)
    assert "\n" not in msg and str(bad) in msg and "not readable" in msg, (name, msg)


def test_operator_samples_are_stored_uncompressed_and_checksummed(aif_model_file):
    """The model file keeps zlib off for the operator samples (the bulk of the file, read
    by every plan) and on for the other data variables; fletcher32 on for all of them."""
    import h5py

    from hgm.model_file import UNCOMPRESSED_GROUPS

    with h5py.File(aif_model_file, "r") as f:
        for g in ("posterior_operators", "observed_data", "log_likelihood"):
            for name in ("theta_route", "counts_route", "operator_rows"):
                if name in f[g]:
                    d = f[g][name]
                    assert d.fletcher32, (g, name)
                    assert (d.compression is None) == (g in UNCOMPRESSED_GROUPS), (g, name)


def test_not_netcdf_is_one_input_error(tmp_path):
    """A file that is not HDF5 gives one InputError line naming what it is and the file."""
    bad = tmp_path / "x.nc"
    bad.write_bytes(b"not a netCDF file at all" * 10)
    with pytest.raises(InputError, match=r"^model file .*x\.nc is not readable") as info:
        read_groups(bad, what="model file")
    assert "\n" not in str(info.value)


def test_dimensions_without_netcdf_ids_come_from_the_scale_references(tmp_path):
    """An HDF5 file with dimension scales but no netCDF bookkeeping (not written by
    netCDF4/h5netcdf): dims are the attached scales' names; a dataset without scales
    gets phony dims; the scale itself is a coordinate."""
    import h5py

    path = tmp_path / "plain.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("g")
        g["time"] = np.arange(3.0)
        g["time"].make_scale("time")
        g["v"] = np.ones((3, 2))
        g["v"].dims[0].attach_scale(g["time"])
        g["w"] = np.zeros(4)
    g = read_groups(path).g
    assert g["time"].dims == ("time",) and g["w"].dims == ("phony_dim_0",)
    assert g["v"].dims == ("time", "phony_dim_1") and g.data_vars == ["v", "w"]
