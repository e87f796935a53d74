"""A plain (extended) Kalman filter for the swarm, the comparison baseline of the
smoother (paper section 4 names an EKF).

The motion model is the shared linear-Gaussian one
(:func:`hgm.inference.estimation.estimator.transition`) and the sensor measures positions, so
the EKF's linearisation is exact and it reduces to the Kalman filter, vectorised over
UAVs (independent per UAV). A delayed measurement taken ``delta`` seconds before the
current time is treated as ``z = p - delta v + noise`` (back-extrapolation along the
current velocity, a standard delayed-measurement approximation) with the position
random walk over ``delta`` added to its noise.

With ``EstimatorConfig.wind_sigma > 0`` and a command, the command is the air velocity
flown and the prediction is the wind model the smoother uses
(:func:`hgm.inference.estimation.estimator.wind_transition`: ``x_k = F x_{k-1} +
G (u_k - u_{k-1}) + w``; the wind, ground minus air velocity, a latent random walk),
with ``u_{-1} = 0`` as there.
"""

from __future__ import annotations

import numpy as np

from hgm.errors import InputError
from hgm.inference.estimation.estimator import (
    Estimate,
    EstimatorConfig,
    check_update,
    prior_estimate,
    start_mean,
    transition,
    wind_transition,
)
from hgm.sim.mission import Mission


class KalmanFilter:
    """Vectorised Kalman filter; implements :class:`hgm.inference.estimation.estimator.Estimator`."""

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        self._est: Estimate | None = None

    def init(self, mission: Mission, pos0: np.ndarray, t0: float = 0.0,
             vel0: np.ndarray | None = None) -> Estimate:
        """Start at ``pos0`` with the configured prior."""
        self._q = mission.uavs
        self._est = prior_estimate(start_mean(mission, pos0, vel0), self.config, t0)
        self._u_prev = np.zeros((self._q, 2))
        return self._est

    def update(self, meas: np.ndarray, t: float, command: np.ndarray | None = None,
               meas_time: float | None = None) -> Estimate:
        """Predict to ``t`` (with the command if given; in the wind model the air
        velocity flown) and correct with ``meas``."""
        if self._est is None:
            raise InputError("filter.update called before init")
        z, u = check_update(meas, command, self._q)
        est = self._est
        dt = float(t) - est.t
        if not dt > 0:
            raise InputError(f"update time {t} must be after the previous one ({est.t})")
        wind = u is not None and self.config.wind_sigma > 0
        if wind:
            f, g, qc = wind_transition(dt, self.config)
        else:
            f, g, qc = transition(dt, self.config, commanded=u is not None)
        mean = est.mean @ f.T
        if u is not None:
            mean = mean + (u - self._u_prev if wind else u) @ g.T
            self._u_prev = u.copy()
        cov = f @ est.cov @ f.T + qc
        delta = 0.0 if meas_time is None else max(float(t) - float(meas_time), 0.0)
        h = np.hstack([np.eye(2), -delta * np.eye(2)])
        r = np.eye(2) * (self.config.sigma_meas**2 + self.config.sigma_w**2 * delta)
        ok = ~np.isnan(z[:, 0])
        if np.any(ok):
            m, p = mean[ok], cov[ok]
            innov = z[ok] - m @ h.T
            s = h @ p @ h.T + r
            gain = p @ h.T @ np.linalg.inv(s)
            mean[ok] = m + np.einsum("qij,qj->qi", gain, innov)
            ikh = np.eye(4) - gain @ h
            # Joseph form keeps the covariance symmetric positive definite.
            cov[ok] = ikh @ p @ np.swapaxes(ikh, -1, -2) + gain @ r @ np.swapaxes(gain, -1, -2)
        self._est = Estimate(mean, cov, float(t))
        return self._est

    @property
    def estimate(self) -> Estimate:
        """The last estimate."""
        if self._est is None:
            raise InputError("filter has no estimate before init")
        return self._est
