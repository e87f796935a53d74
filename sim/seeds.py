"""Independent random streams from one user seed.

A command takes one ``--seed``; every random stream inside it (the planner's proposals
and its expert's variation, the simulator's sensor and its planner, ...) gets its own
child of ``numpy.random.SeedSequence(seed)``, so no two streams share draws and the same
seed still gives the same files.
"""

from __future__ import annotations

import numpy as np

from hgm.errors import InputError


def child_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent integer seeds (0 <= s < 2**32) spawned from ``seed``."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(int(seed)).spawn(n)]
