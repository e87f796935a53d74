"""Abnormality (paper eq. 4) over posterior samples, and the outcome preference.

A candidate action ``a`` on level ``l`` is encoded by the world model into events
``(c_e, k_e)``: in context ``c_e`` the action makes the swarm emit symbol ``k_e``.
The learned operator row ``theta[c_e]`` is the world model's prediction of the
symbol in that context; the action's word is the reference it is compared with.
Per event, with posterior samples ``theta_s`` and the action's symbol smoothed,
``p_k = (1 - eps) * onehot(k) + eps / K`` (zeros must be smoothed: the KL is
infinite otherwise),

    mean_s KL(theta_s[c] || p_k) = KL(theta_bar[c] || p_k) + I[c]           (exact)

where ``theta_bar`` is the posterior mean and ``I[c] = mean_s KL(theta_s[c] ||
theta_bar[c])`` the mutual information between the next symbol and the
parameters (DESIGN.md, "Scoring over posterior samples"). For a Dirichlet row
``Dir(alpha)`` it has the closed form

    I = sum_k p_k (digamma(alpha_k + 1) - digamma(alpha_0 + 1)) - sum_k p_k log p_k,

``p = alpha / alpha_0``; it shrinks like ``(K - 1) / (2 alpha_0)``. The level
abnormality of an action is the sum over its events of ``risk + lambda * I``:
``lambda = +1`` is the expected abnormality (poorly known transitions cost),
``lambda = -1`` the expected free energy (risk minus information gain: poorly
known transitions attract), ``lambda = 0`` the plug-in KL. Risk and ``I`` are
always reported separately.

The preference over outcomes (active inference's ``C``) is separate: a weighted
sum of completion time, total distance and a clearance penalty, each scaled by the
mission's size so that the weights are dimensionless.

Batched scoring (:func:`score_events`) is ``jax.vmap`` over candidates and over
posterior samples, ``jax.jit``-compiled once per padded shape; :func:`pad_size`
rounds batch and event counts up to a few fixed sizes. The closed forms
(:func:`event_tables`) give the per-event costs the numba local search uses, and
the tests check them against the Monte Carlo mean.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from scipy.special import digamma

from hgm.errors import InputError

#: Default smoothing of the action's word (the reference of eq. 4).
DEFAULT_EPS = 0.05
#: Padded sizes for JAX batches (one compilation per size).
PAD_SIZES = (8, 32, 128, 512, 2048)


class LevelScore(NamedTuple):
    """Scores of a batch of candidates on one level, each of shape (B,)."""

    risk: np.ndarray  #: sum over events of KL(theta_bar[c] || p_k)
    info: np.ndarray  #: sum over events of the mutual information I[c]
    abnormality: np.ndarray  #: risk + lambda * info (eq. 4 over posterior samples)


@dataclass(frozen=True)
class Weights:
    """How the planner combines the terms: ``total = preference + beta * abnormality``.

    ``lam`` is the information weight (``+1`` expected abnormality, ``-1``
    expected free energy, ``0`` plug-in); ``beta`` weighs abnormality against the
    outcome preference; ``time``/``distance``/``clearance`` weigh the outcomes
    (completion time, total distance, clearance shortfall) inside the preference.
    ``eps`` smooths the action's word.
    """

    lam: float = 1.0
    beta: float = 0.002
    time: float = 1.0
    distance: float = 0.1
    clearance: float = 1.0
    eps: float = DEFAULT_EPS

    def __post_init__(self) -> None:
        for key in ("lam", "beta", "time", "distance", "clearance", "eps"):
            v = getattr(self, key)
            if not np.isfinite(v):
                raise InputError(f"weight {key!r} must be finite, got {v}")
        for key in ("beta", "time", "distance", "clearance"):
            if getattr(self, key) < 0:
                raise InputError(f"weight {key!r} must be non-negative, got {getattr(self, key)}")
        if not 0 < self.eps < 1:
            raise InputError(f"smoothing eps must be in (0, 1), got {self.eps}")


def smooth(p: np.ndarray, eps: float) -> np.ndarray:
    """``(1 - eps) p + eps / K`` along the last axis: no zeros left."""
    p = np.asarray(p, dtype=float)
    return (1.0 - eps) * p + eps / p.shape[-1]


def kl(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``KL(p || q)`` along the last axis (``0 log 0 = 0``; ``q`` must be positive)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * (np.log(p) - np.log(q)), 0.0)
    return terms.sum(-1)


def dirichlet_mutual_information(alpha: np.ndarray) -> np.ndarray:
    """Closed-form ``I(symbol; theta)`` for ``theta ~ Dir(alpha)`` (last axis), float64."""
    a = np.asarray(alpha, dtype=np.float64)
    if np.any(a <= 0):
        raise InputError("Dirichlet concentrations must be positive")
    a0 = a.sum(-1, keepdims=True)
    p = a / a0
    ent_mean = -np.sum(p * np.log(p), -1)
    mean_ent = digamma(a0[..., 0] + 1.0) - np.sum(p * digamma(a + 1.0), -1)
    return ent_mean - mean_ent


def event_tables(alpha: np.ndarray, eps: float = DEFAULT_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form per-event costs from Dirichlet concentrations ``alpha`` (C, K).

    Returns ``risk`` (C, K): ``KL(theta_bar[c] || p_k)`` for the action emitting
    symbol ``k`` in context ``c``, and ``info`` (C,): ``I[c]``.
    """
    a = np.asarray(alpha, dtype=np.float64)
    if a.ndim != 2:
        raise InputError(f"concentrations must be (contexts, symbols), got shape {a.shape}")
    k = a.shape[1]
    tb = a / a.sum(-1, keepdims=True)
    neg_ent = np.sum(tb * np.log(tb), -1)  # (C,)
    log_hit = np.log(1.0 - eps + eps / k)
    log_miss = np.log(eps / k)
    risk = neg_ent[:, None] - (tb * log_hit + (1.0 - tb) * log_miss)
    return risk, dirichlet_mutual_information(a)


