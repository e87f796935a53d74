"""Shared fixtures: tiny seeded missions; the CPU is forced for JAX."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from hgm.sim.mission import Mission, random_mission  # noqa: E402


@pytest.fixture
def small_mission() -> Mission:
    """A seeded 12-target, 3-UAV mission in the default 1000 x 1000 m area."""
    return random_mission(7, n_targets=12, uavs=3)


# ---- owner E (planner): a tiny world model built in the session, without NUTS --------
@pytest.fixture(scope="session")
def aif_demos(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    """Eight seeded demonstrations (10 targets, 3 UAVs, 1 obstacle, a short GA-RF)."""
    from hgm.sim.demos import DemoConfig, generate_demos
    from hgm.sim.garf import GARFConfig

    path = tmp_path_factory.mktemp("aif") / "demos.nc"
    generate_demos(path, DemoConfig(missions=8, targets=10, uavs=3, seed=3, obstacles=1,
                                    garf=GARFConfig(generations=10, population=8, offspring=8)),
                   workers=1)
    return path


@pytest.fixture(scope="session")
def aif_model(aif_demos):  # noqa: ANN001, ANN201
    """A WorldModel from ``aif_demos``: fitted symbolizer, counts, Dir(0.5 + counts) samples
    (built directly, without NUTS, so the planner tests stay fast)."""
    import math

    import numpy as np

    from hgm.demo_words import encode, extract, fit_symbolizer
    from hgm.operators import count_matrix
    from hgm.sim.demos import load_demos
    from hgm.symbolizer import SymbolizerConfig
    from hgm.world_model import Level, WorldModel

    cfg = SymbolizerConfig()
    raw = extract(load_demos(aif_demos), cfg)
    sym = fit_symbolizer(raw, cfg, 0)
    words = encode(raw, sym)
    shapes = sym.context_shapes()
    ks = {"mission": cfg.k_mission, "route": cfg.k_route, "motion": cfg.k_motion}
    names = {"mission": ("q", "n_per_uav", "spread"), "route": ("span", "remaining", "prev"),
             "motion": ("leg", "threat", "prev")}
    symbols = {"mission": sym.mission_symbol_names(), "route": sym.route_symbol_names(),
               "motion": sym.motion_symbol_names()}
    rng = np.random.default_rng(0)
    levels = {}
    for lvl in ("mission", "route", "motion"):
        ctx, s, _ = words.levels[lvl]
        counts = count_matrix(ctx, s, math.prod(shapes[lvl]), ks[lvl])
        prior = np.full(counts.shape, 0.5)
        draws = rng.gamma(np.broadcast_to(prior + counts, (32, *counts.shape)))
        draws /= draws.sum(-1, keepdims=True)
        levels[lvl] = Level(lvl, names[lvl], shapes[lvl], symbols[lvl], counts, prior,
                            draws.astype(np.float32))
    return WorldModel(sym, levels, {})


@pytest.fixture(scope="session")
def aif_model_file(aif_model, tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN001, ANN201
    """``aif_model`` written as a model file by owner D's writer (hyperparameters stubbed:
    the planner reads only counts, priors, samples and the symbolizer)."""
    from types import SimpleNamespace

    import numpy as np

    from hgm.fit import FitConfig
    from hgm.model_file import save_model

    lv = aif_model.levels
    levels = ("mission", "route", "motion")
    result = SimpleNamespace(
        symbolizer=aif_model.symbolizer,
        hyper=SimpleNamespace(draws={f"log_alpha_{lvl}": np.zeros((1, 2)) for lvl in levels},
                              stats={"diverging": np.zeros((1, 2))}, seconds=0.0,
                              base={lvl: lv[lvl].prior / lv[lvl].prior.sum(-1, keepdims=True)
                                    for lvl in levels}),
        samples={lvl: lv[lvl].samples for lvl in levels},
        prior={lvl: lv[lvl].prior for lvl in levels},
        counts={lvl: lv[lvl].counts for lvl in levels},
        counts_train={lvl: lv[lvl].counts for lvl in levels},
        counts_holdout={lvl: 0 * lv[lvl].counts for lvl in levels},
        dictionaries=None, config=FitConfig(), info={"tiny": True})
    path = tmp_path_factory.mktemp("aif_model") / "model.nc"
    save_model(result, path)
    return path
