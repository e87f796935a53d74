"""A netCDF4 file's groups read straight through h5py (netCDF4 files are HDF5), no xarray.

Loading a model for ``hgm plan`` through xarray costs a third of a second of imports
(xarray and pandas) before the file is opened; this reader gives the same arrays with
h5py alone. Each group becomes a :class:`Group`: its attributes and its variables (the
data and coordinate variables; the bare netCDF dimensions, HDF5 dimension scales that
hold no data, are left out), each a :class:`Variable` of its values and dimension names,
read the way xarray reads them through h5netcdf:

- attributes: fixed-length strings decoded, one-element arrays as their element, the
  netCDF bookkeeping (``_Netcdf4Dimid``, ``DIMENSION_LIST``, ...) hidden;
- float variables: values equal to a non-NaN ``_FillValue`` become NaN (CF masking);
  ``dtype = "bool"`` variables (int8 on disk) are booleans;
- character arrays (netCDF ``char``, HDF5 ``S1``) are joined along their last (string)
  dimension, which is dropped, and decoded to ``str`` (object arrays) when they carry an
  ``_Encoding``.

Every dataset of every group is read in full, so HDF5 checks the fletcher32 checksum of
every stored chunk: a corrupted file is refused, whichever group the damage is in. Any
failure to read is one :class:`~hgm.errors.InputError` line naming the file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError

#: What a damaged or foreign file raises while h5py (or h5netcdf, xarray) reads it.
READ_ERRORS = (OSError, ValueError, KeyError, IndexError, TypeError, RuntimeError,
               AttributeError, EOFError, OverflowError, UnicodeError)
#: Attributes netCDF4 uses for its own bookkeeping (h5netcdf hides the same ones).
HIDDEN_ATTRS = frozenset({"REFERENCE_LIST", "CLASS", "DIMENSION_LIST", "NAME", "_Netcdf4Dimid",
                          "_Netcdf4Coordinates", "_nc3_strict", "_NCProperties"})
#: The NAME of a dimension scale that is a bare dimension (no coordinate variable).
_BARE_DIMENSION = b"This is a netCDF dimension but not a netCDF variable."


class Variable(NamedTuple):
    """One variable: its values and the names of its dimensions."""

    values: np.ndarray
    dims: tuple[str, ...]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.values.shape)


@dataclass(frozen=True)
class Group:
    """One netCDF group: ``attrs``, ``variables`` (name -> :class:`Variable`) and the names
    of its coordinates (dimension coordinates and those a ``coordinates`` attribute lists).
    ``g[name]`` and ``name in g`` as on an xarray Dataset."""

    attrs: Mapping[str, Any]
    variables: Mapping[str, Variable]
    coord_names: frozenset[str]

    def __getitem__(self, name: str) -> Variable:
        return self.variables[name]

    def __contains__(self, name: object) -> bool:
        return name in self.variables

    @property
    def data_vars(self) -> list[str]:
        """The variables that are not coordinates, in file order."""
        return [n for n in self.variables if n not in self.coord_names]


class Groups(dict[str, Group]):
    """The groups of a file: ``groups()`` and attribute access (``g.posterior``) as on an
    :class:`arviz.InferenceData`."""

    def groups(self) -> list[str]:
        """The group names, in file order."""
        return list(self)

    def __getattr__(self, name: str) -> Group:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


def read_groups(path: str | Path, what: str = "file") -> Groups:
    """Every group of the netCDF4 file at ``path``, read in full (checksums verified); a
    file h5py cannot read is one InputError naming ``what`` and the file."""
    import h5py

    try:
        with h5py.File(str(path), "r") as f:
            dict(f.attrs)
            found = {name: (g, [(k, ds, _raw_attrs(ds)) for k, ds in g.items()
                                if isinstance(ds, h5py.Dataset)])
                     for name, g in f.items() if isinstance(g, h5py.Group)}
            dim_names = {int(a["_Netcdf4Dimid"]): k for _, entries in found.values()
                         for k, _, a in entries if _is_scale(a) and "_Netcdf4Dimid" in a}
            return Groups((name, _group(g, entries, dim_names)) for name, (g, entries) in found.items())
    except READ_ERRORS as exc:
        raise unreadable(exc, what, path) from None


def unreadable(exc: BaseException, what: str, path: str | Path) -> InputError:
    """The one-line InputError of a file that failed to read with ``exc``."""
    detail = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ""
    why = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
    return InputError(f"{what} {path} is not readable (damaged or not netCDF: {why})")


def _raw_attrs(ds: Any) -> dict[str, Any]:
    """A dataset's attributes as stored, but the dimension-scale references (object
    references, slow to read; :func:`_dims` reads them only when it needs them)."""
    a = ds.attrs
    return {k: a[k] for k in a if k not in ("DIMENSION_LIST", "REFERENCE_LIST")}


def _is_scale(raw: Mapping[str, Any]) -> bool:
    return bool(raw.get("CLASS") == b"DIMENSION_SCALE")


def _group(g: Any, entries: list[tuple[str, Any, dict[str, Any]]], dim_names: dict[int, str]) -> Group:
    """One HDF5 group (its datasets with their attributes) as a :class:`Group`: every
    dataset read, bare dimensions skipped."""
    variables: dict[str, Variable] = {}
    coords: set[str] = set()
    for name, ds, raw in entries:
        is_scale = _is_scale(raw)
        if is_scale and bytes(raw.get("NAME", b"")).startswith(_BARE_DIMENSION):
            continue
        if is_scale:
            coords.add(name)
        attrs = _attrs(raw)
        coords.update(str(attrs.get("coordinates", "")).split())
        variables[name] = _decode(ds[()], _dims(name, ds, raw, is_scale, dim_names), attrs)
    return Group(_attrs(dict(g.attrs)), variables, frozenset(coords))


def _dims(name: str, ds: Any, raw: dict[str, Any], is_scale: bool,
          dim_names: dict[int, str]) -> tuple[str, ...]:
    """The dimension names of a dataset: from its netCDF dimension ids, else (a file not
    written by netCDF4 or h5netcdf) from its HDF5 dimension-scale references."""
    ids = raw.get("_Netcdf4Coordinates")
    if ids is not None and all(int(i) in dim_names for i in np.ravel(ids)):
        return tuple(dim_names[int(i)] for i in np.ravel(ids))
    if is_scale and ds.ndim == 1:
        return (name,)
    refs = ds.attrs.get("DIMENSION_LIST")
    if refs is None:
        return tuple(f"phony_dim_{i}" for i in range(ds.ndim))
    return tuple(ds.file[r[0]].name.rsplit("/", 1)[-1] if len(r) else f"phony_dim_{i}"
                 for i, r in enumerate(refs))


def _attrs(raw: dict[str, Any]) -> dict[str, Any]:
    """Visible attributes, decoded as h5netcdf decodes them."""
    out = {}
    for key, value in raw.items():
        if key in HIDDEN_ATTRS:
            continue
        if isinstance(value, bytes):
            value = value.decode("utf-8", "surrogateescape")
        elif isinstance(value, np.ndarray) and value.dtype.kind == "S" and value.dtype.itemsize > 1:
            value = [b.decode("utf-8", "surrogateescape") for b in value.flat]
        elif isinstance(value, np.ndarray) and value.dtype.kind in "SO":
            value = value.tolist()
        if isinstance(value, np.ndarray | list) and len(value) == 1:
            value = value[0]
        out[key] = value
    return out


def _decode(values: np.ndarray, dims: tuple[str, ...], attrs: Mapping[str, Any]) -> Variable:
    """The CF decoding xarray applies to hgm's variables (see the module docstring)."""
    values = np.asarray(values)
    fill = attrs.get("_FillValue")
    if values.dtype.kind == "f" and fill is not None and not np.isnan(fill):
        values = np.where(values == fill, np.nan, values).astype(values.dtype)
    if attrs.get("dtype") == "bool":
        values = values.astype(bool)
    if values.dtype == np.dtype("S1") and dims:
        n = values.shape[-1]
        values = np.ascontiguousarray(values).view(f"S{n}").reshape(values.shape[:-1])
        dims = dims[:-1]
        enc = attrs.get("_Encoding")
        if enc is not None:
            values = np.array([b.decode(str(enc)) for b in values.ravel()],
                              dtype=object).reshape(values.shape)
    return Variable(values, dims)
