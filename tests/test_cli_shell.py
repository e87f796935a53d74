"""The command-line shell: help, version, exit codes."""

from __future__ import annotations

import subprocess
import sys

from hgm.cli import COMMANDS, build_parser, main


def test_every_registered_command_has_help():
    """Each registered subcommand builds its parser and documents itself."""
    parser = build_parser()
    text = parser.format_help()
    for name in COMMANDS:
        assert name in text


def test_unknown_command_exits_2(capsys):
    """A misspelt command gives a one-line error and exit code 2."""
    try:
        main(["no-such-command"])
    except SystemExit as exc:
        assert exc.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hgm: error:")


def test_console_script_runs():
    """`python -m hgm --version` works from a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-m", "hgm", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("hgm ")


def _interrupt(cmd: list[str], cwd, after: float) -> tuple[int, str]:  # noqa: ANN001
    """Run ``python -m hgm cmd`` in its own process group, send SIGINT to the group
    ``after`` seconds in (as Ctrl-C does); (exit code, stderr)."""
    import os
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "hgm", *cmd], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(after)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    return p.returncode, err


def test_interrupt_exits_130_in_one_line_and_keeps_the_old_output(tmp_path):
    """Ctrl-C during a long GA-RF run: exit 130, one line on stderr, no traceback, the
    existing output byte-identical and no temporary file left beside it."""
    from hgm.sim.mission import random_mission, save_mission

    save_mission(random_mission(3, 30, 3), tmp_path / "m.json")
    old = tmp_path / "plan.json"
    old.write_text("previous plan\n")
    code, err = _interrupt(["expert", "m.json", "-o", "plan.json", "--force",
                            "--generations", "1000000"], tmp_path, after=6.0)
    lines = err.strip().splitlines()
    assert code == 130, err
    assert lines == ["hgm: interrupted; no output was written or changed"], err
    assert old.read_text() == "previous plan\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "plan.json"]


def test_interrupt_stops_demo_workers(tmp_path):
    """Ctrl-C while worker processes generate demonstrations: exit 130, one line, the
    run's folder kept for --resume, and no worker process left behind."""
    import os

    code, err = _interrupt(["demos", "--missions", "2000", "--targets", "10", "--uavs", "2",
                            "-o", "d.nc", "--workers", "2", "--chunk-size", "4"],
                           tmp_path, after=8.0)
    assert code == 130, err
    assert err.strip().splitlines() == [
        "hgm: interrupted; completed chunks are kept (run again with --resume)"], err
    assert (tmp_path / "d.nc.parts").is_dir() and not (tmp_path / "d.nc").exists()
    alive = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cwd = os.readlink(f"/proc/{pid}/cwd")
            except OSError:
                continue
            if cwd == str(tmp_path):
                alive.append(pid)
    assert not alive, f"processes left running in {tmp_path}: {alive}"
