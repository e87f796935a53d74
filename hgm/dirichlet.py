"""Dirichlet-categorical closed forms: counts, posterior mean, entropy, and the expected
KL of paper eq. 4 over posterior samples.

A transition operator (paper: ``T_D->Msn``, ``T_Msn->Rte``, ``T_Rte->Mot``) is a stack
of categorical rows, one per context. With a ``Dir(a)`` prior on a row and counts
``n`` the posterior is ``Dir(a + n)`` (conjugacy). Eq. 4 puts the action's word ``q``
first and the learned row second, ``A = KL(q || theta)``; averaged over posterior
samples ``theta ~ Dir(a)`` it has a closed form (DESIGN.md, "Scoring over posterior
samples"), the expected surprisal of the word,

    E KL(q || theta) = -H(q) - sum_k q_k (digamma(a_k) - digamma(a0))
                     = KL(q || mean) + sum_k q_k (log mean_k - digamma(a_k) + digamma(a0)),

the plug-in KL (the risk) plus a non-negative information term that is large where
the row is poorly known (each summand is ``g(a_k) - g(a0)`` with ``g(x) = log x -
digamma(x) ~ 1 / (2 x)`` decreasing, and ``a_k < a0``). The last axis is always the
symbol axis ``K``; ``q`` and ``a`` broadcast against each other; everything is numpy
float64.

``digamma`` is computed here (recurrence + asymptotic series, :func:`digamma`) rather than
taken from ``scipy.special``: importing ``scipy.special`` costs 0.3-0.4 s (its vendored
``array_api_compat`` clones the whole numpy namespace), a third of the one-shot
``hgm plan`` budget of issue 12, and this module is on that path. The series also gives
``log x - digamma(x)`` without the cancellation of the difference for large ``x``.
tests/test_dirichlet.py checks both against ``scipy.special.digamma``.
"""

from __future__ import annotations

import numpy as np

from hgm.errors import InputError

# psi(z) ~ ln z - 1/(2z) - sum_k B_2k / (2k z^2k), k = 1..7 (Abramowitz & Stegun 6.3.18);
# for z >= 10 the first omitted term is below 1e-17 relative
_PSI_SERIES = (1 / 12, -1 / 120, 1 / 252, -1 / 240, 1 / 132, -691 / 32760, 1 / 12)
_PSI_SHIFT = 10.0


def _psi_parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(z, recurrence, tail)`` with ``digamma(x) = log z - tail - recurrence``: ``z = x + 10``
    for ``x < 10`` (else ``z = x``) by ``digamma(x) = digamma(x + 1) - 1 / x`` ten times,
    ``recurrence = sum_{j<10} 1 / (x + j)`` (0 for ``x >= 10``), ``tail = 1/(2z) + sum_k B_2k / (2k
    z^2k)``."""
    z = np.array(x, dtype=np.float64)
    recurrence = np.zeros_like(z)
    small = z < _PSI_SHIFT
    if small.any():
        xs = z[small]
        steps = np.zeros_like(xs)
        with np.errstate(divide="ignore", over="ignore"):  # x below ~1e-308: 1/x is inf
            for j in range(int(_PSI_SHIFT)):
                steps += 1.0 / (xs + j)
        recurrence[small] = steps
        z[small] = xs + _PSI_SHIFT
    inv = 1.0 / z
    inv2 = inv * inv  # not 1 / z^2: z^2 overflows above 1.3e154
    series = np.zeros_like(z)
    for c in reversed(_PSI_SERIES):
        series = inv2 * (c + series)
    return z, recurrence, 0.5 / z + series


def digamma(x: np.ndarray) -> np.ndarray:
    """The digamma function ``d/dx log Gamma(x)`` for finite ``x > 0`` (float64: ~1e-15
    relative, absolute near the root ``x ~ 1.4616``; not defined here for ``x <= 0`` or
    infinite ``x``, which no Dirichlet concentration is)."""
    z, recurrence, tail = _psi_parts(x)
    return np.log(z) - tail - recurrence


def log_minus_digamma(x: np.ndarray) -> np.ndarray:
    """``g(x) = log x - digamma(x)`` for ``x > 0``, ``~ 1 / (2 x)`` for large ``x`` (computed
    from the series, not as a difference of two large numbers)."""
    x = np.asarray(x, dtype=np.float64)
    z, recurrence, tail = _psi_parts(x)
    return (np.log(x) - np.log(z)) + tail + recurrence


def count_matrix(ctx: np.ndarray, sym: np.ndarray, n_ctx: int, n_sym: int) -> np.ndarray:
    """Count tensor ``n[c, k]`` (C, K) float64 of events (ctx, sym)."""
    ctx = np.asarray(ctx, dtype=np.int64).ravel()
    sym = np.asarray(sym, dtype=np.int64).ravel()
    flat = np.bincount(ctx * n_sym + sym, minlength=n_ctx * n_sym)
    return flat.reshape(n_ctx, n_sym).astype(np.float64)


def mean(a: np.ndarray) -> np.ndarray:
    """Mean ``a / a0`` of ``Dir(a)`` (float64)."""
    a = np.asarray(a, dtype=np.float64)
    return a / a.sum(-1, keepdims=True)


def entropy(p: np.ndarray) -> np.ndarray:
    """Shannon entropy (nats) of categorical ``p`` along the last axis (``0 log 0 = 0``)."""
    p = np.asarray(p, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log(p), 0.0)
    return -terms.sum(-1)


def kl(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``KL(p || q)`` along the last axis (``0 log 0 = 0``; ``q`` must be positive)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * (np.log(p) - np.log(q)), 0.0)
    return terms.sum(-1)


def _concentration(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if np.any(~((a > 0) & np.isfinite(a))):  # also catches NaN
        raise InputError("Dirichlet concentrations must be positive and finite")
    return a


def expected_log(a: np.ndarray) -> np.ndarray:
    """``E_{theta~Dir(a)} log theta_k = digamma(a_k) - digamma(a0)`` (same shape as ``a``).
    InputError for a non-positive ``a``."""
    a = _concentration(a)
    return digamma(a) - digamma(a.sum(-1, keepdims=True))


def log_gap(a: np.ndarray) -> np.ndarray:
    """``log mean_k - E log theta_k = g(a_k) - g(a0)``, ``g(x) = log x - digamma(x)``:
    per symbol, how far the plug-in log-probability overstates the expected one
    (> 0 for ``K >= 2``; ``~ 1 / (2 a_k)`` with many counts). Same shape as ``a``."""
    a = _concentration(a)
    a0 = a.sum(-1, keepdims=True)
    return log_minus_digamma(a) - log_minus_digamma(a0)


def expected_kl(q: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Eq. 4 over posterior samples: ``E_{theta~Dir(a)} KL(q || theta) = -H(q) - sum_k q_k
    (digamma(a_k) - digamma(a0))`` (DESIGN.md, "Scoring over posterior samples")."""
    q = np.asarray(q, dtype=np.float64)
    return -entropy(q) - np.sum(q * expected_log(a), -1)


def expected_kl_split(q: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`expected_kl` as ``(risk, info)``: ``risk = KL(q || mean(a))`` (the plug-in)
    and ``info = sum_k q_k (log mean_k - digamma(a_k) + digamma(a0)) >= 0`` (the row's
    posterior uncertainty as seen by the word ``q``); ``risk + info = expected_kl``."""
    q = np.asarray(q, dtype=np.float64)
    gap = log_gap(a)
    return kl(q, mean(a)), np.sum(q * gap, -1)
