"""`hgm demos` and `hgm quickstart` on the command line: runs, refusals, exit codes."""

from __future__ import annotations

import pytest
from cli_errors import one_error_line

from hgm.cli import main
from hgm.sim.demos import load_demos, parts_dir

SMALL = ["--missions", "2", "--targets", "6", "--uavs", "2", "--obstacles", "1",
         "--workers", "1", "--quiet"]


def test_demos_writes_a_readable_file(tmp_path, capsys):
    """`hgm demos` exits 0, prints one summary line and writes the requested missions."""
    out = tmp_path / "demos.nc"
    assert main(["demos", *SMALL, "--seed", "5", "-o", str(out)]) == 0
    text = capsys.readouterr().out.strip().splitlines()
    assert len(text) == 1 and "2 demonstrations" in text[0] and "missions/s" in text[0]
    ds = load_demos(out)
    assert ds.sizes["mission"] == 2 and int(ds["n_targets"].max()) == 6
    assert int(ds["n_obstacles"].max()) == 1 and ds.attrs["seed"] == 5


def test_existing_output_without_force_exits_2_unchanged(tmp_path, capsys):
    """An existing output without --force: exit 2, one line, the file untouched."""
    out = tmp_path / "demos.nc"
    out.write_bytes(b"precious")
    assert main(["demos", *SMALL, "-o", str(out)]) == 2
    assert "--force" in one_error_line(capsys)
    assert out.read_bytes() == b"precious" and not parts_dir(out).exists()


@pytest.mark.parametrize("argv", [
    ["--missions", "0"],
    ["--missions", "2", "--targets", "3", "--uavs", "4"],
    ["--missions", "2", "--distribution", "ring"],
    ["--missions", "2", "--obstacles", "-1"],
    ["--missions", "2", "--chunk-size", "x"],
    ["--missions", "2", "--seed", "-3"],
    ["--targets", "5"],
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, argv):
    """Invalid or missing options: exit code 2 and a single error line, nothing written."""
    out = tmp_path / "demos.nc"
    try:
        code = main(["demos", *argv, "-o", str(out)])
    except SystemExit as exc:  # argparse errors
        code = exc.code
    assert code == 2
    one_error_line(capsys)
    assert not out.exists() and not parts_dir(out).exists()


def test_resume_without_unfinished_run_exits_2(tmp_path, capsys):
    """--resume with nothing to resume: exit 2 and a one-line explanation."""
    assert main(["demos", *SMALL, "--resume", "-o", str(tmp_path / "d.nc")]) == 2
    assert "nothing to resume" in one_error_line(capsys)


def test_quickstart_runs_its_steps(tmp_path, capsys, monkeypatch):
    """quickstart (shrunk to 2 tiny missions and a short site fit) writes every step's
    files in a site, reports both flown completion times and a finite predicted one; a
    rerun needs --force."""
    import json
    import math

    import hgm.cli.quickstart as qs

    monkeypatch.setitem(qs.QUICK, "missions", 2)
    monkeypatch.setitem(qs.QUICK, "targets", 6)
    monkeypatch.setitem(qs.QUICK, "uavs", 2)
    monkeypatch.setitem(qs.HELD_OUT, "targets", 6)
    monkeypatch.setitem(qs.HELD_OUT, "uavs", 2)
    monkeypatch.setattr(qs, "SITE_FIT", {"nx": 4, "ny": 4, "chains": 1, "warmup": 30, "samples": 30})
    out = tmp_path / "qs"
    assert main(["quickstart", "-o", str(out), "--workers", "1", "--quiet"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split(":")[0] for ln in lines[:-1]] == [f"[{i}/{len(qs.STEPS)}] {s.name}"
                                                      for i, s in enumerate(qs.STEPS, 1)]
    for name in [n for s in qs.STEPS for n in s.outputs]:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert load_demos(out / "demos.nc").sizes["mission"] == 2
    for name in ("expert_plan.png", "site_wind.png", "plan.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG"), name
    png = (out / "expert_plan.png").read_bytes()
    assert len(png) > 10_000
    rec = json.loads((out / "plan.json").read_text())
    flown = [rec[k]["flown_in_site"]["completion_time"] for k in ("site_plan", "still_air_plan")]
    assert all(t is not None and math.isfinite(t) and t > 0 for t in flown)
    predicted = rec["site_plan"]["scores"]["site"]["predicted_completion"]
    assert math.isfinite(predicted) and predicted > 0 and predicted == rec["predicted_completion_s"]
    assert "site" not in rec["still_air_plan"]["scores"]  # the still-air plan ignores the site level
    plan_line = next(ln for ln in lines if ln.startswith(f"[{[s.name for s in qs.STEPS].index('plan') + 1}/"))
    assert f"model's plan {flown[0]:.0f} s (predicted {predicted:.0f} s)" in plan_line
    assert f"still-air plan {flown[1]:.0f} s" in plan_line
    assert "RMSE" in next(ln for ln in lines if "] wind:" in ln)
    assert main(["quickstart", "-o", str(out), "--workers", "1", "--quiet"]) == 2
    assert "--force" in one_error_line(capsys)
    assert (out / "expert_plan.png").read_bytes() == png
