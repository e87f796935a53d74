"""Wind from what a UAV's log holds so far: the GTSAM smoother on a sliding window.

The learner in flight (:mod:`hgm.inference.control.online_flight`) may read only the
log: noisy GNSS fixes and commanded air velocities. :class:`FixWind` keeps each UAV's
airborne samples and, at every call, runs the site fit's own wind smoother
(:func:`hgm.wind_smoother.smooth_wind`: GNSS priors, the wind triangle
``x_{t+1} - x_t - dt w_t = dt a_t`` and a random-walk wind) on the last ``window_s``
seconds of fixes. The winds of the intervals that ended at least ``lag_s`` before the
last fix (smoothed on both sides, not the filter's edge) and were not handed out before
are returned once each, at the smoothed interval midpoints, with the smoother's marginal
variance (the mean of the 2x2 marginal's diagonal, (m/s)^2) and the smoothed ground
velocity (the track the letters are read along). Intervals less than ``lag_s`` before a
landing are never handed out (at most ``lag_s`` of a flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.flight_log import FlightLog
from hgm.wind_smoother import SmootherConfig, smooth_wind


@dataclass(frozen=True)
class FixWindConfig:
    """``window_s`` (s) of fixes smoothed per call, ``lag_s`` (s) an interval must lie
    before the last fix to be handed out, the smoother's ``smoother`` settings."""

    window_s: float = 60.0
    lag_s: float = 5.0
    smoother: SmootherConfig = SmootherConfig()

    def __post_init__(self) -> None:
        for name in ("window_s", "lag_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InputError(f"fix wind {name!r} must be a non-negative number, got {v!r}")
        if self.window_s <= self.lag_s:
            raise InputError(f"fix wind window_s ({self.window_s}) must exceed lag_s ({self.lag_s})")


class WindSamples(NamedTuple):
    """Winds handed out for one UAV: interval start times ``t`` (n,), midpoints ``points``
    (n, 2), ``wind`` (n, 2), marginal ``variance`` (n,), ``track`` (n, 2) ground velocity."""

    t: np.ndarray
    points: np.ndarray
    wind: np.ndarray
    variance: np.ndarray
    track: np.ndarray


def _empty() -> WindSamples:
    return WindSamples(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0),
                       np.zeros((0, 2)))


class FixWind:
    """Per-UAV windowed smoothing of the fixes (module docstring)."""

    def __init__(self, q: int, gnss_sigma: float, airspeed: float,
                 config: FixWindConfig | None = None) -> None:
        if not (math.isfinite(gnss_sigma) and gnss_sigma > 0):
            raise InputError(f"fix wind needs a positive GNSS sigma, got {gnss_sigma!r}")
        self.config = config or FixWindConfig()
        self.gnss_sigma, self.airspeed = float(gnss_sigma), float(airspeed)
        self.t: list[list[float]] = [[] for _ in range(q)]
        self.fix: list[list[np.ndarray]] = [[] for _ in range(q)]
        self.air: list[list[np.ndarray]] = [[] for _ in range(q)]  # mean air up to the sample
        self.done = np.full(q, -np.inf)  # start time of the last interval handed out

    def add(self, u: int, t: np.ndarray, gnss: np.ndarray, air_mean: np.ndarray) -> WindSamples:
        """Absorb UAV ``u``'s new airborne samples (times, fixes, mean air velocity over the
        interval ending at each) and return the winds now due (module docstring)."""
        self.t[u].extend(float(x) for x in t)
        self.fix[u].extend(np.asarray(gnss, dtype=np.float64))
        self.air[u].extend(np.asarray(air_mean, dtype=np.float64))
        ts = np.asarray(self.t[u])
        keep = ts >= ts[-1] - self.config.window_s if ts.size else np.zeros(0, bool)
        first = int(np.argmax(keep)) if ts.size else 0
        for lst in (self.t[u], self.fix[u], self.air[u]):
            del lst[:first]
        ts = np.asarray(self.t[u])
        if ts.size < 3:
            return _empty()
        log = FlightLog(ts, np.asarray(self.fix[u]), np.asarray(self.air[u])[1:],
                        self.gnss_sigma, self.airspeed)
        sm = smooth_wind(log, self.config.smoother)
        start, end = ts[:-1], ts[1:]
        due = (end <= ts[-1] - self.config.lag_s + 1e-9) & (start > self.done[u] + 1e-9)
        if not due.any():
            return _empty()
        self.done[u] = float(start[due].max())
        var = 0.5 * (sm.wind_cov[due, 0, 0] + sm.wind_cov[due, 1, 1])
        return WindSamples(start[due], sm.midpoint[due], sm.wind[due], var,
                           sm.ground_velocity[due])
