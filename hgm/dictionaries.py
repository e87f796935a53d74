"""The symbolic dictionaries D_Msn, D_Rte, D_Mot (paper 3.2): observed words and frequencies.

A word is written as its symbol indices joined by ``.`` (mission phrases join the
sorted mission words with ``+``). Each dictionary keeps the ``max_words`` most
frequent words with their counts plus the number of distinct words and of
occurrences, so the model file stays small; ``hgm diagnose`` reports the most frequent
words (:func:`hgm.diagnose.top_words`). The count tensors of the transition
operators are built in :func:`hgm.fit.fit_world_model` with
:func:`hgm.operators.count_matrix`.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, NamedTuple

import numpy as np

#: Words kept per dictionary in the model file.
MAX_WORDS = 500


class Dictionary(NamedTuple):
    """Most frequent words (W,) str, their counts (W,), distinct words, total occurrences."""

    words: np.ndarray
    counts: np.ndarray
    n_distinct: int
    n_total: int


def _dictionary(words: list[str], max_words: int) -> Dictionary:
    c = Counter(words)
    top = c.most_common(max_words)
    return Dictionary(np.array([w for w, _ in top], dtype=str),
                      np.array([n for _, n in top], dtype=np.int64), len(c), len(words))


def _join(seq: np.ndarray) -> str:
    return ".".join(str(int(x)) for x in seq if x >= 0)


def build_dictionaries(words: Any, sym: Any, max_words: int = MAX_WORDS) -> dict[str, Dictionary]:
    """D_Msn (mission words), D_Msn_phrase (phrases), D_Rte (route words), D_Mot (motion words)."""
    msn = words.mission_sym
    mission_words = [str(int(w)) for w in msn[msn >= 0]]
    phrases = ["+".join(str(int(w)) for w in sorted(row[row >= 0])) for row in msn]
    rs = words.route_sym.reshape(-1, words.route_sym.shape[-1])
    route_words = [_join(r) for r in rs if (r >= 0).any()]
    _, mot_sym, _ = words.levels["motion"]
    wid = words.motion_word_id
    motion_words: list[str] = []
    if wid.size:
        bounds = np.flatnonzero(np.diff(wid)) + 1
        motion_words = [_join(p) for p in np.split(mot_sym, bounds)]
    return {"mission": _dictionary(mission_words, max_words),
            "phrase": _dictionary(phrases, max_words),
            "route": _dictionary(route_words, max_words),
            "motion": _dictionary(motion_words, max_words)}
