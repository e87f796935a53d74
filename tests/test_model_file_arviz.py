"""The model file follows arviz's conventions (schema 2): what an arviz user types works on
the file as it is; its log-likelihood is the one NUTS sampled; operator samples record their
NUTS draw; old schemas and corrupted files are refused with one line."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.world_model import LEVELS


def _az():  # noqa: ANN202
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz as az
    return az


@pytest.fixture(scope="module")
def second_model_file(aif_demos, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same demonstrations and seed as ``aif_model_file`` (so the same symbolizer and
    observed rows), another NUTS budget (2 chains x 150 draws), written by save_model."""
    from hgm.fit import FitConfig, fit_world_model
    from hgm.model_file import save_model
    from hgm.sim.demos import load_demos

    result = fit_world_model(load_demos(aif_demos),
                             config=FitConfig(samples=8, chains=2, warmup=150, draws=150), seed=0)
    path = tmp_path_factory.mktemp("aif_model2") / "model2.nc"
    save_model(result, path)
    return path


def _observed_rows(idata) -> int:  # noqa: ANN001
    """Operator rows with at least two events (the log-likelihood's observation units)."""
    return sum(int((idata.observed_data[f"counts_{lvl}"].values.sum(-1) >= 2).sum())
               for lvl in LEVELS)


# arviz 0.23's known plotting noise under matplotlib 3.11 (as filtered in hgm.arviz_io)
@pytest.mark.filterwarnings("ignore:.*alias_mapping.*")
@pytest.mark.filterwarnings("ignore:.*single value or no finite values.*")
# 8 demonstrations: a few rows sway the 3 concentrations, so arviz flags Pareto k > 0.54
# (its threshold at 150 draws); the k values themselves are checked finite below
@pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto distribution")
# az.compare (arviz 0.23) sorts with pandas' deprecated inplace keyword
@pytest.mark.filterwarnings("ignore:The inplace keyword in DataFrame.sort_values")
def test_arviz_user_workflow_on_the_file(aif_model_file, second_model_file):
    """az.from_netcdf, az.summary, az.plot_trace, az.plot_posterior, az.loo and az.compare
    run on the files as written and give finite numbers of the expected shapes."""
    import matplotlib.pyplot as plt

    az = _az()
    idata, idata2 = az.from_netcdf(str(aif_model_file)), az.from_netcdf(str(second_model_file))
    for d, chains in ((idata, 1), (idata2, 2)):
        assert all(d.posterior[v].dims == ("chain", "draw") for v in d.posterior.data_vars)
        assert d.posterior.sizes == {"chain": chains, "draw": 150}
    table = az.summary(idata2)  # r_hat needs 2 chains (one chain: arviz gives NaN)
    assert sorted(table.index) == [f"log_alpha_{lvl}" for lvl in sorted(LEVELS)]
    assert np.isfinite(table[["mean", "sd", "ess_bulk", "ess_tail", "r_hat"]].to_numpy()).all()
    assert np.isfinite(az.summary(idata)[["mean", "sd", "ess_bulk"]].to_numpy()).all()
    axes = az.plot_trace(idata)
    assert np.asarray(axes).shape == (3, 2)
    axes = az.plot_posterior(idata)
    assert np.asarray(axes).size == 3
    plt.close("all")
    rows = _observed_rows(idata)
    assert idata.log_likelihood["operator_rows"].shape == (1, 150, rows)
    loo = az.loo(idata, pointwise=True)
    assert np.isfinite(loo["elpd_loo"]) and loo["n_data_points"] == rows
    assert np.isfinite(loo["loo_i"].values).all() and loo["elpd_loo"] < 0
    assert np.isfinite(loo["pareto_k"].values).all() and loo["pareto_k"].shape == (rows,)
    cmp = az.compare({"one_chain": idata, "two_chains": idata2})
    assert sorted(cmp.index) == ["one_chain", "two_chains"]
    assert np.isfinite(cmp["elpd_loo"].to_numpy()).all()
    assert cmp["weight"].sum() == pytest.approx(1.0, abs=1e-9)
    # the same model and data with two NUTS budgets: elpd within 1 nat (Monte Carlo error)
    assert abs(cmp["elpd_loo"].iloc[0] - cmp["elpd_loo"].iloc[1]) <= 1.0


