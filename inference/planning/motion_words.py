"""Motion level: the motion word of a leg (paper eq. 9).

A motion word is a short sequence of motion letters (``WORD_LENGTH`` segments of
the leg ahead). Its events are ``(context(leg symbol, threat, previous letter),
letter)`` under the learned operator ``T_Rte->Mot`` (``wm.motion_context``).
Candidates are the constant words (every letter repeated) and two chains decoded
from the operator: the most probable letter after each letter, over all letters
and over the repulsive ones only.

The threat flag of the context is not observed but predicted: with ``p_threat``
the probability, from the estimator's collision prediction or the planned
separations, that another UAV or an obstacle comes within the threat radius, a
word's abnormality is the expectation ``(1 - p) A(w | threat = 0) + p A(w | threat
= 1)``. When a collision is predicted the attractive words become abnormal and
the argmin switches to words with repulsive letters (paper section 3.3 (3)). The
preference charges the time a slower word loses on the leg.
"""

from __future__ import annotations

import numpy as np

from hgm.inference.planning.choice import Choice
from hgm.inference.planning.model_view import PlannerModel
from hgm.inference.planning.scoring import LevelScore, LevelTables, Weights

#: Letters per motion word (segments of the leg ahead that one decision covers).
WORD_LENGTH = 4


def candidate_table(wm: PlannerModel, tables: LevelTables, lam: float,
                    length: int = WORD_LENGTH) -> np.ndarray:
    """Candidate words of every leg symbol, (K_rte + 1, K_mot + 2, length): the constant
    words and the two decoded chains (all letters / repulsive letters only). Kept in
    ``tables.derived`` (the tables are ``wm``'s motion level)."""
    key = ("candidate_words", float(lam), int(length))
    hit = tables.derived.get(key)
    if hit is not None:
        return hit
    k = len(wm.levels["motion"].symbols)
    n_leg = wm.config.k_route + 1
    rep = np.asarray(wm.letter_repulsive, dtype=bool)
    cost = tables.cost(lam)
    legs = np.arange(n_leg)
    const = np.broadcast_to(np.arange(k)[None, :, None], (n_leg, k, length))
    chains = []
    for allowed in (np.ones(k, bool), rep if rep.any() else np.ones(k, bool)):
        prev = np.full(n_leg, k)
        word = np.empty((n_leg, length), dtype=np.int64)
        for t in range(length):
            c = np.asarray(wm.motion_context(legs, np.zeros_like(legs), prev))
            row = np.where(allowed[None], cost[c], np.inf)
            prev = np.argmin(row, axis=1)
            word[:, t] = prev
        chains.append(word[:, None, :])
    out = np.concatenate([const, *chains], axis=1).astype(np.int64)
    tables.derived[key] = out
    return out


def choose_motion_words(wm: PlannerModel, leg_symbols: np.ndarray, p_threat: np.ndarray, *,
                        tables: LevelTables, weights: Weights, leg_time: np.ndarray,
                        time_scale: float, p_collision: np.ndarray | None = None) -> list[Choice]:
    """Eq. 9 for ``M`` legs at once (one batch over the legs).

    ``p_collision`` (M,): predicted probability of a conflict (coming inside the safety
    distance); the clearance preference charges ``clearance * p * (1 - repulsive
    fraction)`` to a word, the outcome prior that makes a predicted collision switch
    the swarm to repulsive words."""
    leg_symbols = np.asarray(leg_symbols, dtype=np.int64)
    m = leg_symbols.size
    if m == 0:
        return []
    words = candidate_table(wm, tables, weights.lam)[leg_symbols]  # (M, W, L)
    k = len(wm.levels["motion"].symbols)
    prev = np.concatenate([np.full(words.shape[:2] + (1,), k), words[..., :-1]], axis=-1)
    legs = np.broadcast_to(leg_symbols[:, None, None], words.shape)
    valid = np.ones(words.shape, bool)
    p = np.clip(np.asarray(p_threat, dtype=float), 0.0, 1.0)[:, None]
    parts = []
    for threat in (0, 1):
        ctx = np.asarray(wm.motion_context(legs, np.full_like(legs, threat), prev))
        parts.append(tables.score(ctx, words, valid, weights.lam))
    score = LevelScore(*((1 - p) * a + p * b for a, b in zip(parts[0], parts[1], strict=True)))
    cent = np.asarray(wm.letter_centroids)
    speed = np.clip(cent[words, 0].mean(-1), 0.05, 1.0)
    pref = (weights.time * np.asarray(leg_time, float)[:, None] * (1.0 / speed - 1.0)
            / max(time_scale, 1e-9))
    rep = np.asarray(wm.letter_repulsive, dtype=bool)[words].mean(-1)
    if p_collision is not None:
        pc = np.clip(np.asarray(p_collision, dtype=float), 0.0, 1.0)[:, None]
        pref = pref + weights.clearance * pc * (1.0 - rep)
    total = pref + weights.beta * score.abnormality
    best = np.argmin(total, axis=1)
    out = []
    for i in range(m):
        out.append(Choice(list(words[i]), score.risk[i], score.info[i],
                          score.abnormality[i], pref[i], total[i], int(best[i]),
                          {"repulsive_fraction": rep[i], "speed_factor": speed[i],
                           "p_threat": float(p[i, 0])}))
    return out


def is_repulsive(wm: PlannerModel, word: list[int]) -> bool:
    """True when most letters of ``word`` are repulsive."""
    rep = np.asarray(wm.letter_repulsive, dtype=bool)
    return bool(rep[np.asarray(word, dtype=np.int64)].mean() > 0.5)
