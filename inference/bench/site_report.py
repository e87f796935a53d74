"""The site benchmark's summary, tables and plot (:mod:`hgm.inference.bench.site_bench`).

Paired ratio of two methods over the same missions: per mission ``a_i / b_i`` of the
flown completion times (missions where either did not complete are left out and
counted), its median, and the 95 % percentile-bootstrap interval of that median
(:func:`hgm.inference.bench.bench.bootstrap_median`, ``BOOTSTRAP`` resamples, seeded).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hgm.inference.bench.bench import bootstrap_median

#: Bootstrap resamples of every interval.
BOOTSTRAP = 2000


def paired_ratio(a: Sequence[float | None], b: Sequence[float | None], seed: int = 0,
                 n: int = BOOTSTRAP) -> dict[str, Any]:
    """``{"ratio": [median, lo, hi], "pairs": k, "dropped": m, "below_1": share}`` of the
    per-mission ratios ``a_i / b_i`` (pairs with a missing or non-positive value dropped)."""
    if len(a) != len(b):
        raise ValueError(f"paired ratio of {len(a)} and {len(b)} values")
    ok = [(x, y) for x, y in zip(a, b, strict=True) if x is not None and y is not None
          and np.isfinite(x) and np.isfinite(y) and y > 0]
    r = np.array([x / y for x, y in ok], dtype=float)
    med = bootstrap_median(r, seed=seed, n=n)
    return {"ratio": list(med), "pairs": len(ok), "dropped": len(a) - len(ok),
            "below_1": float(np.mean(r < 1.0)) if r.size else float("nan")}


def summarise(rows: list[dict[str, Any]], seed: int = 0) -> dict[str, Any]:
    """Per N: each method's median flown completion and plan seconds (95 % intervals),
    the model plans' median predicted completion, not-landed counts, and the paired
    ratios of :data:`hgm.inference.bench.site_bench.RATIOS` present in the rows."""
    from hgm.inference.bench.site_bench import METHODS, RATIOS

    out: dict[str, Any] = {}
    for n in dict.fromkeys(r["n"] for r in rows):
        rs = [r for r in rows if r["n"] == n]
        have = [m for m in METHODS if all(m in r["methods"] for r in rs)]
        tab: dict[str, Any] = {"missions": len(rs), "methods": {}, "ratios": {}}
        for m in have:
            vals = [r["methods"][m]["flown"] for r in rs]
            ent = {"flown": list(bootstrap_median(np.array([np.nan if v is None else v for v in vals]),
                                                  seed=seed, n=BOOTSTRAP)),
                   "not_landed": sum(v is None for v in vals),
                   "plan_seconds": list(bootstrap_median(
                       np.array([r["methods"][m]["plan_seconds"] for r in rs]), seed=seed))}
            if "predicted" in rs[0]["methods"][m]:
                ent["predicted"] = float(np.median([r["methods"][m]["predicted"][0] for r in rs]))
            tab["methods"][m] = ent
        for name, num, den in RATIOS:
            if num in have and den in have:
                tab["ratios"][name] = paired_ratio([r["methods"][num]["flown"] for r in rs],
                                                   [r["methods"][den]["flown"] for r in rs], seed)
        out[str(n)] = tab
    return out


def _cell(v: Sequence[float], fmt: str = ".1f") -> str:
    return f"{v[0]:{fmt}} [{v[1]:{fmt}}, {v[2]:{fmt}}]"


def markdown(result: dict[str, Any]) -> str:
    """The summary and the learning curve as markdown tables."""
    lines: list[str] = []
    for n, tab in result["summary"].items():
        lines += [f"### N = {n} ({tab['missions']} held-out missions)\n",
                  "| method | flown completion (s) | predicted (s) | not landed | plan (s) |",
                  "|---|---|---|---|---|"]
        for m, e in tab["methods"].items():
            pred = f"{e['predicted']:.1f}" if "predicted" in e else ""
            lines.append(f"| {m} | {_cell(e['flown'])} | {pred} | {e['not_landed']} | "
                         f"{_cell(e['plan_seconds'], '.2f')} |")
        lines += ["", "| paired ratio (flown) | median [95 %] | pairs | share < 1 |", "|---|---|---|---|"]
        for name, v in tab["ratios"].items():
            lines.append(f"| {name} | {_cell(v['ratio'], '.4f')} | {v['pairs']} | {v['below_1']:.0%} |")
        lines.append("")
    lines += ["### Learning curve: aif / ga-rf-oracle (flown)\n", "| model | demonstrations | "
              + " | ".join(f"N = {n}" for n in result["summary"]) + " |",
              "|---|---|" + "---|" * len(result["summary"])]
    for p in result["curve"]:
        cells = [_cell(p["ratio_vs_oracle"][n]["ratio"], ".4f") for n in result["summary"]]
        lines.append(f"| {p['model']} | {p['demos']} | " + " | ".join(cells) + " |")
    lines += ["", *(f"- {note}" for note in result.get("notes", []))]
    return "\n".join(lines).rstrip() + "\n"


def plot(result: dict[str, Any], path: str | Path) -> None:
    """Median flown completion per method and N (bars, 95 % intervals), and the learning
    curve of aif / oracle against the number of demonstrations."""
    from hgm.inference.figures import _plt, save_fig

    plt = _plt()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    sizes = list(result["summary"])
    methods = list(dict.fromkeys(m for n in sizes for m in result["summary"][n]["methods"]))
    width = 0.8 / max(1, len(sizes))
    for j, n in enumerate(sizes):
        tab = result["summary"][n]["methods"]
        med = np.array([tab[m]["flown"][0] if m in tab else np.nan for m in methods])
        lo = np.array([tab[m]["flown"][1] if m in tab else np.nan for m in methods])
        hi = np.array([tab[m]["flown"][2] if m in tab else np.nan for m in methods])
        x = np.arange(len(methods)) + (j - (len(sizes) - 1) / 2) * width
        ax0.bar(x, med, width, yerr=[med - lo, hi - med], capsize=2, label=f"N = {n}")
    ax0.set_xticks(np.arange(len(methods)), methods, rotation=30, ha="right", fontsize=8)
    ax0.set_ylabel("median flown completion (s)")
    ax0.legend(fontsize=8)
    pts = sorted((p for p in result["curve"] if p["demos"] is not None), key=lambda p: p["demos"])
    for n in sizes:
        ax1.plot([p["demos"] for p in pts], [p["ratio_vs_oracle"][n]["ratio"][0] for p in pts],
                 "o-", label=f"N = {n}")
    ax1.axhline(1.02, c="k", lw=0.8, ls=":")
    ax1.set_xlabel("logged demonstrations")
    ax1.set_ylabel("aif / ga-rf-oracle (median, flown)")
    ax1.legend(fontsize=8)
    fig.tight_layout()
    save_fig(fig, path)
