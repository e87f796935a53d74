"""The per-leg flight overhead of the site level: flown leg times against straight-leg predictions.

A straight-leg prediction (:mod:`hgm.site_grid`, the wind triangle along the segment
between two points) misses what a flight adds to each leg: the slow-down of the
potential field near each target, the turn onto the next leg under the heading-rate
limit, the path the field bends around other UAVs and obstacles, and the gusts. Fitted
from the flight logs alone (:mod:`hgm.flown_legs`), a Bayesian linear regression of the
flown leg time ``y`` on the predicted straight time ``T`` (the site level's predictive
mean), the heading change ``theta`` at the start of the leg and the leg's wind ratio
``r = |w| / v`` (the length-weighted mean of the site level's posterior mean wind along
the leg over the airspeed):

    y - T = a T + b + c h(theta) + d (r - rbar) + eps,   eps ~ N(0, sigma^2 w(T)),
    h(theta) = theta - sin(min(theta, pi/2))   (rad: the heading error integrated over a
                turn at the heading-rate limit, the speed along the new heading being
                v cos(error) and floored beyond pi/2),
    w(T) = ((T + t0) / (T_ref + t0))^2        (the noise sd grows with the leg's length;
                T_ref the mean training T, so sigma is the sd at a leg of mean length),

under the reference prior (flat on ``(a, b, c, d)`` with ``a > -1``, ``p(sigma^2) ~ 1/sigma^2``): the
posterior is normal-inverse-gamma in closed form (Gelman et al., BDA3 section 14.2:
``beta | sigma^2 ~ N(beta_wls, sigma^2 (X' W^-1 X)^-1)``, ``sigma^2 ~ IG((n - k) / 2,
RSS / 2)``), exact draws need no sampler, and the marginal likelihood (up to the flat
prior's constant, the same for every ``t0``: the coefficients mean the same) picks the
noise offset ``t0`` from :data:`NOISE_OFFSETS` (``inf``: a constant sd). (Zellner's
g-prior with g = n, tried first, shrinks the large, well-measured overhead toward zero
and inflated sigma by 4 % on simulated legs.) Measured on 30 GA-RF demonstrations in
the breezy site (1650 legs of mean 7.5 s, against straight legs through the true wind):
residual sd 0.44 s on legs under 8 s, 1.2 s on legs of 12-20 s; a BIC-style log score
with sd ~ T + 5 s beats a constant sd by about 280 and the turn term adds about 20;
summed over a flight, the residuals' variance is 1.03 (breezy) and 1.25 (valley) times
the sum of the legs' (lag-1 correlation 0.12-0.13). So sigma is then calibrated on whole
flights (``tour`` in :func:`fit_overhead`): the residuals of the posterior mean summed
per flight, ``R_f ~ N(0, sigma^2 W_f)`` with ``W_f`` the flight's summed ``w(T)``, give
``sigma^2 ~ IG(F / 2, sum_f R_f^2 / (2 W_f))`` over F flights; tour intervals are honest
whatever the legs' correlation, and the noise of the leg boundaries (which only moves
time between neighbouring legs) does not widen them.

The wind term (centred on the training legs' mean ratio ``rbar``, so ``b`` stays the
overhead of a leg at the mean wind, and legs all of one ratio leave it out): each leg's
slow-down at its target and its turn take longer the stronger the wind the controller
corrects for (the crab angle changes through the turn under the heading-rate limit). It
came from the valley's per-leg errors (legs in its channel flown longer than predicted, legs
outside shorter); ``experiments/bench_site_pipeline.py`` measures it against the
three-term form and other wind terms by cross-validation over the demonstrations'
missions (its "leg residual models" lines).

:meth:`LegOverhead.apply` maps predictive straight-leg samples (S, n) to flown-leg samples:
sample ``s`` takes posterior draw ``s`` (evenly spaced over the draws), its mean
``T (1 + a) + b + c h + d (r - rbar)`` and its own independent noise per leg. Without the turn
angle (a bare leg, :meth:`hgm.site_level.SiteLevel.leg_times`) ``h`` is the training
legs' mean ``h``, so the sum of leg times over a typical tour stays unbiased; a tour
(:meth:`~hgm.site_level.SiteLevel.tour_times`) knows its turns. The site level gives
every leg its wind ratio (:meth:`~hgm.site_level.SiteLevel.leg_wind`); without one
``r`` is the training legs' mean. A zero-length leg has no overhead; a leg time is
floored at 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hgm.errors import InputError

#: The regression's terms, in the order of :attr:`LegOverhead.coef`.
TERMS = ("scale", "constant", "turn", "wind")
#: Noise offsets t0 (s) the evidence chooses from (inf: constant noise sd).
NOISE_OFFSETS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, float("inf"))
#: Fewest legs a fit accepts (four coefficients and a noise scale).
MIN_LEGS = 10


def turn_term(theta: np.ndarray) -> np.ndarray:
    """h(theta) = theta - sin(min(theta, pi/2)) of heading changes ``theta`` (rad)."""
    th = np.abs(np.asarray(theta, dtype=np.float64))
    return th - np.sin(np.minimum(th, np.pi / 2))


def _noise_shape(straight: np.ndarray, t0: float, t_ref: float) -> np.ndarray:
    """sqrt(w(T)): the noise sd of legs of straight time ``T`` relative to sigma."""
    if np.isinf(t0):
        return np.ones_like(straight)
    return (straight + t0) / (t_ref + t0)


def _design(straight: np.ndarray, theta: np.ndarray, wind: np.ndarray) -> np.ndarray:
    return np.column_stack([straight, np.ones_like(straight), turn_term(theta), wind])


def _posterior(x: np.ndarray, r: np.ndarray, shape: np.ndarray
               ) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Log evidence (up to the flat prior's constant), posterior mean, scale matrix (times
    sigma^2) and the inverse-gamma rate of the regression of ``r`` on ``x`` with noise sd
    ``sigma * shape`` under the reference prior; all-zero columns get a zero coefficient."""
    from scipy.special import gammaln  # here, not at the top: the fit needs it, hgm plan does not

    n = len(r)
    on = np.any(x != 0, axis=0)
    k = int(on.sum())
    xw, rw = x[:, on] / shape[:, None], r / shape
    xtx = xw.T @ xw
    beta = np.linalg.solve(xtx, xw.T @ rw)
    rss = float(np.sum((rw - xw @ beta) ** 2))
    log_ev = (gammaln((n - k) / 2) - (n - k) / 2 * np.log(np.pi * rss)
              - 0.5 * np.linalg.slogdet(xtx)[1] - np.sum(np.log(shape)))
    mean, scale = np.zeros(x.shape[1]), np.zeros((x.shape[1], x.shape[1]))
    mean[on] = beta
    scale[np.ix_(on, on)] = np.linalg.inv(xtx)
    return float(log_ev), mean, scale, rss / 2


