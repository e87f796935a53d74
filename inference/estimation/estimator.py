"""The shared state-estimator interface of the motion layer (paper section 4, Fig. 3).

Every UAV carries a state ``[x, y, vx, vy]``. An estimator is fed, once per control
step, noisy position measurements of the whole swarm (``NaN`` rows are dropouts) and,
when known, the velocity command that was applied since the previous step; it returns
an :class:`Estimate` (mean ``(Q, 4)`` and covariance ``(Q, 4, 4)``). Three
implementations share :class:`Estimator`: the GTSAM fixed-lag smoother
(:mod:`hgm.inference.estimation.smoother`), a Kalman filter (:mod:`hgm.inference.estimation.ekf`) and a
particle filter (:mod:`hgm.inference.estimation.particle_filter`).

The motion model (one model for all three, :func:`transition`):

- with a command ``u`` (the velocity applied over the interval ``dt``):
  ``v_k = u + e_u``, ``p_k = p_{k-1} + dt v_k + e_w`` with ``e_u ~ N(0, sigma_u^2 I)``,
  ``e_w ~ N(0, sigma_w^2 dt I)`` (actuation noise and wind);
- without one: constant velocity with white-noise acceleration of spectral density
  ``q = accel_sigma^2``, ``x_k = F x_{k-1} + w``, ``F = [[I, dt I], [0, I]]``,
  ``Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]``;
- in wind (``EstimatorConfig.wind_sigma > 0``, :func:`wind_transition`), ``u`` is the air
  velocity flown and the wind ``w = v - u`` (ground minus air velocity) is a latent
  random walk carried by the velocity state: ``v_k = v_{k-1} + (u_k - u_{k-1}) + e``,
  ``e ~ N(0, (wind_sigma^2 dt + sigma_u^2) I)``, ``p_k = p_{k-1} + dt v_k + e_w``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError
from hgm.sim.mission import Mission


class Estimate(NamedTuple):
    """State estimate of the swarm at time ``t``: ``mean`` (Q, 4) rows ``[x, y, vx, vy]``
    and ``cov`` (Q, 4, 4), one marginal covariance per UAV."""

    mean: np.ndarray
    cov: np.ndarray
    t: float

    @property
    def pos(self) -> np.ndarray:
        """Estimated positions (Q, 2)."""
        return self.mean[:, :2]

    @property
    def vel(self) -> np.ndarray:
        """Estimated velocities (Q, 2)."""
        return self.mean[:, 2:]


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise model shared by the estimators (SI units).

    ``sigma_meas``: position measurement noise (m, per axis). ``sigma_u``: actuation
    noise on a commanded velocity (m/s). ``sigma_w``: position random walk (wind),
    m per sqrt(s). ``accel_sigma``: white-noise acceleration (m/s^2 per sqrt(s)) used
    when no command is known. ``init_sigma_pos`` / ``init_sigma_vel``: prior on the
    first state. ``window``: smoother lag in control steps. ``wind_sigma``: random walk
    of the latent wind (m/s per sqrt(s)); 0 (default) is the still-air model.
    """

    sigma_meas: float = 2.0
    sigma_u: float = 0.2
    sigma_w: float = 0.3
    accel_sigma: float = 1.0
    init_sigma_pos: float = 5.0
    init_sigma_vel: float = 2.0
    window: int = 8
    wind_sigma: float = 0.0

    def __post_init__(self) -> None:
        check_fields(self, "estimator", "positive", ("sigma_meas", "sigma_u", "sigma_w",
                                                     "accel_sigma", "init_sigma_pos",
                                                     "init_sigma_vel"))
        if not (isinstance(self.wind_sigma, int | float) and math.isfinite(self.wind_sigma)
                and self.wind_sigma >= 0):
            raise InputError(f"estimator wind_sigma must be a finite number >= 0, got "
                             f"{self.wind_sigma!r}")
        if not (isinstance(self.window, int) and 1 <= self.window <= 1000):
            raise InputError(f"estimator window must be an integer in 1..1000, got {self.window!r}")

    def prior_sd(self) -> np.ndarray:
        """Prior standard deviations of the first state ``[x, y, vx, vy]`` (4,)."""
        return np.array([self.init_sigma_pos] * 2 + [self.init_sigma_vel] * 2)


class Estimator(Protocol):
    """What the planner and the closed loop need from a state estimator."""

    def init(self, mission: Mission, pos0: np.ndarray, t0: float = 0.0,
             vel0: np.ndarray | None = None) -> Estimate:
        """Start estimating ``mission.uavs`` UAVs at ``pos0`` (Q, 2) at time ``t0``."""
        ...

    def update(self, meas: np.ndarray, t: float, command: np.ndarray | None = None,
               meas_time: float | None = None) -> Estimate:
        """Advance to time ``t`` with measurements ``meas`` (Q, 2), NaN rows = dropouts.

        ``command``: velocity (Q, 2) applied since the previous update (None: unknown).
        ``meas_time``: when the measurements were taken (latency), default ``t``.
        """
        ...


