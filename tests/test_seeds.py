"""One user seed, independent streams (sim/seeds.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.seeds import child_seeds


def test_child_seeds_are_distinct_deterministic_and_not_the_seed() -> None:
    """Children of one seed differ from each other and from the seed, repeat for the same
    seed, and give uncorrelated streams (|r| < 0.05 over 10k draws)."""
    a = child_seeds(7, 3)
    assert a == child_seeds(7, 3) and len(set(a)) == 3 and 7 not in a
    assert a != child_seeds(8, 3) and child_seeds(2**63 - 1, 2)[0] >= 0
    x, y = (np.random.default_rng(s).standard_normal(10_000) for s in a[:2])
    assert abs(np.corrcoef(x, y)[0, 1]) < 0.05


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3"])
def test_child_seeds_refuse_a_bad_seed(bad) -> None:  # noqa: ANN001
    """A negative, fractional, boolean or text seed is a one-line InputError."""
    with pytest.raises(InputError, match="seed"):
        child_seeds(bad, 2)
