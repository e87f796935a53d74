"""The site level as xarray Datasets (arviz conventions) and back, validated on load.

``site_to_dataset``: the posterior draws on ``chain``, ``draw`` (the cell field on
``cell_y``, ``cell_x``, ``component``; the hyperparameters; ``mean_wind``), the grid, the
airspeed and the kind in attributes, so ``az.summary`` works on it as the ``posterior``
group of an InferenceData. ``letters_to_dataset``: the derived speed-letter rows, for
their own group. ``overhead_to_dataset``: the per-leg overhead's draws
(:mod:`hgm.leg_overhead`), for the group ``site_overhead``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from hgm.errors import InputError
from hgm.site_field import HYPER_NAMES
from hgm.site_grid import SiteGrid

if TYPE_CHECKING:  # xarray is imported where a dataset is built (loading needs none)
    import xarray as xr

    from hgm.leg_overhead import LegOverhead
    from hgm.site_level import SiteLevel

_ATTRS = ("area_width", "area_height", "nx", "ny", "sectors", "letters", "letter_lo", "letter_hi",
          "airspeed", "kind", "predictive", "seed", "schema")


def site_to_dataset(site: SiteLevel) -> xr.Dataset:
    """The posterior (or prior) draws of ``site`` with ``chain``, ``draw`` dims."""
    import xarray as xr

    from hgm.site_level import SCHEMA

    g = site.grid
    ch, dr = site.field.shape[:2]
    fld = site.field.reshape(ch, dr, g.ny, g.nx, 2)
    data = {"field": (("chain", "draw", "cell_y", "cell_x", "component"), fld),
            "mean_wind": (("chain", "draw", "component"), site.hyper["mean_wind"])}
    data |= {k: (("chain", "draw"), site.hyper[k]) for k in HYPER_NAMES}
    size = g.cell_size
    coords = {"chain": np.arange(ch), "draw": np.arange(dr), "component": ["x", "y"],
              "cell_x": (np.arange(g.nx) + 0.5) * size[0], "cell_y": (np.arange(g.ny) + 0.5) * size[1]}
    attrs = {"area_width": g.area[0], "area_height": g.area[1], "nx": g.nx, "ny": g.ny,
             "sectors": g.sectors, "letters": g.letters, "letter_lo": g.letter_range[0],
             "letter_hi": g.letter_range[1], "airspeed": site.airspeed, "kind": site.kind,
             "predictive": site.predictive, "seed": site.seed, "schema": SCHEMA}
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    ds["field"].attrs["units"] = "m s-1"
    ds["field"].attrs["long_name"] = "cell wind of the site level (posterior draw)"
    return ds


def letters_to_dataset(site: SiteLevel) -> xr.Dataset:
    """Dirichlet concentrations of the speed-letter rows on (cell_y, cell_x, sector, letter)."""
    import xarray as xr

    g = site.grid
    rows = site.letter_rows().reshape(g.ny, g.nx, g.sectors, g.letters)
    edges = g.letter_edges()
    return xr.Dataset(
        {"letter_concentration": (("cell_y", "cell_x", "sector", "letter"), rows)},
        coords={"sector_deg": ("sector", np.arange(g.sectors) * 360.0 / g.sectors),
                "letter_lo": ("letter", edges[:-1]), "letter_hi": ("letter", edges[1:])})


def site_from_dataset(ds: xr.Dataset) -> SiteLevel:
    """Inverse of :func:`site_to_dataset`; any missing or malformed part is one InputError."""
    from hgm.site_level import SCHEMA, SiteLevel

    _check_parts(ds, "site level", SCHEMA, _ATTRS, ("field", "mean_wind", *HYPER_NAMES))
    want = ("chain", "draw", "cell_y", "cell_x", "component")
    if ds["field"].dims != want:
        raise InputError(f"site level: field dims {ds['field'].dims}, expected {want}")
    a = ds.attrs
    try:
        grid = SiteGrid(area=(float(a["area_width"]), float(a["area_height"])), nx=int(a["nx"]),
                        ny=int(a["ny"]), sectors=int(a["sectors"]), letters=int(a["letters"]),
                        letter_range=(float(a["letter_lo"]), float(a["letter_hi"])))
    except (TypeError, ValueError) as exc:
        raise InputError(f"site level: bad grid attributes ({exc})") from None
    fld = np.asarray(ds["field"].values, dtype=np.float64)
    if fld.shape[2:] != (grid.ny, grid.nx, 2):
        raise InputError(f"site level: field shape {fld.shape} does not match the {grid.nx} x {grid.ny} grid")
    hyper = {k: np.asarray(ds[k].values, dtype=np.float64) for k in ("mean_wind", *HYPER_NAMES)}
    for k, v in hyper.items():
        if v.shape[:2] != fld.shape[:2] or not np.all(np.isfinite(v)):
            raise InputError(f"site level: {k} must be finite on (chain, draw) = {fld.shape[:2]}")
    if str(a["kind"]) not in ("posterior", "prior"):
        raise InputError(f"site level: kind {a['kind']!r} is neither 'posterior' nor 'prior'")
    return SiteLevel(grid, float(a["airspeed"]), fld.reshape(fld.shape[:2] + (grid.n_cells, 2)), hyper,
                     str(a["kind"]), int(a["predictive"]), int(a["seed"]))


#: Schema tag of the serialised per-leg overhead (group ``site_overhead`` of the model file).
OVERHEAD_SCHEMA = "hgm-leg-overhead-2"
#: The schema before the wind term (no ``overhead_wind``, no ``mean_wind_ratio``): loads with d = 0,
#: predicting as it did when it was written.
OVERHEAD_SCHEMA_NO_WIND = "hgm-leg-overhead-1"
_OVERHEAD_ATTRS = ("noise_offset", "t_ref", "mean_turn", "n_legs", "log_evidence", "seed", "n_tours",
                   "schema")


def overhead_to_dataset(ov: LegOverhead) -> xr.Dataset:
    """The overhead's exact posterior draws as one chain (``chain`` = 1, ``draw``): the
    coefficients ``overhead_<term>`` and ``noise_sd`` (s), the rest in attributes
    (``noise_offset`` = -1 for a constant noise sd: netCDF attributes hold no inf)."""
    import xarray as xr

    from hgm.leg_overhead import TERMS

    data = {f"overhead_{k}": (("chain", "draw"), ov.coef[None, :, i]) for i, k in enumerate(TERMS)}
    data["noise_sd"] = (("chain", "draw"), ov.noise_sd[None])
    attrs = {"noise_offset": -1.0 if np.isinf(ov.noise_offset) else ov.noise_offset,
             "t_ref": ov.t_ref, "mean_turn": ov.mean_turn, "n_legs": ov.n_legs,
             "log_evidence": ov.log_evidence, "seed": ov.seed, "n_tours": ov.n_tours,
             "mean_wind_ratio": ov.mean_wind_ratio, "schema": OVERHEAD_SCHEMA}
    ds = xr.Dataset(data, coords={"chain": [0], "draw": np.arange(ov.draws)}, attrs=attrs)
    for k, unit in (("scale", "1"), ("constant", "s"), ("turn", "s rad-1"), ("wind", "s")):
        ds[f"overhead_{k}"].attrs["units"] = unit
    ds["noise_sd"].attrs["units"] = "s"
    return ds


def overhead_from_dataset(ds: xr.Dataset) -> LegOverhead:
    """Inverse of :func:`overhead_to_dataset`; any missing or malformed part is one InputError."""
    from hgm.leg_overhead import TERMS, LegOverhead

    no_wind = ds.attrs.get("schema") == OVERHEAD_SCHEMA_NO_WIND
    terms = [k for k in TERMS if not (no_wind and k == "wind")]
    names = [f"overhead_{k}" for k in terms] + ["noise_sd"]
    _check_parts(ds, "leg overhead", OVERHEAD_SCHEMA_NO_WIND if no_wind else OVERHEAD_SCHEMA,
                 _OVERHEAD_ATTRS + (() if no_wind else ("mean_wind_ratio",)), names)
    for name in names:
        if ds[name].dims != ("chain", "draw"):
            raise InputError(f"leg overhead: {name} dims {ds[name].dims}, expected ('chain', 'draw')")
    vals = [np.asarray(ds[n].values, dtype=np.float64).reshape(-1) for n in names]
    if no_wind:
        vals.insert(len(terms), np.zeros_like(vals[0]))
    a = ds.attrs
    try:
        offset = float(a["noise_offset"])
        return LegOverhead(np.column_stack(vals[:-1]), vals[-1], np.inf if offset == -1 else offset,
                           float(a["t_ref"]), float(a["mean_turn"]), int(a["n_legs"]),
                           float(a["log_evidence"]), int(a["seed"]), int(a["n_tours"]),
                           0.0 if no_wind else float(a["mean_wind_ratio"]))
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(f"leg overhead: bad attributes ({exc})") from None


def _check_parts(ds: xr.Dataset, what: str, schema: str, attrs: tuple[str, ...],
                 variables: Sequence[str]) -> None:
    """InputError naming ``what`` unless ``ds`` has every attribute of ``attrs``, the
    schema tag ``schema`` and every variable of ``variables``."""
    missing = [a for a in attrs if a not in ds.attrs]
    if missing:
        raise InputError(f"{what}: dataset lacks attribute {missing[0]!r}")
    if ds.attrs["schema"] != schema:
        raise InputError(f"{what}: schema {ds.attrs['schema']!r}, expected {schema!r}")
    lacking = [v for v in variables if v not in ds]
    if lacking:
        raise InputError(f"{what}: dataset lacks variable {lacking[0]!r}")
