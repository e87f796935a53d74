"""The model file: an arviz InferenceData in netCDF, schema ``hgm.model`` version 2.

Groups (arviz conventions: every variable of ``posterior``, ``sample_stats`` and
``log_likelihood`` is on (chain, draw), so ``az.summary``, ``az.plot_trace``,
``az.plot_posterior``, ``az.loo`` and ``az.compare`` work on the file as it is):

- ``posterior``: NUTS draws of the hyperparameters ``log_alpha_<level>`` (chain, draw)
  (see :mod:`hgm.generative`).
- ``sample_stats``: diverging, n_steps, acceptance_rate, energy (chain, draw).
- ``prior``: draws of every ``log_alpha_<level>`` from its hyperprior (chain, draw), for
  prior-posterior comparisons (``az.plot_dist_comparison``).
- ``log_likelihood``: ``operator_rows`` (chain, draw, row): ``log DirMult(n_c | alpha
  beta_c)`` of every operator row with at least two events, of every level, under every
  draw (:func:`hgm.fit.pointwise_loglik`: a one-event row's likelihood does not depend on
  the draw); the coordinates ``row_level`` and
  ``row_context`` (row,) name the level and flat context index of each row.
- ``posterior_operators`` (custom): the operator samples ``theta_<level>`` (sample,
  <level>_context, <level>_symbol) float32 the planner uses; sample ``s`` of every level
  is one draw of the whole model given the NUTS draw (``sample_chain[s]``,
  ``sample_draw[s]``) of the posterior group.
- ``prior_operators`` (custom): the posterior-mean prior pseudo-counts ``prior_<level>``
  = ``E[alpha] beta`` (<level>_context, <level>_symbol).
- ``observed_data``: ``counts_<level>``, ``counts_train_<level>``, ``counts_holdout_<level>``
  (<level>_context, <level>_symbol) int32 (train + holdout = counts).
- ``constant_data``: the symbolizer's fitted arrays (bin edges, feature scaling,
  k-means centroids), the empirical base measures ``base_<level>`` and the dictionaries
  (most frequent words ``dict_<name>_words`` and their counts, read by ``hgm diagnose``).

With a site level (``hgm fit`` on demonstrations with flight logs, :mod:`hgm.site_level`),
two more groups:

- ``site_posterior`` (custom, arviz conventions): the NUTS draws of the latent wind field,
  ``field`` (chain, draw, cell_y, cell_x, component) m/s, ``mean_wind`` (chain, draw,
  component) and the hyperparameters ``field_variance``, ``lengthscale``, ``obs_sd``,
  ``cell_sd`` (chain, draw), so ``az.summary(idata, group="site_posterior")`` works; its
  attrs hold the grid and fitted area (``area_width``, ``area_height``, ``nx``, ``ny``,
  ``sectors``, ``letters``, ``letter_lo``, ``letter_hi``), ``airspeed``, ``kind``,
  ``predictive``, ``seed``, ``schema = "hgm-site-level-1"`` (the site level's own layout,
  :mod:`hgm.site_io`), ``site_fit_config`` and ``site_diagnostics`` (JSON).
- ``site_operators`` (custom): the derived speed-letter rows ``letter_concentration``
  (cell_y, cell_x, sector, letter), Dirichlet concentrations. The predictive cell winds
  the leg times use are redrawn from ``site_posterior`` and its ``seed`` on loading.
- ``site_overhead`` (custom, optional, only beside the two above): the per-leg flight
  overhead (:mod:`hgm.leg_overhead`), exact posterior draws as one chain:
  ``overhead_scale``, ``overhead_constant`` (s), ``overhead_turn`` (s/rad),
  ``overhead_wind`` (s) and ``noise_sd`` (s) on (chain, draw); attrs ``noise_offset`` (s,
  -1 for a constant noise sd), ``t_ref`` (s), ``mean_turn``, ``mean_wind_ratio``, ``n_legs``,
  ``log_evidence``, ``seed``, ``schema = "hgm-leg-overhead-2"`` (``-1``: written before
  the wind term, loads with it 0). A file without it (written before the overhead
  existed) loads with no overhead: straight-leg predictions, as when it was written.

Every other group carries the attrs ``schema``, ``schema_version``; ``constant_data`` also
holds ``symbolizer_config``, ``fit_config``, ``info``, ``levels`` and ``dictionaries``
(JSON). Every variable is written with HDF5's fletcher32 checksum, so corrupted data is
refused on reading, and zlib-compressed except the operator samples and the
log-likelihoods (:data:`UNCOMPRESSED_GROUPS`). :func:`load_model` reads the file with h5py alone
(:func:`read_groups`, no xarray: the one-shot ``hgm plan`` pays no xarray import),
:func:`read_idata` with xarray for arviz; both validate all of it and raise
:class:`InputError` on a file of the wrong kind, version or shape, or with impossible
values (non-finite symbolizer arrays; operator samples that are not probability rows,
negative counts, non-positive prior: see :class:`~hgm.world_model.Level`); nothing is
ever written by loading.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hgm.errors import InputError
from hgm.fileio import atomic_path
from hgm.world_model import LEVELS, Level, WorldModel

if TYPE_CHECKING:  # xarray is imported where a file is written (reading needs h5py only)
    import xarray as xr

SCHEMA = "hgm.model"
SCHEMA_VERSION = 2
#: Groups :func:`read_idata` requires (sample_stats and log_likelihood are for arviz only).
REQUIRED_GROUPS = ("posterior", "posterior_operators", "prior_operators", "observed_data",
                   "constant_data")
#: Groups written without zlib (still checksummed): the operator samples and the
#: pointwise log-likelihoods are floats that deflate shrinks by under a tenth and that
#: take ten times longer to read compressed (0.4 s against 0.03 s for 200 operator
#: samples of a 50-target model).
UNCOMPRESSED_GROUPS = ("posterior_operators", "log_likelihood")
_SYMBOLIZER_ARRAYS = ("share_edges", "span_edges", "radial_edges", "feature_mean",
                      "feature_std", "centroids")


def _attrs() -> dict[str, Any]:
    return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION}


def _draw_groups(result: Any) -> dict[str, xr.Dataset]:
    """posterior, sample_stats, prior and log_likelihood: everything on (chain, draw)."""
    import xarray as xr

    hyper = result.hyper
    n_chain, n_draw = next(iter(hyper.draws.values())).shape[:2]
    coords = {"chain": np.arange(n_chain), "draw": np.arange(n_draw)}
    post = {name: (("chain", "draw"), np.asarray(v)) for name, v in hyper.draws.items()}
    stats = {k: (("chain", "draw"), np.asarray(v)) for k, v in hyper.stats.items()}
    rows = [result.loglik[lvl] for lvl in LEVELS]
    loglik = np.concatenate([ll for _, ll in rows], axis=-1)
    row_coords = {"row_level": ("row", np.concatenate([np.full(r.size, lvl) for lvl, (r, _)
                                                       in zip(LEVELS, rows, strict=True)])),
                  "row_context": ("row", np.concatenate([r for r, _ in rows]).astype(np.int64))}
    prior = {name: (("chain", "draw"), v) for name, v in result.prior_hyper.items()}
    return {"posterior": xr.Dataset(post, coords=coords, attrs=_attrs()),
            "sample_stats": xr.Dataset(stats, coords=coords, attrs=_attrs()),
            "prior": xr.Dataset(prior, coords=coords, attrs=_attrs()),
            "log_likelihood": xr.Dataset({"operator_rows": (("chain", "draw", "row"), loglik)},
                                         coords={**coords, **row_coords}, attrs=_attrs())}


def _operator_groups(result: Any) -> dict[str, xr.Dataset]:
    """posterior_operators (theta samples with their NUTS draw) and prior_operators."""
    import xarray as xr

    chain, draw = result.sample_draw
    theta = {f"theta_{lvl}": (("sample", f"{lvl}_context", f"{lvl}_symbol"),
                              np.asarray(result.samples[lvl], dtype=np.float32)) for lvl in LEVELS}
    prior = {f"prior_{lvl}": ((f"{lvl}_context", f"{lvl}_symbol"),
                              np.asarray(result.prior[lvl], np.float64)) for lvl in LEVELS}
    coords = {"sample_chain": ("sample", np.asarray(chain, np.int64)),
              "sample_draw": ("sample", np.asarray(draw, np.int64))}
    return {"posterior_operators": xr.Dataset(theta, coords=coords, attrs=_attrs()),
            "prior_operators": xr.Dataset(prior, attrs=_attrs())}


def _constant_data(result: Any) -> xr.Dataset:
    """Symbolizer arrays, base measures, dictionaries and the JSON attrs."""
    import xarray as xr

    sym = result.symbolizer
    const: dict[str, Any] = {}
    arrays = sym.to_arrays()
    for k in _SYMBOLIZER_ARRAYS:
        a = arrays[k]
        const[f"symbolizer_{k}"] = (tuple(f"{k}_dim{i}" for i in range(a.ndim)), a)
    for lvl, b in result.hyper.base.items():
        const[f"base_{lvl}"] = ((f"{lvl}_context", f"{lvl}_symbol"), np.asarray(b, np.float64))
    dict_sizes = {}
    for name, d in (result.dictionaries or {}).items():
        const[f"dict_{name}_words"] = ((f"dict_{name}",), np.asarray(d.words, dtype=str))
        const[f"dict_{name}_counts"] = ((f"dict_{name}",), np.asarray(d.counts, dtype=np.int64))
        dict_sizes[name] = {"n_distinct": int(d.n_distinct), "n_total": int(d.n_total)}
    levels = {lvl: {"context_shape": list(sym.context_shapes()[lvl]),
                    "context_names": list(_CONTEXT_NAMES[lvl]),
                    "symbols": list(_symbol_names(sym, lvl))} for lvl in LEVELS}
    attrs = {**_attrs(), "symbolizer_config": sym.config_json(),
             "fit_config": json.dumps(result.config.to_json()),
             "info": json.dumps(result.info), "levels": json.dumps(levels),
             "dictionaries": json.dumps(dict_sizes)}
    return xr.Dataset(const, attrs=attrs)


def to_groups(result: Any) -> dict[str, xr.Dataset]:
    """The InferenceData groups of a :class:`hgm.fit.FitResult` (see module docstring)."""
    import xarray as xr

    obs: dict[str, Any] = {}
    for lvl in LEVELS:
        for key, src in (("counts", result.counts), ("counts_train", result.counts_train),
                         ("counts_holdout", result.counts_holdout)):
            obs[f"{key}_{lvl}"] = ((f"{lvl}_context", f"{lvl}_symbol"),
                                   np.asarray(np.rint(src[lvl]), dtype=np.int32))
    return {**_draw_groups(result), **_operator_groups(result),
            "observed_data": xr.Dataset(obs, attrs=_attrs()),
            "constant_data": _constant_data(result), **_site_groups(result)}


#: The groups of the site level (both or neither).
SITE_GROUPS = ("site_posterior", "site_operators")
#: The site level's optional group: its per-leg overhead (only beside SITE_GROUPS).
OVERHEAD_GROUP = "site_overhead"


def _site_groups(result: Any) -> dict[str, xr.Dataset]:
    """site_posterior, site_operators and (with an overhead) site_overhead of a fit with a
    site level (none without)."""
    site = getattr(result, "site", None)
    if site is None:
        return {}
    from hgm.site_demos import config_json, diagnostics_json

    post = site.to_dataset()
    post.attrs.update(site_fit_config=config_json(result.site_config) if result.site_config
                      else "{}", site_diagnostics=diagnostics_json(site))
    ops = site.letters_dataset().assign_coords(cell_x=post["cell_x"], cell_y=post["cell_y"])
    ops.attrs.update(_attrs())
    groups = {"site_posterior": post, "site_operators": ops}
    if site.overhead is not None:
        from hgm.site_io import overhead_to_dataset

        groups[OVERHEAD_GROUP] = overhead_to_dataset(site.overhead)
    return groups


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
        arviz_io.write_netcdf(idata, tmp, uncompressed=UNCOMPRESSED_GROUPS)


def read_idata(path: str | Path) -> Any:
    """Read and validate the model file's InferenceData, its groups as xarray Datasets
    (for arviz and ``hgm diagnose``; InputError on anything wrong)."""
    from hgm import arviz_io

    p = _existing(path)
    return _validated(arviz_io.read_netcdf(p, what="model file"), p)


def read_groups(path: str | Path) -> Any:
    """Read and validate the model file's groups through h5py alone
    (:func:`hgm.netcdf_h5.read_groups`: the same arrays and attributes as
    :func:`read_idata`, without importing xarray); what :func:`load_model` reads."""
    from hgm import netcdf_h5

    p = _existing(path)
    return _validated(netcdf_h5.read_groups(p, what="model file"), p)


def _existing(path: str | Path) -> Path:
    """``path`` as a Path, InputError unless it is a non-empty file."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"model file {p} not found")
    if p.is_dir():
        raise InputError(f"model file {p} is a directory")
    if p.stat().st_size == 0:
        raise InputError(f"model file {p} is empty")
    return p


