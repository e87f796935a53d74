"""The model file: an arviz InferenceData in netCDF, schema ``hgm.model`` version 1.

Groups:

- ``posterior``: NUTS draws of the hyperparameters ``log_alpha_<level>`` (chain, draw)
  (see :mod:`hgm.generative`); the operator samples
  ``theta_<level>`` (sample, <level>_context, <level>_symbol) float32 and the
  posterior-mean prior pseudo-counts ``prior_<level>`` (<level>_context, <level>_symbol).
- ``sample_stats``: diverging, n_steps, acceptance_rate, energy (chain, draw).
- ``observed_data``: ``counts_<level>``, ``counts_train_<level>``, ``counts_holdout_<level>``
  (<level>_context, <level>_symbol) int32 (train + holdout = counts).
- ``constant_data``: the symbolizer's fitted arrays (bin edges, feature scaling,
  k-means centroids), the empirical base measures ``base_<level>`` and the dictionaries
  (most frequent words and counts).

Every group carries the attrs ``schema``, ``schema_version``; ``constant_data`` also
holds ``symbolizer_config``, ``fit_config``, ``info`` and ``levels`` (JSON).
:func:`load_model` validates all of it and raises :class:`InputError` on a file of
the wrong kind, version or shape, or with impossible values (non-finite symbolizer
arrays; operator samples that are not probability rows, negative counts, non-positive
prior: see :class:`~hgm.world_model.Level`); nothing is ever written by loading.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from hgm.errors import InputError
from hgm.fileio import atomic_path
from hgm.world_model import LEVELS, Level, WorldModel

SCHEMA = "hgm.model"
SCHEMA_VERSION = 1
_SYMBOLIZER_ARRAYS = ("share_edges", "span_edges", "radial_edges", "feature_mean",
                      "feature_std", "centroids")


def _attrs() -> dict[str, Any]:
    return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION}


def to_groups(result: Any) -> dict[str, xr.Dataset]:
    """The InferenceData groups of a :class:`hgm.fit.FitResult` (see module docstring)."""
    sym = result.symbolizer
    post: dict[str, Any] = {}
    for name, v in result.hyper.draws.items():
        lvl = name.split("_", 2)[-1] if name.startswith("log_alpha") else name.split("_", 1)[1]
        dims = ("chain", "draw") if v.ndim == 2 else ("chain", "draw", f"{lvl}_symbol")
        post[name] = (dims, np.asarray(v))
    for lvl in LEVELS:
        post[f"theta_{lvl}"] = (("sample", f"{lvl}_context", f"{lvl}_symbol"),
                                np.asarray(result.samples[lvl], dtype=np.float32))
        post[f"prior_{lvl}"] = ((f"{lvl}_context", f"{lvl}_symbol"),
                                np.asarray(result.prior[lvl], np.float64))
    n_chain, n_draw = next(iter(result.hyper.draws.values())).shape[:2]
    coords = {"chain": np.arange(n_chain), "draw": np.arange(n_draw)}
    posterior = xr.Dataset(post, coords=coords, attrs=_attrs())
    stats = xr.Dataset({k: (("chain", "draw"), np.asarray(v)) for k, v in result.hyper.stats.items()},
                       coords=coords, attrs=_attrs())
    obs: dict[str, Any] = {}
    for lvl in LEVELS:
        for key, src in (("counts", result.counts), ("counts_train", result.counts_train),
                         ("counts_holdout", result.counts_holdout)):
            obs[f"{key}_{lvl}"] = ((f"{lvl}_context", f"{lvl}_symbol"),
                                   np.asarray(np.rint(src[lvl]), dtype=np.int32))
    observed = xr.Dataset(obs, attrs=_attrs())
    const: dict[str, Any] = {}
    arrays = sym.to_arrays()
    for k in _SYMBOLIZER_ARRAYS:
        a = arrays[k]
        const[f"symbolizer_{k}"] = (tuple(f"{k}_dim{i}" for i in range(a.ndim)), a)
    for lvl, b in result.hyper.base.items():
        const[f"base_{lvl}"] = ((f"{lvl}_context", f"{lvl}_symbol"), np.asarray(b, np.float32))
    dict_sizes = {}
    for name, d in (result.dictionaries or {}).items():
        const[f"dict_{name}_words"] = ((f"dict_{name}",), np.asarray(d.words, dtype=object))
        const[f"dict_{name}_counts"] = ((f"dict_{name}",), np.asarray(d.counts, dtype=np.int64))
        dict_sizes[name] = {"n_distinct": int(d.n_distinct), "n_total": int(d.n_total)}
    levels = {lvl: {"context_shape": list(sym.context_shapes()[lvl]),
                    "context_names": list(_CONTEXT_NAMES[lvl]),
                    "symbols": list(_symbol_names(sym, lvl))} for lvl in LEVELS}
    attrs = {**_attrs(), "symbolizer_config": sym.config_json(),
             "fit_config": json.dumps(result.config.to_json()),
             "info": json.dumps(result.info), "levels": json.dumps(levels),
             "dictionaries": json.dumps(dict_sizes)}
    constant = xr.Dataset(const, attrs=attrs)
    return {"posterior": posterior, "sample_stats": stats, "observed_data": observed,
            "constant_data": constant}


_CONTEXT_NAMES = {"mission": ("q", "n_per_uav", "spread"), "route": ("span", "remaining", "prev"),
                  "motion": ("leg", "threat", "prev")}


def _symbol_names(sym: Any, lvl: str) -> tuple[str, ...]:
    return {"mission": sym.mission_symbol_names, "route": sym.route_symbol_names,
            "motion": sym.motion_symbol_names}[lvl]()


def save_model(result: Any, path: str | Path) -> None:
    """Write a fit result as the model file at ``path`` (atomically)."""
    from hgm import arviz_io

    idata = arviz_io.build(to_groups(result))
    with atomic_path(path, suffix=".nc") as tmp:
        arviz_io.write_netcdf(idata, tmp)


def read_idata(path: str | Path) -> Any:
    """Read and validate the model file's InferenceData (InputError on anything wrong)."""
    from hgm import arviz_io

    p = Path(path)
    if not p.exists():
        raise InputError(f"model file {p} not found")
    if p.is_dir():
        raise InputError(f"model file {p} is a directory")
    if p.stat().st_size == 0:
        raise InputError(f"model file {p} is empty")
    try:
        idata = arviz_io.read_netcdf(p)
    except Exception as exc:  # noqa: BLE001 - any reader failure means a bad file
        raise InputError(f"{p} is not a readable model file ({type(exc).__name__})") from None
    groups = set(idata.groups())
    for g in ("posterior", "observed_data", "constant_data"):
        if g not in groups:
            raise InputError(f"{p} is not an hgm model file (no {g} group)")
    attrs = idata.constant_data.attrs
    if attrs.get("schema") != SCHEMA:
        raise InputError(f"{p} is not an hgm model file (schema {attrs.get('schema')!r})")
    if int(attrs.get("schema_version", -1)) != SCHEMA_VERSION:
        raise InputError(f"{p} has model schema version {attrs.get('schema_version')}; "
                         f"this hgm reads version {SCHEMA_VERSION}")
    return idata


