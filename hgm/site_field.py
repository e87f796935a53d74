"""The latent wind field of the site level: cell aggregates of smoothed winds, the
NumPyro model (an HSGP spatial prior) and its NUTS fit.

Model (per wind component k in {x, y}, cells c with centres s_c scaled to [-1, 1]^2):

    field_variance ~ HalfNormal(20);  lengthscale ~ LogNormal(log 0.5, 0.5)
    obs_sd ~ HalfNormal(2);  cell_sd ~ HalfNormal(1)
    theta_jk ~ N(0, 1)                         (non-centred weights, j = 0..m^2)
    r_ck ~ N(0, cell_sd^2)                     (a cell's own deviation from the smooth field)
    f_ck = 10 theta_0k + sum_j phi_j(s_c) sqrt(S(lambda_j; field_variance, lengthscale)) theta_jk
           + r_ck

i.e. a prevailing mean wind ``10 theta_0`` (prior N(0, 10^2)) plus the squared-exponential
HSGP of Riutort-Mayol et al. (2023, eq. 8) and a per-cell deviation ``r`` (what the
smooth low-rank field misses: local structure, smoother bias shared by a cell's passes);
``obs_sd`` is the pass-to-pass variation inside a cell (gusts, day-to-day change, the
field's variation inside a cell). The data are passes: a flight's
smoothed winds inside one cell averaged into one pass value y_p of variance v_p (the mean
marginal variance of its winds: conservative, as a pass's winds are correlated). Per cell
with n passes, mean ybar, scatter SS (summed over both components) and mean pass
variance v, taking a cell's pass variances equal to v:

    ybar_k ~ N(f_ck, (v + obs_sd^2) / n),   SS ~ (v + obs_sd^2) chi^2_{2(n-1)}

(the exact likelihood of the passes for equal variances, O(cells) whatever the number of
flights). Given the three hyperparameters the model is linear-Gaussian in theta, so NUTS
samples the hyperparameters on the marginal likelihood (theta integrated out in closed
form: ybar_k ~ N(0, A A^T + diag(cell_sd^2 + (v + obs_sd^2) / n)) over the observed cells, A the
scaled design, evaluated by Woodbury on the small J x J matrix) and each draw's field is
then drawn exactly from its Gaussian conditional (theta, then r given theta).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hgm.site_grid import SiteGrid
from hgm.wind_smoother import SmoothedWind

#: Names of the hyperparameters NUTS samples.
HYPER_NAMES = ("field_variance", "lengthscale", "obs_sd", "cell_sd")
#: Prior sd of each component of the prevailing mean wind, m/s.
MEAN_WIND_SD = 10.0
#: HSGP boundary factor: the box [-BOUNDARY, BOUNDARY]^2 holds the scaled area [-1, 1]^2.
BOUNDARY = 1.6


class CellData(NamedTuple):
    """Per-cell aggregates of passes (C cells)."""

    n: np.ndarray  # (C,) number of passes
    mean: np.ndarray  # (C, 2) mean pass wind, m/s (0 where n = 0)
    scatter: np.ndarray  # (C,) sum over passes and components of squared deviations, (m/s)^2
    variance: np.ndarray  # (C,) mean pass variance per component, (m/s)^2 (1 where n = 0)


def aggregate(grid: SiteGrid, smoothed: Sequence[SmoothedWind]) -> CellData:
    """Passes (flight x cell) from the smoothed logs, aggregated per cell."""
    c_all = grid.n_cells
    keys, winds, vars_ = [], [], []
    for f, sw in enumerate(smoothed):
        cells = grid.cell_of(sw.midpoint)
        keys.append(f * c_all + cells)
        winds.append(sw.wind)
        vars_.append(0.5 * (sw.wind_cov[:, 0, 0] + sw.wind_cov[:, 1, 1]))
    if not keys:
        z = np.zeros(c_all)
        return CellData(z.astype(int), np.zeros((c_all, 2)), z, np.ones(c_all))
    key = np.concatenate(keys)
    pk, inv = np.unique(key, return_inverse=True)
    cnt = np.bincount(inv).astype(float)
    wind = np.concatenate(winds)
    pw = np.column_stack([np.bincount(inv, wind[:, k]) for k in range(2)]) / cnt[:, None]
    pv = np.bincount(inv, np.concatenate(vars_)) / cnt
    cell = pk % c_all
    n = np.bincount(cell, minlength=c_all)
    safe = np.maximum(n, 1)
    mean = np.column_stack([np.bincount(cell, pw[:, k], minlength=c_all) for k in range(2)]) / safe[:, None]
    dev = pw - mean[cell]
    scatter = np.bincount(cell, np.sum(dev**2, axis=1), minlength=c_all)
    variance = np.where(n > 0, np.bincount(cell, pv, minlength=c_all) / safe, 1.0)
    return CellData(n, mean, scatter, variance)


def basis(grid: SiteGrid, m: int) -> np.ndarray:
    """(C, m^2) HSGP eigenfunctions at the scaled cell centres."""
    from numpyro.contrib.hsgp.laplacian import eigenfunctions

    s = grid.centres() / np.array(grid.area) * 2.0 - 1.0
    return np.asarray(eigenfunctions(x=s, ell=BOUNDARY, m=m))


def _design(phi, var, length, m: int):  # noqa: ANN001, ANN202
    """Scaled design ``[MEAN_WIND_SD, phi_j sqrt(S_j)]``: field = design @ theta, theta ~ N(0, I)."""
    import jax.numpy as jnp
    from numpyro.contrib.hsgp.spectral_densities import diag_spectral_density_squared_exponential

    spd = jnp.sqrt(diag_spectral_density_squared_exponential(alpha=var, length=length, ell=BOUNDARY,
                                                             m=m, dim=2))
    ones = jnp.full(phi.shape[:-1] + (1,), MEAN_WIND_SD)
    return jnp.concatenate([ones, phi * spd], axis=-1)


def _make_logdet_quad():  # noqa: ANN202
    """``(log det P, sum_k r_k^T P^-1 r_k)`` for SPD ``P`` with a closed-form VJP.

    JAX's Cholesky gradient is slow on the CPU (ms for a 37 x 37 matrix); the forward
    factorisation is fast, so the VJP is written out: d log det P = tr(P^-1 dP),
    d(r^T P^-1 r) = 2 (P^-1 r)^T dr - (P^-1 r)^T dP (P^-1 r).
    """
    import jax
    import jax.numpy as jnp
    from jax.scipy.linalg import cho_solve

    def _forward(p, r):  # noqa: ANN001, ANN202
        chol = jnp.linalg.cholesky(p)
        pinv_r = cho_solve((chol, True), r)
        return (2.0 * jnp.sum(jnp.log(jnp.diag(chol))), jnp.sum(r * pinv_r)), (chol, pinv_r)

    @jax.custom_vjp
    def logdet_quad(p, r):  # noqa: ANN001, ANN202
        return _forward(p, r)[0]

    def fwd(p, r):  # noqa: ANN001, ANN202
        return _forward(p, r)

    def bwd(res, g):  # noqa: ANN001, ANN202
        chol, pinv_r = res
        pinv = cho_solve((chol, True), jnp.eye(chol.shape[0], dtype=chol.dtype))
        return g[0] * pinv - g[1] * pinv_r @ pinv_r.T, 2.0 * g[1] * pinv_r

    logdet_quad.defvjp(fwd, bwd)
    return logdet_quad


_LOGDET_QUAD = None


def _logdet_quad(p, r):  # noqa: ANN001, ANN202
    global _LOGDET_QUAD
    if _LOGDET_QUAD is None:
        _LOGDET_QUAD = _make_logdet_quad()
    return _LOGDET_QUAD(p, r)


def field_model(phi_obs: np.ndarray, m: int, data: CellData | None) -> None:
    """Hyperparameters with theta integrated out (module docstring); ``data=None``: the prior.

    ``phi_obs`` holds the eigenfunctions of the observed cells (those with ``data.n > 0``),
    and ``data`` only those cells.
    """
    import jax.numpy as jnp
    import numpyro
    import numpyro.distributions as dist

    var = numpyro.sample("field_variance", dist.HalfNormal(20.0))
    length = numpyro.sample("lengthscale", dist.LogNormal(np.log(0.5), 0.5))
    obs_sd = numpyro.sample("obs_sd", dist.HalfNormal(2.0))
    cell_sd = numpyro.sample("cell_sd", dist.HalfNormal(1.0))
    if data is None:
        return
    a = _design(jnp.asarray(phi_obs), var, length, m)  # (Co, J)
    n = jnp.asarray(data.n, dtype=a.dtype)
    tot = jnp.asarray(data.variance) + obs_sd**2
    prec = 1.0 / (cell_sd**2 + tot / n)  # (Co,) precision of each cell mean about the smooth field
    y = jnp.asarray(data.mean)  # (Co, 2)
    # Woodbury: K = A A^T + diag(1/prec); P = I + A^T diag(prec) A (J x J, J << Co)
    ap = (a * prec[:, None]).T
    logdet_p, quad_p = _logdet_quad(jnp.eye(a.shape[1]) + ap @ a, ap @ y)
    logdet = logdet_p - jnp.sum(jnp.log(prec))
    quad = jnp.sum(prec[:, None] * y**2) - quad_p
    ll_mean = -0.5 * (quad + 2.0 * logdet + 2.0 * len(data.n) * np.log(2 * np.pi))  # two components
    ll_scatter = jnp.sum(-(n - 1.0) * jnp.log(tot) - jnp.asarray(data.scatter) / (2.0 * tot))
    numpyro.factor("passes", ll_mean + ll_scatter)


def observed(data: CellData) -> tuple[np.ndarray, CellData]:
    """Indices of the cells with passes and the aggregates restricted to them."""
    idx = np.flatnonzero(data.n > 0)
    return idx, CellData(data.n[idx], data.mean[idx], data.scatter[idx], data.variance[idx])


def draw_fields(grid: SiteGrid, m: int, data: CellData, hyper: dict[str, np.ndarray],
                seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact draws of the field given each hyper-draw: (field (..., C, 2), mean_wind (..., 2)).

    ``hyper`` maps HYPER_NAMES to arrays of one shape (chains, draws); theta | hyper, data
    is Gaussian with precision ``I + A_o^T N^-1 A_o`` (A_o the scaled design rows of the
    observed cells, N = diag(cell_sd^2 + (v + obs_sd^2) / n)); then each cell's deviation
    r | theta is the conjugate normal update of N(0, cell_sd^2) by ybar - smooth with
    variance (v + obs_sd^2) / n (the prior alone in cells without passes).
    """
    import jax

    shape = hyper["field_variance"].shape
    amp, length, sd, tau = (np.asarray(hyper[k], dtype=np.float64).reshape(-1) for k in HYPER_NAMES)
    phi = basis(grid, m)
    with jax.enable_x64(True):
        design = np.asarray(jax.vmap(lambda a_, l_: _design(phi, a_, l_, m))(amp, length))  # (S, C, J)
    idx, obs = observed(data)
    rng = np.random.default_rng(seed)
    a_o = design[:, idx, :]
    mean_var = (obs.variance[None, :] + sd[:, None] ** 2) / obs.n[None, :]  # (S, Co)
    w = 1.0 / (tau[:, None] ** 2 + mean_var)  # (S, Co) precisions about the smooth field
    prec = np.eye(design.shape[2])[None] + np.einsum("sci,sc,scj->sij", a_o, w, a_o)
    chol = np.linalg.cholesky(prec)
    rhs = np.einsum("sci,sc,ck->sik", a_o, w, obs.mean)  # (S, J, 2)
    mean = np.linalg.solve(prec, rhs)
    z = rng.standard_normal(mean.shape)
    # theta = mean + L^-T z has covariance (L L^T)^-1 = prec^-1
    theta = mean + np.linalg.solve(np.swapaxes(chol, 1, 2), z)
    smooth = np.einsum("scj,sjk->sck", design, theta)
    # r | theta, data: prior N(0, tau^2), and in observed cells ybar - smooth ~ N(r, mean_var)
    r_var = np.broadcast_to(tau[:, None] ** 2, smooth.shape[:2]).copy()
    r_mean = np.zeros(smooth.shape)
    gain = r_var[:, idx] / (r_var[:, idx] + mean_var)  # (S, Co)
    r_mean[:, idx] = gain[..., None] * (obs.mean[None] - smooth[:, idx])
    r_var[:, idx] *= 1.0 - gain
    field = smooth + r_mean + np.sqrt(r_var)[..., None] * rng.standard_normal(smooth.shape)
    mean_wind = MEAN_WIND_SD * theta[:, 0, :]
    return field.reshape(shape + field.shape[1:]), mean_wind.reshape(shape + (2,))


