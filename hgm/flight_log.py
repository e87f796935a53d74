"""One UAV's flight log: what a real autopilot log holds, and nothing of the site's truth.

A log is the time-stamped noisy GNSS fixes and the commanded air velocity between them.
The wind is not in it: :mod:`hgm.wind_smoother` estimates it from the log (the drift of
the ground track from the commanded air velocity, ``x[t+1] = x[t] + (a[t] + w[t]) dt``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgm.errors import InputError


@dataclass(frozen=True)
class FlightLog:
    """One UAV's flight.

    t: (T,) fix times in s, strictly increasing, T >= 2.
    gnss: (T, 2) noisy position fixes in m.
    air_velocity: (T-1, 2) mean commanded air velocity over each interval between fixes, m/s.
    gnss_sigma: standard deviation of a fix per axis, m (> 0).
    airspeed: the commanded airspeed limit ``v_max``, m/s (> 0).
    """

    t: np.ndarray
    gnss: np.ndarray
    air_velocity: np.ndarray
    gnss_sigma: float
    airspeed: float

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        gnss = np.asarray(self.gnss, dtype=np.float64)
        air = np.asarray(self.air_velocity, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] < 2:
            raise InputError(f"flight log: t must be 1-D with at least 2 fixes, got shape {t.shape}")
        n = t.shape[0]
        if gnss.shape != (n, 2):
            raise InputError(f"flight log: gnss must have shape ({n}, 2), got {gnss.shape}")
        if air.shape != (n - 1, 2):
            raise InputError(f"flight log: air_velocity must have shape ({n - 1}, 2), got {air.shape}")
        for name, arr in (("t", t), ("gnss", gnss), ("air_velocity", air)):
            if not np.all(np.isfinite(arr)):
                raise InputError(f"flight log: {name} holds non-finite values")
        if np.any(np.diff(t) <= 0):
            raise InputError("flight log: fix times t must be strictly increasing")
        for name, val in (("gnss_sigma", self.gnss_sigma), ("airspeed", self.airspeed)):
            if not (np.isfinite(val) and val > 0):
                raise InputError(f"flight log: {name} must be positive and finite, got {val}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "gnss", gnss)
        object.__setattr__(self, "air_velocity", air)
        object.__setattr__(self, "gnss_sigma", float(self.gnss_sigma))
        object.__setattr__(self, "airspeed", float(self.airspeed))

    @property
    def n_fixes(self) -> int:
        """Number of GNSS fixes T."""
        return int(self.t.shape[0])

    @property
    def dt(self) -> np.ndarray:
        """(T-1,) interval lengths in s."""
        return np.diff(self.t)
