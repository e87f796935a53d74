"""The site level's geometry: cells of the mission area, heading sectors, speed letters,
straight legs cut into per-cell segments and the wind triangle.

The wind triangle: a UAV of airspeed ``v`` holding a ground track of unit direction ``u``
in a wind ``w`` flies at ground speed ``g = w_par + sqrt(v^2 - w_perp^2)`` with
``w_par = w . u`` and ``w_perp = u x w``. Where ``|w_perp| >= v`` or ``g`` would be tiny
the track cannot be held; the ground speed is floored at ``MIN_SPEED_RATIO * v`` so leg
times stay finite (such legs are flagged by :func:`ground_speed`'s ``ok`` mask).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from hgm.errors import InputError

#: Floor of the ground speed as a fraction of the airspeed (an unflyable leg stays finite).
MIN_SPEED_RATIO = 0.1


@dataclass(frozen=True)
class SiteGrid:
    """A regular grid of ``nx x ny`` cells over the area ``[0, width] x [0, height]`` (m),
    ``sectors`` heading sectors (sector 0 centred on +x, counter-clockwise) and
    ``letters`` speed letters: equal bins of ground speed / airspeed over ``letter_range``
    (ratios outside fall in the end letters)."""

    area: tuple[float, float] = (1000.0, 1000.0)
    nx: int = 10
    ny: int = 10
    sectors: int = 8
    letters: int = 7
    letter_range: tuple[float, float] = (0.4, 1.6)

    def __post_init__(self) -> None:
        w, h = (float(a) for a in self.area)
        if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
            raise InputError(f"site grid: area must be positive and finite, got {list(self.area)}")
        for name in ("nx", "ny", "sectors", "letters"):
            val = getattr(self, name)
            if int(val) != val or not 1 <= val <= 1000:
                raise InputError(f"site grid: {name} must be an integer in [1, 1000], got {val}")
        lo, hi = (float(r) for r in self.letter_range)
        if not (0 <= lo < hi and np.isfinite(hi)):
            raise InputError(
                f"site grid: letter_range must satisfy 0 <= lo < hi, got {list(self.letter_range)}")
        object.__setattr__(self, "area", (w, h))
        object.__setattr__(self, "letter_range", (lo, hi))

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @property
    def cell_size(self) -> np.ndarray:
        return np.array([self.area[0] / self.nx, self.area[1] / self.ny])

    def centres(self) -> np.ndarray:
        """(ny * nx, 2) cell centres, row-major over (y, x): cell ``c = iy * nx + ix``."""
        cx = (np.arange(self.nx) + 0.5) * self.cell_size[0]
        cy = (np.arange(self.ny) + 0.5) * self.cell_size[1]
        gx, gy = np.meshgrid(cx, cy)
        return np.column_stack([gx.ravel(), gy.ravel()])

    def cell_of(self, p: np.ndarray) -> np.ndarray:
        """Cell index of points ``p (..., 2)``; points outside take the nearest edge cell."""
        p = np.asarray(p, dtype=np.float64)
        ix = np.clip(np.floor(p[..., 0] / self.cell_size[0]).astype(int), 0, self.nx - 1)
        iy = np.clip(np.floor(p[..., 1] / self.cell_size[1]).astype(int), 0, self.ny - 1)
        return iy * self.nx + ix

    def bilinear(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cells (..., 4) and weights (..., 4) interpolating cell-centre values bilinearly at
        ``p (..., 2)``, held at the edge value beyond the outer centres."""
        q = np.asarray(p, dtype=np.float64) / self.cell_size - 0.5
        hi = np.array([self.nx - 1, self.ny - 1])
        q = np.clip(q, 0.0, hi)
        i0 = np.minimum(np.floor(q).astype(int), np.maximum(hi - 1, 0))
        f = q - i0
        i1 = np.minimum(i0 + 1, hi)
        ix0, iy0, ix1, iy1 = i0[..., 0], i0[..., 1], i1[..., 0], i1[..., 1]
        fx, fy = f[..., 0], f[..., 1]
        cells = np.stack([iy0 * self.nx + ix0, iy0 * self.nx + ix1, iy1 * self.nx + ix0,
                          iy1 * self.nx + ix1], axis=-1)
        weights = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=-1)
        return cells, weights

    def sector_of(self, direction: np.ndarray) -> np.ndarray:
        """Heading sector of direction vectors ``(..., 2)``."""
        ang = np.arctan2(direction[..., 1], direction[..., 0])
        width = 2 * np.pi / self.sectors
        return np.floor(np.mod(ang + 0.5 * width, 2 * np.pi) / width).astype(int) % self.sectors

    def sector_units(self) -> np.ndarray:
        """(sectors, 2) unit vectors of the sector centres."""
        ang = np.arange(self.sectors) * 2 * np.pi / self.sectors
        return np.column_stack([np.cos(ang), np.sin(ang)])

    def letter_edges(self) -> np.ndarray:
        return np.linspace(*self.letter_range, self.letters + 1)

    def letter_centres(self) -> np.ndarray:
        e = self.letter_edges()
        return 0.5 * (e[:-1] + e[1:])

    def letter_of(self, ratio: np.ndarray) -> np.ndarray:
        """Speed letter of ground speed / airspeed ratios (end letters take the overflow)."""
        inner = self.letter_edges()[1:-1]
        return np.searchsorted(inner, np.asarray(ratio), side="right")

    def still_air_letter(self) -> int:
        return int(self.letter_of(np.array(1.0)))


