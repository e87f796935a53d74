"""Abnormality (paper eq. 4) over posterior samples, and the outcome preference.

A candidate action ``a`` on level ``l`` is encoded by the world model into events
``(c_e, k_e)``: in context ``c_e`` the action makes the swarm emit symbol ``k_e``.
Eq. 4 compares the action's word with the learned reference, in that order,
``A(a) = KL(q(W | a) || p_ref)``: ``q`` is the action's symbol smoothed,
``q_k = (1 - eps) * onehot(k) + eps / K``, and ``p_ref`` is the operator row
``theta[c_e]`` of the event's context (the row must be positive: a Dirichlet row is).
Averaged over posterior samples ``theta_s ~ Dir(alpha[c])`` (DESIGN.md, "Scoring
over posterior samples") it has the closed form, the expected surprisal of the word,

    mean_s KL(q_k || theta_s[c]) = -H(q_k) - sum_j q_kj (digamma(alpha_cj) - digamma(alpha_c0))
                                 = risk[c, k] + info[c, k]                              (exact)

    risk[c, k] = KL(q_k || theta_bar[c])                                     (the plug-in)
    info[c, k] = sum_j q_kj (log theta_bar_cj - digamma(alpha_cj) + digamma(alpha_c0)) >= 0

with ``theta_bar`` the posterior mean (:func:`hgm.dirichlet.expected_kl_split`). The
information term depends on the symbol: it is large where the word puts its mass on
entries of the row that are poorly known (few counts), and shrinks like
``1 / (2 alpha)``. The level abnormality of an action is the sum over its events of
``risk + lambda * info``: ``lambda = +1`` is the expected abnormality (poorly known
transitions cost), ``lambda = -1`` rewards them (information seeking, expected free
energy's epistemic part), ``lambda = 0`` the plug-in KL. Risk and ``info`` are always
reported separately.

The preference over outcomes (active inference's ``C``) is separate: a weighted
sum of completion time, total distance and a clearance penalty, each scaled by the
mission's size so that the weights are dimensionless.

The closed forms (:func:`event_tables`, on :mod:`hgm.dirichlet`) give the per-event
costs (C, K) that :class:`LevelTables` sums over a candidate's events and that the numba
route kernel reads; the tests check them against the Monte Carlo mean over samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from hgm import dirichlet
from hgm.checks import check_fields
from hgm.errors import InputError

#: Default smoothing of the action's word (the reference of eq. 4).
DEFAULT_EPS = 0.05


class LevelScore(NamedTuple):
    """Scores of a batch of candidates on one level, each of shape (B,)."""

    risk: np.ndarray  #: sum over events of KL(q_k || theta_bar[c])
    info: np.ndarray  #: sum over events of info[c, k] (the posterior-uncertainty term)
    abnormality: np.ndarray  #: risk + lambda * info (eq. 4 over posterior samples)


@dataclass(frozen=True)
class Weights:
    """How the planner combines the terms: ``total = preference + beta * abnormality``.

    ``lam`` is the information weight (``+1`` expected abnormality, ``-1``
    information seeking, ``0`` plug-in); ``beta`` weighs abnormality against the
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
        check_fields(self, "weight", "finite", ("lam", "eps"))
        check_fields(self, "weight", "non-negative", ("beta", "time", "distance", "clearance"))
        if not 0 < self.eps < 1:
            raise InputError(f"smoothing eps must be in (0, 1), got {self.eps}")


def smooth(p: np.ndarray, eps: float) -> np.ndarray:
    """``(1 - eps) p + eps / K`` along the last axis: no zeros left."""
    p = np.asarray(p, dtype=float)
    return (1.0 - eps) * p + eps / p.shape[-1]


def event_tables(alpha: np.ndarray, eps: float = DEFAULT_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form per-event costs (eq. 4 over posterior samples) from Dirichlet
    concentrations ``alpha`` (C, K).

    Returns ``risk`` (C, K), ``KL(q_k || theta_bar[c])``, and ``info`` (C, K), the
    non-negative rest of ``mean_s KL(q_k || theta_s[c])``, for the action emitting
    symbol ``k`` in context ``c`` (``q_k`` the smoothed one-hot of ``k``).
    """
    a = np.asarray(alpha, dtype=np.float64)
    if a.ndim != 2:
        raise InputError(f"concentrations must be (contexts, symbols), got shape {a.shape}")
    k = a.shape[1]
    neg_ent = -dirichlet.entropy(smooth(np.eye(k), eps)[0])  # -H(q_k), the same for every k

    def against_word(f: np.ndarray) -> np.ndarray:
        # sum_j q_kj f[c, j] for q_k = (1 - eps) onehot(k) + eps / K, written so that a
        # row with equal entries gives exactly equal costs (no rounding tie-breaks).
        return (1.0 - eps) * f + (eps / k) * f.sum(-1, keepdims=True)

    info = against_word(dirichlet.log_gap(a))  # validates a > 0
    risk = neg_ent - against_word(np.log(dirichlet.mean(a)))
    return risk, info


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
    """Closed-form per-event costs of one level: ``risk`` (C, K), ``info`` (C, K).

    ``derived`` holds what a level chooser computes once from the tables and reuses
    (the motion level's candidate words per lambda: :func:`~hgm.inference.planning.
    motion_words.candidate_table`); it lives and dies with the tables.
    """

    risk: np.ndarray
    info: np.ndarray
    derived: dict[tuple[Any, ...], np.ndarray] = field(default_factory=dict, repr=False)

    def cost(self, lam: float) -> np.ndarray:
        """(C, K) per-event abnormality ``risk + lam * info``."""
        return self.risk + lam * self.info

    def score(self, ctx: np.ndarray, sym: np.ndarray, valid: np.ndarray, lam: float) -> LevelScore:
        """Sum over each candidate's valid events (last axis) -> :class:`LevelScore`."""
        ctx = np.asarray(ctx)
        sym = np.asarray(sym)
        valid = np.asarray(valid, dtype=bool)
        risk = np.where(valid, self.risk[ctx, sym], 0.0).sum(-1)
        info = np.where(valid, self.info[ctx, sym], 0.0).sum(-1)
        return LevelScore(risk, info, risk + lam * info)


def level_tables(concentration: np.ndarray, eps: float = DEFAULT_EPS) -> LevelTables:
    """:class:`LevelTables` of a level from its Dirichlet posterior concentrations (C, K)."""
    risk, info = event_tables(concentration, eps)
    return LevelTables(risk, info)
