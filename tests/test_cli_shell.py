"""The command-line shell: help, version, exit codes."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hgm.cli import COMMANDS, build_parser, main
from hgm.worker_pool import sigint_disposition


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


#: Generous bound on every wait of the interrupt tests (a loaded 2-core machine); a
#: wait that exceeds it fails the test with the reason instead of hanging.
WAIT = 300.0


def _group(pgid: int) -> list[int]:
    """Live (non-zombie) processes of process group ``pgid``."""
    members = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()  # state, ppid, pgrp, ...
            if int(fields[2]) == pgid and fields[0] != "Z":
                members.append(int(entry))
    return members


def _wait_for(what: str, done: Callable[[], bool], p: subprocess.Popen) -> None:
    """Poll ``done`` until true; fail clearly if ``p`` exits first or after WAIT s."""
    deadline = time.monotonic() + WAIT
    while not done():
        if p.poll() is not None:
            pytest.fail(f"exited with {p.returncode} before {what}: {p.communicate()[1]}")
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} within {WAIT:.0f} s")
        time.sleep(0.05)


def _interrupt(cmd: list[str], cwd: Path, ready: Callable[[], bool] = lambda: True,
               ) -> tuple[int, str, list[int]]:
    """Run ``python -m hgm cmd`` in a new session, wait until it has touched its
    ``HGM_READY_FILE`` (command running, interrupt handler installed) and ``ready()``
    holds, send SIGINT to its process group (as Ctrl-C does); (exit code, stderr, pids
    of the group still alive a few seconds after the exit). The group is always killed
    and the pipes closed, whatever happens."""
    flag = cwd.parent / f"{cwd.name}.ready"
    env = {**os.environ, "HGM_READY_FILE": str(flag)}
    # SIGINT handled in the test process while a child starts (exec resets a handled signal
    # to its default): a suite started in the background by a shell without job control
    # (``cmd &`` in a script) inherits SIGINT ignored, which Python keeps, and a child would
    # then ignore the test's Ctrl-C as a background job should (such a run hung here until
    # the 300 s bound). Not ``preexec_fn``: it runs the fork hooks, and JAX's warns of a
    # fork (an error under the suite's filters).
    with sigint_disposition(signal.default_int_handler):
        p = subprocess.Popen([sys.executable, "-m", "hgm", *cmd], cwd=cwd,
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        _wait_for("readiness signal", lambda: flag.exists() and ready(), p)
        os.killpg(p.pid, signal.SIGINT)
        try:
            _, err = p.communicate(timeout=WAIT)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running {WAIT:.0f} s after SIGINT")
        deadline = time.monotonic() + 10.0  # let killed workers finish dying
        while _group(p.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        return p.returncode, err, _group(p.pid)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=WAIT)
        if p.stderr is not None:
            p.stderr.close()


def test_interrupt_exits_130_in_one_line_and_keeps_the_old_output(tmp_path):
    """Ctrl-C during a long GA-RF run: exit 130, one line on stderr, no traceback, the
    existing output byte-identical and no temporary file left beside it."""
    from hgm.sim.mission import random_mission, save_mission

    run = tmp_path / "run"
    run.mkdir()
    save_mission(random_mission(3, 30, 3), run / "m.json")
    old = run / "plan.json"
    old.write_text("previous plan\n")
    code, err, alive = _interrupt(["expert", "m.json", "-o", "plan.json", "--force",
                                   "--generations", "1000000"], run)
    lines = err.strip().splitlines()
    assert code == 130, err
    assert lines == ["hgm: interrupted; no output was written or changed"], err
    assert old.read_text() == "previous plan\n"
    assert sorted(p.name for p in run.iterdir()) == ["m.json", "plan.json"]
    assert not alive, f"processes left running: {alive}"


def test_interrupt_stops_demo_workers(tmp_path):
    """Ctrl-C while worker processes generate demonstrations (after the first chunk is
    written): exit 130, one line, the run's folder kept for --resume, and no worker
    process left behind."""
    run = tmp_path / "run"
    run.mkdir()
    parts = run / "d.nc.parts"
    code, err, alive = _interrupt(["demos", "--missions", "2000", "--targets", "10", "--uavs", "2",
                                   "-o", "d.nc", "--workers", "2", "--chunk-size", "4"], run,
                                  ready=lambda: any(parts.glob("chunk-*.nc")))
    assert code == 130, err
    assert err.strip().splitlines() == [
        "hgm: interrupted; completed chunks are kept (run again with --resume)"], err
    assert parts.is_dir() and not (run / "d.nc").exists()
    assert any(parts.glob("chunk-*.nc")), "the completed chunk is kept"
    assert not alive, f"processes left running: {alive}"


def _worker_sigint() -> str:
    return "ignored" if signal.getsignal(signal.SIGINT) == signal.SIG_IGN else "handled"


def test_demo_workers_ignore_sigint():
    """The pools' workers (demos, the site level's smoothing) ignore SIGINT from their
    start on: Ctrl-C reaches the
    whole process group, and a worker that took it while waiting for work printed
    "Process SpawnProcess-1:" above the parent's one line (seen once in CI) before the
    parent killed it."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from hgm.worker_pool import process_pool, workers_start_ignoring_sigint

    with process_pool(1) as pool:
        assert pool.submit(_worker_sigint).result(timeout=120) == "ignored"
    with process_pool(1) as pool, workers_start_ignoring_sigint():  # started ignoring it
        future = pool.submit(_worker_sigint)
    assert future.result(timeout=120) == "ignored"
    handled = sigint_disposition(signal.default_int_handler)  # as in a terminal
    with handled, ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        assert pool.submit(_worker_sigint).result(timeout=120) == "handled"  # the control
