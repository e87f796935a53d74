"""Diagnostics of a fitted world model (``hgm diagnose``).

- Convergence: r_hat, bulk and tail ESS of every NUTS hyperparameter (table + CSV).
- Plots: traces and posteriors of the hyperparameters, heatmaps of the posterior-mean
  transition operators (PNG).
- Dictionaries: the most frequent mission, phrase, route and motion words of the
  demonstrations (paper 3.2), with their symbol names and frequencies.
- Held-out log predictive density: the model file keeps the counts of a held-out
  set of missions apart from the training counts. The hierarchical model is refitted
  on the training counts only and scores every held-out event by its posterior
  predictive ``E_s[(alpha_s beta_s + n_train) / (alpha_s + N_train)]``, against a
  uniform model (``1 / K``) and the counts-only plug-ins (``(n + 1) / (N + K)``
  Laplace and ``(n + 1/2) / (N + K/2)``), in nats per symbol and per word (a word
  starts at each START context).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.fit import LEVELS, FitConfig, alpha_draws, parent_groups, run_nuts


@dataclass(frozen=True)
class HeldOut:
    """Held-out log predictive of one level: totals (nats) and counts."""

    level: str
    n_events: int
    n_words: int
    model: float
    uniform: float
    laplace: float
    half: float

    def per_word(self, key: str) -> float:
        return float(getattr(self, key)) / max(self.n_words, 1)

    def per_event(self, key: str) -> float:
        return float(getattr(self, key)) / max(self.n_events, 1)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"level": self.level, "n_events": self.n_events,
                               "n_words": self.n_words}
        for k in ("model", "uniform", "laplace", "half"):
            out[f"{k}_per_word"] = self.per_word(k)
            out[f"{k}_per_event"] = self.per_event(k)
        out["gain_vs_laplace_per_word"] = self.per_word("model") - self.per_word("laplace")
        out["gain_vs_half_per_word"] = self.per_word("model") - self.per_word("half")
        out["gain_vs_uniform_per_word"] = self.per_word("model") - self.per_word("uniform")
        return out


def predictive(train: dict[str, np.ndarray], config: FitConfig, seed: int,
               groups: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Posterior predictive rows (C, K) of the hierarchical model fitted on ``train``."""
    hyper = run_nuts(train, config, seed, groups)
    out = {}
    for lvl, n in train.items():
        alpha = alpha_draws(hyper, lvl)
        base = hyper.base[lvl]
        idx = np.linspace(0, alpha.shape[0] - 1, min(200, alpha.shape[0])).round().astype(int)
        p = np.zeros(n.shape)
        for s in idx:
            row = alpha[s] * base + n
            p += row / row.sum(-1, keepdims=True)
        out[lvl] = p / idx.size
    return out


def held_out(train: dict[str, np.ndarray], hold: dict[str, np.ndarray],
             start_ctx: dict[str, np.ndarray], config: FitConfig, seed: int,
             groups: dict[str, np.ndarray] | None = None) -> dict[str, HeldOut]:
    """Held-out scores of every level; ``start_ctx[level]`` (C,) bool marks word starts."""
    if all(h.sum() == 0 for h in hold.values()):
        raise InputError("the model file holds no held-out missions (fit with --holdout > 0)")
    pred = predictive(train, config, seed, groups)
    out = {}
    for lvl, n in train.items():
        h = hold[lvl]
        k = n.shape[1]
        tot = n.sum(-1, keepdims=True)
        lap = (n + 1.0) / (tot + k)
        half = (n + 0.5) / (tot + 0.5 * k)
        nz = h > 0
        out[lvl] = HeldOut(lvl, int(h.sum()), int(h[start_ctx[lvl]].sum()),
                           float((h[nz] * np.log(pred[lvl][nz])).sum()),
                           float(h.sum() * np.log(1.0 / k)),
                           float((h[nz] * np.log(lap[nz])).sum()),
                           float((h[nz] * np.log(half[nz])).sum()))
    return out


def start_contexts(wm: Any) -> dict[str, np.ndarray]:
    """(C,) bool per level: contexts whose previous symbol is START (a word begins)."""
    out = {}
    for lvl in LEVELS:
        L = wm.levels[lvl]
        if "prev" in L.context_names:
            grid = np.indices(L.context_shape).reshape(len(L.context_shape), -1)
            i = L.context_names.index("prev")
            out[lvl] = grid[i] == L.context_shape[i] - 1
        else:
            out[lvl] = np.ones(L.n_contexts, dtype=bool)
    return out


