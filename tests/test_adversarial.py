"""Adversarial inputs through the real ``hgm`` entry point: every class of issue 12
item 8 ends in exit 2 (or 130) with exactly one stderr line, no traceback, and no
existing file changed.

In-process ``hgm.cli.main`` where possible; subprocesses where signals or concurrency
are involved (children always killed in ``finally``; readiness is waited for on a
pipe or a condition, never with a fixed sleep).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hgm.cli import main
from hgm.errors import InputError
from hgm.fileio import MAX_DEPTH, MAX_INPUT_BYTES, dumps_json, output_lock
from hgm.sim.demos import DemoConfig, generate_demos, load_demos, parts_dir
from hgm.sim.expert.garf import GARFConfig
from hgm.sim.mission import MAX_OBSTACLES, MAX_TARGETS, MAX_WORKERS, random_mission, save_mission
from hgm.worker_pool import sigint_disposition

ROOT = Path(__file__).resolve().parents[1]
#: A tiny, fast GA-RF for generated demonstrations.
FAST = GARFConfig(generations=3, population=4, offspring=4)
SMALL = ["--missions", "2", "--targets", "5", "--uavs", "2", "--obstacles", "1", "--workers", "1",
         "--quiet"]
#: Deadline (s) for a condition a subprocess test waits on; generous for a loaded machine.
DEADLINE = 180.0


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    """Exit code and stderr lines of ``hgm argv`` in-process (argparse exits are codes)."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    return code, capsys.readouterr().err.strip().splitlines()


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str], match: str = "") -> str:
    """Assert ``hgm argv`` exits 2 with one 'hgm: error:' line (containing ``match``)."""
    code, err = _run(argv, capsys)
    assert code == 2, (argv, code, err)
    assert len(err) == 1 and err[0].startswith("hgm: error:"), err
    assert "Traceback" not in err[0] and match in err[0], err
    return err[0]


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file() and not p.is_symlink()}