def _validated(idata: Any, p: Path) -> Any:
    """``idata`` (groups read by either reader) after the schema and group checks."""
    groups = set(idata.groups())
    if "constant_data" not in groups:
        raise InputError(f"{p} is not an hgm model file (no constant_data group)")
    attrs = idata.constant_data.attrs
    if attrs.get("schema") != SCHEMA:
        raise InputError(f"{p} is not an hgm model file (schema {attrs.get('schema')!r})")
    if str(attrs.get("schema_version")) != str(SCHEMA_VERSION):
        raise InputError(f"{p} has model schema version {attrs.get('schema_version')}; this "
                         f"hgm reads version {SCHEMA_VERSION}: fit it again with hgm fit")
    for g in REQUIRED_GROUPS:
        if g not in groups:
            raise InputError(f"{p} is not a complete hgm model file (no {g} group)")
    bad = [v for v in idata.posterior.data_vars
           if idata.posterior[v].dims[:2] != ("chain", "draw")]
    if bad:
        raise InputError(f"{p}: posterior variable {bad[0]!r} is not on (chain, draw)")
    site = [g for g in SITE_GROUPS if g in groups]
    if site and len(site) != len(SITE_GROUPS):
        lack = next(g for g in SITE_GROUPS if g not in groups)
        raise InputError(f"{p} has a partial site level ({site[0]} without {lack})")
    if OVERHEAD_GROUP in groups and not site:
        raise InputError(f"{p} has a partial site level ({OVERHEAD_GROUP} without site_posterior)")
    return idata


