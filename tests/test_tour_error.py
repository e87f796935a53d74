"""The repeat-flight floor of experiments/bench_site_pipeline.py (experiments/_tour_error.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

PATH = Path(__file__).resolve().parents[1] / "experiments" / "_tour_error.py"


@pytest.fixture(scope="module")
def tour_error():  # noqa: ANN201 (a module)
    spec = importlib.util.spec_from_file_location("_tour_error", PATH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["_tour_error"] = mod  # dataclasses resolve their module's annotations there
    spec.loader.exec_module(mod)
    yield mod
    del sys.modules["_tour_error"]


@pytest.mark.parametrize("repeats", [2, 4])
def test_floor_is_one_flights_error_against_the_true_mean(tour_error, repeats):
    """Tours of true mean mu flown with relative noise N(0, s^2): the floor estimates
    median |t / mu - 1| = s * Phi^-1(3/4) (within 5 % for 6000 tours), whatever R."""
    rng = np.random.default_rng(3)
    s = 0.02
    mu = rng.uniform(60.0, 150.0, size=(300, 1, 20))
    flown = mu * (1 + s * rng.standard_normal((300, repeats, 20)))
    got = tour_error.repeat_floor(list(flown))
    assert got == pytest.approx(s * norm.ppf(0.75), rel=0.05)


def test_floor_of_two_flights_is_their_relative_difference_over_root_two(tour_error):
    """R = 2: the floor is the median over both flights of |t_k / t_other - 1| / sqrt 2."""
    flown = [np.array([[100.0, 50.0], [110.0, 50.0]])]
    want = np.median(np.array([100 / 110 - 1, 0.0, 110 / 100 - 1, 0.0]).__abs__()) / np.sqrt(2)
    assert tour_error.repeat_floor(flown) == pytest.approx(want, rel=1e-12)


def test_floor_refuses_a_single_flight(tour_error):
    """One flight of a plan has no flight-to-flight difference: a clear error."""
    with pytest.raises(ValueError, match="two flights"):
        tour_error.repeat_floor([np.ones((1, 3))])
