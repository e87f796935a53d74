"""Planning in a site from scratch: site, demonstrations with flight logs, fits, `hgm bench --site`.

    python experiments/bench_site_planning.py [--kinds breezy valley] [--curve 10 30 100]
        [--missions 20] [--sizes 50 40] [--targets 50] [--uavs 5] [--ortools-seconds 10]
        [--workers 1] [--seed 0] [--fit-args "--site-chains 2 ..."] [--work DIR] [--quick]

For each site kind, in a temporary directory, through the command line a user has:
``hgm site make --kind KIND --seed S``; ``hgm demos --site`` with ``max(--curve)``
demonstrations (GA-RF blind, flight logs); for each count n of ``--curve`` the first n
demonstrations (the first n missions of a run are those of an n-mission run with the same
seed: every mission draws from ``SeedSequence([seed, m])``) fitted by ``hgm fit`` (world
model and site level); then ``hgm bench --site`` with the largest model, ``--models`` the
others (the learning curve), ``--missions`` held-out missions per size of ``--sizes``.
Printed per kind and N: median flown completion per method and the paired ratios (aif /
GA-RF blind, / oracle, / OR-Tools, prior-only / aif) with 95 % bootstrap intervals, and the
learning curve of aif / oracle. Targets of issue 11: aif <= 0.92 x blind, <= 1.02 x oracle,
<= 1.00 x OR-Tools; prior-only >= 1.05 x aif.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from _results import Recorder, add_args, finish

from hgm.cli import main as hgm
from hgm.fileio import atomic_path, write_json_atomic
from hgm.sim.demos import load_demos
from hgm.sim.demos.schema import write_dataset

#: hgm fit options of a --quick run (a tiny NUTS budget; the world model and the site level).
QUICK_FIT = ["--samples", "8", "--chains", "1", "--warmup", "60", "--draws", "60",
             "--site-cells", "6", "--site-chains", "1", "--site-warmup", "60", "--site-samples", "60"]


def call(argv: list[str]) -> None:
    """One hgm command; a non-zero exit stops the experiment."""
    code = hgm(argv)
    if code != 0:
        raise SystemExit(f"hgm {' '.join(argv)} exited {code}")


def first_demos(src: Path, n: int, dst: Path) -> None:
    """The first ``n`` demonstrations of ``src`` as their own file (config says n missions)."""
    ds = load_demos(src)
    attrs = dict(ds.attrs)
    cfg = json.loads(attrs["config"])
    attrs["config"] = json.dumps({**cfg, "missions": n}, sort_keys=True)
    attrs.pop("attrs_sha256", None)
    write_dataset(ds.isel(mission=slice(0, n)), dst, attrs)


def run_kind(kind: str, args: argparse.Namespace, fit: list[str], work: Path) -> dict[str, Any]:
    """Site, demonstrations, one fit per curve count, the bench; its result (bench_site.json).
    Files already in ``work`` (``--work``: ``KIND.nc``, ``KIND_demos_N.nc``,
    ``KIND_model_N.nc``) are reused as they are; the others are made there."""
    site, demos = work / f"{kind}.nc", work / f"{kind}_demos_{max(args.curve)}.nc"
    if not site.exists():
        call(["site", "make", "--kind", kind, "--seed", str(args.seed), "-o", str(site)])
    if not demos.exists():
        call(["demos", "--missions", str(max(args.curve)), "--targets", str(args.targets),
              "--uavs", str(args.uavs), "--site", str(site), "--seed", str(args.seed),
              "--workers", str(args.workers), "--quiet", "-o", str(demos)])
    models = []
    for n in args.curve:
        part = work / f"{kind}_demos_{n}.nc"
        if not part.exists():
            first_demos(demos, n, part)
        models.append(work / f"{kind}_model_{n}.nc")
        if not models[-1].exists():
            call(["fit", str(part), "-o", str(models[-1]), "--seed", str(args.seed), "--quiet", *fit])
    out = work / f"bench-{kind}"
    extra = ["--models", *map(str, models[:-1])] if len(models) > 1 else []
    call(["bench", "--site", str(site), "--model", str(models[-1]), "--demos", str(demos),
          "-o", str(out), "--missions", str(args.missions), "--sizes", *map(str, args.sizes),
          "--ortools-seconds", str(args.ortools_seconds), "--seed", str(args.seed), "--quiet",
          "--force", *extra])
    result = json.loads((out / "bench_site.json").read_text())
    result["png"] = out / "bench_site.png"
    return result


def check_work(work: Path, args: argparse.Namespace, fit: list[str]) -> None:
    """Refuse to reuse ``--work`` files made with other settings: ``work/manifest.json``
    holds what decides them (seed, demonstrations' N and Q, fit options); written on first
    use, compared on every later one (one line, exit 2, on a difference)."""
    made = {"seed": args.seed, "targets": args.targets, "uavs": args.uavs, "fit": fit}
    path = work / "manifest.json"
    if path.exists():
        old = json.loads(path.read_text())
        diff = sorted(k for k in made if old.get(k) != made[k])
        if diff:
            print(f"error: --work {work} holds files made with other {', '.join(diff)} "
                  f"({', '.join(f'{k}={old.get(k)!r}' for k in diff)}); use another directory",
                  file=sys.stderr)
            raise SystemExit(2)
    else:
        write_json_atomic(path, made)


def report(kind: str, result: dict[str, Any]) -> None:
    """Print a kind's medians, paired ratios and learning curve."""
    from hgm.inference.bench.site_report import markdown

    print(f"## {kind} site\n")
    print(markdown(result))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kinds", nargs="+", default=["breezy", "valley"], choices=["calm", "breezy", "valley"])
    p.add_argument("--curve", type=int, nargs="+", default=[10, 30, 100],
                   help="logged demonstrations of the fits (the largest is the bench's model)")
    p.add_argument("--missions", type=int, default=20, help="held-out missions per size")
    p.add_argument("--sizes", type=int, nargs="+", default=[50, 40], help="held-out N")
    p.add_argument("--targets", type=int, default=50, help="N of the demonstrations")
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--ortools-seconds", type=float, default=10.0)
    p.add_argument("--workers", type=int, default=1, help="processes of the demos runs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fit-args", default="", help="more hgm fit options, one string (NUTS budgets)")
    p.add_argument("--quick", action="store_true", help="a tiny run (smoke test)")
    p.add_argument("--work", default=None,
                   help="keep the sites, demonstrations and models in this directory and reuse "
                        "the ones already there (default: a temporary directory)")
    add_args(p)
    args = p.parse_args(argv)
    fit: list[str] = shlex.split(args.fit_args)
    if args.quick:
        args.kinds, args.curve, args.missions, args.sizes = args.kinds[:1], [3], 1, [8]
        args.targets, args.uavs, args.ortools_seconds = 8, 2, 1.0
        fit = QUICK_FIT + fit
    args.curve = sorted(set(args.curve))
    results = {}
    with Recorder() as rec, tempfile.TemporaryDirectory() as scratch:
        tmp = args.work or scratch
        Path(tmp).mkdir(parents=True, exist_ok=True)
        check_work(Path(tmp), args, fit)
        print(f"demonstrations N = {args.targets}, Q = {args.uavs}, counts {args.curve}; held-out "
              f"{args.missions} missions per N in {args.sizes}; OR-Tools {args.ortools_seconds:g} s; "
              f"flown completion times in s (every plan flown in the true site)\n")
        for kind in args.kinds:
            results[kind] = run_kind(kind, args, fit, Path(tmp))
            report(kind, results[kind])
        out = finish(args, __file__, "Planning in a site: hgm bench --site from scratch",
                     rec.text + "".join(f"\n![{k}](bench_site_planning_{k}.png)\n" for k in results),
                     argv)
        if out is not None:
            for kind, res in results.items():
                with atomic_path(out.parent / f"bench_site_planning_{kind}.png", suffix=".png") as t:
                    shutil.copyfile(res["png"], t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