def site_from_idata(idata: Any, source: str = "model") -> Any:
    """The :class:`~hgm.site_level.SiteLevel` of validated groups (:func:`read_idata` or
    :func:`read_groups`; None without site groups), its letter rows checked against its
    grid; one-line InputError. A file without ``site_overhead`` (written before the
    overhead existed) loads with no overhead: its leg times are the straight legs', as
    they were when it was written."""
    if "site_posterior" not in idata.groups():
        return None
    from dataclasses import replace

    from hgm.site_io import site_from_dataset
    from hgm.site_level import SiteDiagnostics

    try:
        site = site_from_dataset(idata.site_posterior)
        g = site.grid
        rows = np.asarray(idata.site_operators["letter_concentration"].values, dtype=np.float64)
        if rows.shape != (g.ny, g.nx, g.sectors, g.letters):
            raise InputError(f"letter_concentration has shape {rows.shape}, expected "
                             f"{(g.ny, g.nx, g.sectors, g.letters)}")
        if not np.all((rows > 0) & (rows < np.inf)):
            raise InputError("letter_concentration must be positive and finite")
        diag = json.loads(idata.site_posterior.attrs.get("site_diagnostics", "{}"))
        if diag:
            site = replace(site, diagnostics=SiteDiagnostics(
                float(diag["r_hat_max"]), float(diag["ess_bulk_min"]), int(diag["divergences"]),
                float(diag["smooth_seconds"]), float(diag["nuts_seconds"])))
        if OVERHEAD_GROUP in idata.groups():
            from hgm.site_io import overhead_from_dataset

            site = replace(site, overhead=overhead_from_dataset(getattr(idata, OVERHEAD_GROUP)))
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{source}: site level is malformed ({type(exc).__name__}: {exc})") from None
    return site


