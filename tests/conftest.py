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