class FieldPosterior(NamedTuple):
    """Hyper-draws grouped by chain: name -> (chains, draws); NUTS divergences; seconds."""

    draws: dict[str, np.ndarray]
    diverging: np.ndarray  # (chains, draws) bool
    seconds: float


def run_nuts(grid: SiteGrid, data: CellData, m: int, chains: int, warmup: int, samples: int,
             seed: int, target_accept: float = 0.9) -> FieldPosterior:
    """NUTS on :func:`field_model` (chains in parallel where host devices allow)."""
    import jax
    from numpyro.infer import MCMC, NUTS

    idx, obs = observed(data)
    phi = basis(grid, m)[idx]
    method = "parallel" if jax.local_device_count() >= chains else "sequential"
    t0 = time.perf_counter()
    with jax.enable_x64(True):
        mcmc = MCMC(NUTS(field_model, target_accept_prob=target_accept), num_warmup=warmup,
                    num_samples=samples, num_chains=chains, chain_method=method, progress_bar=False)
        mcmc.run(jax.random.PRNGKey(seed), phi, m, obs, extra_fields=("diverging",))
        draws = {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}
        div = np.asarray(mcmc.get_extra_fields(group_by_chain=True)["diverging"])
    return FieldPosterior(draws, div, time.perf_counter() - t0)


def sample_prior(grid: SiteGrid, m: int, n_draws: int, seed: int) -> FieldPosterior:
    """``n_draws`` exact draws of the hyperprior (one chain): the prior-only site level
    (its fields then come from :func:`draw_fields` with no observed cell)."""
    import jax
    from numpyro.infer import Predictive

    t0 = time.perf_counter()
    with jax.enable_x64(True):
        out = Predictive(field_model, num_samples=n_draws)(jax.random.PRNGKey(seed), None, m, None)
    draws = {k: np.asarray(v)[None] for k, v in out.items()}
    return FieldPosterior(draws, np.zeros((1, n_draws), dtype=bool), time.perf_counter() - t0)