def model_from_idata(idata: Any, source: str = "model") -> WorldModel:
    """Build the :class:`WorldModel` from validated groups (:func:`read_idata` or
    :func:`read_groups`)."""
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
        ops, pri, obs = idata.posterior_operators, idata.prior_operators, idata.observed_data
        levels = {}
        for lvl in LEVELS:
            meta = levels_meta[lvl]
            levels[lvl] = Level(lvl, tuple(meta["context_names"]), tuple(meta["context_shape"]),
                                tuple(meta["symbols"]),
                                np.asarray(obs[f"counts_{lvl}"].values, dtype=np.float64),
                                np.asarray(pri[f"prior_{lvl}"].values, dtype=np.float64),
                                np.asarray(ops[f"theta_{lvl}"].values, dtype=np.float32))
    except KeyError as exc:
        raise InputError(f"{source} is missing {exc.args[0]!r}") from None
    except (ValueError, TypeError) as exc:
        if isinstance(exc, InputError):
            raise InputError(f"{source}: {exc}") from None
        raise InputError(f"{source} is malformed ({exc})") from None
    meta = {"info": json.loads(const.attrs.get("info", "{}")),
            "fit_config": json.loads(const.attrs.get("fit_config", "{}")), "source": source}
    return WorldModel(sym, levels, meta, site_from_idata(idata, source))


def read_dictionaries(idata: Any) -> dict[str, Any]:
    """The dictionaries of a validated InferenceData: name -> :class:`~hgm.dictionaries.Dictionary`
    (names from the ``dictionaries`` attr; InputError if its arrays are missing)."""
    from hgm.dictionaries import Dictionary

    const = idata.constant_data
    try:
        sizes = json.loads(const.attrs.get("dictionaries", "{}"))
        return {name: Dictionary(np.asarray(const[f"dict_{name}_words"].values, dtype=str),
                                 np.asarray(const[f"dict_{name}_counts"].values, dtype=np.int64),
                                 int(s["n_distinct"]), int(s["n_total"]))
                for name, s in sizes.items()}
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"model file dictionaries are malformed ({exc})") from None


def load_model(path: str | Path) -> WorldModel:
    """Load ``path`` (written by ``hgm fit``) as a :class:`WorldModel` (read with h5py:
    :func:`read_groups`)."""
    return model_from_idata(read_groups(path), source=f"model file {path}")
