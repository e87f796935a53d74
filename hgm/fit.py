"""Fitting the world model: symbolize, count, NUTS on the hyperparameters, draw operators.

:func:`fit_counts` is the core on count tensors (used by the synthetic tests);
:func:`fit_world_model` runs the whole pipeline on a demonstrations Dataset:
symbolizer fitted on all demonstrations, counts split into a training part and a
held-out part (for ``hgm diagnose``'s held-out log predictive), hyperparameters
fitted on all counts, ``S`` posterior samples of every operator row (sample ``s`` of
every level drawn given the same NUTS draw, recorded as its (chain, draw)), and the
pointwise log-likelihood of every observed operator row under every NUTS draw (for
``az.loo`` / ``az.compare``). With a :class:`~hgm.site_level.SiteFitConfig` and a demos file that
holds flight logs, it also fits the site level (:func:`hgm.site_demos.fit_site_from_demos`).

Chains: NUTS runs ``chains`` chains; with ``numpyro.set_host_device_count(chains)``
called before JAX starts (the CLI does), ``chain_method="parallel"`` runs one chain per
host device; with fewer devices the chains are vectorised on one device.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_integers
from hgm.errors import InputError
from hgm.sim.seeds import child_seeds
from hgm.symbolizer import Symbolizer, SymbolizerConfig
from hgm.world_model import LEVELS


@dataclass(frozen=True)
class FitConfig:
    """NUTS and sampling settings.

    samples: S operator samples kept; chains, warmup, draws: NUTS; holdout: fraction of
    missions whose counts are kept apart for the held-out check (the model itself is
    fitted on all of them); chain_method: "parallel", "vectorized" or "sequential".
    """

    samples: int = 200
    chains: int = 4
    warmup: int = 400
    draws: int = 400
    holdout: float = 0.2
    chain_method: str = "parallel"
    target_accept: float = 0.85

    def __post_init__(self) -> None:
        check_integers(self, "fit config", dict.fromkeys(("samples", "chains", "warmup", "draws"),
                                                         (1, None)))
        if not (0.0 <= self.holdout < 1.0):
            raise InputError(f"fit config 'holdout' must be in [0, 1), got {self.holdout}")
        if self.chain_method not in ("parallel", "vectorized", "sequential"):
            raise InputError(f"fit config 'chain_method' must be parallel, vectorized or "
                             f"sequential, got {self.chain_method!r}")
        if not (0.5 <= self.target_accept < 1.0):
            raise InputError("fit config 'target_accept' must be in [0.5, 1)")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


class HyperPosterior(NamedTuple):
    """NUTS draws: ``draws[name]`` (chains, draws), sample stats (chains, draws), and the
    empirical base measures ``base[level]`` (K,) the hyperparameters refer to."""

    draws: dict[str, np.ndarray]
    stats: dict[str, np.ndarray]
    seconds: float
    base: dict[str, np.ndarray]


class FitResult(NamedTuple):
    """Everything the model file holds.

    counts / counts_train / counts_holdout: dict level -> (C, K); hyper: NUTS posterior;
    prior: dict level -> (C, K) posterior-mean ``E[alpha] beta``; samples: dict level ->
    (S, C, K) float32; sample_draw: (chain (S,), draw (S,)) the NUTS draw each operator
    sample was drawn given; loglik: dict level -> (rows (R,), (chains, draws, R)) of
    :func:`pointwise_loglik`; prior_hyper: name -> (chains, draws) hyperprior draws
    (:func:`prior_draws`); symbolizer; dictionaries (dict name ->
    :class:`hgm.dictionaries.Dictionary`, or None); info: dict of timings and sizes;
    site: the :class:`~hgm.site_level.SiteLevel` fitted from the flight logs, or None (no
    logs, or not asked for); site_config: its :class:`~hgm.site_level.SiteFitConfig`.
    """

    counts: dict[str, np.ndarray]
    counts_train: dict[str, np.ndarray]
    counts_holdout: dict[str, np.ndarray]
    hyper: HyperPosterior
    prior: dict[str, np.ndarray]
    samples: dict[str, np.ndarray]
    sample_draw: tuple[np.ndarray, np.ndarray]
    loglik: dict[str, tuple[np.ndarray, np.ndarray]]
    prior_hyper: dict[str, np.ndarray]
    symbolizer: Symbolizer | None
    dictionaries: Any
    config: FitConfig
    info: dict[str, Any]
    site: Any = None
    site_config: Any = None


def parent_groups(context_shapes: dict[str, tuple[int, ...]]) -> dict[str, np.ndarray]:
    """Parent group of every context (the base measure it shares), per level.

    route: (remaining-count bin, previous symbol), pooling the span bins; motion: (threat,
    previous letter), pooling the leg symbols; mission: one group. (Chosen on held-out
    log predictive: better than grouping by the remaining bin or threat flag alone.)
    """
    out = {}
    for lvl, shape in context_shapes.items():
        grid = np.indices(shape).reshape(len(shape), -1)
        if lvl in ("route", "motion"):
            out[lvl] = grid[1] * shape[2] + grid[2]
        else:
            out[lvl] = np.zeros(grid.shape[1], dtype=int)
    return out


def run_nuts(counts: dict[str, np.ndarray], config: FitConfig, seed: int,
             groups: dict[str, np.ndarray] | None = None) -> HyperPosterior:
    """NUTS on the hyperparameters of :func:`hgm.generative.model` given count tensors."""
    import jax
    from numpyro.infer import MCMC, NUTS

    from hgm.generative import level_stats, model

    groups = groups or {}
    rows = {lvl: level_stats(n, groups.get(lvl)) for lvl, n in counts.items()}
    empty = [lvl for lvl, r in rows.items() if r.total.shape[0] == 0]
    if empty:
        raise InputError(f"no {empty[0]} events in the demonstrations: nothing to fit")
    method = config.chain_method
    if method == "parallel" and jax.local_device_count() < config.chains:
        method = "vectorized"
    t0 = time.perf_counter()
    # float64 inside: lgamma(a0) - lgamma(a0 + N) cancels badly in float32 at large alpha
    with jax.enable_x64(True):
        mcmc = MCMC(NUTS(model, target_accept_prob=config.target_accept),
                    num_warmup=config.warmup, num_samples=config.draws,
                    num_chains=config.chains, chain_method=method, progress_bar=False)
        mcmc.run(jax.random.PRNGKey(seed), rows, extra_fields=("diverging", "num_steps",
                                                                "accept_prob", "energy"))
        draws = {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}
        extra = mcmc.get_extra_fields(group_by_chain=True)
        stats = {"diverging": np.asarray(extra["diverging"]),
                 "n_steps": np.asarray(extra["num_steps"]),
                 "acceptance_rate": np.asarray(extra["accept_prob"]),
                 "energy": np.asarray(extra["energy"])}
    base = {lvl: np.asarray(r.base)[r.group] for lvl, r in rows.items()}
    return HyperPosterior(draws, stats, time.perf_counter() - t0, base)


def alpha_draws(hyper: HyperPosterior, level: str) -> np.ndarray:
    """Concentration ``alpha`` of every NUTS draw, flattened over chains: (chains*draws,)."""
    return np.exp(hyper.draws[f"log_alpha_{level}"].reshape(-1).astype(np.float64))


def sample_draws(n_chains: int, n_draws: int, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(chain (S,), draw (S,)) of the NUTS draws the ``S`` operator samples are drawn given:
    ``S`` flat indices spread evenly over all chains' draws (chain-major)."""
    idx = np.linspace(0, n_chains * n_draws - 1, n_samples).round().astype(int)
    chain, draw = np.divmod(idx, n_draws)
    return chain, draw


