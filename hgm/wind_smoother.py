"""Wind from one flight log by a GTSAM factor graph (issue 10, item 4).

Variables: a position ``x_t`` (Point2) per GNSS fix and a wind ``w_t`` (Point2) per
interval between fixes. Factors:

- GNSS: ``PriorFactorPoint2(x_t, z_t, sigma_gnss)``;
- wind as a slowly varying latent: ``BetweenFactorPoint2(w_t, w_{t+1}, 0, q sqrt(dt))``,
  a random walk with ``q = wind_walk_sd`` m/s per sqrt(s), and a weak prior on ``w_0``;
- motion (the wind triangle integrated over an interval):
  ``x_{t+1} - x_t - dt w_t = dt a_t`` with ``a_t`` the mean commanded air velocity,
  a C++ ``gtsam.JacobianFactor`` on the three keys (noise ``motion_sd`` m per interval
  for gusts and tracking errors).

Every factor is linear in Point2 (a vector space), so the nonlinear factors are
linearised once at zero (exact) and the Gaussian factor graph is solved directly: the
answer of one Gauss-Newton step, which is the exact optimum. Marginal covariances of
the winds come from ``gtsam.Marginals`` on the same graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.flight_log import FlightLog

if TYPE_CHECKING:  # gtsam is imported where a log is smoothed (loading a model needs none)
    import gtsam


@dataclass(frozen=True)
class SmootherConfig:
    """Noise parameters of the wind smoother.

    wind_walk_sd: random-walk sd of the wind, m/s per sqrt(s).
    motion_sd: sd of the unmodelled displacement per interval (gusts, tracking), m.
    first_wind_sd: sd of the weak zero-mean prior on the first wind, m/s.
    """

    wind_walk_sd: float = 0.2
    motion_sd: float = 0.5
    first_wind_sd: float = 20.0

    def __post_init__(self) -> None:
        for name in ("wind_walk_sd", "motion_sd", "first_wind_sd"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise InputError(f"smoother config: {name} must be positive and finite, got {val}")


class SmoothedWind(NamedTuple):
    """The smoother's answer for one log (T fixes, T-1 intervals).

    position: (T, 2) smoothed positions, m.
    midpoint: (T-1, 2) smoothed interval midpoints, m.
    t_mid: (T-1,) interval mid times, s.
    wind: (T-1, 2) smoothed wind per interval, m/s.
    wind_cov: (T-1, 2, 2) marginal covariance of each wind, (m/s)^2.
    ground_velocity: (T-1, 2) smoothed displacement / dt per interval, m/s.
    """

    position: np.ndarray
    midpoint: np.ndarray
    t_mid: np.ndarray
    wind: np.ndarray
    wind_cov: np.ndarray
    ground_velocity: np.ndarray


def _x(i: int) -> int:
    import gtsam

    return gtsam.symbol("x", i)


def _w(i: int) -> int:
    import gtsam

    return gtsam.symbol("w", i)


def build_graph(log: FlightLog, config: SmootherConfig) -> gtsam.GaussianFactorGraph:
    """The linear-Gaussian factor graph of ``log`` (see the module docstring)."""
    import gtsam

    n = log.n_fixes
    dt = log.dt
    graph = gtsam.NonlinearFactorGraph()
    zero = gtsam.Values()
    gnss_noise = gtsam.noiseModel.Isotropic.Sigma(2, log.gnss_sigma)
    for i in range(n):
        graph.add(gtsam.PriorFactorPoint2(_x(i), log.gnss[i], gnss_noise))
        zero.insert(_x(i), np.zeros(2))
    for i in range(n - 1):
        zero.insert(_w(i), np.zeros(2))
    graph.add(gtsam.PriorFactorPoint2(_w(0), np.zeros(2),
                                      gtsam.noiseModel.Isotropic.Sigma(2, config.first_wind_sd)))
    # the walk between interval i and i+1 spans the time between their midpoints
    walk_sd = config.wind_walk_sd * np.sqrt(0.5 * (dt[:-1] + dt[1:]))
    for i in range(n - 2):
        graph.add(gtsam.BetweenFactorPoint2(_w(i), _w(i + 1), np.zeros(2),
                                            gtsam.noiseModel.Isotropic.Sigma(2, float(walk_sd[i]))))
    lin = graph.linearize(zero)  # exact: every factor is linear in Point2
    eye = np.eye(2)
    rhs = dt[:, None] * log.air_velocity
    motion_noise = gtsam.noiseModel.Diagonal.Sigmas(np.full(2, config.motion_sd))
    for i in range(n - 1):
        lin.add(gtsam.JacobianFactor(_x(i), -eye, _x(i + 1), eye, _w(i), -dt[i] * eye,
                                     rhs[i], motion_noise))
    return lin


def smooth_wind(log: FlightLog, config: SmootherConfig | None = None,
                covariances: bool = True) -> SmoothedWind:
    """Smoothed positions and winds of one flight log, with the winds' 2x2 marginals.

    With ``covariances=False`` the marginals are skipped (``wind_cov`` is NaN).
    """
    import gtsam

    config = config or SmootherConfig()
    n = log.n_fixes
    graph = build_graph(log, config)
    sol = graph.optimize()
    pos = np.array([sol.at(_x(i)) for i in range(n)])
    wind = np.array([sol.at(_w(i)) for i in range(n - 1)])
    cov = np.full((n - 1, 2, 2), np.nan)
    if covariances:
        marg = gtsam.Marginals(graph, sol)
        for i in range(n - 1):
            cov[i] = marg.marginalCovariance(_w(i))
    dt = log.dt
    return SmoothedWind(position=pos, midpoint=0.5 * (pos[:-1] + pos[1:]),
                        t_mid=0.5 * (log.t[:-1] + log.t[1:]), wind=wind, wind_cov=cov,
                        ground_velocity=np.diff(pos, axis=0) / dt[:, None])


def dense_problem(log: FlightLog, config: SmootherConfig) -> tuple[np.ndarray, np.ndarray]:
    """The same linear least-squares problem as whitened dense ``(A, b)`` in numpy.

    Unknowns are ordered ``[x_0 .. x_{T-1}, w_0 .. w_{T-2}]`` (each 2-D); the solution of
    ``min |A z - b|^2`` is the smoother's mean and ``(A^T A)^-1`` its covariance. For tests.
    """
    n = log.n_fixes
    nv = 2 * n + 2 * (n - 1)
    rows_a, rows_b = [], []
    dt = log.dt

    def block(pairs: list[tuple[int, np.ndarray]], b: np.ndarray, sd: float) -> None:
        a = np.zeros((2, nv))
        for col, mat in pairs:
            a[:, col:col + 2] += mat
        rows_a.append(a / sd)
        rows_b.append(b / sd)

    eye = np.eye(2)
    wcol = 2 * n
    for i in range(n):
        block([(2 * i, eye)], log.gnss[i], log.gnss_sigma)
    block([(wcol, eye)], np.zeros(2), config.first_wind_sd)
    for i in range(n - 2):
        sd = config.wind_walk_sd * np.sqrt(0.5 * (dt[i] + dt[i + 1]))
        block([(wcol + 2 * (i + 1), eye), (wcol + 2 * i, -eye)], np.zeros(2), sd)
    for i in range(n - 1):
        block([(2 * (i + 1), eye), (2 * i, -eye), (wcol + 2 * i, -dt[i] * eye)],
              dt[i] * log.air_velocity[i], config.motion_sd)
    return np.vstack(rows_a), np.concatenate(rows_b)
