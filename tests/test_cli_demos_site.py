"""`hgm demos --site` and `hgm expert --site` (the oracle) on the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_errors import one_error_line

from hgm.cli import main
from hgm.sim.demos import has_flight_logs, iter_flight_logs, load_demos, parts_dir
from hgm.sim.mission import random_mission, save_mission
from hgm.sim.site import make_site, save_site

SMALL = ["--missions", "2", "--targets", "6", "--uavs", "2", "--obstacles", "1",
         "--workers", "1", "--quiet"]
FAST = ["--generations", "5", "--population", "6"]


@pytest.fixture(scope="module")
def site_file(tmp_path_factory):
    """A breezy site (seed 1) over the default 1000 m x 1000 m area."""
    p = tmp_path_factory.mktemp("site") / "breezy.nc"
    save_site(make_site("breezy", 1), p)
    return p


def test_demos_in_a_site_with_the_oracle_writes_logs(tmp_path, site_file):
    """`hgm demos --site --expert oracle --gnss-sigma 1 --gnss-rate 0.5` exits 0 and
    writes logs with those options; the expert's lengths stay the plan's tours in metres."""
    from hgm.sim.demos import iter_demonstrations
    from hgm.sim.metrics import route_lengths

    out = tmp_path / "demos.nc"
    assert main(["demos", *SMALL, "--site", str(site_file), "--expert", "oracle",
                 "--gnss-sigma", "1", "--gnss-rate", "0.5", "-o", str(out)]) == 0
    ds = load_demos(out)
    assert has_flight_logs(ds) and ds.attrs["expert"] == "oracle"
    assert ds.attrs["gnss_sigma"] == 1.0 and ds.attrs["gnss_rate"] == 0.5
    logs = list(iter_flight_logs(ds))
    assert logs and all(np.allclose(np.diff(g.t), 2.0) for g in logs)
    for d in iter_demonstrations(ds):
        assert d.expert_makespan == pytest.approx(route_lengths(d.mission, d.routes).max())


@pytest.mark.parametrize("argv, match", [
    (["--expert", "oracle"], "--expert needs --site"),
    (["--daily"], "--daily needs --site"),
    (["--gnss-rate", "0.5"], "--gnss-rate needs --site"),
    (["--site", "SITE", "--gnss-rate", "3"], "does not divide"),
    (["--site", "SITE", "--gnss-sigma", "-1"], "expected a finite number"),
    (["--site", "missing.nc"], "not found"),
])
def test_bad_site_options_exit_2_with_one_line(tmp_path, capsys, site_file, argv, match):
    """Site options without --site, a rate that does not divide 1 Hz, a negative sigma or
    a missing site file: exit 2, one error line, nothing written."""
    out = tmp_path / "demos.nc"
    argv = [str(site_file) if a == "SITE" else str(tmp_path / a) if a == "missing.nc" else a
            for a in argv]
    try:
        code = main(["demos", *SMALL, *argv, "-o", str(out)])
    except SystemExit as exc:  # argparse errors
        code = exc.code
    assert code == 2
    assert match in one_error_line(capsys)
    assert not out.exists() and not parts_dir(out).exists()


def test_output_that_is_the_site_file_is_refused_even_with_force(tmp_path, capsys, site_file):
    """-o naming the --site file, even with --force: exit 2, one line, the site unchanged."""
    copy = tmp_path / "site.nc"
    copy.write_bytes(site_file.read_bytes())
    assert main(["demos", *SMALL, "--site", str(copy), "--force", "-o", str(copy)]) == 2
    assert "site" in one_error_line(capsys)
    assert copy.read_bytes() == site_file.read_bytes()


def test_demos_with_a_site_smaller_than_the_area_exits_2(tmp_path, capsys):
    """A site covering only 500 m x 500 m of the 1000 m x 1000 m area: exit 2, one line."""
    small = tmp_path / "small.nc"
    save_site(make_site("calm", 0, area=(500.0, 500.0)), small)
    out = tmp_path / "demos.nc"
    assert main(["demos", *SMALL, "--site", str(small), "-o", str(out)]) == 2
    assert "outside the site grid" in one_error_line(capsys)
    assert not out.exists() and not parts_dir(out).exists()


def test_expert_with_a_site_is_the_oracle(tmp_path, site_file):
    """`hgm expert --site` writes a plan marked as the oracle whose makespan in seconds is
    its longest tour on the true leg times; the same seed gives the same bytes; without
    --site the plan is the blind one (no oracle record)."""
    from hgm.sim.expert.oracle import oracle_cost
    from hgm.sim.site import load_site

    mission = random_mission(7, 12, 3)
    mfile = tmp_path / "mission.json"
    save_mission(mission, mfile)
    a, b, blind = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "blind.json"
    for out in (a, b):
        assert main(["expert", str(mfile), "--site", str(site_file), "-o", str(out),
                     *FAST]) == 0
    assert a.read_bytes() == b.read_bytes()
    plan = json.loads(a.read_text())
    assert plan["solver"] == "ga-rf-oracle" and plan["cost_unit"] == "s"
    cost = oracle_cost(mission, load_site(site_file))
    tours = [sum(cost[i, j] for i, j in zip([0, *np.add(r, 1)], [*np.add(r, 1), 0],
                                              strict=True)) for r in plan["routes"]]
    assert plan["oracle"]["makespan_seconds"] == pytest.approx(max(tours), rel=1e-9)
    assert plan["oracle"]["total_seconds"] == pytest.approx(sum(tours), rel=1e-9)
    assert len(plan["oracle"]["site_sha256"]) == 64
    assert main(["expert", str(mfile), "-o", str(blind), *FAST]) == 0
    assert "oracle" not in json.loads(blind.read_text())


def test_expert_with_an_unflyable_site_exits_2(tmp_path, capsys):
    """A site whose wind exceeds v_max over most of the area: exit 2, one line, no plan."""
    from hgm.sim.site import Site

    x = (np.arange(4) + 0.5) * 250.0
    strong = tmp_path / "strong.nc"
    save_site(Site(x, x, np.full((4, 4), 30.0), np.zeros((4, 4))), strong)
    mfile = tmp_path / "mission.json"
    save_mission(random_mission(7, 12, 3), mfile)
    out = tmp_path / "plan.json"
    assert main(["expert", str(mfile), "--site", str(strong), "-o", str(out), *FAST]) == 2
    assert "exceeds v_max" in one_error_line(capsys) and not out.exists()
