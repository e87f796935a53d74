"""Learning in flight: conjugate Gaussian updates of the site level from wind estimates.

A mission flies on one day; the day's wind is the learned field times a latent complex
multiplier ``m = s e^{i theta}`` (strength ``s``, rotation ``theta``, as
:func:`hgm.sim.site.wind_of_day` draws it) plus what the field does not explain in each
cell. With the learned mean field ``fbar(c)`` (C,) complex (the mean of the site level's
posterior draws), the day's cell wind is

    W(c) = m fbar(c) + r(c),     r(c) ~ N(0, tau_c^2) per component,

``tau_c^2 = Var_post f(c) + E[obs_sd^2]``: the posterior's spread of the cell plus the
model's pass-to-pass variance. A wind estimate ``y_j`` (2,) at ``p_j`` with variance
``sigma_j^2`` per component observes the bilinear blend of the cell winds around
``p_j`` (the site level's own interpolation, :meth:`hgm.site_grid.SiteGrid.bilinear`):

    y_j = sum_k w_jk (m fbar(c_k) + r(c_k)) + e_j,     e_j ~ N(0, sigma_j^2 I).

``m fbar = (a fx - b fy) + i (a fy + b fx)`` with ``m = a + ib`` is linear in ``(a, b)``,
so the unknowns ``x = (a, b, r(0)_x, r(0)_y, ..., r(C-1)_y)`` have a Gaussian prior and a
linear-Gaussian likelihood: the posterior is Gaussian, accumulated in information form
(``Lambda = Sigma_0^{-1} + H^T R^{-1} H``, ``eta = Sigma_0^{-1} mu_0 + H^T R^{-1} y``),
exact and order-free. The multiplier moves every cell's prediction, those never flown
through included; a cell's residual moves only where the data weigh it (cells with no
weight keep their prior exactly: their rows of ``Lambda`` are untouched).

The prior of ``m``: the moments of ``s e^{i theta}`` with ``log s ~ N(0, sd_s^2)`` and
``theta ~ N(0, sd_theta^2)`` (the site's daily variation, or a learned spread), divided
by its mean (the learned field already averages the days it was fitted on), matched by
a Gaussian; the spreads are the model's setting (:class:`DailyPrior`'s defaults or the
caller's), never the site's truth. Nothing here reads the truth; the estimates come from
the UAVs' logs (the GTSAM smoother on the GNSS fixes,
:mod:`hgm.inference.control.fix_wind`).

:meth:`OnlineSite.level` gives an :class:`OnlineSiteLevel`: a
:class:`~hgm.site_level.SiteLevel` whose predictive fields are draws of the day's cell
winds from this posterior, so the planner, ``leg_pricing`` and the letter rows use it
unchanged (the per-leg overhead is the model's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hgm.errors import InputError
from hgm.site_level import SiteLevel


@dataclass(frozen=True)
class DailyPrior:
    """The day-to-day variation of the wind: ``strength_sd`` (sd of log strength) and
    ``direction_sd_deg`` (sd of the rotation, degrees). The defaults (0.25, 20 degrees) are
    the model side's assumption of a day's spread, not read from any site."""

    strength_sd: float = 0.25
    direction_sd_deg: float = 20.0

    def __post_init__(self) -> None:
        for name in ("strength_sd", "direction_sd_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"daily prior {name!r} must be a positive number, got {v!r}")

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean (2,) and covariance (2, 2) of ``(a, b)``, ``m = a + ib = s e^{i theta} / E[m]``."""
        vs, vt = self.strength_sd ** 2, math.radians(self.direction_sd_deg) ** 2
        mean_a = math.exp(vs / 2 - vt / 2)
        ea2 = math.exp(2 * vs) * (1 + math.exp(-2 * vt)) / 2
        eb2 = math.exp(2 * vs) * (1 - math.exp(-2 * vt)) / 2
        cov = np.diag([ea2 - mean_a ** 2, eb2]) / mean_a ** 2
        return np.array([1.0, 0.0]), cov


