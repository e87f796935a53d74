"""`hgm bench --site` (issue 11, item 3): every plan flown in the true site, paired ratios with
bootstrap intervals, the learning curve; bad input exits 2; the planners never read the truth."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from cli_errors import one_error_line

from hgm.cli import main

DEMOS = ["--missions", "3", "--targets", "8", "--uavs", "2", "--obstacles", "1",
         "--workers", "1", "--quiet"]
#: small NUTS budgets (as tests/test_site_fit_cli.py): a fit of about 25 s on 2 cores
FIT = ["--samples", "8", "--chains", "1", "--warmup", "60", "--draws", "60", "--quiet",
       "--site-cells", "6", "--site-chains", "1", "--site-warmup", "60", "--site-samples", "60"]
BENCH = ["--missions", "1", "--sizes", "8", "--ortools-seconds", "0.5", "--quiet"]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A breezy site, 3 demonstrations flown in it (with logs), their model fitted by `hgm fit`."""
    d = tmp_path_factory.mktemp("sitebench")
    f = {k: d / n for k, n in (("site", "site.nc"), ("demos", "demos.nc"), ("model", "model.nc"))}
    assert main(["site", "make", "--kind", "breezy", "--seed", "1", "-o", str(f["site"])]) == 0
    assert main(["demos", *DEMOS, "--site", str(f["site"]), "-o", str(f["demos"])]) == 0
    assert main(["fit", str(f["demos"]), "-o", str(f["model"]), *FIT]) == 0
    return f


def _bench(files, out: Path, *extra: str) -> int:  # noqa: ANN001
    return main(["bench", "--site", str(files["site"]), "--model", str(files["model"]),
                 "--demos", str(files["demos"]), "-o", str(out), *BENCH, *extra])


@pytest.fixture(scope="module")
def bench_run(files, tmp_path_factory) -> tuple[Path, dict]:  # noqa: ANN001
    """One `hgm bench --site` run on one held-out 8-target mission, the model also as the
    learning curve's second point."""
    out = tmp_path_factory.mktemp("bench") / "out"
    assert _bench(files, out, "--models", str(files["model"])) == 0
    return out, json.loads((out / "bench_site.json").read_text())


def test_bench_writes_its_outputs_and_every_method_is_flown(bench_run):
    """DIR holds bench_site.md / .json / .png; every method has a positive flown completion,
    the model's plans a predicted one; the held-out seed is not the demonstrations' (0)."""
    from hgm.inference.bench.site_bench import METHODS

    out, res = bench_run
    assert sorted(p.name for p in out.iterdir()) == ["bench_site.json", "bench_site.md", "bench_site.png"]
    (row,) = res["rows"]
    assert set(row["methods"]) == set(METHODS) and row["mission_seed"] != 0
    for name, m in row["methods"].items():
        assert m["flown"] > 0, name
        assert sorted(x for r in m["routes"] for x in r) == list(range(8)), name
    for name in ("aif", "aif-prior"):
        lo, hi = row["methods"][name]["predicted"][1:]
        assert 0 < lo <= row["methods"][name]["predicted"][0] <= hi
    assert "aif / ga-rf-oracle" in (out / "bench_site.md").read_text()


def test_ratios_and_curve_are_the_flown_times_of_the_rows(bench_run):
    """With one mission each paired ratio is the ratio of the two flown times, its interval
    that point; the curve's two points (the same model) agree and count 3 demonstrations."""
    from hgm.inference.bench.site_bench import RATIOS

    _, res = bench_run
    fl = {k: v["flown"] for k, v in res["rows"][0]["methods"].items()}
    tab = res["summary"]["8"]
    for name, num, den in RATIOS:
        assert tab["ratios"][name]["ratio"] == pytest.approx([fl[num] / fl[den]] * 3, rel=1e-12)
        assert tab["ratios"][name]["pairs"] == 1
    assert tab["methods"]["ga-rf-blind"]["flown"][0] == pytest.approx(fl["ga-rf-blind"])
    (given, other) = res["curve"]
    assert given["demos"] == other["demos"] == 3
    assert given["ratio_vs_oracle"] == other["ratio_vs_oracle"]
    assert given["ratio_vs_oracle"]["8"]["ratio"][0] == pytest.approx(fl["aif"] / fl["ga-rf-oracle"])


def test_flown_time_is_reproduced_by_flying_the_plan_again(files, bench_run):
    """The recorded flown completion of the oracle's plan is the simulator's on that
    held-out mission with its gust seed (a paired, seeded flight)."""
    from hgm.inference.bench.site_bench import SiteBenchConfig, demos_settings, held_out, load_truth
    from hgm.sim.demos import load_demos
    from hgm.sim.flown import flown_tours

    _, res = bench_run
    row = res["rows"][0]
    truth = load_truth(files["site"])
    (h,) = held_out(truth, demos_settings(load_demos(files["demos"])), 8,
                    SiteBenchConfig(sizes=(8,), missions=1))
    assert (h.seed, h.gust) == (row["mission_seed"], row["gust_seed"])
    again = flown_tours(h.mission, row["methods"]["ga-rf-oracle"]["routes"], truth.site, seed=h.gust)
    assert again["completion_time"] == pytest.approx(row["methods"]["ga-rf-oracle"]["flown"], rel=1e-12)


