"""experiments/bench_motion.py's routes: the expert planner's by default (GA-RF, blind to
the site, small seeded budget), the sector allocation on request."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from experiment_scripts import load_script

from hgm.errors import InputError
from hgm.inference.control.guarded_motion import sector_routes


def _bench() -> ModuleType:
    return load_script("bench_motion")


def _makespan(m, routes) -> float:  # noqa: ANN001
    """Longest straight-line tour (m) of ``routes`` from and back to the depot."""
    out = []
    for r in routes:
        pts = np.vstack([m.depot, m.targets[r], m.depot])
        out.append(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()))
    return max(out)


def test_planner_routes_cover_the_mission_and_are_seeded() -> None:
    """On two acceptance scenarios (Q = 10, 25 targets, gusty site) the planner's routes
    visit every target once with one route per UAV, repeat for the same seed, and their
    straight-line makespan is at most the sector allocation's (GA-RF minimises it)."""
    bench = _bench()
    for seed in (0, 1):
        m, _, used, _ = bench.make_scenario(seed, 10, 25, "reject", "gusty")
        routes = bench.scenario_routes(m, "planner", used)
        assert len(routes) == m.uavs
        assert sorted(i for r in routes for i in r) == list(range(m.n_targets))
        assert routes == bench.scenario_routes(m, "planner", used)
        assert bench.scenario_routes(m, "sector", used) == sector_routes(m)
        assert _makespan(m, routes) <= _makespan(m, sector_routes(m)) + 1e-9
    with pytest.raises(InputError, match="routes must be planner or sector"):
        bench.scenario_routes(m, "garf", 0)


def test_bench_motion_flies_either_route_kind(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    """The benchmark runs end to end on a tiny case with --routes sector and with the
    default (planner), and says which routes it flew."""
    bench = _bench()
    for extra, name in (([], "planner"), (["--routes", "sector"], "sector")):
        assert bench.main(["--uavs", "2", "--scenarios", "1", "--targets", "4", "--max-time",
                           "15", "--modes", "smoothed", "--results-dir", str(tmp_path),
                           *extra]) == 0
        assert f"routes {name}" in capsys.readouterr().out
