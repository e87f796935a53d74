"""Shared fixtures: tiny seeded missions; the CPU is forced for JAX; one hypothesis
profile (seeded, no deadline)."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

from hgm.sim.mission import Mission, random_mission  # noqa: E402

# Property tests on a busy machine: no per-example time limit (a wall-clock assert in
# effect), no "too slow" health check, and the same examples on every run (seeded).
settings.register_profile("hgm", deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("hgm")


@pytest.fixture
def small_mission() -> Mission:
    """A seeded 12-target, 3-UAV mission in the default 1000 x 1000 m area."""
    return random_mission(7, n_targets=12, uavs=3)


# ---- owner E (planner): a tiny world model built in the session, without NUTS --------
@pytest.fixture(scope="session")
def aif_demos(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    """Eight seeded demonstrations (10 targets, 3 UAVs, 1 obstacle, a short GA-RF)."""
    from hgm.sim.demos import DemoConfig, generate_demos
    from hgm.sim.expert.garf import GARFConfig

    path = tmp_path_factory.mktemp("aif") / "demos.nc"
    generate_demos(path, DemoConfig(missions=8, targets=10, uavs=3, seed=3, obstacles=1,
                                    garf=GARFConfig(generations=10, population=8, offspring=8)),
                   workers=1)
    return path


@pytest.fixture(scope="session")
def aif_model_file(aif_demos, tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN001, ANN201
    """The real pipeline on ``aif_demos``: symbolizer, counts, a short NUTS fit of the
    concentrations (1 chain), 32 posterior samples per operator, written by save_model."""
    from hgm.fit import FitConfig, fit_world_model
    from hgm.model_file import save_model
    from hgm.sim.demos import load_demos

    config = FitConfig(samples=32, chains=1, warmup=150, draws=150)
    result = fit_world_model(load_demos(aif_demos), config=config, seed=0)
    path = tmp_path_factory.mktemp("aif_model") / "model.nc"
    save_model(result, path)
    return path


@pytest.fixture(scope="session")
def aif_model(aif_model_file):  # noqa: ANN001, ANN201
    """The WorldModel of ``aif_model_file``, loaded as a user would."""
    from hgm import load_model

    return load_model(aif_model_file)