#: Most frequent words of each dictionary reported by :func:`diagnose`.
TOP_WORDS = 10


def top_words(idata: Any, wm: Any, n: int = TOP_WORDS) -> dict[str, Any]:
    """The ``n`` most frequent words of every dictionary: name -> {n_distinct, n_total,
    top: [{word, symbols, count, frequency}]}; ``symbols`` spells the word's symbol
    indices with the level's symbol names (phrases: mission words joined by ``+``)."""
    from hgm.model_file import read_dictionaries

    level_of = {"mission": "mission", "phrase": "mission", "route": "route", "motion": "motion"}
    out: dict[str, Any] = {}
    for name, d in read_dictionaries(idata).items():
        names = wm.levels[level_of.get(name, name)].symbols

        def spell(word: str, names: tuple[str, ...] = names) -> str:
            return " + ".join(" ".join(names[int(i)] for i in part.split(".") if i)
                              for part in word.split("+"))

        top = [{"word": str(w), "symbols": spell(str(w)), "count": int(c),
                "frequency": float(c) / max(d.n_total, 1)}
               for w, c in zip(d.words[:n], d.counts[:n], strict=True)]
        out[name] = {"n_distinct": int(d.n_distinct), "n_total": int(d.n_total), "top": top}
    return out


def output_names() -> list[str]:
    """The files :func:`diagnose` writes into its output directory."""
    from hgm.fit import LEVELS

    return ["diagnostics.csv", "summary.json", "trace.png", "posterior.png",
            *(f"operator_{lvl}.png" for lvl in LEVELS), "site_wind.png", "site_legs.png"]


def site_section(level: Any, out: Path, truth_path: str | Path | None = None,
                 held_out_logs: Any = None) -> dict[str, Any]:
    """Write ``site_wind.png`` of the site level (the truth of ``truth_path`` beside it,
    for display only) and, given held-out flight logs, ``site_legs.png`` (their leg
    durations against the predictive); return the ``site`` section of ``summary.json``."""
    from hgm.site_diagnose import leg_time_check, save_leg_check, save_wind_map, site_summary

    truth = None
    if truth_path is not None:
        from hgm.sim.site import load_site

        truth = load_site(truth_path)
    save_wind_map(level, out / "site_wind.png", truth)
    check = None
    if held_out_logs:
        check = leg_time_check(level, held_out_logs)
        save_leg_check(check, out / "site_legs.png")
    return site_summary(level, check)


