"""The site level fitted from a demonstrations file's flight logs (``hgm fit``).

A demos file written by ``hgm demos --site`` holds one flight log per flown UAV
(:func:`hgm.sim.demos.iter_flight_logs`); :func:`fit_site_from_demos` turns them into
:class:`~hgm.flight_log.FlightLog` objects and fits :func:`hgm.site_level.fit_site_level`
on the missions' common area. A file without logs (a still-air run, or schema version 1)
has no site data: no site level. Only the logs are read, never the site's truth.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from hgm.errors import InputError
from hgm.flight_log import FlightLog

if TYPE_CHECKING:
    import xarray as xr

    from hgm.site_level import SiteFitConfig, SiteLevel


def demos_area(ds: xr.Dataset) -> tuple[float, float]:
    """The area (W, H) m shared by every mission of ``ds``; a one-line InputError naming
    the first mission whose area differs (the site level is one grid over one area)."""
    w, h = (np.asarray(ds[k].values, dtype=np.float64) for k in ("area_w", "area_h"))
    odd = np.flatnonzero((w != w[0]) | (h != h[0]))
    if odd.size:
        m = int(odd[0])
        raise InputError(f"the site level needs one area for every mission: mission 0 has "
                         f"{w[0]:g} x {h[0]:g} m, mission {m} has {w[m]:g} x {h[m]:g} m")
    return float(w[0]), float(h[0])


#: GNSS noise (m) a log of exact fixes (``hgm demos --gnss-sigma 0``) is smoothed with: the
#: factor graph needs a positive noise.
MIN_GNSS_SIGMA = 0.01


def demos_logs(ds: xr.Dataset) -> list[FlightLog]:
    """The flight logs of ``ds`` as :class:`FlightLog` (empty for a file without logs); a
    noise-free log gets :data:`MIN_GNSS_SIGMA`."""
    from hgm.sim.demos import iter_flight_logs

    return [FlightLog(a.t, a.gnss, a.air, max(float(a.gnss_sigma), MIN_GNSS_SIGMA), a.airspeed)
            for a in iter_flight_logs(ds)]


def demos_tours(ds: xr.Dataset) -> list[tuple[np.ndarray, np.ndarray]]:
    """The route each log of :func:`demos_logs` flew, in the same order: (depot (2,),
    stops (K, 2)) from the file's depot, targets and route (what the operator planned)."""
    from hgm.sim.demos import iter_flight_logs

    depot, targets = ds["depot"].values, ds["targets"].values
    route, route_len = ds["route"].values, ds["route_len"].values
    return [(depot[a.mission].astype(float),
             targets[a.mission][route[a.mission, a.uav, : int(route_len[a.mission, a.uav])]]
             .astype(float)) for a in iter_flight_logs(ds)]


def fit_site_from_demos(ds: xr.Dataset, config: SiteFitConfig, workers: int = 1
                        ) -> SiteLevel | None:
    """The site level of ``ds``'s flight logs on the missions' area, or None when the file
    holds no logs; the per-leg overhead from the logs' flown legs of the file's routes
    (:func:`demos_tours`). ``workers`` processes run the wind smoother."""
    from hgm.sim.demos import has_flight_logs
    from hgm.site_level import fit_site_level, smooth_logs

    if not has_flight_logs(ds):
        return None
    area = demos_area(ds)
    logs, tours = demos_logs(ds), demos_tours(ds)
    if not logs:
        raise InputError("the demonstrations hold flight-log variables but no log with two "
                         "fixes or more: no site level to fit")
    if workers <= 1:
        return fit_site_level(logs, area, config, tours=tours)
    t0 = time.perf_counter()
    smoothed = smooth_logs(logs, config, workers=workers)
    site = fit_site_level(logs, area, config, smoothed=smoothed, tours=tours)
    if site.diagnostics is None:
        return site
    return replace(site, diagnostics=site.diagnostics._replace(
        smooth_seconds=time.perf_counter() - t0 - site.diagnostics.nuts_seconds))


def config_json(config: SiteFitConfig) -> str:
    """``config`` as JSON (the smoother's settings nested), for the model file's attrs."""
    return json.dumps(asdict(config))


def diagnostics_json(site: SiteLevel) -> str:
    """The fit's convergence figures (r_hat, bulk ESS, divergences, seconds) as JSON
    ("{}" for a site level without them)."""
    d: Any = site.diagnostics
    return json.dumps({} if d is None else {k: float(v) for k, v in d._asdict().items()})