class LegSegments(NamedTuple):
    """Per-cell segments of n straight legs (M segments each, zero-length ones pad)."""

    cells: np.ndarray  # (n, M) cell index of each segment
    lengths: np.ndarray  # (n, M) segment lengths, m
    corners: np.ndarray  # (n, M, 4) cells around each segment's midpoint (bilinear)
    weights: np.ndarray  # (n, M, 4) bilinear weights of the corners
    unit: np.ndarray  # (n, 2) leg directions (zero for a zero-length leg)
    length: np.ndarray  # (n,) leg lengths, m


def segment_legs(grid: SiteGrid, p_from: np.ndarray, p_to: np.ndarray) -> LegSegments:
    """Cut each straight leg ``p_from[i] -> p_to[i]`` at the grid lines (vectorised)."""
    p0 = np.asarray(p_from, dtype=np.float64)
    p1 = np.asarray(p_to, dtype=np.float64)
    if p0.ndim != 2 or p0.shape[1] != 2 or p0.shape != p1.shape:
        raise InputError(f"legs: points_from and points_to must both be (n, 2), got {p0.shape}, {p1.shape}")
    if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(p1))):
        raise InputError("legs: points must be finite")
    d = p1 - p0
    length = np.linalg.norm(d, axis=1)
    xs = np.arange(1, grid.nx) * grid.cell_size[0]
    ys = np.arange(1, grid.ny) * grid.cell_size[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = (xs[None, :] - p0[:, :1]) / d[:, :1]
        ty = (ys[None, :] - p0[:, 1:]) / d[:, 1:]
    cuts = np.concatenate([np.zeros((len(p0), 1)), tx, ty, np.ones((len(p0), 1))], axis=1)
    cuts = np.sort(np.clip(np.nan_to_num(cuts, nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0), axis=1)
    mid = 0.5 * (cuts[:, :-1] + cuts[:, 1:])
    pts = p0[:, None, :] + mid[:, :, None] * d[:, None, :]
    unit = d / np.where(length > 0, length, 1.0)[:, None]
    corners, weights = grid.bilinear(pts)
    return LegSegments(cells=grid.cell_of(pts), lengths=np.diff(cuts, axis=1) * length[:, None],
                       corners=corners, weights=weights, unit=unit, length=length)


def ground_speed(w_par: np.ndarray, w_perp: np.ndarray, airspeed: float) -> tuple[np.ndarray, np.ndarray]:
    """Wind-triangle ground speed ``w_par + sqrt(v^2 - w_perp^2)`` floored at
    ``MIN_SPEED_RATIO * v``, and the mask of where the track can be held."""
    disc = airspeed**2 - w_perp**2
    g = w_par + np.sqrt(np.maximum(disc, 0.0))
    ok = (disc > 0) & (g > MIN_SPEED_RATIO * airspeed)
    return np.maximum(g, MIN_SPEED_RATIO * airspeed), ok


def wind_leg_times(seg: LegSegments, field: np.ndarray, airspeed: float) -> np.ndarray:
    """Leg times (S, n) in s of the segmented legs under cell winds ``field (S, C, 2)``:
    per segment, length / ground speed (:func:`ground_speed`) in the wind interpolated
    bilinearly between the cell centres at the segment's midpoint (a numba kernel: one
    pass over samples x legs x segments, no temporaries)."""
    f = np.ascontiguousarray(field, dtype=np.float64)
    if f.ndim != 3 or f.shape[2] != 2:
        raise InputError(f"cell winds must be (samples, cells, 2), got shape {f.shape}")
    return _leg_times_kernel(np.ascontiguousarray(seg.corners, dtype=np.int64),
                             np.ascontiguousarray(seg.weights, dtype=np.float64),
                             np.ascontiguousarray(seg.lengths, dtype=np.float64),
                             np.ascontiguousarray(seg.unit, dtype=np.float64), f, float(airspeed),
                             MIN_SPEED_RATIO * float(airspeed))


@numba.njit(cache=True, parallel=False)
def _leg_times_kernel(corners, weights, lengths, unit, field, airspeed, floor):  # noqa: ANN001, ANN202
    n, m = lengths.shape
    out = np.zeros((field.shape[0], n))
    v2 = airspeed * airspeed
    for s in range(field.shape[0]):
        for i in range(n):
            ux, uy = unit[i, 0], unit[i, 1]
            total = 0.0
            for j in range(m):
                if lengths[i, j] <= 0.0:
                    continue
                fx = 0.0
                fy = 0.0
                for k in range(4):
                    c = corners[i, j, k]
                    fx += weights[i, j, k] * field[s, c, 0]
                    fy += weights[i, j, k] * field[s, c, 1]
                w_par = fx * ux + fy * uy
                w_perp = ux * fy - uy * fx
                disc = v2 - w_perp * w_perp
                g = w_par + np.sqrt(disc if disc > 0.0 else 0.0)
                total += lengths[i, j] / (g if g > floor else floor)
            out[s, i] = total
    return out


def leg_wind_ratio(seg: LegSegments, field: np.ndarray, airspeed: float) -> np.ndarray:
    """(n,) wind ratio of each segmented leg under one cell wind field ``field (C, 2)``:
    the speed of the length-weighted mean wind along the leg (interpolated as in
    :func:`wind_leg_times`) over ``airspeed``; 0 for a zero-length leg (the regressor of
    the overhead's wind term, :mod:`hgm.leg_overhead`)."""
    f = np.asarray(field, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != 2:
        raise InputError(f"cell winds must be (cells, 2), got shape {f.shape}")
    w = np.einsum("nmk,nmkd->nmd", seg.weights, f[seg.corners])
    mean = np.einsum("nm,nmd->nd", seg.lengths, w) / np.where(seg.length > 0, seg.length, 1.0)[:, None]
    return np.linalg.norm(mean, axis=1) / float(airspeed)


def tour_legs(depot: np.ndarray, targets: np.ndarray,
              routes: list[list[int]] | list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The legs of closed tours depot -> targets[route] -> depot, concatenated.

    Returns (points_from (L, 2), points_to (L, 2), route index of each leg (L,)).
    Empty routes have no legs.
    """
    depot = np.asarray(depot, dtype=np.float64).reshape(2)
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
    froms, tos, owner = [], [], []
    for q, route in enumerate(routes):
        r = np.asarray(route, dtype=int).reshape(-1)
        if r.size == 0:
            continue
        if r.min() < 0 or r.max() >= len(targets):
            raise InputError(f"tour: route {q} names a target outside 0..{len(targets) - 1}")
        pts = np.vstack([depot, targets[r], depot])
        froms.append(pts[:-1])
        tos.append(pts[1:])
        owner.append(np.full(len(pts) - 1, q))
    if not froms:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=int)
    return np.vstack(froms), np.vstack(tos), np.concatenate(owner)


def sum_by_route(leg_times: np.ndarray, owner: np.ndarray, n_routes: int) -> np.ndarray:
    """(S, L) leg times -> (S, Q) tour times (0 for empty routes)."""
    out = np.zeros((leg_times.shape[0], n_routes))
    np.add.at(out.T, owner, leg_times.T)
    return out
