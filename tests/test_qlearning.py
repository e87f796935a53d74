"""The modified Q-learning baseline: initialisation from expert transitions, training, plans."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.baselines import qlearning as ql
from hgm.sim.metrics import check_routes
from hgm.sim.mission import random_mission


@pytest.fixture(scope="module")
def demos(aif_demos):  # noqa: ANN001, ANN201
    """The session's demonstrations as (mission, routes) pairs."""
    return ql.demos_from_file(str(aif_demos))


def test_expert_initialisation_touches_only_expert_transitions(aif_model, demos):
    """With no online episodes, Q is non-zero exactly on the experts' (state, action) pairs,
    and negative there (rewards are minus leg lengths)."""
    table = ql.train(aif_model, demos, ql.QLConfig(episodes=0, init_passes=2))
    seen = np.zeros_like(table.q, dtype=bool)
    for m, r in demos:
        for c, k, _, _ in ql.expert_transitions(aif_model, m, r):
            seen[c, k] = True
    assert np.array_equal(table.visits > 0, seen)
    assert (table.q[seen] < 0).all() and (table.q[~seen] == 0).all()


def test_single_transition_update_is_the_q_learning_rule(aif_model):
    """One terminal update moves Q by alpha * (r - Q)."""
    table = ql.QTable(np.zeros((3, 2)), np.zeros((3, 2)))
    cfg = ql.QLConfig(alpha=0.5, gamma=0.9)
    ql._update(table, 1, 0, -2.0, None, cfg)
    assert table.q[1, 0] == pytest.approx(-1.0)
    ql._update(table, 0, 1, -1.0, 1, cfg)  # bootstraps on max Q[1] = 0 (unvisited action)
    assert table.q[0, 1] == pytest.approx(-0.5)


def test_online_episodes_change_the_table_deterministically(aif_model, demos):
    """Episodes update Q; the same seed gives the same table."""
    a = ql.train(aif_model, demos, ql.QLConfig(episodes=0))
    b = ql.train(aif_model, demos, ql.QLConfig(episodes=5, seed=1))
    c = ql.train(aif_model, demos, ql.QLConfig(episodes=5, seed=1))
    assert not np.allclose(a.q, b.q)
    np.testing.assert_array_equal(b.q, c.q)


def test_q_policy_plans_every_target_once(aif_model, demos):
    """The greedy Q policy's plan visits each target exactly once, with every UAV used."""
    table = ql.train(aif_model, demos, ql.QLConfig(episodes=3))
    m = random_mission(31, n_targets=13, uavs=3)
    routes = ql.plan(m, aif_model, table)
    check_routes(m, routes)
    assert all(len(r) > 0 for r in routes)


def test_bad_config_and_empty_demos_are_input_errors(aif_model):
    """Out-of-range settings and no demonstrations raise InputError."""
    with pytest.raises(InputError, match="alpha"):
        ql.QLConfig(alpha=1.5)
    with pytest.raises(InputError, match="demonstration"):
        ql.train(aif_model, [], ql.QLConfig())
