"""Metrics: lengths, timing, separations, collisions, smoothness."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.metrics import (
    check_routes,
    log_dimensionless_jerk,
    plan_metrics,
    route_lengths,
    trajectory_metrics,
)
from hgm.sim.mission import mission_from_dict


def _square():
    return mission_from_dict(
        {"depot": [500, 500], "targets": [[600, 500], [600, 600], [400, 500], [400, 400]], "uavs": 2}
    )


def test_route_lengths_by_hand():
    """Tour lengths match a hand computation (depot -> targets -> depot)."""
    m = _square()
    lengths = route_lengths(m, [[0, 1], [2, 3]])
    assert np.allclose(lengths, [100 + 100 + np.hypot(100, 100), 100 + 100 + np.hypot(100, 100)])
    pm = plan_metrics(m, [[0, 1], [2, 3]])
    assert pm["completion_time"] == pytest.approx(lengths.max() / m.v_max)
    assert pm["total_distance"] == pytest.approx(lengths.sum())
    assert pm["workload"]["targets"] == [2, 2]


def test_depot_zone_is_not_an_encounter():
    """UAVs sharing the depot at take-off and landing are not counted as collisions."""
    m = mission_from_dict(
        {"depot": [500, 500], "targets": [[500, 800], [500, 200]], "uavs": 2}
    )
    pm = plan_metrics(m, [[0], [1]])
    assert pm["uav_collisions"] == 0
    assert pm["min_separation"] >= 2 * m.d0 - m.v_max  # first samples outside the zone


def test_timed_crossing_is_detected():
    """A crossing away from the depot at the same instant counts as a UAV collision."""
    m = mission_from_dict(
        {"depot": [500, 100], "targets": [[400, 500], [600, 700], [600, 500], [400, 700]],
         "uavs": 2, "d_min": 10.0, "d0": 50.0}
    )
    pm = plan_metrics(m, [[0, 1], [2, 3]])  # mirror-image legs cross at (500, 600) together
    # sampled every d_min / (2 v_max) seconds, the closest sample is within d_min / 2
    assert pm["uav_collisions"] == 1 and pm["min_separation"] < m.d_min / 2


def test_obstacle_clearance():
    """A leg through a static obstacle has negative clearance and counts as a collision."""
    m = mission_from_dict(
        {"depot": [100, 500], "targets": [[900, 500]], "uavs": 1,
         "static_obstacles": [{"center": [500, 500], "radius": 30}]}
    )
    pm = plan_metrics(m, [[0]])
    assert pm["min_obstacle_clearance"] == pytest.approx(-30.0, abs=1.0)
    assert pm["obstacle_collisions"] == 1


@pytest.mark.parametrize(
    ("routes", "message"),
    [
        ([[0, 1], [2]], "never visits target 3"),
        ([[0, 1], [2, 3, 3]], "more than once"),
        ([[0, 1, 2, 3]], "2 UAVs"),
        ([[0, 1], [2, 7]], "outside 0..3"),
        ([[0, 1], [2, "3"]], "non-integer"),
        ("abc", "one list of target indices per UAV"),
    ],
)
def test_bad_routes(routes, message):
    """Invalid plans are rejected with a one-line message naming the problem."""
    with pytest.raises(InputError, match=message):
        check_routes(_square(), routes)


def test_ldlj_prefers_smooth_motion():
    """A constant-speed line is smoother (higher LDLJ) than the same line with jitter."""
    t = np.linspace(0, 10, 201)
    smooth = np.stack([20 * t, np.zeros_like(t)], axis=1)
    rng = np.random.default_rng(0)
    jitter = smooth + rng.normal(0, 0.5, smooth.shape)
    assert log_dimensionless_jerk(t, smooth) > log_dimensionless_jerk(t, jitter)


def test_trajectory_metrics_lengths():
    """Flown path length is the sum of sampled segment lengths."""
    m = _square()
    t = np.linspace(0, 10, 11)
    pos = np.zeros((2, 11, 2))
    pos[0, :, 0] = 500 + 10 * t
    pos[1, :, 1] = 500 - 10 * t
    out = trajectory_metrics(m, t, pos)
    assert out["total_distance"] == pytest.approx(200.0)
    assert out["completion_time"] == pytest.approx(10.0)
