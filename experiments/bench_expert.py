"""Benchmark of the GA-RF expert (issue 2, item 7).

Part 1: GA-RF against OR-Tools routing (min-max through a global span cost, guided
local search, ``--ortools-seconds`` per mission) on ``--missions`` seeded random
missions (``random_mission(seed, 50, 5)``: 1000 x 1000 m, depot at the centre).
Printed: per mission and as medians, the ratios GA-RF / OR-Tools of completion
time and of total distance, the same ratios for the simple baseline run in the
same process (sweep split + intra-route 2-opt/or-opt, best over all start angles),
GA-RF / baseline, and GA-RF's seconds per mission (wall clock and process CPU).
GA-RF runs with the default configuration and with the demonstration preset
``GARFConfig.demo_default()`` (both deterministic, no time limit) unless
``--garf-seconds`` sets a time limit.

Part 2: GA-RF's gap to the best known longest tour on every public min-max mTSP
mission in ``--mtsplib`` (``best.json``; d_min = 0 there), as a markdown table.

    python experiments/bench_expert.py                 # the full run (~3 min)
    python experiments/bench_expert.py --quick         # a smoke run (~20 s)
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

# experiments/ on the path also when a test loads this file by its path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse, record  # noqa: E402

from hgm.sim.baselines import ortools_mtsp  # noqa: E402
from hgm.sim.expert.construction import sweep_baseline  # noqa: E402
from hgm.sim.expert.garf import GARFConfig, solve  # noqa: E402
from hgm.sim.metrics import route_lengths  # noqa: E402
from hgm.sim.mission import Mission, load_mission, random_mission  # noqa: E402

# the packaged copy of ../shared/benchmarks/mtsplib (public min-max mTSP instances)
MTSPLIB = Path(__file__).resolve().parents[1] / "hgm" / "data" / "mtsplib"


def _timed(fn, *args, **kw):  # noqa: ANN001, ANN202
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kw)
    return out, time.perf_counter() - w, time.process_time() - c


def _lengths(mission: Mission, routes: list[list[int]]) -> tuple[float, float]:
    lengths = route_lengths(mission, routes)
    return float(lengths.max()), float(lengths.sum())


def part_random(args: argparse.Namespace, configs: dict[str, GARFConfig]) -> None:
    rows = []
    print(f"## GA-RF vs OR-Tools ({args.ortools_seconds:g} s GLS): {args.missions} missions, "
          f"N={args.targets}, Q={args.uavs}\n")
    head = "| seed | OR-Tools T (m) | baseline/OR T |"
    for name in configs:
        head += f" {name}/OR T | {name}/OR dist | {name} s (cpu) |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for seed in range(args.missions):
        m = random_mission(seed, args.targets, args.uavs)
        base, base_s, _ = _timed(sweep_baseline, m)
        ort, _, ort_cpu = _timed(ortools_mtsp.solve, m, args.ortools_seconds)
        o_ms, o_tot = _lengths(m, ort)
        b_ms, b_tot = _lengths(m, base)
        row = {"seed": seed, "or_ms": o_ms, "or_cpu": ort_cpu, "base_ms": b_ms / o_ms,
               "base_tot": b_tot / o_tot, "base_s": base_s}
        line = f"| {seed} | {o_ms:.1f} | {b_ms / o_ms:.4f} |"
        for name, cfg in configs.items():
            res, wall, cpu = _timed(solve, m, cfg, seed=0)
            g_ms, g_tot = _lengths(m, res.routes)
            row[name] = (g_ms / o_ms, g_tot / o_tot, wall, cpu, g_ms / b_ms, res.min_separation)
            line += f" {g_ms / o_ms:.4f} | {g_tot / o_tot:.4f} | {wall:.2f} ({cpu:.2f}) |"
        rows.append(row)
        print(line, flush=True)
    med = statistics.median
    print("\nmedians over missions:")
    print(f"- baseline (sweep split + 2-opt) / OR-Tools: completion time "
          f"{med(r['base_ms'] for r in rows):.4f}, total distance "
          f"{med(r['base_tot'] for r in rows):.4f}, {med(r['base_s'] for r in rows) * 1e3:.0f} ms")
    for name in configs:
        v = [r[name] for r in rows]
        print(f"- {name} / OR-Tools: completion time {med(x[0] for x in v):.4f} "
              f"(worst {max(x[0] for x in v):.4f}), total distance {med(x[1] for x in v):.4f}; "
              f"{name} / baseline completion time {med(x[4] for x in v):.4f}; "
              f"{med(x[2] for x in v):.2f} s wall, {med(x[3] for x in v):.2f} s CPU per mission; "
              f"min separation {min(x[5] for x in v):.1f} m")
    print(f"- OR-Tools CPU seconds per mission (wall limit {args.ortools_seconds:g} s): "
          f"{med(r['or_cpu'] for r in rows):.2f}")


def part_mtsplib(args: argparse.Namespace, config: GARFConfig, name: str) -> None:
    best = json.loads((args.mtsplib / "best.json").read_text())
    files = sorted(p for p in args.mtsplib.glob("*.json") if p.name != "best.json")
    if args.quick:
        files = [p for p in files if p.stem in ("eil51-m3", "berlin52-m5")]
    print(f"\n## GA-RF ({name}) on public min-max mTSP missions (gap of the longest "
          "straight-line tour to the best known)\n")
    print("| mission | N | Q | best known | GA-RF | gap | baseline gap | GA-RF s (cpu) |")
    print("|---|---|---|---|---|---|---|---|")
    gaps = []
    for p in files:
        m = load_mission(p)
        b = best[m.name]["best"]
        res, wall, cpu = _timed(solve, m, config, seed=0)
        ms, _ = _lengths(m, res.routes)
        bms, _ = _lengths(m, sweep_baseline(m))
        gaps.append(ms / b - 1)
        print(f"| {m.name} | {m.n_targets} | {m.uavs} | {b:.2f} | {ms:.2f} | "
              f"{100 * (ms / b - 1):+.2f} % | {100 * (bms / b - 1):+.2f} % | "
              f"{wall:.2f} ({cpu:.2f}) |", flush=True)
    print(f"\nmedian gap {100 * float(np.median(gaps)):+.2f} %, worst {100 * max(gaps):+.2f} %")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=10)
    p.add_argument("--targets", type=int, default=50)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--ortools-seconds", type=float, default=10.0)
    p.add_argument("--garf-seconds", type=float, default=None,
                   help="wall-clock limit for GA-RF (default: deterministic generation budget)")
    p.add_argument("--mtsplib", type=Path, default=MTSPLIB)
    p.add_argument("--quick", action="store_true", help="a small smoke run")
    args = parse(p, argv)
    if not ortools_mtsp.available():
        sys.stderr.write("bench_expert: ortools is not installed; "
                         "install it with pip install 'hgm[bench]'\n")
        return 2
    if args.quick:
        args.missions = min(args.missions, 2)
        args.ortools_seconds = min(args.ortools_seconds, 1.0)
    return record(args, argv, __file__, "GA-RF expert against OR-Tools and the public min-max mTSP set",
                  run, fence=False)


def run(args: argparse.Namespace) -> None:
    """Both parts of the benchmark (module docstring) after a warm-up; prints their tables."""
    if args.garf_seconds is not None:
        configs = {"GA-RF": GARFConfig(generations=10**6, time_limit=args.garf_seconds)}
    else:
        configs = {"GA-RF": GARFConfig(), "GA-RF demo": GARFConfig.demo_default()}
    if args.quick:
        configs = {k: GARFConfig(generations=5, time_limit=v.time_limit)
                   for k, v in configs.items()}
    warm = random_mission(0, 12, 3)  # compile the numba kernels before timing
    solve(warm, GARFConfig(generations=1))
    sweep_baseline(warm)
    part_random(args, configs)
    if args.mtsplib.is_dir():
        name, cfg = next(iter(configs.items()))
        part_mtsplib(args, cfg, name)
    else:
        print(f"\n(no public missions at {args.mtsplib}; part 2 skipped)")


if __name__ == "__main__":
    sys.exit(main())
