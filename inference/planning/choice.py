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


def term_influence(terms: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """What each additive term of a score carried in a choice among alternatives.

    ``terms``: name -> (A,) contributions whose sum is the total the argmin is taken of.
    Per term: ``reordered``, the pairs of alternatives whose order the term decides (their
    order by the total differs from their order by the total without the term), out of
    ``pairs``; ``decisive``, 1 when without the term another alternative would be chosen;
    ``spread``, the term's range over the alternatives.
    """
    arr = {k: np.asarray(v, dtype=float) for k, v in terms.items()}
    total = sum(arr.values(), np.zeros_like(next(iter(arr.values()))))
    a = total.size
    iu = np.triu_indices(a, 1)
    tol = 1e-12 * max(1.0, float(np.abs(total).max(initial=0.0)))
    out: dict[str, dict[str, float]] = {}
    for name, term in arr.items():
        rest = total - term
        d_all = np.sign(np.where(np.abs(total[:, None] - total[None]) > tol, total[:, None] - total[None], 0))
        d_rest = np.sign(np.where(np.abs(rest[:, None] - rest[None]) > tol, rest[:, None] - rest[None], 0))
        flipped = int(np.sum(d_all[iu] != d_rest[iu]))
        out[name] = {"reordered": flipped, "pairs": len(iu[0]),
                     "decisive": int(a > 1 and int(np.argmin(rest)) != int(np.argmin(total))),
                     "spread": float(np.ptp(term)) if a else 0.0}
    return out


def choice_terms(c: Choice, beta: float, lam: float) -> dict[str, np.ndarray]:
    """A :class:`Choice`'s total split into its additive terms: the outcome preference,
    ``beta * risk`` and ``beta * lam * info`` (eq. 11 with eq. 4)."""
    return {"preference": c.preference, "abnormality_risk": beta * c.risk,
            "abnormality_info": beta * lam * c.info}


def merge_influence(parts: list[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    """Sum :func:`term_influence` over several choices of one level (e.g. every UAV's
    order, every leg's word); ``decisive`` becomes the number of choices decided."""
    out: dict[str, dict[str, float]] = {}
    for part in parts:
        for name, v in part.items():
            acc = out.setdefault(name, {"reordered": 0, "pairs": 0, "decisive": 0, "spread": 0.0})
            acc["reordered"] += v["reordered"]
            acc["pairs"] += v["pairs"]
            acc["decisive"] += v["decisive"]
            acc["spread"] = max(acc["spread"], v["spread"])
    return out
