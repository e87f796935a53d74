"""A bootstrap particle filter for the swarm, the sampling baseline of the smoother.

Each UAV has its own ``n_particles`` states ``[x, y, vx, vy]``, propagated through the
shared motion model (:func:`hgm.inference.estimation.estimator.transition`, noise drawn from its
covariance), weighted by the Gaussian position likelihood and resampled
(systematic) when the effective sample size falls below half. Delayed measurements
are back-extrapolated along each particle's velocity, as in the Kalman filter.
Seeded; the estimate is the weighted mean and covariance.
"""

from __future__ import annotations

import numpy as np

from hgm.errors import InputError
from hgm.inference.estimation.estimator import (
    Estimate,
    EstimatorConfig,
    check_update,
    start_mean,
    transition,
)
from hgm.sim.mission import Mission


class ParticleFilter:
    """Bootstrap particle filter; implements :class:`hgm.inference.estimation.estimator.Estimator`."""

    def __init__(self, config: EstimatorConfig | None = None, n_particles: int = 500,
                 seed: int | np.random.Generator = 0) -> None:
        if not (isinstance(n_particles, int) and 10 <= n_particles <= 1_000_000):
            raise InputError(f"n_particles must be an integer in 10..1000000, got {n_particles!r}")
        self.config = config or EstimatorConfig()
        self.n_particles = n_particles
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._x: np.ndarray | None = None

    def init(self, mission: Mission, pos0: np.ndarray, t0: float = 0.0,
             vel0: np.ndarray | None = None) -> Estimate:
        """Draw the initial particles around ``pos0`` from the configured prior."""
        q = mission.uavs
        mean = start_mean(mission, pos0, vel0)
        self._q = q
        self._x = (mean[:, None, :]
                   + self._rng.normal(size=(q, self.n_particles, 4)) * self.config.prior_sd())
        self._w = np.full((q, self.n_particles), 1.0 / self.n_particles)
        self._t = float(t0)
        return self._estimate()

    def _estimate(self) -> Estimate:
        assert self._x is not None
        w = self._w[..., None]
        mean = np.sum(w * self._x, axis=1)
        d = self._x - mean[:, None, :]
        cov = np.einsum("qn,qni,qnj->qij", self._w, d, d)
        return Estimate(mean, cov, self._t)

    def update(self, meas: np.ndarray, t: float, command: np.ndarray | None = None,
               meas_time: float | None = None) -> Estimate:
        """Propagate to ``t``, weight by ``meas`` and resample where needed."""
        if self._x is None:
            raise InputError("filter.update called before init")
        z, u = check_update(meas, command, self._q)
        dt = float(t) - self._t
        if not dt > 0:
            raise InputError(f"update time {t} must be after the previous one ({self._t})")
        f, g, qc = transition(dt, self.config, commanded=u is not None)
        noise = self._rng.normal(size=self._x.shape) @ np.linalg.cholesky(qc).T
        x = self._x @ f.T + noise
        if u is not None:
            x = x + (u @ g.T)[:, None, :]
        self._x = x
        self._t = float(t)
        delta = 0.0 if meas_time is None else max(float(t) - float(meas_time), 0.0)
        var = self.config.sigma_meas**2 + self.config.sigma_w**2 * delta
        ok = np.flatnonzero(~np.isnan(z[:, 0]))
        if ok.size:
            pred = x[ok, :, :2] - delta * x[ok, :, 2:]
            r2 = np.sum((pred - z[ok, None, :]) ** 2, axis=-1)
            logw = np.log(self._w[ok]) - 0.5 * r2 / var
            logw -= logw.max(axis=1, keepdims=True)
            w = np.exp(logw)
            self._w[ok] = w / w.sum(axis=1, keepdims=True)
            ess = 1.0 / np.sum(self._w**2, axis=1)
            for q in np.flatnonzero(ess < 0.5 * self.n_particles):
                self._resample(int(q))
        return self._estimate()

    def _resample(self, q: int) -> None:
        assert self._x is not None
        n = self.n_particles
        positions = (self._rng.random() + np.arange(n)) / n
        cdf = np.cumsum(self._w[q])
        cdf[-1] = 1.0
        idx = np.searchsorted(cdf, positions)
        self._x[q] = self._x[q, idx]
        self._w[q] = 1.0 / n

    @property
    def estimate(self) -> Estimate:
        """The current weighted mean and covariance."""
        if self._x is None:
            raise InputError("filter has no estimate before init")
        return self._estimate()
