"""The one module that imports arviz (arviz 0.23; a move to 1.x touches only this file).

Builds the model file's :class:`arviz.InferenceData` from plain dicts of arrays, reads
and writes it as netCDF (h5netcdf), and wraps the diagnostics and plots
``hgm diagnose`` uses. arviz itself is imported only where an arviz function runs
(:func:`_az`): reading a model file as xarray Datasets (:func:`read_netcdf`) needs xarray
alone, and importing arviz costs seconds (it loads matplotlib and scipy.stats). Loading a
model for planning needs neither: :func:`hgm.model_file.load_model` reads the file with
h5py (:mod:`hgm.netcdf_h5`).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr


def _az() -> Any:
    """The arviz module, imported on first use (its once-a-day FutureWarning silenced)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=FutureWarning)
        import arviz

    return arviz


class Groups(dict[str, xr.Dataset]):
    """The groups of a model file as read without arviz: ``groups()`` and attribute access
    as on an :class:`arviz.InferenceData` (``g.posterior``); :func:`build` makes one."""

    def groups(self) -> list[str]:
        """The group names, in file order."""
        return list(self)

    def __getattr__(self, name: str) -> xr.Dataset:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


def build(groups: Mapping[str, xr.Dataset]) -> Any:
    """An InferenceData from named xarray Datasets (standard and custom groups)."""
    kw: dict[str, Any] = dict(groups)
    return _az().InferenceData(**kw)


def _idata(data: Any) -> Any:
    """``data`` as an InferenceData (:class:`Groups` are converted)."""
    return build(data) if isinstance(data, Groups) else data


def _encoding(ds: xr.Dataset, zlib: bool = True) -> dict[str, dict[str, Any]]:
    """netCDF encoding of every variable: the fletcher32 checksum, and zlib unless
    ``zlib`` is False, then in one chunk per variable (no padded edge chunks; strings as
    char arrays: HDF5 filters do not apply to variable-length strings)."""
    enc: dict[str, dict[str, Any]] = {}
    for name, var in ds.variables.items():
        enc[str(name)] = {"zlib": zlib, "fletcher32": True}
        if var.dtype.kind in "UO":
            enc[str(name)]["dtype"] = "S1"
        elif not zlib and var.ndim:
            enc[str(name)]["chunksizes"] = tuple(max(1, n) for n in var.shape)
    return enc


def write_netcdf(idata: Any, path: str | Path, uncompressed: Collection[str] = ()) -> None:
    """Write ``idata`` to ``path`` as netCDF4 via h5netcdf, one HDF5 group per arviz group,
    every variable checksummed and compressed, except the groups named in
    ``uncompressed`` (what ``InferenceData.to_netcdf`` does, plus the checksums)."""
    mode = "w"
    for group in idata.groups():
        ds = getattr(idata, group)
        ds.to_netcdf(str(path), mode=mode, group=group, engine="h5netcdf",
                     encoding=_encoding(ds, zlib=group not in uncompressed))
        mode = "a"


def read_netcdf(path: str | Path, what: str = "file") -> Any:
    """Read the groups of an InferenceData netCDF file (as :class:`Groups`, without
    importing arviz), loading (and so checksum-verifying) every group; any read failure is
    a one-line InputError naming ``what`` and the file."""
    import h5py

    from hgm.netcdf_h5 import READ_ERRORS, unreadable

    try:
        # h5py first: h5netcdf leaves a half-built File behind when the root attributes are
        # unreadable, whose __del__ then raises (an unraisable AttributeError)
        with h5py.File(str(path), "r") as f:
            dict(f.attrs)
            names = [k for k, v in f.items() if isinstance(v, h5py.Group)]
        idata = Groups()
        for g in names:
            with xr.open_dataset(str(path), group=g, engine="h5netcdf") as ds:
                idata[g] = ds.load()
    except READ_ERRORS as exc:
        raise unreadable(exc, what, path) from None
    return idata


class _NotShapeWarning(logging.Filter):
    """Drops arviz's "Shape validation failed" record (r_hat of one chain)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Shape validation failed")


def diagnostics(idata: Any, var_names: Sequence[str], one_chain_ok: bool = False) -> Any:
    """Per-parameter r_hat, ess_bulk, ess_tail, mcse as a pandas DataFrame. With one
    chain r_hat is NaN and arviz logs "Shape validation failed" (through its own
    ``arviz._log`` Logger, not ``logging.getLogger("arviz")``); ``one_chain_ok`` drops
    that one record for the call, for a caller that knows it runs one chain."""
    az = _az()
    quiet = _NotShapeWarning()
    if one_chain_ok:
        az._log.addFilter(quiet)
    try:
        return az.summary(_idata(idata), var_names=list(var_names), kind="all", round_to="none")
    finally:
        az._log.removeFilter(quiet)


def _save_plot(draw: Callable[[], Any], path: str | Path) -> None:
    """Run the arviz plot ``draw()`` with arviz 0.23's known plotting noise silenced
    (matplotlib 3.11 deprecations, flat KDEs) and save its figure to a PNG."""
    import matplotlib.pyplot as plt

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*alias_mapping.*")
        warnings.filterwarnings("ignore", message=".*single value or no finite values.*")
        axes = draw()
    fig = np.asarray(axes).ravel()[0].figure
    fig.tight_layout()
    fig.savefig(str(path), dpi=80, format="png")
    plt.close(fig)


def save_trace_plot(idata: Any, var_names: Sequence[str], path: str | Path) -> None:
    """Trace plot of ``var_names`` to a PNG."""
    _save_plot(lambda: _az().plot_trace(_idata(idata), var_names=list(var_names), compact=True), path)


def save_posterior_plot(idata: Any, var_names: Sequence[str], path: str | Path) -> None:
    """Posterior densities (with HDI) of ``var_names`` to a PNG."""
    _save_plot(lambda: _az().plot_posterior(_idata(idata), var_names=list(var_names)), path)
