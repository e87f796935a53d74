"""One-shot latency of ``hgm plan``: a fresh process per run, warm caches, against
``hgm --help`` and ``python -c pass`` timed in the same run.

Each timed command is a new process, as a user's: ``hgm plan MISSION --model MODEL -o
plan.json`` on random missions (``--targets``, ``--uavs``, seeds 101, 102, ...), with the
numba cache and the JAX compilation cache already filled by one untimed run per mission
(the warm case of issue 12: at most 1 s), and Python's bytecode cache as an install has it
(``PYTHONDONTWRITEBYTECODE`` is dropped from the children's environment: with it set, every
run compiles the package's modules again, about 0.2 s here). The baselines run interleaved with it, so a
busy machine slows all of them alike: the ratios are the figures to compare between
commits; the CPU seconds (user + system of the child) move less with the load than the
wall seconds. A fourth command splits the reading of the model from the rest
(``load_model`` alone, in a fresh process). ``--against REV`` also times another commit's
``load_model`` and ``hgm plan`` (exported with ``git archive``), interleaved with this
checkout's, and checks that both write the same plans (every field but
``timing_seconds``, the one wall-clock field of a plan file; floats to 1e-9, see
:func:`same_plan`).

    python experiments/bench_plan_latency.py --model model.nc [--missions 3] [--repeats 5]
    python experiments/bench_plan_latency.py --model model.nc --against main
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
    p.add_argument("--against", default=None, metavar="REV",
                   help="also time load_model and hgm plan of the git commit REV, interleaved "
                        "(its own numba cache: the untimed warm-up compiles its kernels)")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 1 mission of 10 targets and 3 UAVs, 1 repeat")
    return record(parse(p, argv), argv, __file__, "One-shot hgm plan latency (fresh process, warm caches)",
                  run, fence=False)


def timed(run: tuple[list[str], str | None], env: dict[str, str], cwd: Path) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one run of ``run`` = (argv, PYTHONPATH or None) in
    ``cwd`` (not a checkout: ``python -c`` puts the working directory first on sys.path);
    a failure stops the script."""
    cmd, path = run
    if path is not None:
        env = dict(env, PYTHONPATH=path)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
        raise SystemExit(f"bench_plan_latency: {shlex.join(cmd)} exited {proc.returncode}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


#: One timed command per mission: (argv, PYTHONPATH or None for this checkout).
Runs = list[tuple[list[str], str | None]]


def commands(args: argparse.Namespace, work: Path, missions: list[Path],
             other: Path | None) -> dict[str, Runs]:
    """label -> the command of each mission (the baselines repeat one command); with
    ``other`` (a checkout of ``--against``) its ``load_model`` and ``hgm plan`` too."""
    hgm = hgm_executable()
    load = f"from hgm import load_model; load_model({args.model!r})"

    def plans(tag: str, path: str | None) -> Runs:
        return [([*hgm, "plan", str(m), "--model", args.model, "-o", str(work / f"plan-{tag}{i}.json"),
                  "--force"], path) for i, m in enumerate(missions)]

    n = len(missions)
    out: dict[str, Runs] = {"python -c pass": [([sys.executable, "-c", "pass"], None)] * n,
                            "hgm --help": [([*hgm, "--help"], None)] * n,
                            "load_model alone": [([sys.executable, "-c", load], None)] * n,
                            "hgm plan": plans("", None)}
    if other is not None:
        out[f"load_model alone @ {args.against}"] = [([sys.executable, "-c", load], str(other))] * n
        out[f"hgm plan @ {args.against}"] = plans("against-", str(other))
    return out


def checkout(rev: str, root: Path) -> Path:
    """Commit ``rev`` of this repository laid out as installed (``hgm/``, with ``sim/`` and
    ``inference/`` linked in as ``hgm.sim`` and ``hgm.inference``) under ``root``: the
    directory to put first on PYTHONPATH to run that commit's ``hgm``."""
    import io
    import tarfile

    from _results import ROOT

    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True)
    with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as t:
        t.extractall(root, filter="data")
    for sub in ("sim", "inference"):
        (root / "hgm" / sub).symlink_to(root / sub, target_is_directory=True)
    return root


def run(args: argparse.Namespace) -> None:
    """Warm the caches, time every command ``--repeats`` times per mission, print the table."""
    if args.quick:
        args.missions, args.targets, args.uavs, args.repeats = 1, 10, 3, 1
    args.model = str(Path(args.model).resolve())
    from hgm.sim.mission import random_mission, save_mission

    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's install keeps its .pyc files
    env.setdefault("JAX_PLATFORMS", "cpu")
    with tempfile.TemporaryDirectory(prefix="hgm-latency-") as tmp:
        work = Path(tmp)
        missions = []
        for i in range(args.missions):
            missions.append(work / f"mission-{i}.json")
            save_mission(random_mission(101 + i, args.targets, args.uavs), missions[-1])
        other = checkout(args.against, work / "against") if args.against else None
        cmds = commands(args, work, missions, other)
        for label, runs in cmds.items():
            if label.startswith("hgm plan"):
                for run_ in runs:  # warm-up: fills the numba and JAX caches, untimed
                    timed(run_, env, work)
        samples: dict[str, list[tuple[float, float]]] = {k: [] for k in cmds}
        for _ in range(args.repeats):
            for i in range(args.missions):
                for label, runs in cmds.items():  # interleaved: the same load for all
                    samples[label].append(timed(runs[i], env, work))
        same = [same_plan(work / f"plan-{i}.json", work / f"plan-against-{i}.json")
                for i in range(args.missions)] if other else []
    report(args, samples, same)


def same_plan(a: Path, b: Path) -> bool:
    """Whether two plan files hold the same plan: every field but ``timing_seconds`` (the
    one wall-clock field) equal, decisions (strings, integers, list lengths) exactly and
    floats to ``rtol = 1e-9`` (a change of the order of floating-point sums, e.g. another
    digamma, moves the last digits of the scores without changing any decision)."""
    import json
    import math

    def close(x: object, y: object) -> bool:
        if isinstance(x, float) or isinstance(y, float):
            return (isinstance(x, (int, float)) and isinstance(y, (int, float))
                    and math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12))
        if isinstance(x, dict) and isinstance(y, dict):
            return x.keys() == y.keys() and all(close(x[k], y[k]) for k in x)
        if isinstance(x, list) and isinstance(y, list):
            return len(x) == len(y) and all(close(u, v) for u, v in zip(x, y, strict=True))
        return type(x) is type(y) and x == y

    da, db = (json.loads(p.read_text()) for p in (a, b))
    da.pop("timing_seconds", None)
    db.pop("timing_seconds", None)
    return close(da, db)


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


def report(args: argparse.Namespace, samples: dict[str, list[tuple[float, float]]],
           same: list[bool]) -> None:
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
    if args.against:
        w0, c0 = med[f"hgm plan @ {args.against}"]
        print(f"\n`hgm plan` of this checkout against commit `{args.against}`, same runs interleaved: "
              f"{w / w0:.2f} x the wall time, {c / c0:.2f} x the CPU time; same plans as "
              f"its (timing_seconds aside, floats to 1e-9) on {sum(same)} of {len(same)} missions.")
    print(f"\nTarget (issue 12): at most 1 s warm. Measured here: {w:.2f} s wall, {c:.2f} s CPU "
          f"(on a busy machine the wall time exceeds the CPU time by the waiting for a core).")


if __name__ == "__main__":
    sys.exit(main())
