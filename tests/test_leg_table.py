"""Leg prices read from a table in flight (inference/planning/leg_table.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.planning.leg_table import new_city_pricing, table_leg_cost
from hgm.inference.planning.planner import mission_scale


class _Pricer:
    """An asymmetric pricer (eastward legs cost 1.5 x their length) counting its legs."""

    def __init__(self) -> None:
        self.legs = 0

    def __call__(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a, b = np.asarray(a, float), np.asarray(b, float)
        self.legs += len(a)
        d = b - a
        return np.linalg.norm(d, axis=1) * np.where(d[:, 0] > 0, 1.5, 1.0)


def test_table_prices_equal_the_pricer_and_known_legs_are_not_repriced():
    """Node-node, start-node and unknown legs cost exactly what the pricer says; after the
    table is built, legs between known points call the pricer for nothing, an unknown leg
    for itself alone."""
    rng = np.random.default_rng(0)
    nodes, starts = rng.uniform(0, 1000, (6, 2)), rng.uniform(0, 1000, (2, 2))
    price = _Pricer()
    cost = table_leg_cost(nodes, starts, price)
    built = price.legs
    a = np.vstack([nodes[[0, 3, 5]], starts[[1, 0]]])
    b = nodes[[2, 2, 0, 4, 1]]
    np.testing.assert_allclose(cost(a, b), _Pricer()(a, b), rtol=0, atol=0)
    assert price.legs == built
    odd = rng.uniform(0, 1000, (1, 2))
    np.testing.assert_allclose(cost(np.vstack([odd, nodes[:1]]), nodes[1:3]),
                               _Pricer()(np.vstack([odd, nodes[:1]]), nodes[1:3]))
    assert price.legs == built + 1


def test_given_node_prices_are_read_and_only_start_legs_priced():
    """With the node-to-node matrix given, the table reads it (an arbitrary matrix comes
    back as given) and prices only the starts' legs (P x K)."""
    rng = np.random.default_rng(1)
    nodes, starts = rng.uniform(0, 1000, (5, 2)), rng.uniform(0, 1000, (3, 2))
    given = rng.uniform(1, 2, (5, 5))
    np.fill_diagonal(given, 0.0)
    price = _Pricer()
    cost = table_leg_cost(nodes, starts, price, given)
    assert price.legs == 3 * 5
    i, j = np.meshgrid(range(5), range(5), indexing="ij")
    np.testing.assert_array_equal(cost(nodes[i.ravel()], nodes[j.ravel()]), given.ravel())


def test_new_city_pricing_grows_the_node_prices_as_the_site_level_predicts():
    """With a prior site level: the grown node matrix equals predict_leg_times of the grown
    mission (relative 1e-9), the table's legs (from positions, to the new city) equal
    leg_pricing's pricer (also when that pricer was built before the new city), and in
    still air nothing is priced (None, the length scale)."""
    from hgm.inference.planning.site_outcomes import leg_pricing, predict_leg_times
    from hgm.sim.mission import random_mission
    from hgm.site_level import prior_site_level

    m = random_mission(3, 6, 2)
    m2 = m.replace(targets=np.vstack([m.targets, [[420.0, 610.0]]]))

    class Site:
        site = prior_site_level(m.area, m.v_max)

    class StillAir:
        site = None

    pos = np.random.default_rng(3).uniform(100, 900, (2, 2))
    node = predict_leg_times(Site.site, m).mean
    (cost, scale), grown = new_city_pricing(Site(), m2, pos, node, np.array([2, 0]))
    np.testing.assert_allclose(grown, predict_leg_times(Site.site, m2).mean, rtol=1e-9, atol=1e-9)
    price, want_scale = leg_pricing(Site(), m2, mission_scale(m2))
    assert cost is not None and price is not None and scale == want_scale
    a = np.vstack([pos, pos, m2.points[[0, 7]]])  # priced in the call, on demand, nodes
    b = m2.points[[7, 0, 5, 4, 7, 2]]
    np.testing.assert_allclose(cost(a, b), price(a, b), rtol=1e-9)
    before, _ = leg_pricing(Site(), m, mission_scale(m))  # built before the new city
    (cost2, scale2), grown2 = new_city_pricing(Site(), m2, pos, node, np.array([2, 0]),
                                               price=before)
    assert scale2 == scale and grown2 is not None and cost2 is not None
    np.testing.assert_array_equal(grown2, grown)
    np.testing.assert_array_equal(cost2(a, b), cost(a, b))
    (none, length_scale), same = new_city_pricing(StillAir(), m2, pos, None, np.array([2, 0]))
    assert none is None and same is None and length_scale == mission_scale(m2)


def test_wrong_leg_price_shapes_are_one_line_errors():
    """Node or start prices of the wrong shape: one-line InputError."""
    pts = np.zeros((4, 2)) + np.arange(4)[:, None]
    with pytest.raises(InputError, match=r"must be \(4, 4\)"):
        table_leg_cost(pts, pts[:1], _Pricer(), np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"must be \(1, 4\)"):
        table_leg_cost(pts, pts[:1], _Pricer(), None, np.zeros((2, 4)))
