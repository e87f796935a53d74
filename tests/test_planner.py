"""Level planners (eqs. 5-9, 11) on a tiny world model built in the session."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hgm.cli import main
from hgm.inference.planning.division import new_city_uav, propose_divisions
from hgm.inference.planning.motion_words import choose_motion_words
from hgm.inference.planning.ordering import insertion_position, route_score, tour_lengths
from hgm.inference.planning.planner import PlannerConfig, mission_scale, plan, tables_for
from hgm.inference.planning.route_kernel import build_orders
from hgm.inference.planning.scoring import Weights, preference
from hgm.sim.metrics import check_routes
from hgm.sim.mission import random_mission, save_mission
from hgm.sim.routes import pad_routes


@pytest.fixture(scope="module")
def mission():  # noqa: ANN201
    """A seeded 14-target, 3-UAV mission."""
    return random_mission(21, n_targets=14, uavs=3)


def _members(wm, g, m, n):  # noqa: ANN001, ANN202
    a = propose_divisions(wm, g, m, n, np.random.default_rng(0))
    return a, (a[:, None, :] == np.arange(m.uavs)[None, :, None]).reshape(-1, m.n_targets)


@pytest.mark.parametrize("mode", ["greedy", "sample"])
def test_route_kernel_emits_the_encoders_symbols(aif_model, mission, mode):
    """Contexts and symbols of the numba construction equal wm.route_events exactly."""
    g = aif_model.geometry(mission)
    _, members = _members(aif_model, g, mission, 6)
    tabs = tables_for(aif_model, 0.05)
    orders, ctx, sym = build_orders(aif_model, g, members, tables=tabs["route"], weights=Weights(),
                                    scale=mission_scale(mission), mode=mode,
                                    rng=np.random.default_rng(1))
    assert np.array_equal(np.sort(np.where(orders >= 0, orders, -1), 1)[:, ::-1] >= 0,
                          np.sort(members.sum(1)[:, None] > np.arange(orders.shape[1])[None], 1)[:, ::-1])
    c2, s2, valid = aif_model.route_events(g, orders)
    assert np.array_equal(np.where(valid, ctx, 0), np.where(valid, c2, 0))
    assert np.array_equal(np.where(valid, sym, 0), np.where(valid, s2, 0))


def test_divisions_cover_every_target_once(aif_model, mission):
    """Proposed divisions give each target one UAV and every UAV at least one target."""
    a, _ = _members(aif_model, aif_model.geometry(mission), mission, 16)
    assert a.shape == (16, mission.n_targets)
    assert ((a >= 0) & (a < mission.uavs)).all()
    assert all(len(np.unique(row)) == mission.uavs for row in a)


def test_refinement_improves_the_models_starts_and_keeps_the_fittest(mission):
    """improve_plans: every returned plan visits each target once, the best is at least as
    good as the best start after GA-RF's local search alone, fitness is sorted, the run
    repeats with its seed, and malformed starts raise InputError."""
    from hgm.errors import InputError
    from hgm.sim.expert.garf import GARFConfig, improve_plans

    rng = np.random.default_rng(2)
    starts = [[list(map(int, c)) for c in np.array_split(rng.permutation(mission.n_targets), 3)]
              for _ in range(4)]
    ls_only = improve_plans(mission, starts, GARFConfig(population=4, generations=0))
    full = improve_plans(mission, starts, GARFConfig(population=4, offspring=6, generations=5,
                                                     restart_generations=6, elite=1), seed=1)
    again = improve_plans(mission, starts, GARFConfig(population=4, offspring=6, generations=5,
                                                      restart_generations=6, elite=1), seed=1)
    assert full == again
    for routes, _ in ls_only + full:
        check_routes(mission, routes)
    fits = [f for _, f in full]
    assert fits == sorted(fits) and fits[0] <= ls_only[0][1] + 1e-9
    lengths = tour_lengths(mission.targets, mission.depot, pad_routes(starts[0]))
    assert ls_only[0][1] <= lengths.max() + 1e-6  # the local search never lengthens the start
    for bad in ([starts[0][:2]], [[[0, 1], [1], list(range(2, mission.n_targets))]], []):
        with pytest.raises(InputError):
            improve_plans(mission, bad, GARFConfig(population=2, generations=0))


def test_plan_is_valid_deterministic_and_explains_itself(aif_model, mission):
    """plan() covers all targets, repeats with the seed, and each Choice's abnormality is
    its risk plus its information term (lambda = 1)."""
    p1 = plan(mission, aif_model, PlannerConfig(seed=3, proposals=8, generations=1))
    p2 = plan(mission, aif_model, PlannerConfig(seed=3, proposals=8, generations=1))
    check_routes(mission, p1.routes)
    assert p1.routes == p2.routes
    for c in [p1.division, *p1.orders, *[x for legs in p1.motion for x in legs]]:
        np.testing.assert_allclose(c.abnormality, c.risk + c.info, rtol=1e-9)
    assert set(p1.timing) >= {"mission", "refine", "route", "motion", "total"}
    s = p1.scores
    assert s["total"]["abnormality"] == pytest.approx(
        s["mission"]["abnormality"] + s["route"]["abnormality"] + s["motion"]["abnormality"])
    json.dumps(p1.to_json())


def test_insertion_position_is_the_brute_force_argmin(aif_model, mission):
    """Eq. 8 picks the position whose extended word has the lowest total, checked by hand."""
    g = aif_model.geometry(mission)
    tabs = tables_for(aif_model, 0.05)
    w = Weights(beta=0.05)
    scale = mission_scale(mission)
    order = [0, 3, 5, 7, 9]
    c = insertion_position(aif_model, g, mission, order, 11, tables=tabs["route"], weights=w,
                           scale=scale, other_lengths=np.array([900.0, 1000.0]))
    totals = []
    for j in range(len(order) + 1):
        o = order[:j] + [11] + order[j:]
        a = route_score(aif_model, g, pad_routes([o]), tabs["route"], w.lam).abnormality[0]
        length = tour_lengths(mission.targets, mission.depot, pad_routes([o]))[0]
        totals.append(preference(np.array([[length, 900.0, 1000.0]]), scale, w)[0] + w.beta * a)
    assert c.chosen == int(np.argmin(totals))
    np.testing.assert_allclose(c.total, totals, rtol=1e-9)


def test_new_city_goes_to_an_available_uav_by_minimum_score(aif_model, mission):
    """Eq. 6's totals equal a brute force (each UAV: mission abnormality with the city,
    preference after its best insertion over every position), the argmin is chosen, and
    an unavailable (lost) UAV is never picked."""
    from hgm.inference.planning.division import mission_score

    g = aif_model.geometry(mission)
    tabs = tables_for(aif_model, 0.05)
    w = Weights()
    routes = [[0, 1, 2, 3], [4, 5, 6, 7, 8], [9, 10, 11, 12]]
    scale = mission_scale(mission)
    c = new_city_uav(aif_model, g, mission, routes, 13, tables=tabs["mission"], weights=w,
                     scale=scale)
    current = tour_lengths(mission.targets, mission.depot, pad_routes(routes))
    totals = []
    for u in range(3):
        owner = np.array([next(v for v, r in enumerate(routes) if c_ in r) if c_ != 13 else u
                          for c_ in range(mission.n_targets)])
        abn = mission_score(aif_model, g, owner[None], tabs["mission"], w.lam).abnormality[0]
        ext = [routes[u][:j] + [13] + routes[u][j:] for j in range(len(routes[u]) + 1)]
        lengths = current.copy()
        lengths[u] = tour_lengths(mission.targets, mission.depot, pad_routes(ext)).min()
        totals.append(preference(lengths[None], scale, w)[0] + w.beta * abn)
    np.testing.assert_allclose(c.total, totals, rtol=1e-9)
    assert c.chosen == int(np.argmin(totals))
    avail = np.ones(3, bool)
    avail[c.chosen] = False
    c2 = new_city_uav(aif_model, g, mission, routes, 13, tables=tabs["mission"],
                      weights=Weights(), scale=scale, available=avail)
    assert c2.chosen != c.chosen and np.isinf(c2.total[c.chosen])


def test_learned_model_discriminates_orders_uniform_does_not(aif_model, mission):
    """Route abnormality varies across orders of one subset under the learned model and is
    constant under uniform operators (the ablation removes the model's information)."""
    g = aif_model.geometry(mission)
    rng = np.random.default_rng(4)
    orders = np.stack([rng.permutation([0, 2, 4, 6, 8, 10]) for _ in range(12)])
    learned = route_score(aif_model, g, orders, tables_for(aif_model, 0.05)["route"], 1.0)
    wu = aif_model.uniform_like()
    uniform = route_score(wu, g, orders, tables_for(wu, 0.05)["route"], 1.0)
    assert np.ptp(learned.abnormality) > 1e-3
    assert np.ptp(uniform.abnormality) < 1e-9


def test_predicted_collision_switches_to_repulsive_words(aif_model):
    """With a predicted conflict the chosen motion word is mostly repulsive; without, not."""
    tabs = tables_for(aif_model, 0.05)
    legs = np.array([3, 3])
    ch = choose_motion_words(aif_model, legs, np.array([1.0, 0.0]), tables=tabs["motion"],
                             weights=Weights(), leg_time=np.array([10.0, 10.0]), time_scale=50.0,
                             p_collision=np.array([1.0, 0.0]))
    rep = np.asarray(aif_model.letter_repulsive)
    assert rep[ch[0].chosen].mean() > 0.5
    assert rep[ch[1].chosen].mean() <= 0.5


def test_cli_plan_writes_the_expert_plan_fields(aif_model_file, tmp_path):
    """`hgm plan` writes routes + plan_metrics + timing; refuses to overwrite (exit 2)."""
    m = random_mission(5, n_targets=10, uavs=3)
    save_mission(m, tmp_path / "m.json")
    out = tmp_path / "plan.json"
    args = ["plan", str(tmp_path / "m.json"), "--model", str(aif_model_file), "-o", str(out),
            "--proposals", "8", "--generations", "1", "--png", str(tmp_path / "plan.png")]
    assert main(args) == 0
    rec = json.loads(out.read_text())
    check_routes(m, rec["routes"])
    for key in ("completion_time", "total_distance", "min_separation", "timing_seconds",
                "scores", "levels"):
        assert key in rec
    assert (tmp_path / "plan.png").stat().st_size > 0
    assert main(args) == 2
    # the uniform-operator ablation plans the same (seen) mission without --allow-unseen
    uni = tmp_path / "uniform.json"
    assert main(["plan", str(tmp_path / "m.json"), "--model", str(aif_model_file), "-o",
                 str(uni), "--proposals", "8", "--generations", "1", "--uniform"]) == 0
    check_routes(m, json.loads(uni.read_text())["routes"])


def test_cli_plan_rejects_bad_inputs(aif_model_file, aif_demos, tmp_path, capsys):
    """A non-model file, QL without demos or a bad refinement size: one line, exit 2, no output."""
    save_mission(random_mission(6, n_targets=10, uavs=3), tmp_path / "m.json")
    out = tmp_path / "p.json"
    assert main(["plan", str(tmp_path / "m.json"), "--model", str(aif_demos), "-o", str(out)]) == 2
    assert main(["plan", str(tmp_path / "m.json"), "--model", str(aif_model_file), "-o", str(out),
                 "--planner", "qlearning"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("hgm: error:") for e in err)
    with pytest.raises(SystemExit):
        main(["plan", str(tmp_path / "m.json"), "--model", str(aif_model_file), "-o", str(out),
              "--refine-top", "0"])
    assert not out.exists()


def test_more_uavs_than_the_model_knows_gives_a_flagged_plan(aif_model, aif_model_file, tmp_path,
                                                             capsys):
    """Q = 9 > the largest context (8): a valid plan marked context_extrapolated, one warning
    line on stderr from `hgm plan`, and the mapped context is one with demonstrations."""
    from hgm.inference.planning.planner import model_geometry

    m = random_mission(6, n_targets=18, uavs=9)
    g, note = model_geometry(m, aif_model)
    assert note["context_extrapolated"] and note["context_uavs"] <= 8
    assert np.asarray(aif_model.levels["mission"].counts)[g.mission_context].sum() > 0
    p = plan(m, aif_model, PlannerConfig(seed=0, proposals=8, generations=1))
    check_routes(m, p.routes)
    assert p.info["context_extrapolated"] is True
    assert model_geometry(random_mission(6, n_targets=12, uavs=3), aif_model)[1] == {
        "context_extrapolated": False}
    save_mission(m, tmp_path / "m9.json")
    out = tmp_path / "p9.json"
    assert main(["plan", str(tmp_path / "m9.json"), "--model", str(aif_model_file), "-o",
                 str(out), "--proposals", "8", "--generations", "1"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hgm: warning:")
    rec = json.loads(out.read_text())
    assert rec["context_extrapolated"] is True
    check_routes(m, rec["routes"])


def test_refine_switch_and_settings(aif_model, mission):
    """refine=False keeps the best proposal as built; generations=0 still applies the local
    search (never worse on completion time than no refinement); bad settings raise."""
    from hgm.errors import InputError
    from hgm.sim.metrics import plan_metrics

    p = plan(mission, aif_model, PlannerConfig(seed=0, proposals=8, refine=False))
    check_routes(mission, p.routes)
    assert p.info["refined"] == {}
    q = plan(mission, aif_model, PlannerConfig(seed=0, proposals=8, refine_top=3, generations=0))
    check_routes(mission, q.routes)
    assert len(q.info["refined"]["population_fitness"]) <= 3
    assert (plan_metrics(mission, q.routes)["completion_time"]
            <= plan_metrics(mission, p.routes)["completion_time"] + 1e-9)
    for bad in ({"refine_top": 0}, {"generations": -1}, {"offspring": True}, {"refine": 1},
                {"motion": "yes"}):
        with pytest.raises(InputError):
            PlannerConfig(**bad)


def test_refinement_follows_the_outcome_preference(aif_model, mission):
    """Abnormality only (no outcome weight): no refinement, the best proposal is kept;
    distance only: the refinement minimises total distance (no longer than the
    completion-time plan's, whose completion time is no longer than its)."""
    from hgm.sim.metrics import plan_metrics

    kl = plan(mission, aif_model, PlannerConfig(seed=0, proposals=8, weights=Weights(
        time=0.0, distance=0.0, clearance=0.0, beta=1.0)))
    assert kl.info["refined"] == {}
    check_routes(mission, kl.routes)
    t = plan(mission, aif_model, PlannerConfig(seed=0, proposals=8))
    d = plan(mission, aif_model, PlannerConfig(seed=0, proposals=8, weights=Weights(
        time=0.0, distance=1.0)))
    mt, md = plan_metrics(mission, t.routes), plan_metrics(mission, d.routes)
    assert md["total_distance"] <= mt["total_distance"] + 1e-6
    assert mt["completion_time"] <= md["completion_time"] + 1e-6


def test_learned_proposals_are_no_worse_than_uniform_proposals(aif_model):
    """Without local search, best-of-4 proposals from the learned operators (8
    demonstrations) complete 40 seeded missions (10 targets, 3 UAVs) no slower on
    average than from uniform ones, over 2 planner seeds: measured 0.993-0.999 of the
    uniform mean over 4 seeds. (The 8.8 % advantage once claimed here was one seed's
    draw: over seeds 0-3 with the earlier shared random stream it was 0.91-1.015.)"""
    for seed in (0, 1):
        lt, ut = _learned_and_uniform_times(aif_model, PlannerConfig(seed=seed, proposals=4,
                                                                     refine=False, motion=False))
        assert lt.mean() <= 1.0 * ut.mean()


def _learned_and_uniform_times(wm, pc: PlannerConfig) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """Completion times of 40 seeded missions (10 targets, 3 UAVs) planned with ``pc``
    against the learned operators of ``wm`` and against uniform ones."""
    from hgm.sim.metrics import plan_metrics

    wu = wm.uniform_like()
    learned, uniform = [], []
    for s in range(40):
        m = random_mission(700 + s, n_targets=10, uavs=3)
        learned.append(plan_metrics(m, plan(m, wm, pc).routes)["completion_time"])
        uniform.append(plan_metrics(m, plan(m, wu, pc).routes)["completion_time"])
    return np.array(learned), np.array(uniform)


def test_learned_abnormality_alone_plans_far_better_than_uniform(aif_model):
    """Abnormality only (no outcome preference, no refinement): against the learned
    reference (8 demonstrations) 40 seeded missions (10 targets, 3 UAVs) complete >= 5 %
    faster on average than against a uniform one (measured 22.9 %, 35 wins of 40, with
    eq. 4 as KL(q || theta); 7.5 % with the reverse direction, whose learned plans were 0.9 %
    faster then: the uniform side's candidates tie exactly and rounding of the summed
    constants picks among them; 20 held-out missions of 50 targets with the
    5000-demonstration model: median ratio 0.54, reverse direction), and win on more
    missions than they lose: the model alone carries the expert's structure."""
    from hgm.inference.planning.scoring import Weights

    kl_only = Weights(time=0.0, distance=0.0, clearance=0.0, beta=1.0)
    lt, ut = _learned_and_uniform_times(aif_model, PlannerConfig(seed=0, motion=False,
                                                                 weights=kl_only))
    assert lt.mean() <= 0.95 * ut.mean()
    assert (lt < ut).sum() > (lt > ut).sum()


def test_bench_summary_medians_intervals_and_win_shares():
    """The bench table: bootstrap interval brackets the median; win shares count missions."""
    from hgm.inference.bench.bench import bootstrap_median, csv_text, markdown, summarise

    med, lo, hi = bootstrap_median(np.arange(21.0))
    assert med == 10.0 and lo <= med <= hi
    rows = []
    for i in range(4):
        ga = {"completion_time": 100.0, "total_distance": 1000.0, "min_separation": 20.0,
              "collisions": 0, "plan_seconds": 1.0}
        aif = dict(ga, completion_time=99.0 + 2 * (i == 3), plan_seconds=0.05)
        ql = dict(ga, completion_time=150.0, total_distance=1500.0)
        rows.append({"group": "g", "planners": {"aif": aif, "ga-rf": ga, "qlearning": ql}})
    s = summarise(rows)["g"]
    assert s["_aif_vs_ql"] == {"time": 1.0, "distance": 1.0, "both": 1.0}
    assert s["aif"]["time_ratio_vs_ga-rf"][0] == pytest.approx(0.99)
    assert "| aif |" in markdown({"g": s}) and csv_text({"g": s}).startswith("group,planner")


def test_bench_pairs_learned_and_uniform_variants():
    """The bench pairs each learned variant with its uniform twin per mission (ratio, shares)
    and lists the proposal-only and budget-limited ablations."""
    from hgm.inference.bench.bench import _variants, markdown, summarise

    names = set(_variants(True, 7))
    assert {"aif-proposal", "aif-uniform-proposal", "aif-budget", "aif-uniform-budget",
            "aif-kl-only", "aif-uniform-kl-only"} <= names
    v = _variants(True, 7)
    assert v["aif-uniform-kl-only"] == {"uniform": True, "weights": v["aif-kl-only"]["weights"]}
    assert _variants(True, 7)["aif-uniform-budget"] == {"uniform": True, "refine_top": 7,
                                                         "generations": 0}
    rows = []
    for i in range(4):
        base = {"completion_time": 100.0, "total_distance": 1000.0, "min_separation": 20.0,
                "collisions": 0, "plan_seconds": 1.0}
        rows.append({"group": "g", "planners": {
            "aif-proposal": dict(base, completion_time=90.0 + 20 * (i == 0)),
            "aif-uniform-proposal": base}})
    s = summarise(rows)["g"]["_learned_vs_uniform"]["aif-proposal / aif-uniform-proposal"]
    assert s["ratio"][0] == pytest.approx(0.9)
    assert s["better"] == 0.75 and s["worse"] == 0.25
    assert "aif-proposal / aif-uniform-proposal: median ratio 0.9000" in markdown(
        summarise(rows))
