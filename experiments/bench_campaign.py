"""Campaigns from the prior in a breezy site: does epistemic value (lambda) pay off?

    python experiments/bench_campaign.py [--missions 30] [--targets 25] [--uavs 4]
        [--lams -1 0 1] [--last 10] [--seed 0] [--site-seed 0] [--warmup 150]
        [--samples 150] [--candidates 8] [--work DIR] [--quick]

Through the command line a user has: ``hgm site make --kind breezy --seed SITE_SEED``, then
for each lambda ``hgm campaign SITE --missions M --lam L --seed S`` (no model: from the
prior; the same missions, days and gusts for every lambda: paired), and the same with
``--no-refit`` (the prior-only arm: the site level never refitted). Printed: per mission
the oracle's flown completion (the campaign's plan search, GA-RF refined into 12 plans,
on the day's true leg times) and each arm's ratio flown / oracle; per lambda and arm the
median ratio of the first and the last ``--last`` missions with its 95 % bootstrap
interval (target of issue 13: last <= 1.03) and the share of flown completions inside
the model's 90 % predicted interval; the learning (paired median of flown(refitted) /
flown(prior-only) per mission); the paired comparison of the lambdas (median of the
per-mission ratio of their flown completions, 95 % bootstrap interval, over all missions
and the last ones); a plot of the ratio over missions. ``--work DIR`` keeps the site and
the campaigns there: a rerun resumes them. A failing hgm command stops it with one line
on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from _results import Recorder, add_args, finish

from hgm.cli import main as hgm
from hgm.fileio import atomic_path
from hgm.inference.bench.bench import bootstrap_median
from hgm.inference.bench.site_report import paired_ratio


class Stop(Exception):
    """An hgm command failed: the experiment stops with its one line, exit 2."""


def call(argv: list[str]) -> None:
    """One hgm command; a non-zero exit (argparse's usage errors included) stops the
    experiment (:class:`Stop`)."""
    try:
        code = hgm(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    if code != 0:
        raise Stop(f"hgm {' '.join(argv)} exited {code}")


Runs = dict[float, tuple[list[dict[str, Any]], list[dict[str, Any]]]]


def campaigns(args: argparse.Namespace, work: Path) -> Runs:
    """The site and per lambda two campaigns (resumed when ``work`` holds them): refitted
    after every mission, and the prior-only arm (``--no-refit``: the same missions, days
    and gusts planned on the prior site level); their records."""
    site = work / "breezy.nc"
    if not site.exists():
        call(["site", "make", "--kind", "breezy", "--seed", str(args.site_seed), "-o", str(site)])
    out: Runs = {}
    for lam in args.lams:
        arms = []
        for tag, extra in (("", []), ("_prior", ["--no-refit"])):
            d = work / f"campaign_lam{lam:+g}{tag}"
            call(["campaign", str(site), "--missions", str(args.missions), "--targets", str(args.targets),
                  "--uavs", str(args.uavs), "--lam", str(lam), "--seed", str(args.seed), "--warmup",
                  str(args.warmup), "--samples", str(args.samples), "--candidates", str(args.candidates),
                  *extra, "--quiet", "-o", str(d)])
            arms.append(json.loads((d / "campaign.json").read_text())["missions"])
        out[lam] = (arms[0], arms[1])
    return out


def _fmt(ci: Any) -> str:
    return f"{ci[0]:.3f} [{ci[1]:.3f}, {ci[2]:.3f}]"


def _ratios(recs: list[dict[str, Any]]) -> np.ndarray:
    return np.array([np.nan if r["ratio"] is None else r["ratio"] for r in recs], float)


def report(runs: Runs, last: int, seed: int) -> None:
    """Print the per-mission table, the first and last missions' medians, the learning
    (refitted / prior-only, paired) and the paired comparison of the lambdas."""
    lams = list(runs)
    n = len(runs[lams[0]][0])
    print("| mission | oracle (s) | " + " | ".join(f"ratio lambda {lam:+g} | prior-only {lam:+g}"
                                                   for lam in lams) + " |")
    print("|---|---|" + "---|---|" * len(lams))
    for i in range(n):
        o = runs[lams[0]][0][i]["oracle_completion"]
        cells = [f"{r[i]['ratio']:.3f}" if r[i]["ratio"] is not None else
                 "not landed" if r[i]["flown_completion"] is None else "-"
                 for arms in runs.values() for r in arms]
        print(f"| {i} | {'not landed' if o is None else f'{o:.1f}'} | " + " | ".join(cells) + " |")
    k = min(last, n)
    print(f"\nMedian ratio flown / oracle (95 % bootstrap interval); target: last {k} <= 1.03\n")
    print(f"| lambda | arm | first {k} | last {k} | flown inside the 90 % predicted interval | "
          f"median abs. prediction error |")
    print("|---|---|---|---|---|---|")
    for lam, arms in runs.items():
        for name, recs in zip(("refitted", "prior-only"), arms, strict=True):
            ratios = _ratios(recs)
            inside = [r["predicted_completion_p05"] <= r["flown_completion"] <= r["predicted_completion_p95"]
                      for r in recs if r["flown_completion"] is not None]
            err = [abs(r["predicted_completion"] - r["flown_completion"]) / r["flown_completion"]
                   for r in recs[1:] if r["flown_completion"] is not None]
            print(f"| {lam:+g} | {name} | {_fmt(bootstrap_median(ratios[:k], seed))} | "
                  f"{_fmt(bootstrap_median(ratios[-k:], seed))} | {np.mean(inside):.0%} | "
                  f"{np.median(err):.1%} (missions 1-) |")
    print("\nLearning: median of flown(refitted) / flown(prior-only) per mission, the same "
          "missions, days and gusts (95 % interval, share of missions below 1; mission 0 is "
          "planned alike in both)\n")
    print(f"| lambda | missions 1-{n - 1} | last {k} |")
    print("|---|---|---|")
    for lam, (fit, prior) in runs.items():
        fa = [r["flown_completion"] for r in fit[1:]]
        fb = [r["flown_completion"] for r in prior[1:]]
        p_all, p_last = paired_ratio(fa, fb, seed), paired_ratio(fa[-k:], fb[-k:], seed)
        print(f"| {lam:+g} | {_fmt(p_all['ratio'])}, {p_all['below_1']:.0%} below 1 | "
              f"{_fmt(p_last['ratio'])}, {p_last['below_1']:.0%} below 1 |")
    print("\nPaired (refitted arms): median of flown(lambda a) / flown(lambda b) per mission "
          "(95 % interval, share of missions below 1)\n")
    print(f"| a / b | all {n} missions | last {k} |")
    print("|---|---|---|")
    for i, a in enumerate(lams):
        for b in lams[i + 1:]:
            fa = [r["flown_completion"] for r in runs[a][0]]
            fb = [r["flown_completion"] for r in runs[b][0]]
            p_all, p_last = paired_ratio(fa, fb, seed), paired_ratio(fa[-k:], fb[-k:], seed)
            print(f"| {a:+g} / {b:+g} | {_fmt(p_all['ratio'])}, {p_all['below_1']:.0%} below 1 | "
                  f"{_fmt(p_last['ratio'])}, {p_last['below_1']:.0%} below 1 |")


def plot(runs: Runs, path: Path) -> None:
    """The ratio flown / oracle over the missions, one line per lambda and arm (prior-only
    dashed)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c, (lam, (fit, prior)) in enumerate(runs.items()):
        ax.plot([r["mission"] for r in fit], _ratios(fit), color=f"C{c}", marker="o", ms=3,
                label=f"lambda {lam:+g}")
        ax.plot([r["mission"] for r in prior], _ratios(prior), color=f"C{c}", ls="--", lw=0.8,
                label=f"lambda {lam:+g} prior-only")
    ax.axhline(1.03, color="grey", ls="--", lw=0.8, label="target 1.03")
    ax.axhline(1.0, color="black", lw=0.6)
    ax.set_xlabel("mission of the campaign")
    ax.set_ylabel("flown / oracle completion")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def measure(args: argparse.Namespace, work: Path, png: Path) -> None:
    """Print the setting, run (or resume) the campaigns, print the report, draw the plot."""
    print(f"breezy site (seed {args.site_seed}); {args.missions} missions of N = {args.targets}, "
          f"Q = {args.uavs}, campaign seed {args.seed}, from the prior (no model: GA-RF on the "
          f"site level's predicted times, {args.candidates} seed(s), refined into 12 distinct "
          f"plans, expected free energy choosing); refits NUTS 1 chain "
          f"{args.warmup}/{args.samples}; lambdas {args.lams}; oracle: the same search "
          f"(GA-RF, 12 plans x 4 rounds) on the day's true leg times, the best on them kept; "
          f"prior-only: the same missions planned on the prior site level, never refitted\n")
    runs = campaigns(args, work)
    report(runs, args.last, args.seed)
    plot(runs, png)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=30)
    p.add_argument("--targets", type=int, default=25)
    p.add_argument("--uavs", type=int, default=4)
    p.add_argument("--lams", type=float, nargs="+", default=[-1.0, 0.0, 1.0])
    p.add_argument("--last", type=int, default=10, help="missions at the end the target is measured on")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--site-seed", type=int, default=0)
    p.add_argument("--warmup", type=int, default=150)
    p.add_argument("--samples", type=int, default=150)
    p.add_argument("--candidates", type=int, default=1)
    p.add_argument("--work", default=None, help="keep (and resume) the site and campaigns here")
    p.add_argument("--quick", action="store_true", help="a tiny run (smoke test)")
    add_args(p)
    args = p.parse_args(argv)
    if args.quick:
        args.missions, args.targets, args.uavs, args.last = 2, 8, 2, 1
        args.warmup, args.samples = 20, 20
    with tempfile.TemporaryDirectory() as scratch:
        work = Path(args.work or scratch)
        work.mkdir(parents=True, exist_ok=True)
        png = work / "bench_campaign.png"
        try:
            with Recorder() as rec:  # its text is complete once the block is left
                measure(args, work, png)
        except Stop as e:
            print(e, file=sys.stderr)
            return 2
        out = finish(args, __file__, "Campaigns from the prior: flown / oracle over missions, per lambda",
                     rec.text + "\n![ratio over missions](bench_campaign.png)\n", argv)
        if out is not None:
            with atomic_path(out.parent / "bench_campaign.png", suffix=".png") as t:
                shutil.copyfile(png, t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