def _residual_variance(site: SiteLevel) -> np.ndarray:
    """(C, 2) prior variance of each cell's residual: posterior spread + mean obs_sd^2."""
    flat = np.asarray(site.field, dtype=np.float64).reshape((-1,) + site.field.shape[2:])
    noise = float(np.mean(np.asarray(site.hyper["obs_sd"], dtype=np.float64) ** 2))
    return flat.var(axis=0) + noise


@dataclass(frozen=True, eq=False)
class OnlineSite:
    """The posterior over ``x = (a, b, residuals)`` of one day (module docstring), in
    information form: ``precision`` (D, D) and ``info`` (D,), ``D = 2 + 2C``; ``base`` the
    fitted site level it started from, ``fbar`` (C, 2) its mean field, ``prior_mean``,
    ``prior_cov`` (D,) and (D, D); ``n_obs`` the wind estimates absorbed."""

    base: SiteLevel
    fbar: np.ndarray
    prior_mean: np.ndarray
    prior_cov: np.ndarray
    precision: np.ndarray
    info: np.ndarray
    n_obs: int = 0
    _cache: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @staticmethod
    def start(base: SiteLevel, daily: DailyPrior | None = None) -> OnlineSite:
        """The prior of a day before any estimate: ``m`` from ``daily``, residuals at 0."""
        daily = daily or DailyPrior()
        c = base.grid.n_cells
        fbar = np.asarray(base.field, dtype=np.float64).reshape((-1, c, 2)).mean(0)
        m_mean, m_cov = daily.moments()
        mean = np.concatenate([m_mean, np.zeros(2 * c)])
        cov = np.zeros((2 + 2 * c, 2 + 2 * c))
        cov[:2, :2] = m_cov
        idx = np.arange(2, 2 + 2 * c)
        cov[idx, idx] = _residual_variance(base).reshape(-1)
        prec = np.linalg.inv(cov)
        return OnlineSite(base, fbar, mean, cov, prec, prec @ mean)

    @property
    def dim(self) -> int:
        return int(self.prior_mean.size)

    def design(self, points: np.ndarray) -> np.ndarray:
        """(2n, D) rows ``H`` of the estimates at ``points`` (n, 2): x then y per point."""
        cells, w = self.base.grid.bilinear(np.asarray(points, dtype=np.float64))
        f = np.einsum("nk,nkd->nd", w, self.fbar[cells])  # (n, 2) blended mean field
        n = len(f)
        h = np.zeros((n, 2, self.dim))
        h[:, 0, 0], h[:, 0, 1] = f[:, 0], -f[:, 1]
        h[:, 1, 0], h[:, 1, 1] = f[:, 1], f[:, 0]
        rows = np.repeat(np.arange(n), 4)
        np.add.at(h[:, 0], (rows, 2 + 2 * cells.ravel()), w.ravel())
        np.add.at(h[:, 1], (rows, 3 + 2 * cells.ravel()), w.ravel())
        return h.reshape(2 * n, self.dim)

    def update(self, points: np.ndarray, winds: np.ndarray, variances: np.ndarray) -> OnlineSite:
        """The posterior after wind estimates ``winds`` (n, 2) m/s at ``points`` (n, 2) m,
        each with variance ``variances`` (n,) (m/s)^2 per component (conjugate, exact)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        y = np.asarray(winds, dtype=np.float64).reshape(-1, 2)
        v = np.broadcast_to(np.asarray(variances, dtype=np.float64), (len(p),))
        if len(y) != len(p):
            raise InputError(f"online site update: {len(p)} points but {len(y)} wind estimates")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
            raise InputError("online site update: points, winds and variances must be finite")
        if np.any(v <= 0):
            raise InputError("online site update: estimate variances must be positive")
        if len(p) == 0:
            return self
        h = self.design(p)
        r_inv = np.repeat(1.0 / v, 2)
        hw = h * r_inv[:, None]
        return OnlineSite(self.base, self.fbar, self.prior_mean, self.prior_cov,
                          self.precision + h.T @ hw, self.info + hw.T @ y.reshape(-1),
                          self.n_obs + len(p))

    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        if "mean" not in self._cache:
            if self.n_obs == 0:  # exactly the prior (no round trip through the inverse)
                self._cache["mean"], self._cache["cov"] = self.prior_mean, self.prior_cov
            else:
                cho = np.linalg.cholesky(self.precision)
                eye = np.eye(self.dim)
                lo = np.linalg.solve(cho, eye)
                cov = lo.T @ lo
                self._cache["cov"] = 0.5 * (cov + cov.T)
                self._cache["mean"] = self._cache["cov"] @ self.info
        return self._cache["mean"], self._cache["cov"]

    @property
    def mean(self) -> np.ndarray:
        """(D,) posterior mean."""
        return self._moments()[0]

    @property
    def cov(self) -> np.ndarray:
        """(D, D) posterior covariance."""
        return self._moments()[1]

    def multiplier(self) -> tuple[complex, np.ndarray]:
        """Posterior mean of ``m`` (complex) and covariance (2, 2) of ``(a, b)``."""
        return complex(self.mean[0], self.mean[1]), self.cov[:2, :2]

    def residuals(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (C, 2) and variance (C, 2) of every cell's residual."""
        c = self.base.grid.n_cells
        return self.mean[2:].reshape(c, 2), np.diag(self.cov)[2:].reshape(c, 2)

    def cell_winds(self) -> np.ndarray:
        """(C, 2) posterior mean of the day's cell winds ``m fbar + r``."""
        return day_winds(self.mean, self.fbar)

    def level(self) -> OnlineSiteLevel:
        """The site level of the day as the planner reads it (module docstring)."""
        mean, cov = self._moments()
        chol = np.linalg.cholesky(cov + 1e-12 * np.eye(self.dim))
        return OnlineSiteLevel(self.base.grid, self.base.airspeed, self.base.field, self.base.hyper,
                               "online", self.base.predictive, self.base.seed, self.base.diagnostics,
                               self.base.overhead, self.fbar, mean, chol)


