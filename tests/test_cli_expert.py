"""``hgm expert`` and ``hgm evaluate``: plan files, determinism, validation, exit codes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hgm.cli import main
from hgm.sim.mission import random_mission, save_mission

FAST = ["--generations", "3", "--population", "4"]


@pytest.fixture
def mission_file(tmp_path: Path) -> Path:
    """A seeded 15-target, 3-UAV mission on disk."""
    p = tmp_path / "mission.json"
    save_mission(random_mission(21, 15, 3), p)
    return p


def _expert(mission: Path, out: Path, *extra: str) -> int:
    return main(["expert", str(mission), "-o", str(out), *FAST, *extra])


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.startswith("hgm: error:") and err.count("\n") == 1, err
    return err


def test_expert_writes_a_plan_that_evaluate_confirms(mission_file: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """The plan holds valid routes, plan_metrics fields and solver info; hgm evaluate
    prints the same metric values (exact)."""
    plan = tmp_path / "plan.json"
    assert _expert(mission_file, plan, "--seed", "4") == 0
    data = json.loads(plan.read_text())
    assert sorted(i for r in data["routes"] for i in r) == list(range(15))
    assert len(data["routes"]) == 3
    for key in ("total_distance", "completion_time", "min_separation", "seed", "generations",
                "history", "solver", "config"):
        assert key in data
    assert data["seed"] == 4 and data["generations"] == 3 and "seconds" not in data
    capsys.readouterr()
    assert main(["evaluate", str(mission_file), str(plan)]) == 0
    metrics = json.loads(capsys.readouterr().out)
    for key, value in metrics.items():
        assert data[key] == value


def test_same_seed_gives_byte_identical_plans(mission_file: Path, tmp_path: Path) -> None:
    """Two runs with one seed write byte-identical files; --timing adds only 'seconds'."""
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    assert _expert(mission_file, a, "--seed", "3") == 0
    assert _expert(mission_file, b, "--seed", "3") == 0
    assert a.read_bytes() == b.read_bytes()
    assert _expert(mission_file, c, "--seed", "3", "--timing") == 0
    timed = json.loads(c.read_text())
    assert math.isfinite(timed.pop("seconds"))
    assert timed == json.loads(a.read_text())


def test_existing_output_needs_force(mission_file: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """An existing -o without --force: exit 2, one line, file unchanged; --force replaces it."""
    out = tmp_path / "plan.json"
    out.write_text("keep me")
    assert _expert(mission_file, out) == 2
    _one_line_error(capsys)
    assert out.read_text() == "keep me"
    assert _expert(mission_file, out, "--force") == 0
    assert "routes" in json.loads(out.read_text())


@pytest.mark.parametrize("change", [
    {"targets": [[float("nan"), 1.0], [5.0, 5.0]]},
    {"targets": [[2000.0, 1.0], [5.0, 5.0]]},
    {"uavs": 0},
    {"uavs": 99},
    {"colour": "red"},
])
def test_bad_mission_exit_2_and_no_output(tmp_path: Path, change: dict,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """NaN or out-of-area targets, UAV count out of range, unknown key: exit 2, one line,
    no plan file."""
    data = random_mission(0, 4, 2).to_json()
    data.update(change)
    mission = tmp_path / "bad.json"
    mission.write_text(json.dumps(data))
    out = tmp_path / "plan.json"
    assert _expert(mission, out) == 2
    _one_line_error(capsys)
    assert not out.exists()


@pytest.mark.parametrize("extra", [["--population", "1"], ["--time-limit", "-1"],
                                   ["--generations", "-2"], ["--mix-weight", "2"]])
def test_impossible_ga_parameters_exit_2(mission_file: Path, tmp_path: Path, extra: list[str],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Impossible GA parameters: exit 2 (from the command or argparse), one line, no plan file."""
    out = tmp_path / "plan.json"
    try:
        code = main(["expert", str(mission_file), "-o", str(out), *extra])
    except SystemExit as exc:  # argparse errors
        code = exc.code
    assert code == 2
    _one_line_error(capsys)
    assert not out.exists()


@pytest.mark.parametrize("plan,needle", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
    ('{"routes": [[0, 1]]}', "3 UAVs"),
    ('{"routes": [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10, 11, 12, 13, 15]]}', "outside"),
    ('{"routes": [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10, 11, 12, 13, 13, 14]]}', "more than once"),
    ('{"routes": [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10, 11, 12, 13]]}', "never visits"),
    ('{"routes": [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10, 11, 12, 13, 14.0]]}', "non-integer"),
])
def test_evaluate_rejects_bad_plans(mission_file: Path, tmp_path: Path, plan: str, needle: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Malformed JSON, wrong route count, index out of range, duplicates, missing targets,
    non-integer indices: exit 2 with one line naming the problem, nothing on stdout."""
    p = tmp_path / "plan.json"
    p.write_text(plan)
    assert main(["evaluate", str(mission_file), str(p)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert needle in captured.err and captured.err.count("\n") == 1


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), n=st.integers(1, 20), q=st.integers(1, 5))
def test_evaluate_agrees_with_brute_force_lengths(tmp_path: Path, seed: int, n: int, q: int,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """For any valid plan (random order, random cuts), hgm evaluate's distances equal a
    point-by-point recomputation (1e-9 relative)."""
    q = min(q, n)
    m = random_mission(seed, n, q)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n).tolist()
    cuts = sorted(rng.choice(np.arange(0, n + 1), size=q - 1).tolist())
    routes = [order[a:b] for a, b in zip([0, *cuts], [*cuts, n], strict=True)]
    mp, pp = tmp_path / f"m{seed}.json", tmp_path / f"p{seed}.json"
    save_mission(m, mp)
    pp.write_text(json.dumps({"routes": routes}))
    capsys.readouterr()
    assert main(["evaluate", str(mp), str(pp)]) == 0
    out = json.loads(capsys.readouterr().out)
    lengths = []
    for r in routes:
        pts = [tuple(m.depot)] + [tuple(m.targets[i]) for i in r] + [tuple(m.depot)]
        lengths.append(sum(((x2 - x1) ** 2 + (y2 - y1) ** 2) ** 0.5
                           for (x1, y1), (x2, y2) in zip(pts, pts[1:], strict=False)
                           ) if r else 0.0)
    assert out["total_distance"] == pytest.approx(sum(lengths), rel=1e-9)
    assert out["completion_time"] == pytest.approx(max(lengths) / m.v_max, rel=1e-9)
    assert out["workload"]["distance"] == pytest.approx(lengths, rel=1e-9)