def transition(dt: float, cfg: EstimatorConfig, commanded: bool) -> tuple[np.ndarray, np.ndarray,
                                                                           np.ndarray]:
    """Linear-Gaussian motion model over ``dt`` for one UAV (module docstring).

    Returns ``F`` (4, 4), ``G`` (4, 2) and ``Q`` (4, 4) with
    ``x_k = F x_{k-1} + G u + w``, ``w ~ N(0, Q)``; ``G`` is zero when not ``commanded``.
    """
    i2 = np.eye(2)
    z2 = np.zeros((2, 2))
    if commanded:
        f = np.block([[i2, z2], [z2, z2]])
        g = np.vstack([dt * i2, i2])
        su2 = cfg.sigma_u**2
        q = np.block([[(dt * dt * su2 + cfg.sigma_w**2 * dt) * i2, dt * su2 * i2],
                      [dt * su2 * i2, su2 * i2]])
    else:
        f = np.block([[i2, dt * i2], [z2, i2]])
        g = np.zeros((4, 2))
        qa = cfg.accel_sigma**2
        q = qa * np.block([[dt**3 / 3 * i2, dt**2 / 2 * i2], [dt**2 / 2 * i2, dt * i2]])
        # The position random walk keeps Q positive definite for any dt.
        q[:2, :2] += cfg.sigma_w**2 * dt * i2
    return f, g, q


def wind_transition(dt: float, cfg: EstimatorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The wind model over ``dt`` (module docstring): ``F`` (4, 4), ``G`` (4, 2), ``Q`` (4, 4)
    with ``x_k = F x_{k-1} + G (u_k - u_{k-1}) + w``, ``w ~ N(0, Q)``, ``u`` the air velocity."""
    i2 = np.eye(2)
    z2 = np.zeros((2, 2))
    f = np.block([[i2, dt * i2], [z2, i2]])
    g = np.vstack([dt * i2, i2])
    s2 = cfg.wind_sigma**2 * dt + cfg.sigma_u**2
    q = np.block([[(dt * dt * s2 + cfg.sigma_w**2 * dt) * i2, dt * s2 * i2],
                  [dt * s2 * i2, s2 * i2]])
    return f, g, q


def check_positions(x: np.ndarray, q: int, name: str, allow_nan: bool = False) -> np.ndarray:
    """``x`` as a float array (q, 2); InputError naming ``name`` otherwise."""
    a = np.asarray(x, dtype=float)
    if a.shape != (q, 2):
        raise InputError(f"{name} must have shape ({q}, 2), got {a.shape}")
    bad = ~np.isfinite(a)
    if allow_nan:
        bad &= ~np.isnan(a)
        half = np.isnan(a[:, 0]) != np.isnan(a[:, 1])
        if np.any(half):
            raise InputError(f"{name} row {int(np.flatnonzero(half)[0])} is half NaN")
    if np.any(bad):
        raise InputError(f"{name} holds a non-finite value")
    return a


def check_update(meas: np.ndarray, command: np.ndarray | None, q: int
                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """An estimator update's measurements (q, 2), NaN rows for dropouts, and optional
    command (q, 2), checked (:func:`check_positions`)."""
    z = check_positions(meas, q, "measurements", allow_nan=True)
    return z, None if command is None else check_positions(command, q, "command")


def check_start(mission: Mission, pos0: np.ndarray) -> np.ndarray:
    """Validate estimator start positions: shape, finite, inside the area, and not
    inside a static obstacle or a dynamic obstacle at the start."""
    p = check_positions(pos0, mission.uavs, "start positions")
    w, h = mission.area
    out = np.flatnonzero((p[:, 0] < 0) | (p[:, 0] > w) | (p[:, 1] < 0) | (p[:, 1] > h))
    if out.size:
        raise InputError(f"start position of UAV {int(out[0])} lies outside the area")
    circles = mission.obstacle_circles(0.0)
    if circles.shape[0]:
        d = np.linalg.norm(p[:, None, :] - circles[None, :, :2], axis=-1) - circles[None, :, 2]
        qi, ki = np.nonzero(d <= 0)
        if qi.size:
            raise InputError(f"start position of UAV {int(qi[0])} lies inside obstacle {int(ki[0])}")
    return p


def start_mean(mission: Mission, pos0: np.ndarray, vel0: np.ndarray | None = None) -> np.ndarray:
    """Validated first state (Q, 4): :func:`check_start` positions and the start velocities
    (zero when not given)."""
    p = check_start(mission, pos0)
    v = np.zeros_like(p) if vel0 is None else check_positions(vel0, mission.uavs, "start velocities")
    return np.hstack([p, v])


def prior_estimate(mean: np.ndarray, cfg: EstimatorConfig, t0: float = 0.0) -> Estimate:
    """The configured Gaussian prior (:meth:`EstimatorConfig.prior_sd`) around ``mean`` (Q, 4)."""
    cov = np.diag(cfg.prior_sd() ** 2)
    return Estimate(np.asarray(mean, float), np.broadcast_to(cov, (mean.shape[0], 4, 4)).copy(),
                    float(t0))


def cv_predict(est: Estimate, t: float, cfg: EstimatorConfig) -> Estimate:
    """Constant-velocity prediction of ``est`` to time ``t >= est.t`` (no command)."""
    dt = float(t - est.t)
    if dt < 0:
        raise InputError(f"cannot predict backwards in time ({t} < {est.t})")
    if dt == 0:
        return est
    f, _, q = transition(dt, cfg, commanded=False)
    mean = est.mean @ f.T
    cov = f @ est.cov @ f.T + q
    return Estimate(mean, cov, float(t))
