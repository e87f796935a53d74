"""Seeded position sensing of the swarm: Gaussian noise, dropouts and latency.

A :class:`Sensor` is called once per control step with the true positions; it returns
the measurement that *arrives* at that step: the positions taken ``latency`` steps
earlier plus ``N(0, sigma^2 I)`` noise, with each UAV's row replaced by ``NaN`` with
probability ``dropout``. Until ``latency`` steps have passed nothing arrives (all NaN).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hgm.errors import InputError


@dataclass(frozen=True)
class SensorConfig:
    """``sigma``: position noise (m, per axis, > 0); ``dropout``: probability in [0, 1)
    that a UAV's measurement is lost; ``latency``: delay in control steps (>= 0)."""

    sigma: float = 2.0
    dropout: float = 0.0
    latency: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.sigma, int | float) and math.isfinite(self.sigma)
                and self.sigma > 0):
            raise InputError(f"sensor sigma must be a positive finite number, got {self.sigma!r}")
        if not (isinstance(self.dropout, int | float) and 0 <= self.dropout < 1):
            raise InputError(f"sensor dropout must be in [0, 1), got {self.dropout!r}")
        if not (isinstance(self.latency, int) and not isinstance(self.latency, bool)
                and 0 <= self.latency <= 100):
            raise InputError(f"sensor latency must be an integer in 0..100 steps, got "
                             f"{self.latency!r}")


class Measurement(NamedTuple):
    """Positions ``z`` (Q, 2) (NaN rows: dropouts) taken at time ``t_meas``."""

    z: np.ndarray
    t_meas: float


class Sensor:
    """Stateful seeded sensor (module docstring)."""

    def __init__(self, config: SensorConfig, seed: int | np.random.Generator = 0) -> None:
        self.config = config
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._queue: deque[Measurement] = deque()

    def measure(self, pos: np.ndarray, t: float) -> Measurement:
        """Measure true positions ``pos`` (Q, 2) at time ``t``; return what arrives now."""
        pos = np.asarray(pos, dtype=float)
        c = self.config
        z = pos + self._rng.normal(0.0, c.sigma, pos.shape)
        lost = self._rng.random(pos.shape[0]) < c.dropout
        z[lost] = np.nan
        self._queue.append(Measurement(z, float(t)))
        if len(self._queue) > c.latency:
            return self._queue.popleft()
        return Measurement(np.full_like(pos, np.nan), float(t))
