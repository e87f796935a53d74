"""The one module that imports arviz (arviz 0.23; a move to 1.x touches only this file).

Builds the model file's :class:`arviz.InferenceData` from plain dicts of arrays, reads
and writes it as netCDF (h5netcdf), and wraps the diagnostics and plots
``hgm diagnose`` uses.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", category=FutureWarning)
    import arviz as az

InferenceData = az.InferenceData


def build(groups: Mapping[str, xr.Dataset]) -> Any:
    """An InferenceData from named xarray Datasets (standard and custom groups)."""
    kw: dict[str, Any] = dict(groups)
    return az.InferenceData(**kw)


def write_netcdf(idata: Any, path: str | Path) -> None:
    """Write ``idata`` to ``path`` as netCDF4 via h5netcdf (compressed)."""
    idata.to_netcdf(str(path), engine="h5netcdf", compress=True)


def read_netcdf(path: str | Path) -> Any:
    """Read an InferenceData from netCDF (loads every group into memory)."""
    idata = az.from_netcdf(str(path), engine="h5netcdf")
    for g in idata.groups():
        getattr(idata, g).load()
    return idata


def diagnostics(idata: Any, var_names: Sequence[str]) -> Any:
    """Per-parameter r_hat, ess_bulk, ess_tail, mcse as a pandas DataFrame."""
    return az.summary(idata, var_names=list(var_names), kind="all", round_to="none")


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
    _save_plot(lambda: az.plot_trace(idata, var_names=list(var_names), compact=True), path)


def save_posterior_plot(idata: Any, var_names: Sequence[str], path: str | Path) -> None:
    """Posterior densities (with HDI) of ``var_names`` to a PNG."""
    _save_plot(lambda: az.plot_posterior(idata, var_names=list(var_names)), path)
