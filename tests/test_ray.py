"""``hgm demos --ray``: a run on a local Ray cluster writes the process pool's file.

The fixture starts a one-CPU Ray head as a user would (auth token first, then
``ray start --head``; docs/ray.md), in a temporary folder and on free ports, in its
own process group, and always stops it (that group only: ``ray stop`` would stop
every Ray of the machine, other users' included).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import pytest

#: Generous bound on each step (a loaded 2-core machine); exceeded, the test fails clearly.
WAIT = 300.0
MISSION = ["--missions", "3", "--targets", "8", "--uavs", "2", "--obstacles", "1", "--seed", "5"]


class Head(NamedTuple):
    address: str
    env: dict[str, str]
    log: Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ray(*args: str) -> list[str]:
    """The ``ray`` command of this interpreter (its workers then import this hgm)."""
    return [sys.executable, "-m", "ray.scripts.scripts", *args]


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _stop(p: subprocess.Popen) -> None:
    """SIGTERM the head's process group, SIGKILL what is left after 10 s, reap."""
    for sig, grace in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 10.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, sig)
        deadline = time.monotonic() + grace
        while _group_alive(p.pid) and time.monotonic() < deadline:
            p.poll()  # reap the leader so that it does not count as alive
            time.sleep(0.2)
    with contextlib.suppress(subprocess.TimeoutExpired):
        p.wait(timeout=10)


@pytest.fixture(scope="module")
def ray_head() -> Iterator[Head]:
    """A local Ray head (1 CPU, token auth, free ports, no usage stats) for the module."""
    if importlib.util.find_spec("ray") is None:
        pytest.skip("Ray is not installed here (pip install -e '.[ray]' failed or was not run)")
    # a short folder: Ray's unix sockets live under it (107-character limit)
    root = Path(tempfile.mkdtemp(prefix="hgmray", dir="/tmp"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_TOKEN_PATH=str(root / ".ray" / "auth_token"))
    # --generate writes ~/.ray/auth_token (HOME: the fixture's folder); it refuses a
    # RAY_AUTH_TOKEN_PATH that does not exist yet, so that one is set only afterwards
    gen_env = {k: v for k, v in env.items() if k != "RAY_AUTH_TOKEN_PATH"}
    gen = subprocess.run(_ray("get-auth-token", "--generate"), env={**gen_env, "HOME": str(root)},
                         stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=WAIT,
                         check=False)
    if gen.returncode != 0 or not (root / ".ray" / "auth_token").is_file():
        shutil.rmtree(root, ignore_errors=True)
        pytest.fail(f"ray get-auth-token --generate failed ({gen.returncode}): {gen.stderr[-2000:]}")
    port = _free_port()
    log = root / "head.log"
    with open(log, "w") as out:
        p = subprocess.Popen(
            _ray("start", "--head", "--block", "--num-cpus", "1", "--port", str(port),
                 "--node-ip-address", "127.0.0.1", "--temp-dir", str(root / "t"),
                 "--disable-usage-stats", "--include-dashboard", "false",
                 "--dashboard-port", str(_free_port()),
                 "--dashboard-agent-listen-port", str(_free_port()),
                 "--ray-client-server-port", str(_free_port()),
                 "--object-store-memory", str(100 * 2**20)),
            env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
            start_new_session=True)
    try:
        deadline = time.monotonic() + WAIT
        while "Ray runtime started" not in log.read_text(errors="replace"):
            if p.poll() is not None:
                pytest.fail(f"ray start exited with {p.returncode}: {log.read_text()[-3000:]}")
            if time.monotonic() > deadline:
                pytest.fail(f"Ray did not start within {WAIT:.0f} s: {log.read_text()[-3000:]}")
            time.sleep(0.2)
        yield Head(f"127.0.0.1:{port}", env, log)
    finally:
        _stop(p)
        shutil.rmtree(root, ignore_errors=True)


def _hgm(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    try:
        return subprocess.run([sys.executable, "-m", "hgm", *args], cwd=cwd, env=env,
                              stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=WAIT, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hgm {' '.join(args)} did not finish within {WAIT:.0f} s")


def test_ray_run_equals_the_process_pool_run(ray_head, tmp_path):
    """The same demos on the Ray head and with --workers 1 give equal files (every
    variable and attribute but the wall-clock expert_seconds)."""
    import xarray as xr

    from hgm.sim.demos import load_demos

    r = _hgm(["demos", *MISSION, "--quiet", "--ray", ray_head.address, "-o", "ray.nc"],
             tmp_path, ray_head.env)
    assert r.returncode == 0, r.stderr
    w = _hgm(["demos", *MISSION, "--quiet", "--workers", "1", "-o", "pool.nc"], tmp_path,
             ray_head.env)
    assert w.returncode == 0, w.stderr
    a, b = load_demos(tmp_path / "ray.nc"), load_demos(tmp_path / "pool.nc")
    assert a.sizes == b.sizes and a.n_targets.size == 3
    xr.testing.assert_identical(a.drop_vars("expert_seconds"), b.drop_vars("expert_seconds"))


def test_ray_run_in_a_site_equals_the_process_pool_run(ray_head, tmp_path):
    """In a gusty site with the day's wind, the Ray run and --workers 1 give equal files,
    flight logs included."""
    import xarray as xr

    from hgm.sim.demos import has_flight_logs, load_demos
    from hgm.sim.site import make_site, save_site

    save_site(make_site("gusty", 3), tmp_path / "site.nc")
    site = ["--site", "site.nc", "--daily"]
    r = _hgm(["demos", *MISSION, *site, "--quiet", "--ray", ray_head.address, "-o", "ray.nc"],
             tmp_path, ray_head.env)
    assert r.returncode == 0, r.stderr
    w = _hgm(["demos", *MISSION, *site, "--quiet", "--workers", "1", "-o", "pool.nc"],
             tmp_path, ray_head.env)
    assert w.returncode == 0, w.stderr
    a, b = load_demos(tmp_path / "ray.nc"), load_demos(tmp_path / "pool.nc")
    assert has_flight_logs(a)
    xr.testing.assert_identical(a.drop_vars("expert_seconds"), b.drop_vars("expert_seconds"))


def test_ray_without_the_token_is_a_one_line_error(ray_head, tmp_path):
    """A client without the cluster's token is refused: exit 2, one line naming the fix."""
    env = {k: v for k, v in ray_head.env.items() if k != "RAY_AUTH_TOKEN_PATH"}
    env["HOME"] = str(tmp_path)  # no ~/.ray/auth_token there
    r = _hgm(["demos", *MISSION, "--quiet", "--ray", ray_head.address, "-o", "x.nc"], tmp_path,
             env)
    lines = [x for x in r.stderr.splitlines() if x.startswith("hgm:")]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and "cannot connect to the Ray cluster" in lines[0], r.stderr
    assert "auth_token" in lines[0] and not (tmp_path / "x.nc").exists()
