"""replan_remaining: the rest of a mission re-planned from mid-flight positions (issue 13)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from experiment_scripts import load_script

from hgm.errors import InputError
from hgm.inference.planning.replan import Replan, replan_remaining
from hgm.sim.mission import Mission, random_mission


class _StillAir:
    """A planner model without a site level: legs priced as straight lengths."""

    site = None


def _route_cost(route, start, node_costs, mission):  # noqa: ANN001, ANN202
    """Cost of ``start -> route -> depot``: the start leg a straight length, the rest read
    from ``node_costs`` (node 0 the depot, target i node i + 1)."""
    if not route:
        return float(np.linalg.norm(start - mission.depot))
    c = float(np.linalg.norm(mission.targets[route[0]] - start))
    nodes = [x + 1 for x in route] + [0]
    return c + float(sum(node_costs[a, b] for a, b in zip(nodes[:-1], nodes[1:], strict=True)))


def _brute_force(targets, starts, node_costs, mission):  # noqa: ANN001, ANN202
    """Min over every assignment of ``targets`` to the UAVs at ``starts`` and every order
    of each route of the longest route's cost."""
    best = np.inf
    q = len(starts)
    for assign in itertools.product(range(q), repeat=len(targets)):
        worst = 0.0
        for u in range(q):
            mine = [t for t, a in zip(targets, assign, strict=True) if a == u]
            worst = max(worst, min(_route_cost(list(p), starts[u], node_costs, mission)
                                   for p in itertools.permutations(mine)))
        best = min(best, worst)
    return best


def _tiny(seed: int) -> tuple[Mission, np.ndarray, np.ndarray, list[list[int]]]:
    """5 targets, 3 UAVs mid-flight (UAV 2 lost with two targets), an asymmetric matrix:
    legs flown eastward cost 1.6 x their length, westward 0.7 x."""
    m = random_mission(100 + seed, n_targets=5, uavs=3)
    pts = m.points
    d = pts[None] - pts[:, None]
    cost = np.linalg.norm(d, axis=-1) * np.where(d[..., 0] > 0, 1.6, 0.7)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 1000, (3, 2))
    perm = [int(x) for x in rng.permutation(5)]
    return m, cost, pos, [perm[:2], perm[2:3], perm[3:]]