@dataclass(frozen=True)
class LegOverhead:
    """Posterior draws of the overhead regression (module docstring).

    coef: (D, 4) draws of (a, b, c, d) (:data:`TERMS`); noise_sd: (D,) draws of sigma (s);
    noise_offset: t0 (s, inf for a constant sd); t_ref: mean straight time of the training
    legs (s); mean_turn: their mean h(theta); n_legs: legs fitted; log_evidence: log
    marginal likelihood of the chosen t0; seed: of the per-leg noise in :meth:`apply`;
    n_tours: flights sigma was calibrated on (0: on the legs); mean_wind_ratio: the
    training legs' mean wind ratio ``rbar`` (the wind term is centred on it).
    """

    coef: np.ndarray
    noise_sd: np.ndarray
    noise_offset: float
    t_ref: float
    mean_turn: float
    n_legs: int
    log_evidence: float = 0.0
    seed: int = 0
    n_tours: int = 0
    mean_wind_ratio: float = 0.0

    def __post_init__(self) -> None:
        coef = np.asarray(self.coef, dtype=np.float64)
        sd = np.asarray(self.noise_sd, dtype=np.float64)
        if coef.ndim != 2 or coef.shape[1] != len(TERMS) or coef.shape[0] < 1:
            raise InputError(f"leg overhead: coef must be (draws, {len(TERMS)}), got {coef.shape}")
        if sd.shape != coef.shape[:1]:
            raise InputError(f"leg overhead: noise_sd must be ({coef.shape[0]},), got {sd.shape}")
        if not (np.all(np.isfinite(coef)) and np.all(np.isfinite(sd)) and np.all(sd >= 0)):
            raise InputError("leg overhead: coef and noise_sd must be finite, noise_sd >= 0")
        if np.any(coef[:, 0] <= -1):
            raise InputError("leg overhead: the scale term a must exceed -1 (a leg takes time)")
        if not (self.noise_offset > 0 and self.t_ref >= 0 and np.isfinite(self.t_ref)
                and np.isfinite(self.mean_turn) and self.mean_turn >= 0
                and np.isfinite(self.mean_wind_ratio) and self.mean_wind_ratio >= 0):
            raise InputError(f"leg overhead: bad noise_offset {self.noise_offset}, t_ref "
                             f"{self.t_ref}, mean_turn {self.mean_turn} or mean_wind_ratio "
                             f"{self.mean_wind_ratio}")
        for name in ("n_legs", "seed", "n_tours"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | np.integer) or val < 0:
                raise InputError(f"leg overhead: {name} must be an integer >= 0, got {val!r}")
        object.__setattr__(self, "coef", coef)
        object.__setattr__(self, "noise_sd", sd)

    @property
    def draws(self) -> int:
        return int(self.coef.shape[0])

    def apply(self, straight: np.ndarray, length: np.ndarray, theta: np.ndarray | None = None,
              eps: np.ndarray | None = None, wind: np.ndarray | None = None) -> np.ndarray:
        """(S, n) flown-leg samples of straight-leg samples ``straight`` (S, n) of legs of
        ``length`` (n,) m; ``theta`` (n,) the heading change at each leg's start (None: the
        training mean of h); ``wind`` (n,) each leg's wind ratio r (None: the training mean
        of r). Sample s takes draw ``round(s (D - 1) / (S - 1))``. ``eps``
        (S, n): the noise's standard-normal draws (None: seeded draws, one per sample and
        position in the call; zeros: no noise, the expected flown time of each draw)."""
        straight = np.asarray(straight, dtype=np.float64)
        n_s, n = straight.shape
        pick = np.linspace(0, self.draws - 1, n_s).round().astype(int)
        a, b, c, d = (self.coef[pick, i][:, None] for i in range(len(TERMS)))
        h = np.full(n, self.mean_turn) if theta is None else turn_term(theta)
        if h.shape != (n,):
            raise InputError(f"leg overhead: theta must be ({n},), got {h.shape}")
        r = np.full(n, self.mean_wind_ratio) if wind is None else np.asarray(wind, dtype=np.float64)
        if r.shape != (n,):
            raise InputError(f"leg overhead: wind must be ({n},), got {r.shape}")
        sd = self.noise_sd[pick][:, None] * _noise_shape(straight, self.noise_offset, self.t_ref)
        if eps is None:
            eps = np.random.default_rng([self.seed, 7]).standard_normal((n_s, n))
        elif np.shape(eps) != (n_s, n):
            raise InputError(f"leg overhead: eps must be ({n_s}, {n}), got {np.shape(eps)}")
        mean = straight * (1 + a) + b + c * h[None] + d * (r - self.mean_wind_ratio)[None]
        flown = np.maximum(mean + sd * eps, 0.0)
        return np.where(np.asarray(length)[None] > 0, flown, straight)


