"""A level's decision: the chosen alternative with the scores of every alternative.

Every chooser of :mod:`hgm.inference.planning` (eqs. 5-9) returns a :class:`Choice`;
:func:`make_choice` combines a level score and an outcome preference into one by
eq. 11's ``total = preference + beta * abnormality``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hgm.inference.planning.scoring import LevelScore, Weights


@dataclass(frozen=True)
class Choice:
    """A level decision: the chosen alternative and the scores of every alternative.

    ``alternatives`` are the candidate actions (orders, positions, UAVs, words, ...),
    ``risk``/``info``/``abnormality``/``preference``/``total`` (A,) their scores
    (``total = preference + beta * abnormality``), ``index`` the argmin of ``total``.
    """

    alternatives: list[Any]
    risk: np.ndarray
    info: np.ndarray
    abnormality: np.ndarray
    preference: np.ndarray
    total: np.ndarray
    index: int
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def chosen(self) -> Any:
        """The chosen alternative."""
        return self.alternatives[self.index]

    def to_json(self, limit: int = 8) -> dict[str, Any]:
        """The choice and up to ``limit`` best alternatives with their scores."""
        order = np.argsort(self.total, kind="stable")[:limit]

        def plain(a: Any) -> Any:
            if isinstance(a, np.ndarray):
                return a.tolist()
            if isinstance(a, np.integer):
                return int(a)
            return a

        return {
            "chosen": plain(self.chosen),
            "n_alternatives": len(self.alternatives),
            "alternatives": [
                {"action": plain(self.alternatives[i]), "risk": float(self.risk[i]),
                 "info": float(self.info[i]), "abnormality": float(self.abnormality[i]),
                 "preference": float(self.preference[i]), "total": float(self.total[i])}
                for i in order
            ],
        }


def make_choice(alternatives: list[Any], score: LevelScore, preference: np.ndarray,
                weights: Weights, **extra: Any) -> Choice:
    """Combine a level score and a preference into a :class:`Choice` (argmin of the total)."""
    pref = np.asarray(preference, dtype=float)
    total = pref + weights.beta * score.abnormality
    return Choice(alternatives, score.risk, score.info, score.abnormality, pref, total,
                  int(np.argmin(total)), dict(extra))