def test_row_loglik_matches_scipy_and_the_nuts_likelihood():
    """row_loglik equals scipy's dirichlet_multinomial.logpmf row by row (1e-10), skips empty
    rows, and summed without the multinomial coefficients equals the sufficient-statistics
    likelihood NUTS samples (stats_loglik, float64, 1e-9 relative)."""
    import jax
    from scipy.special import gammaln
    from scipy.stats import dirichlet_multinomial

    from hgm.generative import level_stats, row_loglik, stats_loglik

    rng = np.random.default_rng(5)
    counts = rng.integers(0, 6, (9, 4)).astype(float)
    counts[[2, 7]] = 0
    group = np.array([0, 1, 0, 1, 2, 2, 0, 1, 2])
    st = level_stats(counts, group)
    base = st.base[group]
    alpha = np.exp(rng.normal(1.0, 1.5, size=7))
    rows, ll = row_loglik(counts, base, alpha)
    np.testing.assert_array_equal(rows, [0, 1, 3, 4, 5, 6, 8])
    single = np.zeros((2, 4))
    single[1, 2] = 1  # one event: the likelihood is beta_k whatever the concentration
    r1, l1 = row_loglik(single, np.full((2, 4), 0.25), alpha)
    np.testing.assert_allclose(l1, np.log(0.25), rtol=1e-12)
    assert row_loglik(single, np.full((2, 4), 0.25), alpha, min_total=2)[0].size == 0
    ref = [[dirichlet_multinomial.logpmf(counts[c], a * base[c], counts[c].sum()) for c in rows]
           for a in alpha]
    np.testing.assert_allclose(ll, ref, rtol=0, atol=1e-10)
    n = counts[rows]
    coef = (gammaln(n.sum(1) + 1) - gammaln(n + 1).sum(1)).sum()
    with jax.enable_x64(True):
        nuts = [float(stats_loglik(st, a)) for a in alpha]
    np.testing.assert_allclose(ll.sum(1) - coef, nuts, rtol=1e-9)


def test_file_log_likelihood_is_recomputed_from_its_own_draws(aif_model_file):
    """The log_likelihood group equals row_loglik of the file's counts and base measures
    under the file's own (chain, draw) concentrations, row by row (1e-12), for exactly the
    rows with at least two events."""
    from hgm.generative import row_loglik
    from hgm.model_file import read_idata

    idata = read_idata(aif_model_file)
    ll = idata.log_likelihood["operator_rows"]
    for lvl in LEVELS:
        alpha = np.exp(idata.posterior[f"log_alpha_{lvl}"].values.reshape(-1))
        rows, expect = row_loglik(idata.observed_data[f"counts_{lvl}"].values,
                                  idata.constant_data[f"base_{lvl}"].values, alpha, min_total=2)
        mine = ll.where(ll.row_level == lvl, drop=True)
        np.testing.assert_array_equal(mine.row_context.values, rows)
        np.testing.assert_allclose(mine.values.reshape(alpha.size, -1), expect, rtol=0,
                                   atol=1e-12)


def test_operator_samples_record_their_nuts_draw(aif_model_file):
    """Sample s of every level is the conjugate draw Dir(alpha beta + n) given the NUTS draw
    (sample_chain[s], sample_draw[s]) the file records: re-drawn from those, with the fit's
    random stream, the operator samples come out bit for bit."""
    from hgm.fit import sample_draws
    from hgm.model_file import read_idata

    idata = read_idata(aif_model_file)
    ops = idata.posterior_operators
    chain, draw = ops.sample_chain.values, ops.sample_draw.values
    np.testing.assert_array_equal(np.stack([chain, draw]), np.stack(sample_draws(1, 150, 32)))
    from hgm.sim.seeds import child_seeds

    rng = np.random.default_rng(child_seeds(0, 2)[1])  # draw_operators' stream of a fit with seed 0
    for lvl in LEVELS:
        alpha = np.exp(idata.posterior[f"log_alpha_{lvl}"].values.astype(np.float64))
        base = idata.constant_data[f"base_{lvl}"].values.astype(np.float64)
        n = idata.observed_data[f"counts_{lvl}"].values.astype(np.float64)
        theta = ops[f"theta_{lvl}"].values
        for s in range(theta.shape[0]):
            g = np.maximum(rng.standard_gamma(alpha[chain[s], draw[s]] * base + n), 1e-30)
            np.testing.assert_array_equal(theta[s], (g / g.sum(-1, keepdims=True)).astype(np.float32))


def _one_line(info: pytest.ExceptionInfo, path: Path) -> str:
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_old_schema_version_is_refused(aif_model_file, tmp_path):
    """A model file of schema version 1 gives one line naming both versions and the fix."""
    import h5py

    from hgm.model_file import SCHEMA_VERSION, load_model

    assert SCHEMA_VERSION == 2
    old = tmp_path / "old.nc"
    shutil.copy(aif_model_file, old)
    with h5py.File(old, "r+") as f:
        f["constant_data"].attrs["schema_version"] = 1
    with pytest.raises(InputError) as info:
        load_model(old)
    msg = _one_line(info, old)
    assert "schema version 1" in msg and "reads version 2" in msg and "hgm fit" in msg


