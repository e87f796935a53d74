"""Wall time of ``hgm quickstart`` on a fresh install: cold, then warm.

Runs the command twice in a fresh temporary directory, each time into a new output
directory. Cold: the numba and JAX compilation caches point at empty temporary
directories (``NUMBA_CACHE_DIR``, ``JAX_COMPILATION_CACHE_DIR``), as on a machine that
has never run hgm; warm: the second run, with the caches the first one filled. The
warm run is the baseline the cold one is reported against (same process, same
machine). ``--quick`` times ``hgm --help`` instead (a smoke run of this script: the
quickstart has no smaller size, and anything that compiles takes minutes cold).

    python experiments/quickstart_timing.py            # writes docs/results/quickstart.md
    python experiments/quickstart_timing.py --quick
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import parse, record

#: The command timed by ``--quick``: the CLI's start-up through the same install.
QUICK = ["--help"]


def hgm_executable() -> list[str]:
    """The ``hgm`` of this interpreter's environment (the console script), else ``python -m``."""
    script = Path(sys.executable).parent / "hgm"
    if script.exists():
        return [str(script)]
    found = shutil.which("hgm")
    return [found] if found else [sys.executable, "-m", "hgm.cli"]


def timed_run(cmd: list[str], cwd: Path, env: dict[str, str]) -> float:
    """Wall seconds of one run of ``cmd`` (a failure stops the script with its stderr)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
        raise SystemExit(f"quickstart_timing: {shlex.join(cmd)} exited {proc.returncode}")
    return wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="time hgm --help instead")
    return record(parse(p, argv), argv, __file__, "hgm quickstart on a fresh install: cold and warm",
                  run, fence=False, name="quickstart")


def run(args: argparse.Namespace) -> None:
    """Time the cold and the warm run and print them as a table."""
    with tempfile.TemporaryDirectory(prefix="hgm-quickstart-") as tmp:
        root = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(root / "numba-cache"),
                   JAX_COMPILATION_CACHE_DIR=str(root / "jax-cache"), MPLBACKEND="Agg")
        env.setdefault("JAX_PLATFORMS", "cpu")
        walls = {}
        shown = ""
        for label in ("cold", "warm"):
            out = root / f"quickstart-{label}"
            tail = QUICK if args.quick else ["quickstart", "-o", str(out), "--quiet"]
            cmd = [*hgm_executable(), *tail]
            shown = "hgm " + shlex.join(tail).replace(str(out), "<new directory>")
            walls[label] = timed_run(cmd, root, env)
    print(f"Timed command (run twice in a fresh temporary directory): `{shown}`\n")
    print("| run | caches | wall s | ratio to warm |")
    print("|---|---|---|---|")
    print(f"| cold | empty numba and JAX caches | {walls['cold']:.1f} | "
          f"{walls['cold'] / walls['warm']:.2f} |")
    print(f"| warm | filled by the cold run | {walls['warm']:.1f} | 1.00 |")
    print(f"\nThe cold run's extra {walls['cold'] - walls['warm']:.1f} s is what the empty caches "
          "cost (compiling the numba kernels and JAX programs), paid once per install.")


if __name__ == "__main__":
    sys.exit(main())
