"""Flight logs of the demonstrations in a site: what a real UAV's log holds, not the truth.

A demonstration flown in a site (``hgm demos --site``) stores per UAV, from its take-off
sample to the sample before its landing sample (:func:`log_window`), on the recorded
grid every ``step`` samples (``step = 1 / (gnss_rate * record_dt)``, an integer):

- ``t`` (F,): fix times (s since the first take-off);
- ``gnss`` (F, 2): the flown position at ``t`` plus independent ``N(0, gnss_sigma^2)``
  noise per component (m);
- ``air`` (F, 2): the commanded air velocity averaged over each fix interval
  ``[t_j, t_{j+1}]`` (from :attr:`hgm.sim.motion.Flight.air_mean`; the last entry NaN, no
  interval follows it), so that ``pos(t_{j+1}) = pos(t_j) + (t_{j+1} - t_j) (air_j +
  mean wind over the interval)``;
- the wind-limited time (s) of the UAV (:attr:`hgm.sim.motion.Flight.wind_limited_s`).

The airspeed limit is the mission's ``v_max``. The true wind, the gusts and the hidden
obstacles never go into a log. :class:`DemoSite` is the site a run flies in: its path,
the SHA-256 of its bytes (so ``--resume`` refuses another site) and its content.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.sim.motion import Flight
from hgm.sim.site import Site, load_site

#: GNSS noise sd (m) and fix rate (Hz) of a log unless told otherwise.
DEFAULT_GNSS_SIGMA = 3.0
DEFAULT_GNSS_RATE = 1.0
#: Largest GNSS noise sd accepted (m): beyond it a log says nothing about the wind.
MAX_GNSS_SIGMA = 1000.0


@dataclass(frozen=True)
class DemoSite:
    """The site a demos run flies in: ``path`` (absolute, as given), ``sha256`` of the
    file's bytes, ``site`` its content (not compared: the hash stands for it)."""

    path: str
    sha256: str
    site: Site = field(compare=False, repr=False)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> DemoSite:
        """Read and hash the site file ``path`` (one-line InputError if unreadable)."""
        p = Path(path)
        site = load_site(p)  # refuses a missing or bad file first, in its own words
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
        return cls(os.path.abspath(p), digest, site)

    def to_json(self) -> dict[str, str]:
        """Provenance: the path and the content hash."""
        return {"path": self.path, "sha256": self.sha256}


def fix_step(record_dt: float, rate: float) -> int:
    """Recorded samples between GNSS fixes: ``1 / (rate * record_dt)``, which must be a
    whole number (the fix rate divides the recorded sample rate ``1 / record_dt``)."""
    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise InputError(f"GNSS rate must be a positive number of Hz, got {rate!r}")
    ratio = 1.0 / (rate * record_dt)
    step = round(ratio)
    if step < 1 or abs(ratio - step) > 1e-6 * ratio:
        raise InputError(f"GNSS rate {rate:g} Hz does not divide the recorded sample rate "
                         f"{1.0 / record_dt:g} Hz (give {1.0 / record_dt:g} Hz divided by a "
                         f"whole number)")
    return int(step)


def check_gnss_sigma(sigma: float) -> None:
    """A GNSS noise sd in [0, :data:`MAX_GNSS_SIGMA`] m, else InputError."""
    if not (isinstance(sigma, int | float) and math.isfinite(sigma)
            and 0 <= sigma <= MAX_GNSS_SIGMA):
        raise InputError(f"GNSS sigma must be from 0 to {MAX_GNSS_SIGMA:g} m, got {sigma!r}")


def log_window(flight: Flight, u: int, length: int) -> tuple[int, int]:
    """Recorded samples ``[first, last]`` of UAV ``u``'s log: from its take-off sample
    (the first with a leg) to the sample before its landing sample ``length - 1`` (the UAV
    touches down inside that last interval, so the wind moves it for only part of it: the
    interval would tell the smoother a wrong wind); ``(0, -1)`` if it never took off."""
    airborne = np.flatnonzero(flight.leg[u, :length] >= 0)
    if airborne.size == 0:
        return 0, -1
    return int(airborne[0]), length - 2


def landing_samples(flight: Flight) -> np.ndarray:
    """(Q,) recorded samples of each UAV up to and including its landing sample (the
    first at or after its landing time ``done``; all of them if it never landed): what a
    demonstration keeps of a flight and what :func:`flight_logs` is given."""
    out = np.empty(len(flight.done), dtype=int)
    for u, done in enumerate(flight.done):
        after = np.flatnonzero(flight.t >= done - 1e-9) if np.isfinite(done) else np.array([])
        out[u] = int(after[0]) + 1 if after.size else flight.t.size
    return out


def flight_logs(flight: Flight, lens: np.ndarray, step: int, sigma: float,
                rng: np.random.Generator) -> dict[str, Any]:
    """The logs of every UAV of ``flight`` (module docstring) as unpadded record
    arrays: ``log_t`` (Q, F), ``log_gnss`` and ``log_air`` (Q, F, 2), ``log_len`` (Q,),
    ``wind_limited_s`` (Q,); ``lens`` (Q,) recorded samples up to each landing sample.
    The noise is drawn UAV by UAV, fix by fix, from ``rng``."""
    if flight.air_mean is None or flight.wind_limited_s is None:
        raise InputError("a flight log needs a flight from hgm.sim.motion.fly (air velocities)")
    q = flight.pos.shape[0]
    rows = []
    for u in range(q):
        first, last = log_window(flight, u, int(lens[u]))
        k = np.arange(first, last + 1, step)
        # air_mean[k] is the mean over [k, k + 1]: the fix interval's mean is their mean
        air = np.full((k.size, 2), np.nan)
        if k.size > 1:
            means = flight.air_mean[u, first: k[-1]]
            air[:-1] = means.reshape(k.size - 1, step, 2).mean(axis=1)
        noise = rng.standard_normal((k.size, 2)) * sigma
        rows.append((flight.t[k], flight.pos[u, k] + noise, air))
    width = max(r[0].size for r in rows)
    t = np.full((q, width), np.nan)
    gnss = np.full((q, width, 2), np.nan)
    air = np.full((q, width, 2), np.nan)
    for u, (tu, gu, au) in enumerate(rows):
        t[u, : tu.size], gnss[u, : tu.size], air[u, : tu.size] = tu, gu, au
    return {"log_t": t, "log_gnss": gnss, "log_air": air,
            "log_len": np.array([r[0].size for r in rows]),
            "wind_limited_s": np.asarray(flight.wind_limited_s, dtype=float)}