def draw_operators(counts: dict[str, np.ndarray], hyper: HyperPosterior, n_samples: int,
                   seed: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``S`` exact conjugate draws ``theta_s ~ Dir(alpha_s beta + n)`` per level.

    Returns (samples level -> (S, C, K) float32, prior level -> (C, K) = E[alpha] beta).
    Sample ``s`` of every level is drawn given the same NUTS draw (:func:`sample_draws`),
    so it is one coherent sample of the whole model.
    """
    rng = np.random.default_rng(seed)
    samples, prior = {}, {}
    for lvl, n in counts.items():
        alpha = alpha_draws(hyper, lvl)
        base = hyper.base[lvl]
        n_chains, n_draws = hyper.draws[f"log_alpha_{lvl}"].shape
        chain, draw = sample_draws(n_chains, n_draws, n_samples)
        idx = chain * n_draws + draw
        out = np.empty((n_samples, *n.shape), dtype=np.float32)
        for i, s in enumerate(idx):
            g = np.maximum(rng.standard_gamma(alpha[s] * base + n), 1e-30)
            out[i] = g / g.sum(-1, keepdims=True)
        samples[lvl] = out
        prior[lvl] = alpha.mean() * base
    return samples, prior


def pointwise_loglik(counts: dict[str, np.ndarray], hyper: HyperPosterior
                     ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Log-likelihood of every operator row with at least 2 events under every NUTS draw.

    ``log DirMult(n_c | alpha_{chain,draw} beta_c)`` (:func:`hgm.generative.row_loglik`):
    level -> (context indices (R,), (chains, draws, R) float64). A row with one event
    has likelihood ``beta_{c,k}`` whatever the concentration: constant over the draws, it
    would only add the same number to every draw (and PSIS-LOO is undefined on it).
    """
    from hgm.generative import row_loglik

    out = {}
    for lvl, n in counts.items():
        shape = hyper.draws[f"log_alpha_{lvl}"].shape
        rows, ll = row_loglik(n, hyper.base[lvl], alpha_draws(hyper, lvl), min_total=2)
        out[lvl] = (rows, ll.reshape(*shape, rows.size))
    return out


def prior_draws(n_symbols: dict[str, int], shape: tuple[int, int], seed: int
                ) -> dict[str, np.ndarray]:
    """Draws of every ``log_alpha_<level>`` from its hyperprior (:func:`hgm.generative.hyperprior`),
    ``shape`` (chains, draws) like the posterior: arviz's ``prior`` group. Its own stream:
    ``fold_in(PRNGKey(seed), 1 + level index)``."""
    import jax

    from hgm.generative import hyperprior

    key = jax.random.PRNGKey(seed)
    return {f"log_alpha_{lvl}": np.asarray(hyperprior(k).sample(jax.random.fold_in(key, 1 + i),
                                                                 shape), dtype=np.float64)
            for i, (lvl, k) in enumerate(n_symbols.items())}


def fit_counts(counts: dict[str, np.ndarray], config: FitConfig | None = None,
               seed: int = 0, groups: dict[str, np.ndarray] | None = None
               ) -> tuple[HyperPosterior, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Fit the hyperparameters on count tensors and draw operator samples."""
    config = config or FitConfig()
    hyper = run_nuts(counts, config, seed, groups)
    # the operator draws' own stream (seed + 1 was also the site level's field draws)
    samples, prior = draw_operators(counts, hyper, config.samples, child_seeds(seed, 2)[1])
    return hyper, samples, prior


def split_missions(n_missions: int, holdout: float, seed: int) -> np.ndarray:
    """Boolean mask (M,) of held-out missions (seeded, ``round(holdout * M)`` of them)."""
    rng = np.random.default_rng(seed)
    mask = np.zeros(n_missions, dtype=bool)
    k = int(round(holdout * n_missions))
    if 0 < k < n_missions:
        mask[rng.choice(n_missions, k, replace=False)] = True
    return mask


def fit_world_model(ds: Any, symbolizer_config: SymbolizerConfig | None = None,
                    config: FitConfig | None = None, seed: int = 0,
                    progress: Callable[[str], None] | None = None,
                    site_config: Any = None, site_workers: int = 1) -> FitResult:
    """The whole fit on a demonstrations Dataset (see module docstring); the site level
    too when ``site_config`` is given and the file holds flight logs (its seed is
    ``site_config.seed``; ``site_workers`` processes smooth the logs)."""
    from hgm.demo_words import encode, extract, fit_symbolizer
    from hgm.dictionaries import build_dictionaries

    config = config or FitConfig()
    sc = symbolizer_config or SymbolizerConfig()
    say = progress or (lambda _msg: None)
    if site_config is not None:
        from hgm.sim.demos import has_flight_logs
        from hgm.site_demos import demos_area

        if has_flight_logs(ds):
            demos_area(ds)  # before any NUTS: one area for the site level, or a one-line error
    t0 = time.perf_counter()
    raw = extract(ds, sc)
    t1 = time.perf_counter()
    say(f"extracted {raw.mission_ctx.shape[0]} demonstrations in {t1 - t0:.1f} s")
    sym = fit_symbolizer(raw, sc, seed)
    words = encode(raw, sym)
    t2 = time.perf_counter()
    shapes = sym.context_shapes()
    ks = {"mission": sc.k_mission, "route": sc.k_route, "motion": sc.k_motion}
    from hgm.dirichlet import count_matrix

    held = split_missions(raw.mission_ctx.shape[0], config.holdout, seed)
    counts, c_train, c_hold = {}, {}, {}
    for lvl in LEVELS:
        ctx, s, mi = words.levels[lvl]
        c = math.prod(shapes[lvl])
        h = held[mi]
        c_train[lvl] = count_matrix(ctx[~h], s[~h], c, ks[lvl])
        c_hold[lvl] = count_matrix(ctx[h], s[h], c, ks[lvl])
        counts[lvl] = c_train[lvl] + c_hold[lvl]
    say(f"symbolized in {t2 - t1:.1f} s; running NUTS ({config.chains} chains)")
    hyper, samples, prior = fit_counts(counts, config, seed, parent_groups(shapes))
    loglik = pointwise_loglik(counts, hyper)
    t3 = time.perf_counter()
    dictionaries = build_dictionaries(words, sym)
    info: dict[str, Any] = {"n_missions": int(raw.mission_ctx.shape[0]), "seconds_symbolize": t2 - t0,
            "seconds_nuts": hyper.seconds, "seconds_total": t3 - t0,
            "n_holdout": int(held.sum())}
    if "expert" in getattr(ds, "attrs", {}):  # demonstrations in a site: which expert planned them
        info["demos_expert"] = str(ds.attrs["expert"])
    say(f"NUTS done in {hyper.seconds:.1f} s")
    n_chains, n_draws = hyper.draws[f"log_alpha_{LEVELS[0]}"].shape
    draws = sample_draws(n_chains, n_draws, config.samples)
    hyperprior = prior_draws(ks, (n_chains, n_draws), seed)
    site = _fit_site(ds, site_config, site_workers, info, say)
    return FitResult(counts, c_train, c_hold, hyper, prior, samples, draws, loglik, hyperprior,
                     sym, dictionaries, config, info, site, site_config if site else None)


def _fit_site(ds: Any, site_config: Any, workers: int, info: dict[str, Any],
              say: Callable[[str], None]) -> Any:
    """The site level of ``ds``'s flight logs (None without a config or without logs);
    its sizes and times go into ``info``."""
    if site_config is None:
        return None
    from hgm.site_demos import fit_site_from_demos

    t0 = time.perf_counter()
    site = fit_site_from_demos(ds, site_config, workers)
    if site is None:
        return None
    d = site.diagnostics
    info["seconds_site"] = time.perf_counter() - t0
    if d is not None:
            say(f"site level: {site.grid.nx} x {site.grid.ny} cells, NUTS {d.nuts_seconds:.1f} s, "
            f"r_hat max {d.r_hat_max:.3f}, bulk ESS min {d.ess_bulk_min:.0f}, "
            f"{d.divergences} divergences")
    return site