def test_paired_ratio_against_a_hand_computation():
    """Ratios [1.0, 0.9, 1.2] (the pair with a missing value dropped): median 1.0; the
    bootstrap median of 3 values is an extreme with probability 7/27 each, far above 2.5 %,
    so the 95 % interval is [0.9, 1.2]; a constant ratio has a point interval; seeded."""
    from hgm.inference.bench.site_report import paired_ratio

    r = paired_ratio([100.0, 90.0, None, 120.0], [100.0, 100.0, 80.0, 100.0], seed=3)
    assert r["ratio"] == pytest.approx([1.0, 0.9, 1.2])
    assert (r["pairs"], r["dropped"], r["below_1"]) == (3, 1, pytest.approx(1 / 3))
    # the 7/27 by enumeration of all 27 resamples
    meds = [np.median(s) for s in itertools.product([1.0, 0.9, 1.2], repeat=3)]
    assert sum(m == 0.9 for m in meds) == 7
    assert paired_ratio([2.0, 4.0], [1.0, 2.0])["ratio"] == [2.0, 2.0, 2.0]
    assert paired_ratio([1.0, 2.0], [1.0, 1.0])["ratio"][0] == 1.5
    a, b = [1, 5, 2, 7, 3], [2, 3, 3, 4, 1]
    assert paired_ratio(a, b, seed=9) == paired_ratio(a, b, seed=9)


def test_summary_counts_a_flight_that_did_not_land():
    """A method whose UAV never landed on a mission: counted as not landed, left out of its
    median and of the pairs it is in."""
    from hgm.inference.bench.site_report import summarise

    def m(v):  # noqa: ANN001, ANN202
        return {"flown": v, "plan_seconds": 0.1}

    rows = [{"n": 5, "methods": {"aif": m(90.0), "aif-prior": m(99.0), "ga-rf-blind": m(100.0),
                                 "ga-rf-oracle": m(95.0)}},
            {"n": 5, "methods": {"aif": m(None), "aif-prior": m(110.0), "ga-rf-blind": m(120.0),
                                 "ga-rf-oracle": m(100.0)}}]
    tab = summarise(rows)["5"]
    assert tab["methods"]["aif"]["not_landed"] == 1 and tab["methods"]["aif"]["flown"][0] == 90.0
    assert tab["ratios"]["aif / ga-rf-blind"]["ratio"][0] == pytest.approx(0.9)
    assert tab["ratios"]["aif / ga-rf-blind"]["pairs"] == 1
    assert tab["ratios"]["aif-prior / aif"]["ratio"][0] == pytest.approx(1.1)
    assert "aif / ortools" not in tab["ratios"]


def test_planners_never_read_the_site(files, tmp_path, monkeypatch):
    """While the planner plans, the site file is moved away and every read of a site counted:
    no read, and no argument of plan() is the truth (Site); the planner did plan."""
    import hgm
    import hgm.inference.planning.planner as planner
    import hgm.sim.site as sim_site
    from hgm.inference.baselines import qlearning as ql
    from hgm.inference.bench import site_bench
    from hgm.sim.demos import load_demos

    site_file = tmp_path / "site.nc"
    site_file.write_bytes(files["site"].read_bytes())
    truth = site_bench.load_truth(site_file)
    wm = hgm.load_model(files["model"])
    state = {"planning": False, "plans": 0, "reads": 0}
    real_plan, real_load = planner.plan, sim_site.load_site

    def counting_load(*a, **k):  # noqa: ANN002, ANN003, ANN202
        state["reads"] += state["planning"]
        return real_load(*a, **k)

    def guarded_plan(*a, **k):  # noqa: ANN002, ANN003, ANN202
        assert not any(isinstance(x, sim_site.Site) for x in [*a, *k.values()])
        site_file.rename(tmp_path / "away.nc")
        state["planning"], state["plans"] = True, state["plans"] + 1
        try:
            return real_plan(*a, **k)
        finally:
            state["planning"] = False
            (tmp_path / "away.nc").rename(site_file)

    monkeypatch.setattr(sim_site, "load_site", counting_load)
    monkeypatch.setattr(planner, "plan", guarded_plan)
    config = site_bench.SiteBenchConfig(sizes=(8,), missions=1, ortools_seconds=0, ql_episodes=2)
    res = site_bench.run_site_bench(wm, site_bench.prior_like(wm), truth,
                                    ql.demos_from_file(str(files["demos"])),
                                    site_bench.demos_settings(load_demos(files["demos"])), config)
    assert state["plans"] == 4 and state["reads"] == 0  # warm-up + timed, aif and aif-prior
    assert res["notes"] == ["OR-Tools skipped: --ortools-seconds 0"]


