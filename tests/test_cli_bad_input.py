"""Bad input on the command line: one error line, exit code 2, no data lost, no work done.

Every check here fires before a model is loaded or a plan computed, so the model and
demonstration files can be stand-ins (a few bytes) and the tests stay fast.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_errors import one_error_line

from hgm.cli import main
from hgm.errors import InputError
from hgm.fileio import check_distinct, check_output_dir, check_writable
from hgm.sim.mission import random_mission, save_mission


def _code(argv: list[str]) -> int:
    """Exit code of ``hgm argv`` (argparse errors raise SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    """A real mission and stand-in model / demonstration files with known bytes."""
    mission = tmp_path / "mission.json"
    save_mission(random_mission(3, 8, 2), mission)
    model, demos = tmp_path / "model.nc", tmp_path / "demos.nc"
    model.write_bytes(b"model bytes")
    demos.write_bytes(b"demo bytes")
    return {"mission": mission, "model": model, "demos": demos}


def _snapshot(files: dict[str, Path]) -> dict[str, bytes]:
    return {k: p.read_bytes() for k, p in files.items()}


# ---- fileio: the shared checks --------------------------------------------------------

def test_check_distinct_catches_same_files_under_other_names(tmp_path: Path) -> None:
    """The same file via '..', a symlink, or two outputs with one path; None is skipped."""
    a = tmp_path / "a.json"
    a.write_text("{}")
    (tmp_path / "sub").mkdir()
    with pytest.raises(InputError, match="same file as the input mission"):
        check_distinct({"mission": a}, {"output": tmp_path / "sub" / ".." / "a.json"})
    (tmp_path / "link.json").symlink_to(a)
    with pytest.raises(InputError, match="same file"):
        check_distinct({"mission": a}, {"output": tmp_path / "link.json"})
    with pytest.raises(InputError, match="--png output .* same file as the output"):
        check_distinct({}, {"output": tmp_path / "x.png", "--png output": tmp_path / "x.png"})
    with pytest.raises(InputError, match="same file as the output"):
        check_distinct({}, [tmp_path / "new", tmp_path / "new"])  # neither exists yet
    check_distinct({"mission": a, "demonstrations": None},
                   {"output": tmp_path / "b.json", "--png output": None})


def test_check_writable_refuses_a_file_as_parent_directory(tmp_path: Path) -> None:
    """``-o m.json/x.json`` with m.json a regular file: an InputError, not NotADirectoryError."""
    (tmp_path / "m.json").write_text("{}")
    with pytest.raises(InputError, match="is not a directory"):
        check_writable(tmp_path / "m.json" / "x.json", force=True)
    with pytest.raises(InputError, match="is not a directory"):
        check_output_dir(tmp_path / "m.json" / "out", ["a"], force=True)


def test_check_output_dir_checks_the_kind_of_existing_outputs_even_with_force(tmp_path: Path) -> None:
    """A file name that is a directory, a sub-directory name that is a file: refused with force."""
    out = tmp_path / "out"
    (out / "metrics.json").mkdir(parents=True)
    with pytest.raises(InputError, match="metrics.json is a directory, not a file"):
        check_output_dir(out, ["metrics.json"], force=True)  # the old signature: names are files
    (out / "simulation").write_text("x")
    with pytest.raises(InputError, match="simulation exists and is not a directory"):
        check_output_dir(out, [], force=True, dirs=["simulation"])
    (out / "simulation").unlink()
    (out / "simulation").mkdir()
    with pytest.raises(InputError, match="--force"):
        check_output_dir(out, [], force=False, dirs=["simulation"])
    assert check_output_dir(out, ["a.json"], force=True, dirs=["simulation"]) == out


# ---- A: an output that is an input ----------------------------------------------------

@pytest.mark.parametrize("argv,needle", [
    (["expert", "{mission}", "-o", "{mission}", "--force"], "input mission"),
    (["fit", "{demos}", "-o", "{demos}", "--force"], "input demonstrations"),
    (["plan", "{mission}", "--model", "{model}", "-o", "{mission}", "--force"], "input mission"),
    (["plan", "{mission}", "--model", "{model}", "-o", "{model}", "--force"], "input model"),
    (["plan", "{mission}", "--model", "{model}", "-o", "{dir}/p.json", "--png", "{dir}/p.json",
      "--force"], "same file as the output"),
    (["plan", "{mission}", "--model", "{model}", "--planner", "qlearning", "--demos", "{demos}",
      "-o", "{demos}", "--force"], "input demonstrations"),
    (["bench", "--model", "{dir}/raw.json", "--demos", "{demos}", "-o", "{dir}", "--force"],
     "input model"),
    (["diagnose", "{dir}/summary.json", "-o", "{dir}", "--force"], "input model"),
])
def test_an_output_may_not_be_an_input(files: dict[str, Path], tmp_path: Path, argv: list[str],
                                       needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Even with --force an output naming an input (or another output) is refused, unchanged."""
    (tmp_path / "raw.json").write_text("{}")
    (tmp_path / "summary.json").write_text("{}")
    files = {**files, "raw": tmp_path / "raw.json", "summary": tmp_path / "summary.json"}
    before = _snapshot(files)
    names = {k: str(v) for k, v in files.items()} | {"dir": str(tmp_path)}
    assert _code([a.format(**names) for a in argv]) == 2
    assert needle in one_error_line(capsys)
    assert _snapshot(files) == before


# ---- B: bad option values -------------------------------------------------------------

REQUIRED = {
    "expert": ["{mission}", "-o", "{dir}/o.json"],
    "fit": ["{demos}", "-o", "{dir}/o.nc"],
    "demos": ["--missions", "2", "-o", "{dir}/o.nc"],
    "plan": ["{mission}", "--model", "{model}", "-o", "{dir}/o.json"],
    "diagnose": ["{model}", "-o", "{dir}/o"],
    "bench": ["--model", "{model}", "--demos", "{demos}", "-o", "{dir}/o"],
    "quickstart": ["-o", "{dir}/o"],
}


def _argv(command: str, files: dict[str, Path], tmp_path: Path, *extra: str) -> list[str]:
    names = {k: str(v) for k, v in files.items()} | {"dir": str(tmp_path)}
    return [command, *(a.format(**names) for a in REQUIRED[command]), *extra]


@pytest.mark.parametrize("seed", ["-1", str(10**26), "1.5"])
@pytest.mark.parametrize("command", sorted(REQUIRED))
def test_seed_out_of_range_is_an_argument_error(files: dict[str, Path], tmp_path: Path,
                                                command: str, seed: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """Every command's --seed takes an integer in [0, 2**63 - 1]."""
    assert _code(_argv(command, files, tmp_path, "--seed", seed)) == 2
    assert "--seed" in one_error_line(capsys)
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.json").exists()


@pytest.mark.parametrize("command,extra,needle", [
    ("demos", ["--targets", "100000000"], "--targets: expected an integer from 1 to 10000"),
    ("demos", ["--missions", "1000000000000"], "--missions: expected an integer from 1 to 10000000"),
    ("demos", ["--uavs", "5000"], "--uavs"),
    ("demos", ["--workers", "100000"], "--workers"),
    ("plan", ["--proposals", "1000000000"], "--proposals: expected an integer from 1 to 10000"),
    ("plan", ["--episodes", "-1"], "--episodes"),
    ("expert", ["--population", "100000000"], "--population: expected an integer from 2 to 10000"),
    ("expert", ["--generations", "10000000000"], "--generations"),
    ("fit", ["--samples", "100000000"], "--samples"),
    ("bench", ["--sizes", "8", "100000000"], "--sizes"),
    ("bench", ["--ortools-seconds", "inf"], "--ortools-seconds"),
    ("bench", ["--ortools-seconds", "nan"], "--ortools-seconds"),
    ("bench", ["--ortools-seconds", "-1"], "--ortools-seconds"),
])
def test_counts_and_limits_are_bounded(files: dict[str, Path], tmp_path: Path, command: str,
                                       extra: list[str], needle: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Huge counts fail at once with the limit named; non-finite time limits are refused."""
    assert _code(_argv(command, files, tmp_path, *extra)) == 2
    assert needle in one_error_line(capsys)


def test_output_below_a_regular_file(files: dict[str, Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """``-o mission.json/x.json``: one line naming the file that is not a directory."""
    m = files["mission"]
    assert _code(["expert", str(m), "-o", f"{m}/x.json"]) == 2
    assert "is not a directory" in one_error_line(capsys)
    assert _code(["demos", "--missions", "2", "-o", f"{m}/x.nc"]) == 2
    assert "is not a directory" in one_error_line(capsys)


def test_demos_parts_path_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A regular file where the unfinished-run directory goes: refused, left alone."""
    (tmp_path / "d.nc.parts").write_text("mine")
    assert _code(["demos", "--missions", "2", "-o", str(tmp_path / "d.nc"), "--force"]) == 2
    assert "d.nc.parts" in one_error_line(capsys)
    assert (tmp_path / "d.nc.parts").read_text() == "mine"


def test_plan_png_needs_a_png_name(files: dict[str, Path], tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """--png x.txt is refused before any planning (matplotlib would fail at the end)."""
    assert _code(_argv("plan", files, tmp_path, "--png", str(tmp_path / "x.txt"))) == 2
    assert "--png" in one_error_line(capsys) and not (tmp_path / "o.json").exists()


def test_plan_site_samples_need_a_site_level(files: dict[str, Path], aif_model_file: Path,
                                             tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--site-samples on a model without a site level has no effect: refused, nothing written."""
    argv = ["plan", str(files["mission"]), "--model", str(aif_model_file), "-o",
            str(tmp_path / "o.json"), "--allow-unseen", "--site-samples", "8"]
    assert _code(argv) == 2
    assert "--site-samples has no effect" in one_error_line(capsys) and not (tmp_path / "o.json").exists()


@pytest.mark.parametrize("command,inside,kind", [
    ("bench", "raw.json", "dir"),
    ("diagnose", "summary.json", "dir"),
    ("quickstart", "demos.nc", "dir"),
    ("quickstart", "plan.json", "dir"),
    ("quickstart", "simulation", "file"),
    ("quickstart", "simulation/metrics.json", "dir"),
])
def test_force_with_an_output_of_the_wrong_kind(files: dict[str, Path], tmp_path: Path,
                                                command: str, inside: str, kind: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """With --force, an output file that is a directory (or a sub-directory that is a file)
    inside the output directory is reported before any work, and left alone."""
    target = tmp_path / "o" / inside
    if kind == "dir":
        target.mkdir(parents=True)
    else:
        target.parent.mkdir(parents=True)
        target.write_text("mine")
    assert _code(_argv(command, files, tmp_path, "--force")) == 2
    err = one_error_line(capsys)
    assert inside in err and ("is a directory" in err or "is not a directory" in err)
    assert target.is_dir() if kind == "dir" else target.read_text() == "mine"


# ---- bench: the mtsplib directory -------------------------------------------------------

def _mtsplib(d: Path, best: str | None, instance: str | None) -> Path:
    d.mkdir()
    if best is not None:
        (d / "best.json").write_text(best)
    if instance is not None:
        (d / "i1.json").write_text(instance)
    return d


GOOD_INSTANCE = json.dumps({"depot": [50, 50], "targets": [[10, 10], [90, 20], [40, 80]],
                            "uavs": 2, "area": [100, 100]})


@pytest.mark.parametrize("best,instance,needle", [
    (None, None, "best.json not found"),
    ("", None, "best.json is not valid JSON"),
    ('{"i1": {', None, "best.json is not valid JSON"),
    ("[]", None, "best.json must be a non-empty JSON object"),
    ('{"i1": {"best": 10}}', None, "i1.json not found"),
    ('{"i1": {"targets": 3}}', GOOD_INSTANCE, "needs 'best'"),
    ('{"i1": {"best": "x"}}', GOOD_INSTANCE, "needs 'best'"),
    ('{"../i1": {"best": 10}}', GOOD_INSTANCE, "not an instance name"),
    ('{"i1": {"best": 10}}', GOOD_INSTANCE[:20], "i1.json is not valid JSON"),
    ('{"i1": {"best": 10}}', '{"depot": [1, 2]}', "i1.json"),
])
def test_broken_mtsplib_fails_before_any_planning(files: dict[str, Path], tmp_path: Path,
                                                  best: str | None, instance: str | None,
                                                  needle: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Each broken mtsplib directory: one line naming the file, before the model is read."""
    d = _mtsplib(tmp_path / "mt", best, instance)
    assert _code(_argv("bench", files, tmp_path, "--mtsplib", str(d))) == 2
    assert needle in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_mtsplib_loads_a_valid_directory_and_the_shipped_instances(tmp_path: Path) -> None:
    """A valid directory loads; so do the instances shipped with the package."""
    import hgm
    from hgm.inference.bench.bench import BenchConfig, mtsplib_missions

    [(name, mission, best)] = mtsplib_missions(_mtsplib(tmp_path / "mt", '{"i1": {"best": 10}}',
                                                        GOOD_INSTANCE))
    assert (name, mission.n_targets, best) == ("i1", 3, 10.0)
    assert len(mtsplib_missions(Path(hgm.__file__).parent / "data" / "mtsplib")) > 0
    for bad in (float("nan"), float("inf"), -1.0):
        with pytest.raises(InputError, match="OR-Tools"):
            BenchConfig(ortools_seconds=bad)


# ---- diagnose: no empty output directory left behind ------------------------------------

def test_diagnose_leaves_no_directory_when_it_fails(files: dict[str, Path], tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A model that fails to load creates nothing; a failure after the directory was made
    removes the directory this run created (a retry needs no --force), never an existing one."""
    import hgm.diagnose
    import hgm.model_file

    out = tmp_path / "dg"
    assert _code(["diagnose", str(files["model"]), "-o", str(out)]) == 2
    one_error_line(capsys)
    assert not out.exists()

    def broken(model: object, out_dir: Path, seed: int = 0) -> dict:
        (Path(out_dir) / "diagnostics.csv").write_text("partial")
        raise InputError("model file lacks counts_train_route")

    monkeypatch.setattr(hgm.model_file, "load_model", lambda path: None)
    monkeypatch.setattr(hgm.diagnose, "diagnose", broken)
    assert _code(["diagnose", str(files["model"]), "-o", str(out)]) == 2
    assert "counts_train_route" in one_error_line(capsys)
    assert not out.exists()
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert _code(["diagnose", str(files["model"]), "-o", str(out), "--force"]) == 2
    one_error_line(capsys)
    assert (out / "keep.txt").read_text() == "mine"


def test_outputs_that_are_not_regular_files_or_not_file_names(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]
                                                                ) -> None:
    """A pipe (or a device) is never replaced, even with --force; ``-o .`` is not a file
    name for hgm demos: one line, exit 2, the pipe still a pipe."""
    import os
    import stat

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        check_writable(fifo, force=True)
    with pytest.raises(InputError, match="not a regular file"):
        check_output_dir(tmp_path, ["pipe"], force=True)
    base = ["demos", "--missions", "1", "--targets", "5", "--uavs", "2", "--force", "-o"]
    for out in (str(fifo), "."):
        assert main([*base, out]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hgm: error:"), err
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_new_output_dir_is_staged_and_swapped_in_whole(tmp_path: Path) -> None:
    """An output directory is built beside the target: a failure or an interrupt's cleanup
    (remove_pending) leaves the target as it was (missing, or with its old files); success
    replaces the command's own old outputs and keeps the user's other files."""
    from hgm.fileio import _PENDING_DIRS, new_output_dir, remove_pending

    with pytest.raises(RuntimeError), new_output_dir(tmp_path / "a") as stage:
        (stage / "half.csv").write_text("x")
        raise RuntimeError("stopped")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    with pytest.raises(SystemExit), new_output_dir(tmp_path / "b") as stage:
        (stage / "half.csv").write_text("x")
        assert stage in _PENDING_DIRS  # what the interrupt handler sees
        remove_pending()
        raise SystemExit(130)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    c = tmp_path / "c"
    c.mkdir()
    for name, text in (("keep.txt", "mine"), ("operator_old.png", "old model"), ("m.csv", "old")):
        (c / name).write_text(text)
    with pytest.raises(RuntimeError), new_output_dir(c, owned=["m.csv", "operator_*.png"]) as st:
        (st / "m.csv").write_text("new")
        raise RuntimeError("stopped")
    assert {p.name: p.read_text() for p in c.iterdir()} == {
        "keep.txt": "mine", "operator_old.png": "old model", "m.csv": "old"}
    with new_output_dir(c, owned=["m.csv", "operator_*.png"]) as st:
        (st / "m.csv").write_text("new")
    assert {p.name: p.read_text() for p in c.iterdir()} == {"keep.txt": "mine", "m.csv": "new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]
