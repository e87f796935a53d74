"""Every script in experiments/ runs end to end at a tiny size and writes its result page.

Each script is run as a user would (a subprocess, ``python experiments/<script>.py``)
with its smoke options and ``--results-dir`` in the test's temporary directory, so
the tests never touch ``docs/results``; the runs go two at a time. A new script without an entry in ``SMOKE``
fails ``test_every_script_has_a_smoke_run``. Scripts that need a world model get the
session's tiny one (``aif_model_file``, ``aif_demos`` of tests/conftest.py: 10 targets,
3 UAVs, the size of the scripts' ``--quick`` missions).
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
SCRIPTS = sorted(p.name for p in EXPERIMENTS.glob("*.py") if not p.name.startswith("_"))

#: script -> (smoke arguments, result page name); {model}, {demos}, {tmp} are filled in.
SMOKE: dict[str, tuple[list[str], str]] = {
    "bench_aif.py": (["--quick", "--model", "{model}", "--demos", "{demos}"], "bench_aif"),
    "bench_campaign.py": (["--quick"], "bench_campaign"),
    "bench_demos.py": (["--quick", "--workers", "1"], "bench_demos"),
    "bench_demos_site.py": (["--quick"], "bench_demos_site"),
    "bench_expert.py": (["--quick", "--missions", "1", "--ortools-seconds", "0.5"], "bench_expert"),
    "bench_fit.py": (["--quick", "--demos", "{demos}"], "bench_fit"),
    "bench_launch_order.py": (["--quick"], "bench_launch_order"),
    "bench_lost_uav.py": (["--quick", "--model", "{model}"], "bench_lost_uav"),
    "bench_motion.py": (["--quick"], "bench_motion"),
    "bench_online_ablation.py": (["--quick", "--model", "{model}"], "bench_online_ablation"),
    "bench_planner.py": (["--quick", "--model", "{model}"], "bench_planner"),
    "bench_plan_latency.py": (["--quick", "--model", "{model}"], "bench_plan_latency"),
    "bench_replan.py": (["--quick", "--model", "{model}"], "bench_replan"),
    "bench_site_model.py": (["--quick"], "bench_site_model"),
    "bench_site_new_target.py": (["--quick", "--model", "{model}", "--prior-site"],
                                 "bench_site_new_target"),
    "bench_site_pipeline.py": (["--quick"], "bench_site_pipeline"),
    "bench_site_planning.py": (["--quick"], "bench_site_planning"),
    "bench_stall_escape.py": (["--quick", "--demos", "{demos}"], "bench_stall_escape"),
    "bench_wind_of_day.py": (["--quick", "--model", "{model}"], "bench_wind_of_day"),
    "fig_completion_distance.py": (["--quick", "--model", "{model}", "--demos", "{demos}",
                                    "--workdir", "{tmp}"], "fig_completion_distance"),
    "fig_ekf_obstacles.py": (["--quick", "-o", "{tmp}/fig.png"], "fig_ekf_obstacles"),
    "fig_hierarchical.py": (["--quick", "--model", "{model}", "--demos", "{demos}",
                             "--workdir", "{tmp}"], "fig_hierarchical"),
    "fig_surprise.py": (["--quick", "--model", "{model}", "--demos", "{demos}",
                         "--workdir", "{tmp}"], "fig_surprise"),
    "fig_symbols.py": (["--quick", "--demos", "{demos}", "-o", "{tmp}/symbols.png"], "fig_symbols"),
    "fig_trajectories_ql.py": (["--quick", "--model", "{model}", "--demos", "{demos}",
                                "--workdir", "{tmp}"], "fig_trajectories_ql"),
    "quickstart_timing.py": (["--quick"], "quickstart"),
}


def test_every_script_has_a_smoke_run() -> None:
    """Each experiment script has a smoke entry, and every entry names an existing script."""
    assert set(SCRIPTS) == set(SMOKE), (f"no smoke run for {sorted(set(SCRIPTS) - set(SMOKE))}; "
                                        f"entries without a script {sorted(set(SMOKE) - set(SCRIPTS))}")


def _run(script: str, tmp: Path, fill: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """One smoke run of ``script`` in ``tmp`` with its page in ``tmp/results``."""
    argv = [a.format(tmp=str(tmp), **fill) for a in SMOKE[script][0]]
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, str(EXPERIMENTS / script), *argv,
                           "--results-dir", str(tmp / "results")],
                          cwd=tmp, env=env, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def smoke_runs(aif_model_file: Path, aif_demos: Path, tmp_path_factory: pytest.TempPathFactory
               ) -> dict[str, tuple[subprocess.CompletedProcess[str], Path]]:
    """Every script with a smoke entry, run two at a time (the machine's two cores)."""
    fill = {"model": str(aif_model_file), "demos": str(aif_demos)}
    root = tmp_path_factory.mktemp("experiments")
    names = [s for s in SCRIPTS if s in SMOKE]
    dirs = {s: root / Path(s).stem for s in names}
    for d in dirs.values():
        d.mkdir()
    with ThreadPoolExecutor(max_workers=2) as pool:
        procs = list(pool.map(lambda s: _run(s, dirs[s], fill), names))
    return {s: (proc, dirs[s]) for s, proc in zip(names, procs, strict=True)}


@pytest.mark.parametrize("script", SCRIPTS)
def test_script_smoke_run_writes_its_result_page(
        script: str, smoke_runs: dict[str, tuple[subprocess.CompletedProcess[str], Path]]) -> None:
    """The script exits 0 at its tiny size and writes results/<name>.md with the command
    that ran it and the commit line."""
    if script not in SMOKE:
        pytest.fail(f"experiments/{script} has no smoke run in tests/test_experiments.py")
    proc, tmp = smoke_runs[script]
    assert proc.returncode == 0, proc.stderr[-3000:]
    page = tmp / "results" / f"{SMOKE[script][1]}.md"
    assert page.is_file(), f"{script} wrote no {page.name}; stderr: {proc.stderr[-1000:]}"
    text = page.read_text()
    assert f"- command: `python experiments/{script} " in text
    assert "- commit: `" in text and "- machine: " in text and "- date (end of the run): " in text
    body = text.split("- date (end of the run): ", 1)[1]
    printed = [ln for ln in proc.stdout.splitlines() if ln.strip() and not ln.startswith("results:")]
    assert printed, f"{script} printed nothing"
    assert any(ln in body for ln in printed), "the page's body holds what the script printed"


def test_results_page_header_and_atomic_overwrite(tmp_path: Path) -> None:
    """write_result puts the given command, a commit, the machine and the body on the
    page, replaces an older page whole, and refuses a name that is not a file stem."""
    sys.path.insert(0, str(EXPERIMENTS))
    try:
        import _results
    finally:
        sys.path.remove(str(EXPERIMENTS))
    old = _results.write_result("x", "Old", "old body", "python old.py", tmp_path)
    path = _results.write_result("x", "New title", "| a |\n|---|\n| 1 |", "python experiments/x.py --n 2",
                                 tmp_path)
    assert path == old == tmp_path / "x.md"
    text = path.read_text()
    assert text.startswith("# New title\n") and "old body" not in text
    assert "- command: `python experiments/x.py --n 2`" in text and text.rstrip().endswith("| 1 |")
    commit = text.split("- commit: `", 1)[1].split("`", 1)[0]
    assert commit.startswith("unknown") or len(commit.removesuffix("+dirty")) >= 4
    assert f"{os.cpu_count()} CPUs" in text
    assert [p.name for p in tmp_path.iterdir()] == ["x.md"], "no temporary file left behind"
    with pytest.raises(ValueError, match="file stem"):
        _results.write_result("../y", "T", "b", "python y.py", tmp_path)


def test_site_planning_work_dir_refuses_files_of_other_settings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """bench_site_planning --work reuses its files only when they were made with the same
    seed, demonstration size and fit options (manifest.json), and says which differ."""
    import argparse

    sys.path.insert(0, str(EXPERIMENTS))
    try:
        import bench_site_planning as bench
    finally:
        sys.path.remove(str(EXPERIMENTS))
    same = argparse.Namespace(seed=0, targets=8, uavs=2)
    bench.check_work(tmp_path, same, ["--site-chains", "1"])  # first use: writes the manifest
    bench.check_work(tmp_path, same, ["--site-chains", "1"])  # same settings: reused
    with pytest.raises(SystemExit) as stop:
        bench.check_work(tmp_path, argparse.Namespace(seed=1, targets=8, uavs=2), [])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "other fit, seed (fit=['--site-chains', '1'], seed=0)" in err


def test_recorder_text_is_readable_inside_its_block(capsys: pytest.CaptureFixture[str]) -> None:
    """Recorder.text holds what was printed so far, inside the block as after it (a page
    finished inside the block once came out without its tables)."""
    sys.path.insert(0, str(EXPERIMENTS))
    try:
        from _results import Recorder
    finally:
        sys.path.remove(str(EXPERIMENTS))
    with Recorder() as rec:
        print("row 1")
        inside = rec.text
        print("row 2")
    assert inside == "row 1\n"
    assert rec.text == "row 1\nrow 2\n"
    assert capsys.readouterr().out == "row 1\nrow 2\n"


def test_bench_campaign_bad_input_exits_2_with_one_line(tmp_path: Path) -> None:
    """bench_campaign.py with impossible sizes (more UAVs than targets) stops with exit 2,
    its own one stderr line naming the failed hgm command, no traceback and no page."""
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, str(EXPERIMENTS / "bench_campaign.py"), "--missions", "1",
                          "--targets", "2", "--uavs", "3", "--lams", "0", "--work", str(tmp_path / "w"),
                          "--results-dir", str(tmp_path / "results")],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    ours = [ln for ln in res.stderr.splitlines() if ln.startswith("hgm campaign ")]
    assert len(ours) == 1 and ours[0].endswith("exited 2"), res.stderr
    assert not (tmp_path / "results").exists()
