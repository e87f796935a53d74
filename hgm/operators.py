"""Dirichlet-categorical transition operators: counts, conjugate posteriors, closed forms.

A transition operator ``T`` (paper: ``T_D->Msn``, ``T_Msn->Rte``, ``T_Rte->Mot``) is a
stack of categorical rows, one per context. With a ``Dir(a)`` prior on a row and
counts ``n`` the posterior is ``Dir(a + n)`` (conjugacy). This module holds the count
tensors and the closed forms used to score candidates (paper eq. 4, abnormality as a
KL divergence), written in ``jax.numpy`` so the planner can ``jit``/``vmap`` them;
they accept numpy arrays. The last axis is always the symbol axis ``K``.

Scoring over posterior samples (DESIGN.md): with ``theta ~ Dir(a)``,
``E KL(theta || p) = KL(mean || p) + I(a)``, where ``I(a) = H(mean) - E H(theta)`` is
the mutual information between the next symbol and the row parameters
(``~ (K - 1) / (2 a0)``). ``score(risk, info, lam)`` makes the choice explicit:
``lam = +1`` expected abnormality, ``-1`` expected free energy, ``0`` plug-in.
The ``digamma(a + 1)`` forms avoid float32 cancellation.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import digamma, gammaln

#: Floor applied to reference probabilities before taking logs (zero smoothing).
P_FLOOR = 1e-12


def count_matrix(ctx: np.ndarray, sym: np.ndarray, n_ctx: int, n_sym: int) -> np.ndarray:
    """Count tensor ``n[c, k]`` (C, K) float64 of events (ctx, sym)."""
    ctx = np.asarray(ctx, dtype=np.int64).ravel()
    sym = np.asarray(sym, dtype=np.int64).ravel()
    flat = np.bincount(ctx * n_sym + sym, minlength=n_ctx * n_sym)
    return flat.reshape(n_ctx, n_sym).astype(np.float64)


def dirichlet_mean(a):  # noqa: ANN001, ANN201 - arrays in, arrays out
    """Mean ``a / a0`` of ``Dir(a)``."""
    a = jnp.asarray(a)
    return a / jnp.sum(a, axis=-1, keepdims=True)


def log_predictive(a):  # noqa: ANN001, ANN201
    """``log(a_k / a0)``: log posterior-predictive probability of each symbol."""
    a = jnp.asarray(a)
    return jnp.log(a) - jnp.log(jnp.sum(a, axis=-1, keepdims=True))


def expected_log_prob(a):  # noqa: ANN001, ANN201
    """``E_{theta~Dir(a)} log theta_k = digamma(a_k) - digamma(a0)``."""
    a = jnp.asarray(a)
    return digamma(a) - digamma(jnp.sum(a, axis=-1, keepdims=True))


def entropy(p):  # noqa: ANN001, ANN201
    """Shannon entropy (nats) of categorical ``p``."""
    p = jnp.asarray(p)
    return -jnp.sum(jnp.where(p > 0, p * jnp.log(jnp.where(p > 0, p, 1.0)), 0.0), axis=-1)


def kl_categorical(p, q):  # noqa: ANN001, ANN201
    """``KL(p || q)`` of categoricals; ``q`` floored at :data:`P_FLOOR`."""
    p = jnp.asarray(p)
    q = jnp.maximum(jnp.asarray(q), P_FLOOR)
    return jnp.sum(jnp.where(p > 0, p * (jnp.log(jnp.where(p > 0, p, 1.0)) - jnp.log(q)), 0.0),
                   axis=-1)


def expected_entropy(a):  # noqa: ANN001, ANN201
    """``E_{theta~Dir(a)} H(theta) = digamma(a0 + 1) - sum_k m_k digamma(a_k + 1)``."""
    a = jnp.asarray(a)
    a0 = jnp.sum(a, axis=-1, keepdims=True)
    m = a / a0
    return digamma(a0[..., 0] + 1.0) - jnp.sum(m * digamma(a + 1.0), axis=-1)


def mutual_information(a):  # noqa: ANN001, ANN201
    """``I(a) = H(mean) - E H(theta)`` >= 0: information the next symbol carries about theta."""
    return jnp.maximum(entropy(dirichlet_mean(a)) - expected_entropy(a), 0.0)


def expected_kl_from_dirichlet(a, p):  # noqa: ANN001, ANN201
    """``E_{theta~Dir(a)} KL(theta || p) = KL(mean || p) + I(a)``."""
    return kl_categorical(dirichlet_mean(a), p) + mutual_information(a)


def expected_kl_to_dirichlet(q, a):  # noqa: ANN001, ANN201
    """``E_{theta~Dir(a)} KL(q || theta) = -H(q) - sum_k q_k E log theta_k``."""
    q = jnp.asarray(q)
    return -entropy(q) - jnp.sum(jnp.where(q > 0, q * expected_log_prob(a), 0.0), axis=-1)


def kl_dirichlet(a, b):  # noqa: ANN001, ANN201
    """``KL(Dir(a) || Dir(b))``."""
    a = jnp.asarray(a)
    b = jnp.asarray(b)
    a0 = jnp.sum(a, axis=-1)
    b0 = jnp.sum(b, axis=-1)
    return (gammaln(a0) - jnp.sum(gammaln(a), -1) - gammaln(b0) + jnp.sum(gammaln(b), -1)
            + jnp.sum((a - b) * (digamma(a) - digamma(a0)[..., None]), -1))


def score(risk, info, lam: float):  # noqa: ANN001, ANN201
    """``risk + lam * info`` (+1 expected abnormality, -1 expected free energy, 0 plug-in)."""
    return jnp.asarray(risk) + lam * jnp.asarray(info)


def dirichlet_multinomial_loglik(counts, a):  # noqa: ANN001, ANN201
    """Sum over rows of ``log DirMult(n_c | a)`` without the multinomial coefficient.

    ``counts`` (R, K), ``a`` (K,) or (R, K). The coefficient does not depend on ``a``, so
    this is the hyperparameters' log-likelihood with the rows integrated out.
    """
    counts = jnp.asarray(counts)
    a = jnp.broadcast_to(jnp.asarray(a), counts.shape)
    a0 = jnp.sum(a, -1)
    n0 = jnp.sum(counts, -1)
    return jnp.sum(gammaln(a0) - gammaln(a0 + n0)) + jnp.sum(gammaln(a + counts) - gammaln(a))
