"""Benchmark of ``hgm fit``: time, model size, convergence and held-out gain.

    python experiments/bench_fit.py --demos demos.nc [--missions 5000] [--augment]
    python experiments/bench_fit.py --parts demos.nc.parts --missions 5000 --augment

``--parts`` reads the finished chunks of an unfinished ``hgm demos`` run. With
``--augment`` the demonstrations are completed to ``--missions`` by the 8 symmetries
of the square about the depot (rotations by 90 degrees and reflections: the
symbolizer is invariant to them, so the copies add volume, not information). The
held-out log predictive is measured on the real demonstrations only (a fit with
``holdout=0.2`` of the missions, split by mission), so copies never leak across the
split. The baseline timed in the same process is the counts-only plug-in (symbolize
and count, no NUTS).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import parse, record


def load(args: argparse.Namespace):  # noqa: ANN201
    import xarray as xr

    if args.demos:
        from hgm.sim.demos import load_demos

        return load_demos(args.demos)
    files = sorted(Path(args.parts).glob("chunk-*.nc"))
    if not files:
        sys.exit(f"no chunks in {args.parts}")
    from hgm.sim.demos import _pad_dataset

    parts = [xr.load_dataset(f, engine="h5netcdf") for f in files]
    sizes = {d: max(x.sizes[d] for x in parts) for d in ("target", "uav", "stop", "step",
                                                         "obstacle")}
    ds = xr.concat([_pad_dataset(x, sizes) for x in parts], dim="mission")
    ds.attrs = parts[0].attrs
    return ds


def augment(ds, n: int):  # noqa: ANN001, ANN201
    """Complete ``ds`` to ``n`` missions with the dihedral copies about each depot."""
    import xarray as xr

    mats = [np.array(m, float) for m in ([[0, -1], [1, 0]], [[-1, 0], [0, -1]], [[0, 1], [-1, 0]],
                                         [[1, 0], [0, -1]], [[-1, 0], [0, 1]], [[0, 1], [1, 0]],
                                         [[0, -1], [-1, 0]])]
    out = [ds]
    have = ds.sizes["mission"]
    j = 0
    while have < n and j < len(mats):
        r = mats[j]
        c = ds.copy(deep=True)
        dep = c["depot"].values[:, None, :]
        c["targets"].values[:] = (c["targets"].values - dep) @ r.T + dep
        ob = c["obstacles"].values
        ob[..., :2] = (ob[..., :2] - dep) @ r.T + dep
        dep4 = dep[:, None]
        c["motion_pos"].values[:] = (c["motion_pos"].values - dep4) @ r.T + dep4
        c["motion_vel"].values[:] = c["motion_vel"].values @ r.T
        take = min(n - have, ds.sizes["mission"])
        out.append(c.isel(mission=slice(0, take)))
        have += take
        j += 1
    res = xr.concat(out, dim="mission")
    res.attrs = ds.attrs
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demos")
    p.add_argument("--parts")
    p.add_argument("--missions", type=int, default=5000)
    p.add_argument("--augment", action="store_true")
    p.add_argument("--samples", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="tiny NUTS budget (smoke run)")
    return record(parse(p, argv), argv, __file__,
                  "hgm fit: time, model size, convergence and held-out gain", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    import numpyro

    numpyro.set_host_device_count(max(4, os.cpu_count() or 1))
    from hgm.demo_words import encode, extract, fit_symbolizer
    from hgm.diagnose import held_out, start_contexts
    from hgm.fit import FitConfig, fit_world_model, parent_groups
    from hgm.model_file import load_model, read_idata, save_model
    from hgm.symbolizer import SymbolizerConfig

    real = load(args)
    n_real = real.sizes["mission"]
    ds = augment(real, args.missions) if args.augment and n_real < args.missions else \
        real.isel(mission=slice(0, args.missions))
    print(f"demonstrations: {ds.sizes['mission']} ({n_real} real"
          f"{', rest dihedral copies' if ds.sizes['mission'] > n_real else ''}), "
          f"N={int(ds['n_targets'].max())}, Q={int(ds['n_uavs'].max())}")
    cfg = FitConfig(samples=args.samples)
    if args.quick:
        cfg = FitConfig(samples=8, chains=1, warmup=30, draws=30)
    # baseline: counts only (no NUTS)
    t0 = time.perf_counter()
    sc = SymbolizerConfig()
    raw = extract(ds, sc)
    encode(raw, fit_symbolizer(raw, sc, args.seed))
    t_base = time.perf_counter() - t0
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = fit_world_model(ds, config=cfg, seed=args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.nc"
        save_model(res, path)
        t_fit = time.perf_counter() - t0
        cpu_fit = time.process_time() - c0
        size = path.stat().st_size / 1e6
        t1 = time.perf_counter()
        wm = load_model(path)
        t_load = time.perf_counter() - t1
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from hgm import arviz_io

            idata = read_idata(path)
            table = arviz_io.diagnostics(idata, [f"log_alpha_{x}" for x in
                                                 ("mission", "route", "motion")])
    print(f"fit + save: {t_fit:.1f} s (symbolize {res.info['seconds_symbolize']:.1f} s, "
          f"NUTS {res.info['seconds_nuts']:.1f} s); counts-only baseline {t_base:.1f} s; "
          f"ratio {t_fit / max(t_base, 1e-9):.1f}x; load {t_load:.2f} s; "
          f"fit CPU time {cpu_fit:.1f} s; load average {os.getloadavg()[0]:.1f}")
    print(f"model file: {size:.1f} MB (S={cfg.samples})")
    print(table[["mean", "sd", "r_hat", "ess_bulk", "ess_tail"]].to_string())
    print(f"r_hat max {table['r_hat'].max():.4f}, bulk ESS min {table['ess_bulk'].min():.0f}")
    # held-out on the real demonstrations only
    sub = real.isel(mission=slice(0, min(n_real, args.missions)))
    res_h = res if ds.sizes["mission"] == n_real else fit_world_model(sub, config=cfg,
                                                                      seed=args.seed)
    scores = held_out(res_h.counts_train, res_h.counts_holdout, start_contexts(wm), cfg,
                      args.seed, parent_groups(wm.symbolizer.context_shapes()))
    print(f"held-out ({res_h.info['n_holdout']} of {res_h.info['n_missions']} real missions), "
          f"nats per word:")
    for lvl, h in scores.items():
        j = h.to_json()
        print(f"  {lvl:8s} words {h.n_words:6d} model {j['model_per_word']:9.3f} "
              f"laplace {j['laplace_per_word']:9.3f} add-1/2 {j['half_per_word']:9.3f} "
              f"uniform {j['uniform_per_word']:9.3f}  gain vs laplace "
              f"{j['gain_vs_laplace_per_word']:+.3f}, vs add-1/2 {j['gain_vs_half_per_word']:+.3f}")


if __name__ == "__main__":
    sys.exit(main())
