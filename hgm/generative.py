"""The hierarchical generative model in NumPyro (paper eq. 10).

``p(W_msn | D) p(W_rte | W_msn) p(W_mot | W_rte)``: each level ``l`` is a stack of
categorical rows ``theta_{l,c} ~ Dir(alpha_l * beta_l)`` (one row per context ``c``).
Hyperprior: ``log alpha_l ~ Normal(log K_l, 2)`` truncated to [-6, 12] on the concentration; the base
measure ``beta_{l,c} = m_{l,g(c)}`` is the smoothed symbol frequency ``(n + 1) / (N + K)``
of the context's parent group ``g(c)`` (an empirical-Bayes top level: route contexts
share a base per (remaining-count bin, previous symbol), motion contexts per (threat,
previous letter), the mission level one base). Words are observed, so the rows integrate out analytically: the
counts of row ``c`` follow a Dirichlet-multinomial in the hyperparameters, and NUTS
runs only on the three ``log alpha_l``. The likelihood is evaluated from
sufficient statistics (distinct (symbol, count) pairs and row totals with their
multiplicities), so its cost does not grow with the number of demonstrations.
Rows are then drawn exactly from their conjugate posteriors
``Dir(alpha_l beta_{l,c} + n_{l,c})`` (:func:`hgm.fit.draw_operators`). A row with few
counts is shrunk toward the base measure by the learned ``alpha_l``: that is what
beats a counts-only plug-in on sparse contexts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist

#: Scale of the Normal hyperprior on log alpha.
LOG_ALPHA_SCALE = 2.0
#: Truncation of log alpha: beyond e^12 a row equals its base measure for any data we
#: see, and lgamma differences lose all precision even in float64.
LOG_ALPHA_RANGE = (-6.0, 12.0)


class LevelStats(NamedTuple):
    """Sufficient statistics of a count tensor for the Dirichlet-multinomial likelihood.

    base (G, K) smoothed marginal ``m_g`` of each parent group; group (C,) parent group of
    every context; idx, count, mult (U,): distinct (group * K + symbol, count > 0) pairs
    and how often each occurs; total, total_mult (V,): distinct row totals > 0 and their
    multiplicities.
    """

    base: np.ndarray
    group: np.ndarray
    idx: np.ndarray
    count: np.ndarray  # type: ignore[assignment]
    mult: np.ndarray
    total: np.ndarray
    total_mult: np.ndarray


def level_stats(counts: np.ndarray, group: np.ndarray | None = None) -> LevelStats:
    """:class:`LevelStats` of a count tensor (C, K); ``group`` (C,) parent of each context."""
    n = np.rint(np.asarray(counts, dtype=np.float64)).astype(np.int64)
    c, k = n.shape
    grp = np.zeros(c, dtype=np.int64) if group is None else np.asarray(group, dtype=np.int64)
    n_groups = int(grp.max()) + 1 if c else 1
    gsum = np.zeros((n_groups, k))
    np.add.at(gsum, grp, n)
    base = (gsum + 1.0) / (gsum.sum(1, keepdims=True) + k)
    c_idx, k_idx = np.nonzero(n)
    pairs = np.stack([grp[c_idx] * k + k_idx, n[c_idx, k_idx]], axis=1)
    if pairs.size:
        uniq, mult = np.unique(pairs, axis=0, return_counts=True)
    else:
        uniq, mult = np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
    tot = n.sum(1)
    ut, tm = np.unique(tot[tot > 0], return_counts=True)
    return LevelStats(base, grp, uniq[:, 0], uniq[:, 1].astype(np.float64),
                      mult.astype(np.float64), ut.astype(np.float64), tm.astype(np.float64))


def stats_loglik(st: LevelStats, alpha):  # noqa: ANN001, ANN201
    """Sum over rows of log DirMult(n_c | alpha m_{g(c)}) (no multinomial coefficient)."""
    from jax.scipy.special import gammaln

    rows = jnp.sum(st.total_mult * (gammaln(alpha) - gammaln(alpha + st.total)))
    ak = alpha * jnp.asarray(st.base).reshape(-1)[st.idx]
    return rows + jnp.sum(st.mult * (gammaln(ak + st.count) - gammaln(ak)))


def hyperprior(k: int) -> dist.Distribution:
    """The hyperprior of ``log alpha`` of a level of ``k`` symbols: Normal(log k, 2)
    truncated to :data:`LOG_ALPHA_RANGE`."""
    return dist.TruncatedNormal(float(np.log(k)), LOG_ALPHA_SCALE, low=LOG_ALPHA_RANGE[0],
                                high=LOG_ALPHA_RANGE[1])


def model(stats: Mapping[str, LevelStats]) -> None:
    """NumPyro model over the hyperparameters ``log alpha_l`` of every level."""
    for level, st in stats.items():
        k = st.base.shape[1]
        log_alpha = numpyro.sample(f"log_alpha_{level}", hyperprior(k))
        numpyro.factor(f"rows_{level}", stats_loglik(st, jnp.exp(log_alpha)))


def hyper_names(levels: list[str]) -> list[str]:
    """Names of the NUTS-sampled hyperparameters of ``levels``."""
    return [f"log_alpha_{lvl}" for lvl in levels]


#: NUTS draws per block in :func:`row_loglik` (bounds its memory: block x pairs floats).
_DRAW_BLOCK = 128


def row_loglik(counts: np.ndarray, base: np.ndarray, alpha: np.ndarray, min_total: int = 1
               ) -> tuple[np.ndarray, np.ndarray]:
    """Pointwise log-likelihood of the observed rows: ``log DirMult(n_c | alpha_d beta_c)``.

    counts (C, K) and base (C, K) the base measure ``beta_c`` of every context; alpha (D,)
    concentration draws. Returns (rows (R,) the contexts with at least ``min_total``
    events, (D, R) float64), each
    entry a full log pmf (multinomial coefficient included), from the nonzero counts only:
    ``lgamma(N+1) - sum lgamma(n_k+1) + lgamma(A) - lgamma(A+N) + sum lgamma(a_k+n_k) -
    lgamma(a_k)`` with ``a = alpha_d beta_c``, ``A = sum_k a_k``.
    """
    from scipy.special import gammaln

    n = np.rint(np.asarray(counts, dtype=np.float64)).astype(np.int64)
    tot = n.sum(1)
    rows = np.flatnonzero(tot >= max(min_total, 1))
    r_of, k_of = np.nonzero(n[rows])  # row-major: r_of is sorted, every row present
    cnt = n[rows][r_of, k_of].astype(np.float64)
    b = np.asarray(base, dtype=np.float64)[rows]
    b_pair, b_sum, n_row = b[r_of, k_of], b.sum(1), tot[rows].astype(np.float64)
    starts = np.searchsorted(r_of, np.arange(rows.size))
    coef = gammaln(n_row + 1) - np.bincount(r_of, gammaln(cnt + 1), minlength=rows.size)
    a = np.asarray(alpha, dtype=np.float64)
    out = np.empty((a.size, rows.size))
    for lo in range(0, a.size, _DRAW_BLOCK):
        ab = a[lo:lo + _DRAW_BLOCK, None]
        ak = ab * b_pair
        pairs = gammaln(ak + cnt) - gammaln(ak)
        summed = np.add.reduceat(pairs, starts, axis=1) if rows.size else pairs[:, :0]
        a0 = ab * b_sum
        out[lo:lo + _DRAW_BLOCK] = coef + gammaln(a0) - gammaln(a0 + n_row) + summed
    return rows, out
