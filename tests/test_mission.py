"""Missions: JSON schema, defaults, validation, generator, benchmark files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.mission import (
    DEFAULTS,
    DynamicObstacle,
    load_mission,
    mission_from_dict,
    random_mission,
    save_mission,
)

MTSPLIB = Path(__file__).resolve().parents[1] / "hgm" / "data" / "mtsplib"  # copy of the public set
MINIMAL = {"depot": [500, 500], "targets": [[100, 100], [900, 200], [400, 800]], "uavs": 2}


def test_minimal_file_gets_defaults():
    """The minimal {depot, targets, uavs} object loads with every other field defaulted."""
    m = mission_from_dict(MINIMAL)
    assert m.n_targets == 3 and m.uavs == 2
    assert m.area == DEFAULTS["area"] and m.v_max == DEFAULTS["v_max"]
    assert m.static_obstacles == () and m.dynamic_obstacles == ()
    assert m.points.shape == (4, 2) and np.allclose(m.points[0], [500, 500])


def test_json_round_trip(tmp_path):
    """save_mission then load_mission reproduces every field, obstacles included."""
    m = random_mission(3, 15, 3, n_static_obstacles=3, n_dynamic_obstacles=2, name="rt")
    save_mission(m, tmp_path / "m.json")
    back = load_mission(tmp_path / "m.json")
    assert back.to_json() == m.to_json()


def test_generator_is_seeded():
    """The same seed gives the same mission; another seed a different one."""
    a, b, c = random_mission(5, 20, 4), random_mission(5, 20, 4), random_mission(6, 20, 4)
    assert np.array_equal(a.targets, b.targets)
    assert not np.array_equal(a.targets, c.targets)
    assert np.allclose(a.depot, [500, 500])


def test_generator_keeps_obstacles_clear():
    """Generated static obstacles, and the start and end (parking) points of the dynamic
    ones, keep d0 clear of depot and targets; an impossible request is a clear error."""
    m = random_mission(11, 40, 5, n_static_obstacles=10, n_dynamic_obstacles=5)
    for o in m.static_obstacles:
        d = np.linalg.norm(m.points - np.asarray(o.center), axis=1) - o.radius
        assert d.min() > m.d0
    assert len(m.dynamic_obstacles) == 5
    for o in m.dynamic_obstacles:
        for t in (0.0, 1e6):  # start, and parked at the end for ever after
            d = np.linalg.norm(m.points - o.position(t), axis=1) - o.radius
            assert d.min() > m.d0
    with pytest.raises(InputError, match="dynamic obstacles"):
        random_mission(1, 400, 5, area=(300.0, 300.0), n_dynamic_obstacles=1)


def test_clustered_distribution_inside_area():
    """Clustered targets stay inside the area."""
    m = random_mission(2, 60, 3, distribution="clustered")
    assert np.all((m.targets >= 0) & (m.targets <= 1000))


def test_dynamic_obstacle_interpolates():
    """A dynamic obstacle's centre is linear between waypoints and held outside them."""
    o = DynamicObstacle(5.0, ((0.0, 0.0, 0.0), (10.0, 100.0, 50.0)))
    assert np.allclose(o.position(5.0), [50.0, 25.0])
    assert np.allclose(o.position(20.0), [100.0, 50.0])
    assert o.position(np.array([0.0, 10.0])).shape == (2, 2)


def test_benchmark_copy_is_complete():
    """The packaged copy of the public benchmark holds all 20 missions and their best values."""
    best = json.loads((MTSPLIB / "best.json").read_text())
    assert len(best) == 20 and sorted(best) == sorted(p.stem for p in MTSPLIB.glob("*-m*.json"))


@pytest.mark.parametrize("path", sorted(MTSPLIB.glob("*-m*.json")), ids=lambda p: p.stem)
def test_benchmark_missions_load(path):
    """Every public mTSPLib benchmark mission loads as it is."""
    m = load_mission(path)
    assert m.d_min == 0.0 and m.name == path.stem


BAD = [
    ({**MINIMAL, "targets": [[float("nan"), 1.0], [2.0, 2.0], [3, 3]]}, "non-finite"),
    ({**MINIMAL, "depot": [float("inf"), 1.0]}, "depot has a non-finite"),
    ({**MINIMAL, "targets": [[1200, 100], [900, 200], [400, 800]]}, "outside the area"),
    ({**MINIMAL, "targets": [[100, 100], [100, 100], [400, 800]]}, "duplicates"),
    ({**MINIMAL, "uavs": 0}, "between 1 and 3"),
    ({**MINIMAL, "uavs": 4}, "between 1 and 3"),
    ({**MINIMAL, "uavs": 2.5}, "integer"),
    ({**MINIMAL, "uavs": True}, "integer"),
    ({**MINIMAL, "v_max": -1}, "positive"),
    ({**MINIMAL, "d_min": -1}, "non-negative"),
    ({**MINIMAL, "d_min": 60, "d0": 50}, "below the safety distance"),
    ({**MINIMAL, "v_max": "fast"}, "must be a number"),
    ({**MINIMAL, "colour": "red"}, "unknown key 'colour'"),
    ({"depot": [1, 1], "uavs": 1}, "missing required key 'targets'"),
    ({**MINIMAL, "targets": []}, "no targets"),
    ({**MINIMAL, "targets": [[1, 2, 3]]}, "[x, y] pair"),
    ({**MINIMAL, "area": [0, 100]}, "positive"),
    ({**MINIMAL, "static_obstacles": [{"center": [500, 500], "radius": 20}]}, "covers the depot"),
    ({**MINIMAL, "static_obstacles": [{"center": [100, 110], "radius": 20}]}, "covers target 0"),
    ({**MINIMAL, "static_obstacles": [{"center": [300, 300], "radius": -2}]}, "positive radius"),
    ({**MINIMAL, "static_obstacles": [{"centre": [300, 300], "radius": 2}]}, "static obstacle 0"),
    (
        {**MINIMAL, "dynamic_obstacles": [{"radius": 5, "waypoints": [[0, 500, 502], [9, 0, 0]]}]},
        "covers the depot at t = 0",
    ),
    (
        {**MINIMAL, "dynamic_obstacles": [{"radius": 5, "waypoints": [[3, 1, 1], [2, 0, 0]]}]},
        "times must increase",
    ),
    ([1, 2, 3], "JSON object"),
]


@pytest.mark.parametrize(("data", "message"), BAD, ids=[m for _, m in BAD])
def test_bad_missions_are_rejected(data, message):
    """Each malformed or impossible mission raises InputError naming the problem."""
    with pytest.raises(InputError) as info:
        mission_from_dict(data)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_unreadable_files(tmp_path):
    """Missing, truncated and non-JSON files give one-line InputErrors."""
    with pytest.raises(InputError, match="not found"):
        load_mission(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(MINIMAL)[:-5])
    with pytest.raises(InputError, match="not valid JSON"):
        load_mission(bad)
