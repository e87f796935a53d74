"""Obstacle events are the truth's (inference/control/world.py): present from their event
time, on the UAVs' map only once a UAV senses them within the sensing range."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import hgm.inference.control.loop as loop
from hgm.errors import InputError
from hgm.inference.control import world
from hgm.inference.control.guarded_motion import GuardConfig
from hgm.inference.control.simulator import simulate
from hgm.inference.planning.planner import PlannerConfig
from hgm.sim.metrics import check_routes
from hgm.sim.mission import Mission
from hgm.sim.scenario import scenario_from_dict

#: One UAV flying east along y = 500 from x = 100 to x = 900 (sensing range 150 m).
MISSION = Mission(depot=np.array([100.0, 500.0]), targets=np.array([[900.0, 500.0]]), uavs=1)
NEAR = [500.0, 580.0, 15.0]  # boundary 65 m off the course: sensed
FAR = [500.0, 900.0, 15.0]  # boundary 385 m off the course: never within range
LATE = [300.0, 560.0, 15.0]  # near the course, but appears after the UAV has passed


def _fly(appearing: np.ndarray, seconds: float) -> loop.LoopState:
    """The loop (GNSS fixes only, mode raw) for ``seconds`` with ``appearing`` obstacles."""
    cfg = GuardConfig(mode="raw", max_time=120.0)
    state = loop.init(MISSION, check_routes(MISSION, [[0]]), cfg, seed=3, appearing=appearing)
    while state.t < seconds:
        state = loop.step(state)
    return state


def _on_map(state: loop.LoopState, circle: list[float]) -> bool:
    """Whether ``circle`` is one of the belief's static obstacles."""
    return any(np.allclose([*o.center, o.radius], circle) for o in state.belief.known.static_obstacles)


def test_an_event_obstacle_enters_the_map_only_when_sensed_within_range() -> None:
    """Of three obstacles appearing mid-flight, the one within the sensing range of the
    UAV's course enters the belief's map; the one outside every UAV's range does not, nor
    does one near the course that appears only after the UAV has gone (it was not there
    when the UAV could have sensed it); the truth holds all three."""
    appearing = np.array([[*NEAR, 2.0], [*FAR, 2.0], [*LATE, 30.0]])
    state = _fly(appearing, 40.0)
    assert state.belief.est.pos[0, 0] > 600.0, "the UAV has passed the obstacles"
    assert _on_map(state, NEAR)
    assert not _on_map(state, FAR) and not _on_map(state, LATE)
    np.testing.assert_array_equal(state.belief.sensed, [NEAR])
    assert state.counts.hidden_sensed == 1
    np.testing.assert_array_equal(world.present_off_map(state.truth, 40.0), appearing[:, :3])
    np.testing.assert_array_equal(world.present_off_map(state.truth, 10.0), appearing[:2, :3])


def test_an_event_obstacle_is_absent_before_its_time() -> None:
    """An obstacle within range of the course from the start, appearing at 100 s, is not
    sensed while the UAV flies past it before then; appearing at 0 s it is."""
    early = _fly(np.array([[*NEAR, 0.0]]), 40.0)
    later = _fly(np.array([[*NEAR, 100.0]]), 40.0)
    assert _on_map(early, NEAR) and not _on_map(later, NEAR)
    assert later.belief.sensed.shape == (0, 3)


@pytest.mark.parametrize("bad", [np.zeros((1, 3)), np.array([[1.0, 2.0, 0.0, 5.0]]),
                                 np.array([[1.0, np.nan, 3.0, 5.0]])])
def test_bad_appearing_obstacles_are_refused(bad: np.ndarray) -> None:
    """A wrong shape, a non-positive radius or a NaN is a one-line InputError."""
    with pytest.raises(InputError, match="appearing obstacles"):
        world.init_truth(np.zeros(2), 1, None, 0, bad)


def _scenario(events: list[dict[str, Any]]) -> Any:
    return scenario_from_dict({"horizon": 120.0, "dt": 1.0, "record_every": 1, "seed": 0,
                               "mission": {"depot": [100.0, 500.0], "uavs": 1,
                                           "targets": [[900.0, 500.0]]},
                               "events": events})


def test_simulate_logs_when_event_obstacles_are_sensed(aif_model: Any) -> None:
    """hgm simulate: the obstacle near the course is sensed after its event time, the far
    one never (sensed_at None); both count for the evaluator from their event time (the
    final mission holds them), the layer counts split them from hidden ones."""
    events = [{"time": 3.0, "kind": "obstacle", "center": NEAR[:2], "radius": NEAR[2]},
              {"time": 4.0, "kind": "obstacle", "center": FAR[:2], "radius": FAR[2]}]
    res = simulate(_scenario(events), aif_model, PlannerConfig(proposals=8, generations=1))
    near, far = res.events
    assert near["sensed_at"] is not None and near["sensed_at"] >= 3.0 and far["sensed_at"] is None
    circles = [[*o.center, o.radius] for o in res.mission.static_obstacles]
    np.testing.assert_allclose(circles, [NEAR, FAR])
    m = res.metrics()
    assert m["layers"]["event_obstacles_sensed"] == 1 and m["layers"]["hidden_sensed"] == 0
    assert m["all_reached"] and m["collisions"] == 0
    # the near one is measured from its event time, before the UAV passes it (65 m off)
    assert m["min_obstacle_clearance"] < 80.0