@pytest.mark.parametrize("seed", range(4))
def test_replan_reaches_the_brute_force_optimum_on_asymmetric_legs(seed):
    """On 5 targets, 2 alive UAVs and asymmetric leg costs, the re-plan's longest route
    equals the optimum over all assignments and orders (relative tolerance 1e-9)."""
    m, cost, pos, rem = _tiny(seed)
    alive = np.array([True, True, False])
    res = replan_remaining(m, _StillAir(), pos, rem, alive, seed=0, budget_s=5.0,
                           node_costs=cost)
    opt = _brute_force(list(range(5)), pos[:2], cost, m)
    assert res.predicted_completion == pytest.approx(opt, rel=1e-9)
    got = max(_route_cost(r, pos[u], cost, m) for u, r in enumerate(res.routes[:2]))
    assert got == pytest.approx(res.predicted_completion, rel=1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_replan_without_a_loss_reaches_the_optimum(seed):
    """No UAV lost (a re-plan on surprise): on 5 targets, 3 UAVs and asymmetric legs the
    re-plan's longest route equals the brute-force optimum (relative 1e-9)."""
    m, cost, pos, rem = _tiny(seed)
    res = replan_remaining(m, _StillAir(), pos, rem, np.ones(3, bool), seed=0, budget_s=5.0,
                           node_costs=cost)
    assert res.predicted_completion == pytest.approx(_brute_force(list(range(5)), pos, cost, m),
                                                     rel=1e-9)


def test_every_remaining_target_once_and_the_lost_uav_gets_none():
    """N = 30, Q = 4 mid-flight, UAV 1 lost: the routes hold exactly the remaining targets
    once each, UAV 1's route is empty, and visited targets are not re-planned."""
    m = random_mission(5, n_targets=30, uavs=4)
    rem = [list(range(k, 30, 4))[2:] for k in range(4)]  # two visited per UAV
    pos = m.targets[[r[0] for r in rem]] + 5.0
    alive = np.array([True, False, True, True])
    res = replan_remaining(m, _StillAir(), pos, rem, alive, seed=1)
    assert isinstance(res, Replan)
    assert res.routes[1] == []
    flat = sorted(c for r in res.routes for c in r)
    assert flat == sorted(c for r in rem for c in r)
    assert res.seconds > 0


def test_predicted_completion_includes_the_start_leg():
    """The objective is the longest route from each UAV's position (straight lengths),
    recomputed here; moving a UAV's start 300 m away raises it."""
    m = random_mission(9, n_targets=12, uavs=3)
    rem = [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]]
    alive = np.ones(3, bool)
    pos = np.repeat(m.depot[None], 3, 0)
    res = replan_remaining(m, _StillAir(), pos, rem, alive, budget_s=1.0)
    d = m.distance_matrix()
    lengths = [_route_cost(r, pos[u], d, m) for u, r in enumerate(res.routes)]
    assert max(lengths) == pytest.approx(res.predicted_completion, rel=1e-12)
    far = pos + np.array([[300.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    far[0] = np.clip(far[0], 0, 1000)
    moved = replan_remaining(m, _StillAir(), far, rem, alive, budget_s=1.0)
    lengths = [_route_cost(r, far[u], d, m) for u, r in enumerate(moved.routes)]
    assert max(lengths) == pytest.approx(moved.predicted_completion, rel=1e-12)
    assert moved.predicted_completion != res.predicted_completion


def test_nothing_left_to_visit_flies_every_alive_uav_home():
    """With no target left, every route is empty and the objective is the longest flight
    home from the alive UAVs' positions (the lost UAV's does not count)."""
    m = random_mission(13, n_targets=6, uavs=3)
    pos = np.array([[100.0, 100.0], [900.0, 900.0], [400.0, 700.0]])
    res = replan_remaining(m, _StillAir(), pos, [[], [], []], np.array([True, False, True]))
    assert res.routes == [[], [], []]
    home = np.linalg.norm(pos - m.depot, axis=1)
    assert res.predicted_completion == pytest.approx(max(home[0], home[2]), rel=1e-12)


def test_same_seed_same_routes():
    """Two calls with the same inputs and seed (a budget that does not bind) return the
    same routes."""
    m = random_mission(11, n_targets=25, uavs=4)
    rem = [list(range(k, 25, 4)) for k in range(4)]
    pos = np.repeat(m.depot[None], 4, 0)
    alive = np.array([True, True, False, True])
    a = replan_remaining(m, _StillAir(), pos, rem, alive, seed=3, budget_s=30.0)
    b = replan_remaining(m, _StillAir(), pos, rem, alive, seed=3, budget_s=30.0)
    assert a.routes == b.routes
    assert a.predicted_completion == b.predicted_completion


_M = random_mission(2, n_targets=6, uavs=2)
_POS = np.repeat(_M.depot[None], 2, 0)
_OK = dict(positions=_POS, remaining=[[0, 1, 2], [3, 4, 5]], alive=np.array([True, True]))


@pytest.mark.parametrize(("change", "match"), [
    ({"positions": np.zeros((3, 2))}, "positions must be finite, shape"),
    ({"positions": np.full((2, 2), np.nan)}, "positions must be finite"),
    ({"alive": np.array([False, False])}, "at least one alive UAV"),
    ({"alive": np.array([1, 1])}, "alive must be a"),
    ({"remaining": [[0, 1, 2], [2, 3, 4, 5]]}, "target 2 is in two routes"),
    ({"remaining": [[0, 1, 9], [3, 4, 5]]}, "outside 0..5"),
    ({"remaining": [[0, 1, 2]]}, "one target list per UAV"),
    ({"budget_s": 0.0}, "budget_s must be a positive"),
    ({"seed": -1}, "seed must be an integer"),
])
def test_bad_input_is_one_line_input_error(change, match):
    """Wrong shapes, NaN, a target in two routes, no alive UAV, a bad budget or seed:
    one-line InputError."""
    kw = {**_OK, **change}
    with pytest.raises(InputError, match=match) as err:
        replan_remaining(_M, _StillAir(), **kw)
    assert "\n" not in str(err.value)


def test_the_simulators_lost_uav_event_is_replanned_from_mid_flight(aif_model, monkeypatch):
    """In ``simulate``, a UAV lost at t = 30 s triggers one replan_remaining call with the
    alive UAVs' believed mid-flight positions (the loop's estimates at 30 s, not the true
    ones) and every target not yet visited (the lost UAV's included); the event records
    the routes it chose, the UAVs fly them, all are reached."""
    from hgm.inference.control import simulator
    from hgm.inference.planning.planner import PlannerConfig
    from hgm.sim.scenario import scenario_from_dict

    calls = []
    real = simulator.replan_remaining

    def spy(*a, **k):  # noqa: ANN002, ANN003, ANN202
        res = real(*a, **k)
        calls.append((a, res))
        return res

    monkeypatch.setattr(simulator, "replan_remaining", spy)
    scn = scenario_from_dict({"horizon": 400.0, "dt": 1.0, "record_every": 2, "seed": 0,
                              "mission": {"random": {"seed": 4, "targets": 9, "uavs": 3}},
                              "events": [{"time": 30.0, "kind": "uav_lost", "uav": 1}]})
    res = simulator.simulate(scn, aif_model, PlannerConfig(proposals=8, generations=1))
    (call,) = calls
    mission, _, positions, remaining, alive = call[0][:5]
    assert alive.tolist() == [True, False, True] and remaining[1], "UAV 1 lost with targets"
    k = int(np.searchsorted(res.t, 30.0))
    air = res.airborne[:, k]
    assert air.any() and np.array_equal(positions[air], res.est[air, k])
    assert not np.allclose(positions[air], res.pos[air, k]), "the truth never reaches the plan"
    assert np.linalg.norm(positions[air] - mission.depot, axis=1).max() > mission.d0
    visited = {c for c in range(mission.n_targets) if res.arrival[c] <= 30.0}
    assert sorted(c for r in remaining for c in r) == sorted(set(range(9)) - visited)
    (ev,) = res.events
    chosen = call[1].routes
    assert ev["replanned_routes"] == chosen and chosen[1] == []
    for v in (0, 2):
        assert res.routes[v][len(res.routes[v]) - len(chosen[v]):] == chosen[v]
    assert ev["predicted_completion"] == call[1].predicted_completion
    assert res.metrics()["all_reached"]


def test_bench_replan_script_smoke_run(aif_model_file, tmp_path, capsys):
    """experiments/bench_replan.py --quick runs end to end, prints the ratios to the
    re-solve and writes its result page (to the test's directory)."""
    mod = load_script("bench_replan")
    assert mod.main(["--quick", "--model", str(aif_model_file),
                     "--results-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "replan_remaining / re-solve: median" in out and "eqs. 6 + 8 / re-solve" in out
    assert "max rel. gap 0.0e+00" in out, "the reported objective is its routes' cost"
    assert (tmp_path / "bench_replan.md").is_file()


def test_the_simulator_prices_a_loss_after_a_new_target_as_the_planner_does(aif_model,
                                                                            monkeypatch):
    """With a (prior) site level, a loss after a new target re-plans on leg_pricing's
    prices of the grown mission (the planner on 4 samples, leg_pricing on its default): the
    cached matrix handed to replan_remaining equals predict_leg_times(site, final
    mission).mean at the default samples (relative 1e-9)."""
    from dataclasses import replace

    from hgm.inference.control import simulator
    from hgm.inference.planning.planner import PlannerConfig
    from hgm.inference.planning.site_outcomes import predict_leg_times
    from hgm.sim.scenario import scenario_from_dict
    from hgm.site_level import prior_site_level

    seen = []
    real = simulator.replan_remaining

    def spy(*a, **k):  # noqa: ANN002, ANN003, ANN202
        seen.append(k["node_costs"])
        return real(*a, **k)

    monkeypatch.setattr(simulator, "replan_remaining", spy)
    scn = scenario_from_dict({"horizon": 300.0, "dt": 1.0, "record_every": 2, "seed": 0,
                              "mission": {"random": {"seed": 4, "targets": 9, "uavs": 3}},
                              "events": [{"time": 8.0, "kind": "new_target",
                                          "position": [120.0, 870.0]},
                                         {"time": 16.0, "kind": "uav_lost", "uav": 2}]})
    wm = replace(aif_model, site=prior_site_level(scn.mission.area, scn.mission.v_max))
    res = simulator.simulate(scn, wm, PlannerConfig(proposals=8, generations=1, site_samples=4))
    (costs,) = seen
    want = predict_leg_times(wm.site, res.mission).mean
    assert costs is not None and costs.shape == (11, 11)
    np.testing.assert_allclose(costs, want, rtol=1e-9, atol=1e-9)


def test_warm_up_loads_every_kernel_the_search_calls():
    """In a fresh interpreter, the kernels the search calls from Python (local search, split
    + local search, crossover, the 2-opt tour) hold no compiled signature before
    start_nodes.warm_up and each holds one after it (the first re-plan in flight does not
    load them)."""
    import subprocess
    import sys

    code = """
from hgm.sim.expert import construction, localsearch, offspring
from hgm.sim.expert.start_nodes import warm_up
ks = (localsearch.local_search, offspring.make_children, offspring.improve_giant,
      construction.nearest_neighbour_tour, construction._optimise_tour)
before = [len(k.signatures) for k in ks]
warm_up()
print(before, [len(k.signatures) for k in ks])
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split("]")
    assert out[0].strip() == "[0, 0, 0, 0, 0"
    assert "0" not in out[1].replace("[", "").replace(",", " ").split()