def _chunks(path: Path) -> list[tuple[str, int, int]]:
    """(variable, byte offset, size) of every stored chunk of every HDF5 dataset."""
    import h5py

    out: list[tuple[str, int, int]] = []

    def visit(name: str, obj) -> None:  # noqa: ANN001
        if isinstance(obj, h5py.Dataset) and obj.chunks is not None:
            for i in range(obj.id.get_num_chunks()):
                info = obj.id.get_chunk_info(i)
                out.append((name, int(info.byte_offset), int(info.size)))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def test_every_variable_is_checksummed(aif_model_file):
    """Every variable of every group (data and coordinates) is stored with fletcher32."""
    import h5py

    from hgm.model_file import read_idata

    idata = read_idata(aif_model_file)
    with h5py.File(aif_model_file, "r") as f:
        for g in idata.groups():
            names = list(getattr(idata, g).variables)
            assert names
            for name in names:
                assert f[g][name].fletcher32, f"{g}/{name}"


def test_flipped_byte_is_refused(aif_model_file, tmp_path, capsys):
    """One flipped byte in the middle of the file, in the middle of its largest data chunk, or
    in its HDF5 metadata (an object header near the start): load_model refuses the file with
    one line naming it, and hgm diagnose exits 2 with one line and creates nothing."""
    from hgm.cli import main
    from hgm.model_file import load_model

    raw = aif_model_file.read_bytes()
    name, start, size = max(_chunks(aif_model_file), key=lambda c: c[2])
    assert "theta" in name  # the operator samples are the bulk of the file
    for off in (len(raw) // 2, start + size // 2, 200):
        bad = tmp_path / f"flip{off}.nc"
        b = bytearray(raw)
        b[off] ^= 0xFF
        bad.write_bytes(bytes(b))
        with pytest.raises(InputError) as info:
            load_model(bad)
        _one_line(info, bad)
        out = tmp_path / f"diag{off}"
        assert main(["diagnose", str(bad), "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hgm: error:") and not out.exists()


def test_prior_group_follows_the_hyperprior(aif_model_file):
    """The prior group holds (chain, draw) draws of every log_alpha from its hyperprior: a
    Kolmogorov-Smirnov test against scipy's Normal(log K, 2) truncated to [-6, 12] does not
    reject (p > 0.001), and every draw lies in the truncation range."""
    from scipy.stats import kstest, truncnorm

    from hgm.generative import LOG_ALPHA_RANGE, LOG_ALPHA_SCALE
    from hgm.model_file import read_idata

    idata = read_idata(aif_model_file)
    for lvl in LEVELS:
        k = idata.observed_data[f"counts_{lvl}"].shape[1]
        x = idata.prior[f"log_alpha_{lvl}"]
        assert x.dims == ("chain", "draw") and x.shape == (1, 150)
        lo, hi = ((b - np.log(k)) / LOG_ALPHA_SCALE for b in LOG_ALPHA_RANGE)
        ref = truncnorm(lo, hi, loc=np.log(k), scale=LOG_ALPHA_SCALE)
        assert kstest(x.values.ravel(), ref.cdf).pvalue > 1e-3
        assert LOG_ALPHA_RANGE[0] <= x.min() and x.max() <= LOG_ALPHA_RANGE[1]


def test_posterior_variable_off_chain_draw_is_refused(aif_model_file, tmp_path):
    """A posterior variable that is not on (chain, draw) (schema 1 kept theta there on a
    sample dimension) makes load_model refuse the file, naming the variable."""
    from hgm import arviz_io
    from hgm.model_file import load_model, read_idata

    idata = read_idata(aif_model_file)
    idata.posterior["theta_route"] = idata.posterior_operators["theta_route"]
    bad = tmp_path / "bad.nc"
    arviz_io.write_netcdf(idata, bad)
    with pytest.raises(InputError) as info:
        load_model(bad)
    assert "'theta_route' is not on (chain, draw)" in _one_line(info, bad)


def test_one_chain_diagnostics_drop_only_the_shape_warning() -> None:
    """arviz_io.diagnostics with ``one_chain_ok`` logs no "Shape validation failed" record for
    a one-chain posterior (r_hat NaN, bulk ESS finite), while without it arviz logs one
    (the control: the test can fail); the filter is removed after the call."""
    import logging

    import xarray as xr

    from hgm import arviz_io

    az = _az()
    seen: list[str] = []

    class Catch(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record.getMessage())

    catch = Catch()
    az._log.addHandler(catch)
    rng = np.random.default_rng(5)
    try:  # draw counts no other test uses: arviz logs a message once per process
        quiet = xr.Dataset({"a": (("chain", "draw"), rng.normal(size=(1, 37)))})
        summ = arviz_io.diagnostics(arviz_io.build({"posterior": quiet}), ["a"], one_chain_ok=True)
        assert not any(m.startswith("Shape validation failed") for m in seen), seen
        assert np.isnan(summ["r_hat"].iloc[0]) and np.isfinite(summ["ess_bulk"].iloc[0])
        assert not az._log.filters
        loud = xr.Dataset({"a": (("chain", "draw"), rng.normal(size=(1, 41)))})
        arviz_io.diagnostics(arviz_io.build({"posterior": loud}), ["a"])
        assert any(m.startswith("Shape validation failed: input_shape: (1, 41)") for m in seen), seen
    finally:
        az._log.removeHandler(catch)