def diagnose(model_path: str | Path, out_dir: str | Path, seed: int = 0,
             heldout_config: FitConfig | None = None,
             site_truth: str | Path | None = None, held_out_logs: Any = None) -> dict[str, Any]:
    """Write the diagnostics of ``model_path`` into the directory ``out_dir``; return a
    summary. A model with a site level also gets ``site_wind.png`` and a ``site``
    section (:func:`site_section`; ``site_truth`` a site file drawn beside the map,
    ``held_out_logs`` flight logs not in the fit for the leg-time check)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgm import arviz_io
    from hgm.fileio import atomic_path, write_json_atomic, write_text_atomic
    from hgm.model_file import model_from_idata, read_idata

    out = Path(out_dir)
    idata = read_idata(model_path)
    wm = model_from_idata(idata, source=f"model file {model_path}")
    hyper = list(idata.posterior.data_vars)
    table = arviz_io.diagnostics(idata, hyper)
    write_text_atomic(out / "diagnostics.csv", table.to_csv())
    with atomic_path(out / "trace.png", suffix=".png") as tmp:
        arviz_io.save_trace_plot(idata, hyper, tmp)
    with atomic_path(out / "posterior.png", suffix=".png") as tmp:
        arviz_io.save_posterior_plot(idata, hyper, tmp)
    for lvl in LEVELS:
        L = wm.levels[lvl]
        used = L.counts.sum(-1) > 0
        fig, ax = plt.subplots(1, 2, figsize=(10, 5), gridspec_kw={"width_ratios": [4, 1]})
        im = ax[0].imshow(L.mean[used], aspect="auto", cmap="viridis", interpolation="nearest")
        ax[0].set_title(f"T -> {lvl}: posterior mean of the {int(used.sum())} observed contexts")
        ax[0].set_xlabel("symbol")
        ax[0].set_ylabel("context (observed rows)")
        fig.colorbar(im, ax=ax[0])
        ax[1].barh(np.arange(L.n_symbols), L.counts.sum(0) / max(L.counts.sum(), 1))
        ax[1].invert_yaxis()
        ax[1].set_title("symbol frequency")
        fig.tight_layout()
        with atomic_path(out / f"operator_{lvl}.png", suffix=".png") as tmp:
            fig.savefig(tmp, dpi=80, format="png")
        plt.close(fig)
    obs = idata.observed_data
    train = {lvl: np.asarray(obs[f"counts_train_{lvl}"].values, float) for lvl in LEVELS}
    hold = {lvl: np.asarray(obs[f"counts_holdout_{lvl}"].values, float) for lvl in LEVELS}
    fit_cfg = heldout_config or FitConfig(**{**wm.metadata.get("fit_config", {}), "samples": 1})
    scores = held_out(train, hold, start_contexts(wm), fit_cfg, seed,
                      parent_groups(wm.symbolizer.context_shapes()))
    summary = {
        "r_hat_max": float(table["r_hat"].max()),
        "ess_bulk_min": float(table["ess_bulk"].min()),
        "ess_tail_min": float(table["ess_tail"].min()),
        "divergences": int(np.asarray(idata.sample_stats["diverging"]).sum())
        if "sample_stats" in idata.groups() else 0,
        "held_out": {k: v.to_json() for k, v in scores.items()},
        "dictionaries": top_words(idata, wm),
    }
    level = getattr(wm, "site", None)
    if level is not None:
        summary["site"] = site_section(level, out, site_truth, held_out_logs)
    elif site_truth is not None or held_out_logs:
        raise InputError(f"--site / --held-out-logs: model file {model_path} has no site level (fit it from "
                         f"demonstrations with flight logs)")
    write_json_atomic(out / "summary.json", summary)
    summary["table"] = table
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """Readable text of :func:`diagnose`'s summary (table, then held-out scores)."""
    cols = ["mean", "sd", "r_hat", "ess_bulk", "ess_tail"]
    lines = [summary["table"][cols].to_string(float_format=lambda x: f"{x:.3f}"), ""]
    lines.append(f"r_hat max {summary['r_hat_max']:.4f}, bulk ESS min "
                 f"{summary['ess_bulk_min']:.0f}, tail ESS min {summary['ess_tail_min']:.0f}, "
                 f"divergences {summary['divergences']}")
    lines.append("held-out log predictive (nats per word; higher is better):")
    for lvl, h in summary["held_out"].items():
        lines.append(f"  {lvl:8s} words {h['n_words']:6d}  model {h['model_per_word']:9.3f}  "
                     f"laplace {h['laplace_per_word']:9.3f}  add-1/2 {h['half_per_word']:9.3f}  "
                     f"uniform {h['uniform_per_word']:9.3f}  gain vs laplace "
                     f"{h['gain_vs_laplace_per_word']:+.3f}")
    lines.append("most frequent words (share of all words; symbol names):")
    for name, d in summary["dictionaries"].items():
        words = "; ".join(f"{w['frequency']:.1%} {w['symbols']}" for w in d["top"][:3])
        lines.append(f"  {name:8s} {d['n_distinct']:6d} distinct of {d['n_total']:7d}: {words}")
    if "site" in summary:
        lines.append(format_site(summary["site"]))
    return "\n".join(lines)


def format_site(site: dict[str, Any]) -> str:
    """One line of the site section: the map's ranges and the latent field's convergence."""
    text = (f"site level ({site['kind']}, {site['cells'][0]} x {site['cells'][1]} cells): mean "
            f"wind {site['mean_speed_min']:.1f}-{site['mean_speed_max']:.1f} m/s, sd up to "
            f"{site['sd_max']:.2f} m/s")
    c = site["convergence"]
    if c is not None:
        text += (f"; r_hat max {c['r_hat_max']:.4f}, bulk ESS min {c['ess_bulk_min']:.0f}, "
                 f"divergences {c['divergences']}")
    ov = site.get("overhead")
    if ov is not None:
        text += (f"\n  per-leg overhead ({ov['legs']} legs, {ov['flights']} flights): scale "
                 f"{ov['scale']:+.3f}, constant {ov['constant']:+.2f} s, turn {ov['turn']:+.2f} s/rad, "
                 f"wind {ov['wind']:+.2f} s, noise sd {ov['noise_sd']:.2f} s")
    if "leg_check" in site:
        lc = site["leg_check"]
        text += (f"\n  held-out legs: {lc['n_legs']}, {lc['coverage_90']:.0%} inside the 90 % "
                 f"interval, median |error| {lc['median_abs_rel_error']:.1%}")
    return text


def summary_json(summary: dict[str, Any]) -> str:
    return json.dumps({k: v for k, v in summary.items() if k != "table"}, indent=1)
