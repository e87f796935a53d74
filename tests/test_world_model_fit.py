"""World-model fit: recovery of known operators, exact file round-trip, CLI bad input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from hgm.fit import FitConfig, fit_counts

TINY = FitConfig(samples=40, chains=1, warmup=120, draws=120, holdout=0.25)


@pytest.fixture(scope="module")
def synthetic():
    """One NUTS fit over three synthetic 'levels' drawn from known operators."""
    rng = np.random.default_rng(1)
    base = np.array([0.4, 0.25, 0.15, 0.12, 0.08])
    true = rng.dirichlet(8.0 * base, size=10)
    counts = {f"n{n}": np.stack([rng.multinomial(n, p) for p in true]).astype(float)
              for n in (30, 3000)}
    sparse_base = rng.dirichlet(np.ones(8) * 0.7)
    sparse_true = rng.dirichlet(20.0 * sparse_base, size=60)
    counts["sparse"] = np.stack([rng.multinomial(3, p) for p in sparse_true]).astype(float)
    fresh = np.stack([rng.multinomial(50, p) for p in sparse_true]).astype(float)
    hyper, samples, prior = fit_counts(counts, TINY, seed=0)
    return dict(true=true, counts=counts, hyper=hyper, samples=samples, prior=prior,
                fresh=fresh)


def test_fit_recovers_known_operators_and_error_shrinks_with_data(synthetic):
    """Rows drawn from known operators are recovered within 2/sqrt(n) (4 binomial sd) with
    n = 30 and n = 3000 events per row, the error shrinks, and the operator samples' mean
    matches the closed-form posterior mean (<= 0.02)."""
    err = {}
    for name in ("n30", "n3000"):
        n = synthetic["counts"][name]
        a = synthetic["prior"][name] + n
        mean = a / a.sum(-1, keepdims=True)
        err[name] = float(np.abs(mean - synthetic["true"]).max())
        assert float(np.abs(synthetic["samples"][name].mean(0) - mean).max()) <= 0.02
    assert err["n30"] <= 2 / np.sqrt(30)
    assert err["n3000"] <= 2 / np.sqrt(3000)
    assert err["n3000"] < err["n30"]


def test_shrinkage_beats_laplace_on_sparse_rows(synthetic):
    """With 3 events per row, the hierarchical posterior predictive scores fresh draws better
    than the counts-only Laplace plug-in and the uniform model (log score gain > 0)."""
    from hgm.fit import alpha_draws

    n = synthetic["counts"]["sparse"]
    h = synthetic["fresh"]
    alpha = alpha_draws(synthetic["hyper"], "sparse")
    base = synthetic["hyper"].base["sparse"]
    pred = np.mean([(a * base + n) / (a * base + n).sum(-1, keepdims=True) for a in alpha], 0)
    lap = (n + 1) / (n.sum(-1, keepdims=True) + n.shape[1])
    model, laplace = float((h * np.log(pred)).sum()), float((h * np.log(lap)).sum())
    uniform = float(h.sum() * np.log(1 / n.shape[1]))
    assert model > laplace and model > uniform


# ---------------------------------------------------------------------- real pipeline
@pytest.fixture(scope="module")
def demos_path(tmp_path_factory) -> Path:
    """A seeded demonstrations file from the real pipeline (random missions, GA-RF, flight)."""
    from hgm.sim.demos import DemoConfig, generate_demos
    from hgm.sim.expert.garf import GARFConfig

    path = tmp_path_factory.mktemp("wm") / "demos.nc"
    generate_demos(path, DemoConfig(missions=12, targets=10, uavs=2, seed=4, obstacles=2,
                                    chunk_size=12,
                                    garf=GARFConfig(generations=3, population=6, offspring=6)),
                   workers=1)
    return path


@pytest.fixture(scope="module")
def model_path(demos_path) -> Path:
    """`hgm fit` run through the CLI with a small NUTS budget: 2 chains x 1000 draws, so the
    README's r_hat <= 1.01 and bulk ESS >= 400 hold with margin (seeds 0-3 measured: r_hat
    max 1.006, bulk ESS min 764; 2 x 500 draws gave ESS 335 at seed 1)."""
    from hgm.cli import main

    out = demos_path.parent / "model.nc"
    rc = main(["fit", str(demos_path), "-o", str(out), "--samples", "20", "--chains", "2",
               "--warmup", "500", "--draws", "1000", "--holdout", "0.25", "--quiet"])
    assert rc == 0
    return out


def test_model_file_round_trip_is_exact(model_path, tmp_path):
    """load_model(save(fit)) reproduces every operator array bit for bit and re-saves identically."""
    import hgm
    from hgm import arviz_io
    from hgm.model_file import read_idata, save_model

    wm = hgm.load_model(model_path)
    idata = read_idata(model_path)
    for lvl in ("mission", "route", "motion"):
        L = wm.levels[lvl]
        np.testing.assert_array_equal(L.samples,
                                      idata.posterior_operators[f"theta_{lvl}"].values)
        np.testing.assert_array_equal(L.counts, idata.observed_data[f"counts_{lvl}"].values)
        assert L.samples.dtype == np.float32
        assert L.samples.shape[0] == 20
        np.testing.assert_allclose(L.mean.sum(-1), 1.0, rtol=1e-5)
    assert wm.levels["route"].counts.sum() == 10 * 12  # one transition per visited target
    # re-save through the same writer: identical arrays
    copy = tmp_path / "copy.nc"
    with __import__("hgm.fileio", fromlist=["atomic_path"]).atomic_path(copy, ".nc") as tmp:
        arviz_io.write_netcdf(idata, tmp)
    wm2 = hgm.load_model(copy)
    for lvl in ("mission", "route", "motion"):
        np.testing.assert_array_equal(wm.levels[lvl].samples, wm2.levels[lvl].samples)
        np.testing.assert_array_equal(wm.levels[lvl].prior, wm2.levels[lvl].prior)
    np.testing.assert_array_equal(wm.symbolizer.centroids, wm2.symbolizer.centroids)
    assert save_model  # the fit path above used save_model


def test_world_model_encodes_a_new_mission(model_path):
    """The loaded model encodes an unseen mission's plan into valid events and scores them."""
    import hgm
    from hgm.sim.mission import random_mission

    wm = hgm.load_model(model_path)
    m = random_mission(99, n_targets=10, uavs=2)
    routes = [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9]]
    ev = wm.plan_events(m, routes)
    assert ev["mission"][1].shape == (2,) and ev["route"][1].shape == (10,)
    lp = wm.log_prob(ev)
    lps = wm.log_prob(ev, samples=True)
    assert np.isfinite(lp) and lps.shape == (20,)
    uni = wm.uniform_like()
    assert uni.log_prob(ev) == pytest.approx(2 * np.log(1 / 49) + 10 * np.log(1 / 40), rel=1e-5)
    rows = wm.p_ref("route", ev["route"][0], samples=True)
    assert rows.shape == (20, 10, 40)


