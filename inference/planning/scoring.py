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

The closed forms (:func:`event_tables`, on :mod:`hgm.dirichlet`) give the per-event
costs that :class:`LevelTables` sums over a candidate's events and that the numba route
kernel reads; the tests check them against the Monte Carlo mean over samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from hgm import dirichlet
from hgm.errors import InputError

#: Default smoothing of the action's word (the reference of eq. 4).
DEFAULT_EPS = 0.05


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


def event_tables(alpha: np.ndarray, eps: float = DEFAULT_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form per-event costs from Dirichlet concentrations ``alpha`` (C, K).

    Returns ``risk`` (C, K): ``KL(theta_bar[c] || p_k)`` for the action emitting
    symbol ``k`` in context ``c``, and ``info`` (C,): ``I[c]``.
    """
    a = np.asarray(alpha, dtype=np.float64)
    if a.ndim != 2:
        raise InputError(f"concentrations must be (contexts, symbols), got shape {a.shape}")
    k = a.shape[1]
    tb = dirichlet.mean(a)
    neg_ent = -dirichlet.entropy(tb)  # (C,)
    log_hit = np.log(1.0 - eps + eps / k)
    log_miss = np.log(eps / k)
    risk = neg_ent[:, None] - (tb * log_hit + (1.0 - tb) * log_miss)
    return risk, dirichlet.mutual_information(a)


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


@dataclass(frozen=True, eq=False)
class LevelTables:
    """Closed-form per-event costs of one level: ``risk`` (C, K), ``info`` (C,).

    ``derived`` holds what a level chooser computes once from the tables and reuses
    (the motion level's candidate words per lambda: :func:`~hgm.inference.planning.
    motion_words.candidate_table`); it lives and dies with the tables.
    """

    risk: np.ndarray
    info: np.ndarray
    derived: dict[tuple[Any, ...], np.ndarray] = field(default_factory=dict, repr=False)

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