@pytest.fixture(scope="module")
def demos_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small real demos file (2 missions, 5 targets)."""
    path = tmp_path_factory.mktemp("adv") / "demos.nc"
    generate_demos(path, DemoConfig(missions=2, targets=5, uavs=2, obstacles=1, seed=1,
                                    garf=FAST), workers=1)
    return path


@pytest.fixture
def inputs(tmp_path: Path) -> dict[str, Path]:
    """A real mission, plan, scenario and stand-in model / demos files."""
    mission = tmp_path / "mission.json"
    save_mission(random_mission(3, 8, 2), mission)
    plan = tmp_path / "plan.json"
    plan.write_text('{"routes": [[0, 1, 2, 3], [4, 5, 6, 7]]}')
    scenario = tmp_path / "s.toml"
    scenario.write_text('[mission]\nrandom = { seed = 3, targets = 8, uavs = 2 }\n')
    model, demos = tmp_path / "model.nc", tmp_path / "demos-standin.nc"
    model.write_bytes(b"model bytes")
    demos.write_bytes(b"demo bytes")
    return {"mission": mission, "plan": plan, "scenario": scenario, "model": model,
            "demos": demos}


def _commands(f: dict[str, Path], out: str) -> dict[str, list[str]]:
    """One argv per command writing the output ``out``."""
    return {
        "expert": ["expert", str(f["mission"]), "-o", out, "--generations", "1"],
        "plan": ["plan", str(f["mission"]), "--model", str(f["model"]), "-o", out],
        "demos": ["demos", *SMALL, "-o", out],
        "fit": ["fit", str(f["demos"]), "-o", out],
        "simulate": ["simulate", str(f["scenario"]), "--model", str(f["model"]), "-o", out],
        "bench": ["bench", "--model", str(f["model"]), "--demos", str(f["demos"]), "-o", out],
        "diagnose": ["diagnose", str(f["model"]), "-o", out],
        "quickstart": ["quickstart", "-o", out, "--quiet"],
    }


COMMANDS = ["expert", "plan", "demos", "fit", "simulate", "bench", "diagnose", "quickstart"]


# ---- two runs writing one output -------------------------------------------------------

@pytest.fixture
def lock_holder(tmp_path: Path):  # noqa: ANN201
    """Start a process holding hgm's lock on a path; yields a function(path) that waits
    until the lock is held (a 'ready' line on its stdout)."""
    procs: list[subprocess.Popen[str]] = []

    def hold(path: Path) -> subprocess.Popen[str]:
        code = ("import sys\nfrom hgm.fileio import output_lock\n"
                "with output_lock(sys.argv[1]):\n    print('ready', flush=True)\n"
                "    sys.stdin.read()\n")
        proc = subprocess.Popen([sys.executable, "-c", code, str(path)], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
        procs.append(proc)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        return proc

    try:
        yield hold
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()
            for pipe in (proc.stdin, proc.stdout):
                if pipe is not None:
                    pipe.close()


@pytest.mark.parametrize("command", COMMANDS)
def test_a_second_writer_of_the_same_output_is_refused(command, inputs, tmp_path, lock_holder,
                                                       capsys):
    """While another process holds an output's lock, every command writing it exits 2
    with 'another hgm run is writing NAME' and the existing output is untouched."""
    out = tmp_path / "same.out"
    out.mkdir() if command in ("simulate", "bench", "diagnose", "quickstart") else \
        out.write_bytes(b"old")
    lock_holder(out)
    before = _snapshot(tmp_path)
    _refused([*_commands(inputs, str(out))[command], "--force"], capsys,
             "another hgm run is writing same.out")
    assert _snapshot(tmp_path) == before


def test_two_demos_processes_on_one_output(tmp_path, lock_holder):
    """A real `hgm demos --force -o same.nc` subprocess against a lock held by another
    process: exit 2, one line, same.nc and its absent .parts untouched."""
    out = tmp_path / "same.nc"
    out.write_bytes(b"old")
    lock_holder(out)
    proc = subprocess.run([sys.executable, "-m", "hgm", "demos", *SMALL, "--seed", "7",
                           "--force", "-o", str(out)], capture_output=True, text=True,
                          timeout=DEADLINE, cwd=tmp_path)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and err == ["hgm: error: another hgm run is writing same.nc"], err
    assert out.read_bytes() == b"old" and not parts_dir(out).exists()


def test_the_lock_is_released_and_reentrant(tmp_path):
    """After a run the lock file is gone and a new run can lock; within a process the
    lock nests (generate_demos inside the CLI's lock)."""
    out = tmp_path / "x.nc"
    with output_lock(out), output_lock(out):
        assert (tmp_path / ".x.nc.lock").exists()
    assert not (tmp_path / ".x.nc.lock").exists()
    with output_lock(out):
        pass


# ---- resume trusts only its own chunks -------------------------------------------------

def _interrupted_run(out: Path, seed: int, force: bool = False, after: int = 3) -> None:
    """An hgm demos run (3 missions, chunks of 1) stopped by a KeyboardInterrupt once
    ``after`` - 1 chunks are written."""
    config = DemoConfig(missions=3, targets=5, uavs=2, obstacles=1, seed=seed, chunk_size=1)

    def stop(done: int, total: int) -> None:
        if done == after:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_demos(out, config, workers=1, force=force, callback=stop)


RESUME = ["demos", "--missions", "3", "--targets", "5", "--uavs", "2", "--obstacles", "1",
          "--chunk-size", "1", "--workers", "1", "--quiet", "--resume"]


@pytest.mark.parametrize("tamper", ["copied-over-another", "from-another-seed"])
def test_resume_refuses_a_foreign_chunk(tamper, tmp_path, capsys):
    """A chunk copied over another, or one from a run with another seed, is refused by
    --resume with one line naming the chunk; the parts stay for the user to fix."""
    out = tmp_path / "d.nc"
    _interrupted_run(out, seed=4)
    chunk1 = parts_dir(out) / "chunk-000001.nc"
    if tamper == "copied-over-another":
        shutil.copyfile(parts_dir(out) / "chunk-000000.nc", chunk1)
    else:
        other = tmp_path / "other.nc"
        _interrupted_run(other, seed=5)
        shutil.copyfile(parts_dir(other) / "chunk-000001.nc", chunk1)
    before = _snapshot(tmp_path)
    line = _refused([*RESUME, "--seed", "4", "-o", str(out)], capsys, "chunk-000001.nc")
    assert ("belongs to another run" in line) == (tamper == "from-another-seed"), line
    assert _snapshot(tmp_path) == before and not out.exists()
    chunk1.unlink()  # the advice: delete it and resume
    assert _run([*RESUME, "--seed", "4", "-o", str(out)], capsys)[0] == 0
    assert load_demos(out).sizes["mission"] == 3


def test_resume_continues_an_interrupted_force_run(tmp_path, capsys):
    """The interrupt's advice 'run again with --resume' is accepted after a --force run
    over an existing complete output (no --force needed the second time)."""
    out = tmp_path / "d.nc"
    generate_demos(out, DemoConfig(missions=3, targets=5, uavs=2, obstacles=1, seed=4,
                                   chunk_size=1), workers=1)  # a complete first run
    first = out.read_bytes()
    _interrupted_run(out, seed=4, force=True)
    assert out.read_bytes() == first  # the interrupted --force run left it as it was
    code, err = _run([*RESUME, "--seed", "4", "-o", str(out)], capsys)
    assert code == 0, err
    assert not parts_dir(out).exists() and load_demos(out).sizes["mission"] == 3


# ---- corrupted files -------------------------------------------------------------------

def _flip(src: Path, dst: Path, offset: int, bit: int) -> None:
    data = bytearray(src.read_bytes())
    data[offset] ^= 1 << bit
    dst.write_bytes(bytes(data))


def _chunk_offsets(path: Path) -> list[int]:
    """A byte in the middle of the stored chunk of every chunked variable."""
    import h5py

    out = []
    with h5py.File(path, "r") as f:
        for name in f:
            ds = f[name]
            if isinstance(ds, h5py.Dataset) and ds.chunks:
                info = ds.id.get_chunk_info(0)
                out.append(int(info.byte_offset) + int(info.size) // 2)
    return out


def test_every_bit_flip_in_a_demos_file_is_refused_or_harmless(demos_file, tmp_path):
    """One flipped bit at ~70 places (superblock and headers, free space, and the middle
    of every variable's data): load_demos either refuses with a one-line InputError or
    returns exactly the original content (a flip in unused space), never other data and
    never another exception; every flip inside stored data is refused (fletcher32)."""
    original = load_demos(demos_file)
    size = demos_file.stat().st_size
    data = _chunk_offsets(demos_file)
    offsets = sorted(set(np.linspace(0, size - 1, 24).astype(int).tolist()
                         + list(range(0, 4096, 256)) + data))
    refused = set()
    for i, offset in enumerate(offsets):
        bad = tmp_path / "flip.nc"
        _flip(demos_file, bad, offset, i % 8)
        try:
            ds = load_demos(bad)
        except InputError as exc:
            assert "\n" not in str(exc)
            refused.add(offset)
        else:
            assert ds.identical(original), f"flip at byte {offset} read silently"
    assert set(data) <= refused, sorted(set(data) - refused)


@pytest.mark.parametrize("where", ["metadata", "data"])
def test_fit_refuses_a_corrupted_demos_file(where, demos_file, tmp_path, capsys):
    """`hgm fit` on a demos file with a bit flipped in its HDF5 superblock or in a
    checksummed data chunk: exit 2, one line, no model written."""
    bad = tmp_path / "bad.nc"
    _flip(demos_file, bad, 8 if where == "metadata" else _chunk_offsets(demos_file)[1], 3)
    _refused(["fit", str(bad), "-o", str(tmp_path / "m.nc"), "--quiet"], capsys, "bad.nc")
    assert not (tmp_path / "m.nc").exists()


@pytest.mark.parametrize("kind", ["mission", "scenario"])
def test_bit_flips_in_mission_and_scenario_files(kind, inputs, tmp_path, capsys):
    """A flipped bit at 40 places of a mission JSON (hgm evaluate) or a scenario TOML
    (load through hgm simulate): exit 0 for a still-valid file or 2 with one line."""
    src = inputs[kind]
    size = src.stat().st_size
    codes = []
    for i, offset in enumerate(np.linspace(0, size - 1, 40).astype(int).tolist()):
        bad = tmp_path / f"flip.{src.suffix}"
        _flip(src, bad, offset, i % 7)
        if kind == "mission":
            argv = ["evaluate", str(bad), str(inputs["plan"])]
        else:  # the scenario is loaded before the model: a stand-in model ends a valid run
            argv = ["simulate", str(bad), "--model", str(inputs["model"]), "-o",
                    str(tmp_path / "sim")]
        code, err = _run(argv, capsys)
        if kind == "scenario" and code == 2 and "model" in err[0]:
            code = 0  # the scenario itself was accepted
        assert code in (0, 2), (offset, code, err)
        if code == 2:
            assert len(err) == 1 and err[0].startswith("hgm: error:"), err
        codes.append(code)
    assert codes.count(2) >= 10, codes


# ---- outputs that cannot be written ----------------------------------------------------

def _unwritable(tmp_path: Path, case: str) -> tuple[str, str]:
    """An output path for ``case`` and the text its refusal names."""
    if case == "read-only-fs":
        return "/proc/hgm-adversarial.out", "not writable"
    if case == "name-too-long":
        return str(tmp_path / ("n" * 250)), "too long"
    if case == "name-far-too-long":
        return str(tmp_path / ("n" * 300)), "too long"
    if case == "missing-directory":
        return str(tmp_path / "no" / "out"), "does not exist"
    raise AssertionError(case)


@pytest.mark.parametrize("case", ["read-only-fs", "name-too-long", "name-far-too-long",
                                  "missing-directory"])
@pytest.mark.parametrize("command", COMMANDS)
def test_unwritable_outputs_are_refused_before_work(command, case, inputs, tmp_path, capsys):
    """Every command refuses an output it could not write, before any work: exit 2, one
    line, nothing created."""
    out, match = _unwritable(tmp_path, case)
    before = _snapshot(tmp_path)
    _refused(_commands(inputs, out)[command], capsys, match)
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("png", ["/proc/hgm-adversarial.png", "", "{tmp}/" + "p" * 250 + ".png"])
def test_an_unwritable_png_output_is_refused(png, inputs, tmp_path, capsys):
    """hgm plan's second output (--png) is checked like -o: exit 2 before any work."""
    _refused(["plan", str(inputs["mission"]), "--model", str(inputs["model"]), "-o",
              str(tmp_path / "p.json"), "--png", png.format(tmp=tmp_path)], capsys)
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize("command", ["expert", "plan", "demos", "fit"])
def test_a_directory_where_a_file_is_expected(command, inputs, tmp_path, capsys):
    """A directory as a file output is refused even with --force; it stays a directory."""
    out = tmp_path / "outdir"
    out.mkdir()
    _refused([*_commands(inputs, str(out))[command], "--force"], capsys, "directory")
    assert out.is_dir() and not any(out.iterdir())


def test_an_immutable_output_is_refused(inputs, tmp_path, capsys):
    """An immutable file (chattr +i) is refused before the work, even with --force."""
    out = tmp_path / "plan.json"
    out.write_text("old")
    if shutil.which("chattr") is None or subprocess.run(
            ["chattr", "+i", str(out)], capture_output=True).returncode != 0:
        pytest.skip("this file system (or user) cannot set the immutable flag")
    try:
        _refused(["expert", str(inputs["mission"]), "-o", str(out), "--force"], capsys,
                 "immutable")
        assert out.read_text() == "old"
    finally:
        subprocess.run(["chattr", "-i", str(out)], check=True)


# ---- inputs: depth, counts, sizes, devices ---------------------------------------------

def _deep_json(path: Path) -> None:
    path.write_text("[" * 100_000 + "]" * 100_000)


def _deep_toml(path: Path) -> None:
    path.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")


def _moderately_deep_json(path: Path) -> None:  # parses, but deeper than MAX_DEPTH
    path.write_text('{"targets": ' + "[" * (MAX_DEPTH + 5) + "]" * (MAX_DEPTH + 5) + "}")


def _too_many_targets(path: Path) -> None:
    path.write_text(dumps_json({"depot": [0, 0], "uavs": 2,
                                "targets": [[1.0, 1.0]] * (MAX_TARGETS + 1)}))


def _too_many_obstacles(path: Path) -> None:
    obstacle = {"center": [5.0, 5.0], "radius": 1.0}
    path.write_text(dumps_json({"depot": [0, 0], "uavs": 1, "targets": [[1.0, 1.0]],
                                "static_obstacles": [obstacle] * (MAX_OBSTACLES + 1)}))


def _too_large(path: Path) -> None:
    with open(path, "wb") as f:  # sparse: no disk used
        f.truncate(MAX_INPUT_BYTES + 1)


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _symlink_loop(path: Path) -> None:
    path.symlink_to(path)


def _huge_uav_count(path: Path) -> None:
    path.write_text('{"depot": [0, 0], "uavs": ' + "9" * 400 + ', "targets": [[1, 1]]}')


MISSION_INPUTS: dict[str, tuple[Callable[[Path], None], str]] = {
    "symlink-loop": (_symlink_loop, "cannot read"),
    "huge-uav-count": (_huge_uav_count, "at most"),
    "deep-json": (_deep_json, "nested too deeply"),
    "deeper-than-limit": (_moderately_deep_json, "nested too deeply"),
    "too-many-targets": (_too_many_targets, "at most"),
    "too-many-obstacles": (_too_many_obstacles, "at most"),
    "too-large": (_too_large, "too large"),
    "fifo": (_fifo, "not a regular file"),
}


@pytest.mark.parametrize("case", sorted(MISSION_INPUTS))
@pytest.mark.parametrize("command", ["evaluate", "expert", "plan"])
def test_hostile_mission_files(command, case, inputs, tmp_path, capsys):
    """Deep nesting, too many targets or obstacles, an oversized file or a FIFO as the
    mission: exit 2, one line, at load (a FIFO never blocks)."""
    make, match = MISSION_INPUTS[case]
    bad = tmp_path / "bad.json"
    make(bad)
    argv = {"evaluate": ["evaluate", str(bad), str(inputs["plan"])],
            "expert": ["expert", str(bad), "-o", str(tmp_path / "p.json")],
            "plan": ["plan", str(bad), "--model", str(inputs["model"]), "-o",
                     str(tmp_path / "p.json")]}[command]
    _refused(argv, capsys, match)
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
@pytest.mark.parametrize("command", ["evaluate", "fit", "simulate"])
def test_devices_as_inputs(command, device, inputs, tmp_path, capsys):
    """A device as the mission, demos or scenario file is refused without reading it."""
    argv = {"evaluate": ["evaluate", device, str(inputs["plan"])],
            "fit": ["fit", device, "-o", str(tmp_path / "m.nc")],
            "simulate": ["simulate", device, "--model", str(inputs["model"]), "-o",
                         str(tmp_path / "sim")]}[command]
    _refused(argv, capsys, "not a regular file")


def _device_mission(path: Path) -> None:
    path.write_text('[mission]\nfile = "/dev/zero"\n')


@pytest.mark.parametrize("make", [_deep_toml, _fifo, _too_large, _device_mission])
def test_hostile_scenario_files(make, inputs, tmp_path, capsys):
    """Deep TOML, a FIFO, an oversized scenario or one whose mission file is a device:
    exit 2, one line."""
    bad = tmp_path / "bad.toml"
    make(bad)
    _refused(["simulate", str(bad), "--model", str(inputs["model"]), "-o", str(tmp_path / "o")],
             capsys)
    assert not (tmp_path / "o").exists()


# ---- empty names, non-finite numbers ---------------------------------------------------

@pytest.mark.parametrize("name", ["", "  ", "."])
@pytest.mark.parametrize("command", ["expert", "plan", "demos", "simulate", "bench", "diagnose"])
def test_empty_output_names(command, name, inputs, tmp_path, capsys, monkeypatch):
    """An empty, blank or '.' output is refused; nothing is written into the cwd."""
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    _refused([*_commands(inputs, name)[command], "--force"], capsys)
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize(("option", "value"), [
    ("--lambda", "1e308"), ("--lambda", "inf"), ("--lambda", "nan"), ("--lambda", "-1e309"),
    ("--beta", "1e308"), ("--beta", "-1"),
])
def test_non_finite_or_overflowing_plan_options(option, value, inputs, tmp_path, capsys):
    """Numeric options that would make scores overflow (bare Infinity in JSON) are refused
    at parse time."""
    _refused(["plan", str(inputs["mission"]), "--model", str(inputs["model"]), "-o",
              str(tmp_path / "p.json"), f"{option}={value}"], capsys, "finite number")


@pytest.mark.parametrize(("option", "value"), [
    ("--mix-weight", "nan"), ("--repulsion-weight", "1e309"), ("--repulsion-weight", "1e300"),
    ("--time-limit", "inf"),
])
def test_non_finite_expert_options(option, value, inputs, tmp_path, capsys):
    """The expert's numeric options refuse non-finite and overflowing values."""
    _refused(["expert", str(inputs["mission"]), "-o", str(tmp_path / "p.json"),
              f"{option}={value}"], capsys, "finite number")


def test_json_writer_never_writes_bare_infinity():
    """The one JSON writer turns non-finite numbers (numpy ones too) into null."""
    text = dumps_json({"a": float("inf"), "b": [np.float64("nan"), 1.5], "c": np.array([np.inf])})
    assert "Infinity" not in text and "NaN" not in text
    import json

    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": [None]}


def test_json_writer_writes_paths_as_strings():
    """Parsed options hold paths (``--results-dir``); a script writing its arguments into
    its JSON output once died there with a TypeError traceback after a 9-minute run."""
    import json

    assert json.loads(dumps_json({"args": {"results_dir": Path("docs/r"), "n": 2}})) == \
        {"args": {"results_dir": "docs/r", "n": 2}}


# ---- workers, dangling symlinks --------------------------------------------------------

@pytest.mark.parametrize("command", ["demos", "quickstart"])
def test_too_many_workers(command, inputs, tmp_path, capsys):
    """--workers above 4 per core (at least 64) is refused with the limit named."""
    argv = _commands(inputs, str(tmp_path / "o"))[command]
    _refused([*argv, "--workers", str(MAX_WORKERS + 1)], capsys, f"1 to {MAX_WORKERS}")
    _refused([*argv, "--workers", "1024" if MAX_WORKERS < 1024 else "0"], capsys)


@pytest.mark.parametrize("target", ["nowhere", "itself"])
@pytest.mark.parametrize("command", ["expert", "demos", "fit", "simulate"])
def test_a_dangling_symlink_output_needs_force(command, target, inputs, tmp_path, capsys):
    """A symbolic link to nothing (or to itself) as -o counts as an existing output:
    refused without --force, and the link is still there."""
    link = tmp_path / "link.out"
    link.symlink_to(tmp_path / "nowhere" if target == "nowhere" else link)
    _refused(_commands(inputs, str(link))[command], capsys)
    assert link.is_symlink() and not (tmp_path / "nowhere").exists()


# ---- processes: kill -9, early Ctrl-C, stale temporaries -------------------------------

def _children(pid: int) -> list[int]:
    """Pids of the live processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return state[state.rindex(")") + 2] != "Z"


def _wait_for(condition: Callable[[], bool], what: str) -> None:
    end = time.monotonic() + DEADLINE
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)  # polling a condition, not a fixed wait


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and prctl")
def test_kill_9_of_demos_takes_its_workers_along(tmp_path):
    """`kill -9` of `hgm demos --workers 2`: its worker processes die too, so the caller's
    pipes reach end-of-file; the next run of the same output removes the dead run's
    temporary files."""
    out = tmp_path / "d.nc"
    proc = subprocess.Popen([sys.executable, "-m", "hgm", "demos", "--missions", "40",
                             "--targets", "40", "--uavs", "3", "--workers", "2",
                             "--chunk-size", "1", "--quiet", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    workers: list[int] = []
    try:
        def spawned() -> bool:
            workers[:] = [c for c in _children(proc.pid)
                          if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
            return len(workers) >= 2
        _wait_for(spawned, "two pool workers")
        proc.kill()
        proc.wait()
        _wait_for(lambda: not any(_alive(w) for w in workers), "the workers to die")
        stdout, stderr = proc.communicate(timeout=DEADLINE)  # EOF: nobody holds the pipes
    finally:
        proc.kill()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    # a temporary of the dead run, and one of a live writer (this test) that must stay
    dead = tmp_path / f".d.nc.{proc.pid}.hgmdead0001.nc.tmp"
    live = tmp_path / f".d.nc.{os.getpid()}.hgmlive0001.nc.tmp"
    dead.write_bytes(b"x")
    live.write_bytes(b"x")
    code = main(["demos", *SMALL, "--force", "-o", str(out)])
    assert code == 0 and not dead.exists() and live.exists()
    assert load_demos(out).sizes["mission"] == 2


def test_ctrl_c_while_the_commands_load_exits_130(tmp_path):
    """A SIGINT delivered while the subcommand modules import (the first moments of a
    run) exits 130 with one line, no traceback (the child's SIGINT at its default, so
    that holds in a suite started in the background, which inherits it ignored)."""
    code = ("import importlib, os, signal, sys\nimport hgm.cli as cli\n"
            "real = importlib.import_module\n"
            "def hooked(name, *a, **k):\n"
            "    if name == 'hgm.cli.demos':\n"
            "        os.kill(os.getpid(), signal.SIGINT)\n"
            "    return real(name, *a, **k)\n"
            "importlib.import_module = hooked\n"
            "sys.exit(cli.main(['demos', '--missions', '1', '-o', sys.argv[1]]))\n")
    with sigint_disposition(signal.default_int_handler):
        proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "d.nc")],
                              capture_output=True, text=True, timeout=DEADLINE)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 130, (proc.returncode, err)
    assert len(err) == 1 and err[0].startswith("hgm: interrupted;"), err
    assert not (tmp_path / "d.nc").exists()


def test_stale_staging_directory_of_a_dead_run_is_cleaned(tmp_path):
    """A staging directory left by a killed directory-writing run is removed by the next
    run of the same output; a directory it had moved aside mid-swap is restored."""
    from hgm.fileio import new_output_dir

    dead_pid = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout.strip()
    stale = tmp_path / f".sim.{dead_pid}.hgmabc.new"
    stale.mkdir()
    (stale / "metrics.json").write_text("half")
    aside = tmp_path / f".other.{dead_pid}.hgmabc.old"
    aside.mkdir()
    (aside / "keep.txt").write_text("mine")
    with new_output_dir(tmp_path / "sim") as stage:
        (stage / "metrics.json").write_text("{}")
    with new_output_dir(tmp_path / "other", owned=["metrics.json"]) as stage:
        (stage / "metrics.json").write_text("{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "sim"]
    assert (tmp_path / "other" / "keep.txt").read_text() == "mine"


def test_an_interrupted_diagnose_force_leaves_the_directory_as_it_was(inputs, tmp_path, capsys,
                                                                       monkeypatch):
    """`hgm diagnose --force` stopped by Ctrl-C half-way through writing: exit 130 and the
    output directory holds exactly the old model's files (never a mix of two models)."""
    import hgm.diagnose
    import hgm.model_file

    out = tmp_path / "diag"
    out.mkdir()
    (out / "summary.json").write_text("old model")
    (out / "operator_route.png").write_text("old model")
    before = _snapshot(out)

    def half_way(model, out_dir, seed=0):  # noqa: ANN001, ANN202
        (Path(out_dir) / "summary.json").write_text("new model")
        raise KeyboardInterrupt

    monkeypatch.setattr(hgm.model_file, "load_model", lambda path: None)
    monkeypatch.setattr(hgm.diagnose, "diagnose", half_way)
    code, err = _run(["diagnose", str(inputs["model"]), "-o", str(out), "--force"], capsys)
    assert code == 130 and len(err) == 1 and err[0].startswith("hgm: interrupted;"), err
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".diag")) == []