def fit_overhead(straight: np.ndarray, flown: np.ndarray, theta: np.ndarray,
                 tour: np.ndarray | None = None, draws: int = 1000, seed: int = 0,
                 offsets: tuple[float, ...] = NOISE_OFFSETS, *, wind: np.ndarray | None = None
                 ) -> LegOverhead:
    """The posterior of the overhead regression on legs of predicted straight time
    ``straight`` (n,), flown time ``flown`` (n,), starting heading change ``theta``
    (n,) and wind ratio ``wind`` (n,) (None: no wind term, ``d`` = 0): the noise offset
    of the largest evidence, then ``draws`` exact draws (a term no leg exercises, all
    its regressors 0, is 0 in every draw). With
    ``tour`` (n,), the flight of each leg, sigma is calibrated on whole flights (module
    docstring: the residuals summed per flight, ``sigma^2 ~ IG(F/2, sum_f R_f^2 / (2 W_f))``
    with ``W_f`` the flight's summed ``w(T)``), so tour intervals are honest whatever the
    legs' correlation and the boundary noise between them."""
    t, y, th = (np.asarray(v, dtype=np.float64).reshape(-1) for v in (straight, flown, theta))
    wr = np.zeros_like(t) if wind is None else np.asarray(wind, dtype=np.float64).reshape(-1)
    if not (t.shape == y.shape == th.shape == wr.shape):
        raise InputError(f"leg overhead: straight, flown, theta and wind must have one length, "
                         f"got {t.shape}, {y.shape}, {th.shape}, {wr.shape}")
    if t.size < MIN_LEGS:
        raise InputError(f"leg overhead: {t.size} legs, at least {MIN_LEGS} needed")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y)) and np.all(np.isfinite(th))
            and np.all(np.isfinite(wr)) and np.all(t > 0) and np.all(y >= 0) and np.all(wr >= 0)):
        raise InputError("leg overhead: straight times must be positive, flown times and wind "
                         "ratios >= 0, all finite")
    if int(draws) != draws or draws < 1:
        raise InputError(f"leg overhead: draws must be a positive integer, got {draws}")
    # centred on the legs' mean: b stays the overhead of a leg at the mean wind, and legs of
    # one wind ratio (a uniform field) leave the term out instead of duplicating b
    rbar = float(wr.mean())
    centred = wr - rbar if np.ptp(wr) > 1e-9 else np.zeros_like(wr)
    x, r, t_ref = _design(t, th, centred), y - t, float(t.mean())
    active = np.any(x != 0, axis=0)
    fits = [(_posterior(x, r, _noise_shape(t, t0, t_ref)), t0) for t0 in offsets]
    (log_ev, mean, scale, rate), t0 = max(fits, key=lambda f: f[0][0])
    rng = np.random.default_rng([seed, 5])
    shape_n, n_tours = (t.size - int(active.sum())) / 2, 0
    if tour is not None:
        ids = np.unique(np.asarray(tour).reshape(-1), return_inverse=True)[1]
        if ids.shape != t.shape:
            raise InputError(f"leg overhead: tour must be ({t.size},), got {np.shape(tour)}")
        n_tours = int(ids.max()) + 1
        if n_tours < 2:
            raise InputError("leg overhead: the noise calibrated on flights needs two flights or more")
        res = np.bincount(ids, r - x @ mean, n_tours)
        wsum = np.bincount(ids, _noise_shape(t, t0, t_ref) ** 2, n_tours)
        shape_n, rate = n_tours / 2, float(np.sum(res**2 / wsum)) / 2
    chol = np.linalg.cholesky(scale + 1e-12 * np.eye(len(TERMS)) * max(np.trace(scale), 1e-300))
    coef, var = _truncated_draws(mean, chol, shape_n, rate, int(draws), rng)
    coef[:, ~active] = 0.0  # a term the legs never exercise (no turns, no wind) stays out
    return LegOverhead(coef, np.sqrt(var), float(t0), t_ref, float(turn_term(th).mean()), int(t.size),
                       log_ev, int(seed), n_tours, rbar)


