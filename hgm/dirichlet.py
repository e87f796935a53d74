"""Dirichlet-categorical closed forms: counts, posterior mean, entropy, mutual information.

A transition operator (paper: ``T_D->Msn``, ``T_Msn->Rte``, ``T_Rte->Mot``) is a stack
of categorical rows, one per context. With a ``Dir(a)`` prior on a row and counts
``n`` the posterior is ``Dir(a + n)`` (conjugacy). The planner scores a candidate
against posterior samples through (DESIGN.md, "Scoring over posterior samples")

    E_{theta ~ Dir(a)} KL(theta || p) = KL(mean || p) + I(a),

where ``I(a) = H(mean) - E H(theta)`` is the mutual information between the next
symbol and the row parameters (``~ (K - 1) / (2 a0)``): the information term of
paper eq. 4 over posterior samples. The last axis is always the symbol axis ``K``;
everything is numpy float64. The ``digamma(a + 1)`` form of ``E H(theta)`` avoids
cancellation.
"""

from __future__ import annotations

import numpy as np
from scipy.special import digamma

from hgm.errors import InputError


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
    """Shannon entropy (nats) of categorical ``p`` with no zero entry."""
    p = np.asarray(p, dtype=np.float64)
    return -np.sum(p * np.log(p), -1)


def kl(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``KL(p || q)`` along the last axis (``0 log 0 = 0``; ``q`` must be positive)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * (np.log(p) - np.log(q)), 0.0)
    return terms.sum(-1)


def expected_entropy(a: np.ndarray) -> np.ndarray:
    """``E_{theta~Dir(a)} H(theta) = digamma(a0 + 1) - sum_k m_k digamma(a_k + 1)``."""
    a = np.asarray(a, dtype=np.float64)
    a0 = a.sum(-1, keepdims=True)
    return digamma(a0[..., 0] + 1.0) - np.sum((a / a0) * digamma(a + 1.0), -1)


def mutual_information(a: np.ndarray) -> np.ndarray:
    """``I(a) = H(mean) - E H(theta)``: information the next symbol carries about the
    row ``theta ~ Dir(a)`` (last axis), float64. InputError for a non-positive ``a``."""
    a = np.asarray(a, dtype=np.float64)
    if np.any(a <= 0):
        raise InputError("Dirichlet concentrations must be positive")
    return entropy(mean(a)) - expected_entropy(a)


def expected_kl(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``E_{theta~Dir(a)} KL(theta || p) = KL(mean || p) + I(a)`` (``p`` positive)."""
    return kl(mean(a), p) + mutual_information(a)