def _code(argv: list[str]) -> int:
    """main's exit code, also when argparse exits (SystemExit) on a bad option value."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.mark.parametrize("case, match", [
    ("no_site_level", "has no site level"),
    ("small_site", "reaches outside the site grid [0, 500] x [0, 500] m by 500 m east"),
    ("wide_missions", "reaches outside the area the site level was fitted on (1000 x 1000 m) by 500 m east"),
    ("nan_seconds", "--ortools-seconds"),
    ("inf_seconds", "--ortools-seconds"),
    ("models_without_site", "--models needs --site"),
    ("exists", "exists; pass --force"),
    ("other_site", "were flown in another site"),
    ("uavs_with_site", "--uavs has no effect with --site"),
])
def test_bad_input_exits_2_with_one_line_and_overwrites_nothing(files, aif_model_file, tmp_path,
                                                                capsys, case, match):
    """A model without a site level, a site not covering the missions, missions outside the
    model's fitted area, non-finite OR-Tools seconds, --models without --site, an existing
    output, demonstrations flown in another site, an option the site bench ignores: exit 2,
    one line, the output directory as it was."""
    from hgm.sim.demos import load_demos
    from hgm.sim.demos.schema import write_dataset

    out = tmp_path / "out"
    out.mkdir()
    (out / "bench_site.md").write_text("keep")
    force, argv = ["--force"], None
    site, demos = files["site"], files["demos"]
    if case == "no_site_level":
        argv = ["--model", str(aif_model_file)]
    elif case in ("small_site", "wide_missions"):
        site = tmp_path / "site.nc"
        side = "500" if case == "small_site" else "1500"
        assert main(["site", "make", "--kind", "breezy", "--area", side, side, "-o", str(site)]) == 0
        from hgm.sim.demos.flight_log import DemoSite

        ds = load_demos(files["demos"])
        cfg = json.loads(ds.attrs["config"])
        if case == "wide_missions":
            cfg["mission_params"] = {"area": [1500.0, 1000.0]}
        demos = tmp_path / "demos.nc"
        # flown in this other site, as far as the file says: the area check is the one hit
        write_dataset(ds, demos, {**ds.attrs, "config": json.dumps(cfg),
                                  "site_sha256": DemoSite.load(site).sha256})
        capsys.readouterr()
    elif case == "other_site":
        site = tmp_path / "other.nc"
        assert main(["site", "make", "--kind", "breezy", "--seed", "99", "-o", str(site)]) == 0
        capsys.readouterr()
    elif case == "uavs_with_site":
        argv = ["--uavs", "3"]
    elif case in ("nan_seconds", "inf_seconds"):
        argv = ["--ortools-seconds", case[:3]]
    elif case == "models_without_site":
        assert main(["bench", "--model", str(files["model"]), "--demos", str(files["demos"]),
                     "-o", str(out), "--models", str(files["model"])]) == 2
        assert match in one_error_line(capsys, quiet_stdout=True)
        return
    elif case == "exists":
        force = []
    base = ["bench", "--site", str(site), "--model", str(files["model"]), "--demos", str(demos),
            "-o", str(out), *BENCH, *force]
    assert _code(base + (argv or [])) == 2
    assert match in one_error_line(capsys, quiet_stdout=True)
    assert sorted(p.name for p in out.iterdir()) == ["bench_site.md"]
    assert (out / "bench_site.md").read_text() == "keep"


def test_ortools_on_an_asymmetric_cost_matrix_finds_the_brute_force_tour():
    """OR-Tools with cost= (one UAV, 4 targets, a matrix whose reverse tours cost more):
    the tour it returns costs the brute-force minimum over all 24 orders; +inf legs get a
    finite prohibitive cost, NaN is refused."""
    pytest.importorskip("ortools", reason="ortools is an optional benchmark dependency")
    from hgm.errors import InputError
    from hgm.sim.baselines.ortools_mtsp import integer_costs, solve
    from hgm.sim.mission import random_mission

    m = random_mission(5, n_targets=4, uavs=1)
    rng = np.random.default_rng(1)
    c = rng.uniform(10, 100, (5, 5))
    np.fill_diagonal(c, 0.0)

    def cost(order) -> float:  # noqa: ANN001
        nodes = [0, *[i + 1 for i in order], 0]
        return float(sum(c[a, b] for a, b in itertools.pairwise(nodes)))

    best = min(cost(p) for p in itertools.permutations(range(4)))
    assert cost(list(reversed(min(itertools.permutations(range(4)), key=cost)))) > best + 1e-6
    (route,) = solve(m, time_limit=1.0, cost=c)
    assert cost(route) == pytest.approx(best, abs=0.02)
    c_inf = c.copy()
    c_inf[1, 2] = np.inf
    d = integer_costs(m, c_inf)
    assert d.dtype == np.int64 and d[1, 2] > 4 * d[np.isfinite(c_inf)].max()
    with pytest.raises(InputError, match="non-negative"):
        integer_costs(m, np.where(np.eye(5) > 0, np.nan, c))
    with pytest.raises(InputError, match=r"must be \(5, 5\)"):
        integer_costs(m, c[:4, :4])