def _cli(argv: list[str]) -> int:
    from hgm.cli import main

    return main(argv)


def test_cli_fit_bad_inputs_exit_2(demos_path, model_path, tmp_path, capsys):
    """Wrong kind, truncated, empty or missing files and an existing output: exit 2, one line."""
    out = tmp_path / "m.nc"
    text = tmp_path / "x.txt"
    text.write_text("not a netcdf\n")
    empty = tmp_path / "empty.nc"
    empty.write_bytes(b"")
    trunc = tmp_path / "trunc.nc"
    trunc.write_bytes(demos_path.read_bytes()[:2000])
    for bad in (text, empty, trunc, tmp_path / "missing.nc", model_path):
        assert _cli(["fit", str(bad), "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hgm: error:"), err
        assert not out.exists()
    existing = tmp_path / "keep.nc"
    existing.write_bytes(b"keep")
    assert _cli(["fit", str(demos_path), "-o", str(existing)]) == 2
    assert existing.read_bytes() == b"keep"


def test_vocabulary_mismatch_is_rejected(demos_path, tmp_path, capsys):
    """Demonstrations with more UAVs than the vocabulary covers give a one-line error, exit 2."""
    import xarray as xr

    ds = xr.load_dataset(demos_path, engine="h5netcdf")
    ds["n_uavs"] = ds["n_uavs"] * 0 + 9
    bad = tmp_path / "q9.nc"
    ds.to_netcdf(bad, engine="h5netcdf")
    assert _cli(["fit", str(bad), "-o", str(tmp_path / "m.nc")]) == 2
    assert "UAVs" in capsys.readouterr().err


def test_cli_diagnose_bad_inputs_exit_2(demos_path, model_path, tmp_path, capsys):
    """diagnose refuses demos files, truncated models and an existing output directory."""
    trunc = tmp_path / "trunc.nc"
    trunc.write_bytes(model_path.read_bytes()[: os.path.getsize(model_path) // 2])
    for bad in (demos_path, trunc, tmp_path / "none.nc"):
        assert _cli(["diagnose", str(bad), "-o", str(tmp_path / "d")]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
        assert not (tmp_path / "d").exists()
    (tmp_path / "exists").mkdir()
    assert _cli(["diagnose", str(model_path), "-o", str(tmp_path / "exists")]) == 2


@pytest.fixture(scope="module")
def diagnosed(model_path) -> tuple[Path, str]:
    """`hgm diagnose` run once through the CLI: (output directory, printed text)."""
    import contextlib
    import io

    out = model_path.parent / "diag"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert _cli(["diagnose", str(model_path), "-o", str(out)]) == 0
    return out, text.getvalue()


def test_cli_diagnose_writes_tables_and_plots(diagnosed):
    """hgm diagnose writes the r_hat/ESS CSV, the plots, the held-out scores and the top
    words; the README's convergence thresholds hold: r_hat <= 1.01, bulk ESS >= 400, no
    divergence, on every hyperparameter of the CSV."""
    import json

    import pandas as pd

    out, text = diagnosed
    for name in ("diagnostics.csv", "summary.json", "trace.png", "posterior.png",
                 "operator_route.png"):
        assert (out / name).stat().st_size > 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["held_out"]) == {"mission", "route", "motion"}
    table = pd.read_csv(out / "diagnostics.csv", index_col=0)
    assert sorted(table.index) == ["log_alpha_mission", "log_alpha_motion", "log_alpha_route"]
    assert table["r_hat"].max() <= 1.01 and s["r_hat_max"] == table["r_hat"].max()
    assert table["ess_bulk"].min() >= 400 and s["ess_bulk_min"] == table["ess_bulk"].min()
    assert s["divergences"] == 0
    assert "held-out" in text and "most frequent words" in text


def test_diagnose_reports_the_dictionaries(model_path, diagnosed):
    """The dictionaries written by the fit are read back by hgm diagnose: 12 missions give
    12 mission phrases and 12..24 route words (one per UAV with targets), counts sorted,
    frequencies summing to at most 1, every word spelled with its level's symbol names."""
    import json

    import hgm

    d = json.loads((diagnosed[0] / "summary.json").read_text())["dictionaries"]
    assert set(d) == {"mission", "phrase", "route", "motion"}
    assert d["phrase"]["n_total"] == 12 and 12 <= d["route"]["n_total"] <= 24
    wm = hgm.load_model(model_path)
    for name, lvl in (("route", "route"), ("motion", "motion"), ("mission", "mission")):
        counts = [w["count"] for w in d[name]["top"]]
        assert counts == sorted(counts, reverse=True) and counts
        assert sum(w["frequency"] for w in d[name]["top"]) <= 1 + 1e-12
        top = d[name]["top"][0]
        names = wm.levels[lvl].symbols
        assert top["symbols"] == " ".join(names[int(i)] for i in top["word"].split("."))
