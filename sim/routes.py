"""A plan's routes in array form: the assignment ``A_m`` and the padded visiting orders.

Routes are lists of 0-based target indices, one list per UAV (the expert's, the
planner's and the demonstrations' common form); the encoders read them as arrays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def assignment_from_routes(routes: Sequence[Sequence[int]], n_targets: int) -> np.ndarray:
    """(N,) int64 UAV of each target (``A_m``), -1 for a target no route visits."""
    a = np.full(n_targets, -1, dtype=np.int64)
    for q, r in enumerate(routes):
        a[np.asarray(r, dtype=np.int64)] = q
    return a


def pad_routes(routes: Sequence[Sequence[int]]) -> np.ndarray:
    """Routes as an (R, L) int64 array, -1 padded (L >= 1)."""
    length = max((len(r) for r in routes), default=0)
    out = np.full((len(routes), max(length, 1)), -1, dtype=np.int64)
    for u, r in enumerate(routes):
        out[u, : len(r)] = r
    return out