def model_from_idata(idata: Any, source: str = "model") -> WorldModel:
    """Build the :class:`WorldModel` from a validated InferenceData."""
    from hgm.symbolizer import Symbolizer, config_from_json

    const = idata.constant_data
    try:
        cfg = config_from_json(json.loads(const.attrs["symbolizer_config"]))
        arrays = {k: np.asarray(const[f"symbolizer_{k}"].values, dtype=np.float64)
                  for k in _SYMBOLIZER_ARRAYS}
        bad = [k for k, a in arrays.items() if not np.all(np.isfinite(a))]
        if bad:
            raise InputError(f"symbolizer_{bad[0]} holds non-finite values")
        if not np.all(arrays["feature_std"] > 0):
            raise InputError("symbolizer_feature_std must be positive")
        levels_meta = json.loads(const.attrs["levels"])
        sym = Symbolizer(cfg, **arrays)
        post, obs = idata.posterior, idata.observed_data
        levels = {}
        for lvl in LEVELS:
            meta = levels_meta[lvl]
            levels[lvl] = Level(lvl, tuple(meta["context_names"]), tuple(meta["context_shape"]),
                                tuple(meta["symbols"]),
                                np.asarray(obs[f"counts_{lvl}"].values, dtype=np.float64),
                                np.asarray(post[f"prior_{lvl}"].values, dtype=np.float64),
                                np.asarray(post[f"theta_{lvl}"].values, dtype=np.float32))
    except KeyError as exc:
        raise InputError(f"{source} is missing {exc.args[0]!r}") from None
    except (ValueError, TypeError) as exc:
        if isinstance(exc, InputError):
            raise InputError(f"{source}: {exc}") from None
        raise InputError(f"{source} is malformed ({exc})") from None
    meta = {"info": json.loads(const.attrs.get("info", "{}")),
            "fit_config": json.loads(const.attrs.get("fit_config", "{}")), "source": source}
    return WorldModel(sym, levels, meta)


def load_model(path: str | Path) -> WorldModel:
    """Load ``path`` (written by ``hgm fit``) as a :class:`WorldModel`."""
    return model_from_idata(read_idata(path), source=f"model file {path}")
