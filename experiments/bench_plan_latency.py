"""One-shot latency of ``hgm plan``: a fresh process per run, warm caches, against
``hgm --help`` and ``python -c pass`` timed in the same run.

Each timed command is a new process, as a user's: ``hgm plan MISSION --model MODEL -o
plan.json`` on random missions (``--targets``, ``--uavs``, seeds 101, 102, ...), with the
numba cache and the JAX compilation cache already filled by one untimed run per mission
(the warm case of issue 12: at most 1 s). The baselines run interleaved with it, so a
busy machine slows all of them alike: the ratios are the figures to compare between
commits; the CPU seconds (user + system of the child) move less with the load than the
wall seconds. A fourth command splits the reading of the model from the rest
(``load_model`` alone, in a fresh process).

    python experiments/bench_plan_latency.py --model model.nc [--missions 3] [--repeats 5]
    python experiments/bench_plan_latency.py --model model.nc --quick
"""

from __future__ import annotations

import argparse
import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import parse, record
from quickstart_timing import hgm_executable


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="world model file (hgm fit)")
    p.add_argument("--missions", type=int, default=3, help="missions planned (default 3)")
    p.add_argument("--targets", type=int, default=50, help="targets per mission (default 50)")
    p.add_argument("--uavs", type=int, default=5, help="UAVs per mission (default 5)")
    p.add_argument("--repeats", type=int, default=5,
                   help="fresh processes per command and mission; the median is reported (default 5)")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 mission of 10 targets and 3 UAVs, 1 repeat")
    return record(parse(p, argv), argv, __file__, "One-shot hgm plan latency (fresh process, warm caches)",
                  run, fence=False)


def timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one run of ``cmd``; a failure stops the script."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
        raise SystemExit(f"bench_plan_latency: {shlex.join(cmd)} exited {proc.returncode}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def commands(args: argparse.Namespace, work: Path, missions: list[Path]) -> dict[str, list[list[str]]]:
    """label -> the command of each mission (the baselines repeat one command)."""
    hgm = hgm_executable()
    load = f"from hgm import load_model; load_model({str(Path(args.model).resolve())!r})"
    plans = [[*hgm, "plan", str(m), "--model", args.model, "-o", str(work / f"plan-{i}.json"), "--force"]
             for i, m in enumerate(missions)]
    return {"python -c pass": [[sys.executable, "-c", "pass"]] * len(missions),
            "hgm --help": [[*hgm, "--help"]] * len(missions),
            "load_model alone": [[sys.executable, "-c", load]] * len(missions),
            "hgm plan": plans}


def run(args: argparse.Namespace) -> None:
    """Warm the caches, time every command ``--repeats`` times per mission, print the table."""
    if args.quick:
        args.missions, args.targets, args.uavs, args.repeats = 1, 10, 3, 1
    from hgm.sim.mission import random_mission, save_mission

    env = dict(os.environ, MPLBACKEND="Agg")
    env.setdefault("JAX_PLATFORMS", "cpu")
    with tempfile.TemporaryDirectory(prefix="hgm-latency-") as tmp:
        work = Path(tmp)
        missions = []
        for i in range(args.missions):
            missions.append(work / f"mission-{i}.json")
            save_mission(random_mission(101 + i, args.targets, args.uavs), missions[-1])
        cmds = commands(args, work, missions)
        for cmd in cmds["hgm plan"]:
            timed(cmd, env)  # warm-up: fills the numba and JAX caches, untimed
        samples: dict[str, list[tuple[float, float]]] = {k: [] for k in cmds}
        for _ in range(args.repeats):
            for i in range(args.missions):
                for label, per_mission in cmds.items():  # interleaved: same load for all
                    samples[label].append(timed(per_mission[i], env))
    report(args, samples)


def describe(path: str) -> str:
    """One line on the model file: size, demonstrations, operator samples, zlib on them."""
    import json

    import h5py

    from hgm.model_file import read_groups

    g = read_groups(path)
    info = json.loads(g.constant_data.attrs.get("info", "{}"))
    with h5py.File(path, "r") as f:
        zlib = f["posterior_operators/theta_route"].compression is not None
    return (f"model `{Path(path).name}` ({Path(path).stat().st_size / 2**20:.1f} MiB, "
            f"{info.get('n_missions', '?')} demonstrations, "
            f"{g.posterior_operators['theta_route'].shape[0]} operator samples stored "
            f"{'with' if zlib else 'without'} zlib)")


def report(args: argparse.Namespace, samples: dict[str, list[tuple[float, float]]]) -> None:
    """The markdown table of medians and ratios."""
    med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
           for k, v in samples.items()}
    base_w, base_c = med["hgm --help"]
    seeds = ", ".join(str(101 + i) for i in range(args.missions))
    print(f"`hgm plan` one-shot on random missions of N = {args.targets} targets, Q = {args.uavs} UAVs "
          f"(seeds {seeds}), {describe(args.model)}; medians of {args.repeats} fresh "
          f"processes per mission, after one untimed warm-up run per mission.\n")
    print("| command | wall s | CPU s | wall / `hgm --help` | wall / `python -c pass` |")
    print("|---|---|---|---|---|")
    pw, _ = med["python -c pass"]
    for label, (w, c) in med.items():
        print(f"| `{label}` | {w:.3f} | {c:.3f} | {w / base_w:.2f} | {w / pw:.1f} |")
    w, c = med["hgm plan"]
    print(f"\nTarget (issue 12): at most 1 s warm. Measured here: {w:.2f} s wall, {c:.2f} s CPU "
          f"(on a busy machine the wall time exceeds the CPU time by the waiting for a core).")


if __name__ == "__main__":
    sys.exit(main())