def event_tables_mc(samples: np.ndarray, eps: float = DEFAULT_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo per-event costs from posterior samples (S, C, K): ``risk`` from
    the sample mean, ``info`` as ``mean_s KL(theta_s || theta_bar)`` (float64)."""
    s = np.asarray(samples, dtype=np.float64)
    s = np.clip(s, 1e-300, None)
    s = s / s.sum(-1, keepdims=True)
    tb = s.mean(0)
    k = s.shape[-1]
    eye = smooth(np.eye(k), eps)  # (K, K): row k is p_k
    risk = kl(tb[:, None, :], eye[None, :, :])
    info = kl(s, tb[None]).mean(0)
    return risk, info


def pad_size(n: int, sizes: tuple[int, ...] = PAD_SIZES) -> int:
    """The smallest fixed size >= n (multiples of the largest beyond it)."""
    for s in sizes:
        if n <= s:
            return s
    top = sizes[-1]
    return int(-(-n // top) * top)


@functools.cache
def _batched_kernel() -> Any:
    """The jitted (candidates x samples) scorer; built on first use (JAX loads lazily)."""
    import jax
    import jax.numpy as jnp

    def one_sample(theta: Any, log_p: Any, ctx: Any, sym: Any, mask: Any) -> Any:
        rows = theta[ctx]  # (E, K)
        lp = log_p[sym]  # (E, K)
        neg_ent = jnp.sum(jnp.where(rows > 0, rows * jnp.log(jnp.where(rows > 0, rows, 1.0)), 0.0), -1)
        per = neg_ent - jnp.sum(rows * lp, -1)
        return jnp.sum(jnp.where(mask, per, 0.0))

    def one_candidate(theta_s: Any, theta_bar: Any, log_p: Any, info_c: Any,
                      ctx: Any, sym: Any, mask: Any) -> Any:
        expected = jax.vmap(one_sample, in_axes=(0, None, None, None, None))(
            theta_s, log_p, ctx, sym, mask
        ).mean()
        risk = one_sample(theta_bar, log_p, ctx, sym, mask)
        info = jnp.sum(jnp.where(mask, info_c[ctx], 0.0))
        return risk, info, expected

    batched = jax.vmap(one_candidate, in_axes=(None, None, None, None, 0, 0, 0))
    return jax.jit(batched)


class BatchScorer:
    """Scores batches of event lists against one level's posterior samples with JAX.

    ``samples`` (S, C, K) posterior samples of the level's operator. Candidates
    come as ``contexts`` / ``symbols`` (B, E) int arrays with ``mask`` (B, E) bool;
    they are padded to :data:`PAD_SIZES` so that each shape compiles once.
    Returns a :class:`LevelScore`; ``expected`` (the Monte Carlo mean of the KL
    over samples, equal to ``risk + info`` up to sampling error) is kept for checks.
    """

    def __init__(self, samples: np.ndarray, eps: float = DEFAULT_EPS) -> None:
        s = np.asarray(samples, dtype=np.float64)
        if s.ndim != 3 or s.shape[0] < 1:
            raise InputError(f"posterior samples must be (S, C, K), got shape {s.shape}")
        s = np.clip(s, 1e-30, None)
        s = s / s.sum(-1, keepdims=True)
        self.n_contexts = s.shape[1]
        self.n_symbols = s.shape[2]
        self.eps = eps
        _, info = event_tables_mc(s, eps)
        self._theta_s = s.astype(np.float32)
        self._theta_bar = s.mean(0).astype(np.float32)
        self._log_p = np.log(smooth(np.eye(self.n_symbols), eps)).astype(np.float32)
        self._info = info.astype(np.float32)
        self.expected: np.ndarray | None = None

    def __call__(self, contexts: np.ndarray, symbols: np.ndarray, mask: np.ndarray | None = None,
                 lam: float = 1.0) -> LevelScore:
        ctx = np.asarray(contexts, dtype=np.int32)
        sym = np.asarray(symbols, dtype=np.int32)
        if ctx.ndim != 2 or ctx.shape != sym.shape:
            raise InputError("contexts and symbols must be (candidates, events) arrays of one shape")
        m = np.ones(ctx.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if ctx.size and (ctx.min() < 0 or ctx.max() >= self.n_contexts):
            raise InputError(f"context index outside 0..{self.n_contexts - 1}")
        if sym.size and (sym.min() < 0 or sym.max() >= self.n_symbols):
            raise InputError(f"symbol index outside 0..{self.n_symbols - 1}")
        b, e = ctx.shape
        bp, ep = pad_size(max(b, 1)), pad_size(max(e, 1))
        pc = np.zeros((bp, ep), np.int32)
        ps = np.zeros((bp, ep), np.int32)
        pm = np.zeros((bp, ep), bool)
        pc[:b, :e], ps[:b, :e], pm[:b, :e] = ctx, sym, m
        risk, info, expected = _batched_kernel()(
            self._theta_s, self._theta_bar, self._log_p, self._info, pc, ps, pm
        )
        risk = np.asarray(risk, dtype=float)[:b]
        info = np.asarray(info, dtype=float)[:b]
        self.expected = np.asarray(expected, dtype=float)[:b]
        return LevelScore(risk, info, risk + lam * info)


def preference(lengths: np.ndarray, scale: float, weights: Weights,
               clearance_shortfall: np.ndarray | float = 0.0) -> np.ndarray:
    """Outcome preference of candidates from their tour lengths ``lengths`` (B, Q).

    ``time * L_max / scale + distance * L_sum / (Q * scale) + clearance * shortfall
    / scale``: at constant speed the completion time is ``L_max / v_max``, so the
    ratios are speed-free; ``scale`` is a length of the mission (e.g. twice the
    mean depot-target distance). ``clearance_shortfall`` (B,) is the summed amount
    (metres) by which predicted separations fall below ``d_min``. Lower is preferred.
    """
    lengths = np.atleast_2d(np.asarray(lengths, dtype=float))
    q = lengths.shape[1]
    makespan = lengths.max(1) / scale
    total = lengths.sum(1) / (q * scale)
    short = np.asarray(clearance_shortfall, dtype=float) / scale
    return weights.time * makespan + weights.distance * total + weights.clearance * short


class LevelTables(NamedTuple):
    """Closed-form per-event costs of one level: ``risk`` (C, K), ``info`` (C,)."""

    risk: np.ndarray
    info: np.ndarray

    def cost(self, lam: float) -> np.ndarray:
        """(C, K) per-event abnormality ``risk + lam * info``."""
        return self.risk + lam * self.info[:, None]

    def score(self, ctx: np.ndarray, sym: np.ndarray, valid: np.ndarray, lam: float) -> LevelScore:
        """Sum over each candidate's valid events (last axis) -> :class:`LevelScore`."""
        ctx = np.asarray(ctx)
        sym = np.asarray(sym)
        valid = np.asarray(valid, dtype=bool)
        risk = np.where(valid, self.risk[ctx, sym], 0.0).sum(-1)
        info = np.where(valid, self.info[ctx], 0.0).sum(-1)
        return LevelScore(risk, info, risk + lam * info)


def level_tables(concentration: np.ndarray, eps: float = DEFAULT_EPS) -> LevelTables:
    """:class:`LevelTables` of a level from its Dirichlet posterior concentrations (C, K)."""
    risk, info = event_tables(concentration, eps)
    return LevelTables(risk, info)
