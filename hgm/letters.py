"""City letters: features of a target that mean the same in every mission (paper 3.2).

Cities are new in each mission, so a target's index carries no meaning. A *letter*
describes a city by where it lies relative to the depot and to the mission's own
layout: its polar sector, measured from the mission's principal direction (the
circular mean of the target bearings around the depot), and its ring, the distance
to the depot divided by the mean target distance. Both are invariant to relabelling
the targets, translating, rotating and uniformly scaling the mission.

:class:`MissionGeometry` holds these per-city quantities for one mission or for a
batch of padded missions (leading axis ``M``); every encoder in
:mod:`hgm.symbolizer` works from it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Mission context ``D``: factor sizes (q, n_per_uav, spread).
CONTEXT_SHAPE = (8, 4, 2)
#: Edges of the N/Q bins of the mission context.
N_PER_UAV_EDGES = (4.0, 8.0, 16.0)
#: Clustered when the mean nearest-neighbour distance is below this fraction of uniform's.
SPREAD_THRESHOLD = 0.7


class MissionGeometry(NamedTuple):
    """Per-city geometry of ``M`` missions padded to ``N`` targets.

    depot (M, 2); targets (M, N, 2) (padding: copies of the depot); valid (M, N) bool;
    n_targets (M,); n_uavs (M,); radius (M, N) distance to the depot; angle (M, N)
    bearing around the depot relative to the principal direction, in [-pi, pi);
    radius_scale (M,) mean target radius; context (M,) flat mission context ``D``;
    v_max, phi_max, d0 (M,).
    """

    depot: np.ndarray
    targets: np.ndarray
    valid: np.ndarray
    n_targets: np.ndarray
    n_uavs: np.ndarray
    radius: np.ndarray
    angle: np.ndarray
    radius_scale: np.ndarray
    context: np.ndarray
    v_max: np.ndarray
    phi_max: np.ndarray
    d0: np.ndarray

    @property
    def mission_context(self) -> int:
        """Flat mission context of a single-mission geometry."""
        return int(self.context[0])


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def mission_context(n_targets: np.ndarray, n_uavs: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """Flat mission context D from Q, N/Q and the clustering index (see :data:`CONTEXT_SHAPE`)."""
    q = np.clip(np.asarray(n_uavs) - 1, 0, CONTEXT_SHAPE[0] - 1)
    npq = np.digitize(np.asarray(n_targets) / np.maximum(n_uavs, 1), N_PER_UAV_EDGES)
    clustered = (np.asarray(spread) < SPREAD_THRESHOLD).astype(int)
    return np.ravel_multi_index((q, npq, clustered), CONTEXT_SHAPE).astype(np.int32)


def spread_index(targets: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Mean nearest-neighbour distance over that of uniform targets in the bounding box, (M,)."""
    t = np.asarray(targets, dtype=float)
    d = np.sqrt(((t[:, :, None, :] - t[:, None, :, :]) ** 2).sum(-1))
    pair = valid[:, :, None] & valid[:, None, :]
    n = t.shape[1]
    d = np.where(pair & ~np.eye(n, dtype=bool)[None], d, np.inf)
    nn = d.min(axis=2)
    count = valid.sum(1)
    mean_nn = np.where(valid & np.isfinite(nn), nn, 0.0).sum(1) / np.maximum(count, 1)
    big = np.where(valid[..., None], t, np.nan)
    span = np.nanmax(big, axis=1) - np.nanmin(big, axis=1)
    area = np.maximum(span[:, 0] * span[:, 1], 1e-9)
    uniform = 0.5 * np.sqrt(area / np.maximum(count, 1))
    out = mean_nn / np.maximum(uniform, 1e-9)
    return np.where(count >= 2, out, 1.0)


def geometry(
    depot: np.ndarray,
    targets: np.ndarray,
    valid: np.ndarray,
    n_uavs: np.ndarray,
    v_max: np.ndarray,
    phi_max: np.ndarray,
    d0: np.ndarray,
) -> MissionGeometry:
    """Build a :class:`MissionGeometry` from padded arrays (leading axis M)."""
    depot = np.asarray(depot, dtype=float).reshape(-1, 2)
    targets = np.asarray(targets, dtype=float)
    valid = np.asarray(valid, dtype=bool)
    targets = np.where(valid[..., None], targets, depot[:, None, :])
    rel = targets - depot[:, None, :]
    radius = np.sqrt((rel**2).sum(-1))
    raw = np.arctan2(rel[..., 1], rel[..., 0])
    unit = np.where(valid[..., None], rel / np.maximum(radius, 1e-9)[..., None], 0.0).sum(1)
    ref = np.arctan2(unit[:, 1], unit[:, 0])
    angle = wrap_angle(raw - ref[:, None])
    n = valid.sum(1)
    scale = np.where(valid, radius, 0.0).sum(1) / np.maximum(n, 1)
    spread = spread_index(targets, valid)
    m = depot.shape[0]
    n_uavs = np.broadcast_to(np.asarray(n_uavs, dtype=np.int64), (m,)).copy()
    ctx = mission_context(n, n_uavs, spread)

    def col(x: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(x, dtype=float), (m,)).copy()

    return MissionGeometry(depot, targets, valid, n, n_uavs, radius, angle,
                           np.maximum(scale, 1e-9), ctx, col(v_max), col(phi_max), col(d0))


def mission_geometry(mission: object) -> MissionGeometry:
    """Geometry of one :class:`hgm.sim.mission.Mission` (leading axis of size 1)."""
    t = np.asarray(mission.targets, dtype=np.float64)  # type: ignore[attr-defined]
    return geometry(
        np.asarray(mission.depot)[None],  # type: ignore[attr-defined]
        t[None],
        np.ones((1, t.shape[0]), dtype=bool),
        np.array([mission.uavs]),  # type: ignore[attr-defined]
        mission.v_max, mission.phi_max, mission.d0,  # type: ignore[attr-defined]
    )


def city_letters(g: MissionGeometry, n_sectors: int, ring_edges: tuple[float, ...]) -> np.ndarray:
    """Letter of every city, ``sector * n_rings + ring``; (M, N) int32, -1 on padding.

    sector: bearing around the depot from the principal direction in ``n_sectors``
    equal bins; ring: radius / mean radius binned by ``ring_edges``.
    """
    sector = np.floor((g.angle + np.pi) / (2 * np.pi / n_sectors)).astype(int) % n_sectors
    ring = np.digitize(g.radius / g.radius_scale[:, None], ring_edges)
    letters = sector * (len(ring_edges) + 1) + ring
    return np.where(g.valid, letters, -1).astype(np.int32)


def letter_names(n_sectors: int, ring_edges: tuple[float, ...]) -> tuple[str, ...]:
    """Readable names ``s<sector>r<ring>`` of the city letters."""
    return tuple(f"s{s}r{r}" for s in range(n_sectors) for r in range(len(ring_edges) + 1))