@dataclass(frozen=True)
class OnlineSiteLevel(SiteLevel):
    """A :class:`~hgm.site_level.SiteLevel` whose predictive fields are draws of the day's
    cell winds ``m fbar + r`` from the online posterior (mean ``post_mean`` (D,), lower
    Cholesky factor ``post_chol`` (D, D) of its covariance); everything else (leg times,
    tour times, letter rows, the overhead) is the site level's own."""

    fbar: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    post_mean: np.ndarray = field(default_factory=lambda: np.zeros(0))
    post_chol: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def __post_init__(self) -> None:
        super().__post_init__()
        d = 2 + 2 * self.grid.n_cells
        if self.fbar.shape != (self.grid.n_cells, 2) or self.post_mean.shape != (d,) \
                or self.post_chol.shape != (d, d):
            raise InputError(f"online site level: need fbar ({self.grid.n_cells}, 2), post_mean "
                             f"({d},), post_chol ({d}, {d}); got {self.fbar.shape}, "
                             f"{self.post_mean.shape}, {self.post_chol.shape}")

    def mean_field(self) -> np.ndarray:
        """(C, 2) posterior mean of the day's cell winds ``m fbar + r`` (the overhead's wind
        ratios are taken in it)."""
        return day_winds(self.post_mean, self.fbar)

    def predictive_fields(self) -> np.ndarray:
        """(S, C, 2) draws of the day's cell winds from the online posterior (seeded)."""
        rng = np.random.default_rng([self.seed, 23])
        x = self.post_mean + rng.standard_normal((self.predictive, self.post_mean.size)) \
            @ self.post_chol.T
        return day_winds(x, self.fbar)


def day_winds(x: np.ndarray, fbar: np.ndarray) -> np.ndarray:
    """(..., C, 2) cell winds ``m fbar + r`` of online states ``x`` (..., 2 + 2 C): the
    multiplier ``m = a + i b`` (complex) turning the mean field ``fbar`` (C, 2), plus the
    cells' residuals ``r``."""
    a, b = x[..., :1], x[..., 1:2]
    mf = np.stack([a * fbar[:, 0] - b * fbar[:, 1], a * fbar[:, 1] + b * fbar[:, 0]], -1)
    return mf + x[..., 2:].reshape(x.shape[:-1] + (-1, 2))