#: Rounds of redraws :func:`_truncated_draws` makes before it calls the logs unusable.
MAX_REDRAWS = 100


def _truncated_draws(mean: np.ndarray, chol: np.ndarray, shape_n: float, rate: float, n: int,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` exact draws of ``(coef, sigma^2)`` from the normal-inverse-gamma posterior
    truncated to ``a > -1`` (a leg takes time: the prior's support), by rejection: a draw
    with ``a <= -1`` (possible when few flights leave sigma's posterior heavy-tailed) is
    drawn again. A posterior with nearly all its mass below -1 (a draw still below after
    :data:`MAX_REDRAWS` rounds) is an InputError. The evidence that chose ``t0`` is the
    untruncated posterior's (it leaves out ``log P(a > -1 | data)``, which is 0 unless
    the truncation bites)."""
    coef = np.empty((n, len(TERMS)))
    var = np.empty(n)
    todo = np.arange(n)
    for _ in range(MAX_REDRAWS):
        v = rate / rng.standard_gamma(shape_n, size=todo.size)  # sigma^2 ~ IG(shape, rate)
        coef[todo] = mean + np.sqrt(v)[:, None] * (rng.standard_normal((todo.size, len(TERMS)))
                                                   @ chol.T)
        var[todo] = v
        todo = todo[coef[todo, 0] <= -1]
        if todo.size == 0:
            return coef, var
    raise InputError("leg overhead: the logs put the scale term a at or below -1 (a leg "
                     "taking no time) in nearly all posterior draws: too few or inconsistent "
                     "flights")
