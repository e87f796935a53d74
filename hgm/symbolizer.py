"""The symbolizer: demonstrations -> mission, route and motion words (paper 3.2).

Fitted once on the demonstrations (:func:`hgm.demo_words.fit_symbolizer`), then applied unchanged
to unseen missions. Every encoder is vectorised numpy over a leading batch axis.

Mission word (one UAV's subset ``C_q``, the paper's ``W^(mission)_q``):
``(share_bin, span_bin, radial_bin)`` or EMPTY, where share = ``|C_q| Q / N``,
span = the smallest arc around the depot holding the subset times ``Q / 2 pi`` and
radial = mean depot distance of the subset over that of all targets. Bin edges are
quantiles of the demonstrations. The mission phrase is the multiset of words.

Route word (``W^(route)_q``, order ``pi_q``): one transition symbol per visited city,
``(rank, turn, radial)``: rank of the next city's distance from the current position
among the UAV's remaining cities; signed turn from the current heading (the last
leg; at the depot the direction to the subset's centroid); whether it moves away
from the depot. Context: (span bin of the mission word, remaining-count bin,
previous symbol or START), which couples the route level to the mission level.

Motion letters: legs are cut into segments of about ``segment_steps`` recorded
samples, described by ``phi(gamma) = (speed / v_max, heading rate / phi_max,
curvature * d0, clearance / d0)``. A segment is *repulsive* when the ratio of its
repulsive to attractive potential energy (paper eq. 3 over U_att) exceeds
``rep_ratio``; attractive and repulsive segments are clustered separately by k-means,
so each letter carries one label. A motion word is the letter sequence of a leg;
its context is (the leg's route symbol or RETURN, threat flag, previous letter).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_fields, check_integers
from hgm.errors import InputError
from hgm.letters import CONTEXT_SHAPE, MissionGeometry, wrap_angle

#: Number of motion features.
N_FEATURES = 4
FEATURE_NAMES = ("speed", "heading_rate", "curvature", "clearance")
#: Clearances are clipped at this many d0 (beyond it nothing repels).
CLEARANCE_CAP = 4.0


@dataclass(frozen=True)
class SymbolizerConfig:
    """Vocabulary sizes and bins of the symbolizer (all validated)."""

    n_sectors: int = 8
    ring_edges: tuple[float, ...] = (0.6, 1.2)
    share_bins: int = 4
    span_bins: int = 4
    radial_bins: int = 3
    rank_bins: int = 4
    turn_edges: tuple[float, ...] = (-math.pi / 2, -math.pi / 6, math.pi / 6, math.pi / 2)
    remaining_edges: tuple[int, ...] = (2, 5)
    segment_steps: int = 10
    attractive_letters: int = 6
    repulsive_letters: int = 4
    rep_ratio: float = 0.005
    threat_radius: float = 2.0
    kmeans_iter: int = 25
    kmeans_max_segments: int = 200_000

    def __post_init__(self) -> None:
        check_integers(self, "symbolizer config", dict.fromkeys(
            ("n_sectors", "share_bins", "span_bins", "radial_bins", "rank_bins", "segment_steps",
             "attractive_letters", "repulsive_letters", "kmeans_iter", "kmeans_max_segments"),
            (1, None)))
        for key in ("ring_edges", "turn_edges", "remaining_edges"):
            v = tuple(getattr(self, key))
            object.__setattr__(self, key, v)
            if any(b <= a for a, b in zip(v, v[1:], strict=False)):
                raise InputError(f"symbolizer config {key!r} must increase, got {list(v)}")
        check_fields(self, "symbolizer config", "positive", ("rep_ratio", "threat_radius"))

    @property
    def n_turn(self) -> int:
        return len(self.turn_edges) + 1

    @property
    def n_remaining(self) -> int:
        return len(self.remaining_edges) + 1

    @property
    def k_mission(self) -> int:
        """Mission vocabulary size (share x span x radial words + EMPTY)."""
        return self.share_bins * self.span_bins * self.radial_bins + 1

    @property
    def k_route(self) -> int:
        """Transition-symbol vocabulary size (rank x turn x radial)."""
        return self.rank_bins * self.n_turn * 2

    @property
    def k_motion(self) -> int:
        return self.attractive_letters + self.repulsive_letters

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def config_from_json(data: dict[str, Any]) -> SymbolizerConfig:
    """Inverse of :meth:`SymbolizerConfig.to_json` (InputError on unknown keys)."""
    known = set(SymbolizerConfig.__dataclass_fields__)
    bad = sorted(set(data) - known)
    if bad:
        raise InputError(f"symbolizer config has unknown key {bad[0]!r}")
    kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return SymbolizerConfig(**kw)


class RouteState(NamedTuple):
    """State of incremental route construction for ``B`` candidates.

    pos (B, 2) current position; heading (B, 2) unit; remaining (B, N) bool;
    prev (B,) previous transition symbol (K_route = START); span (B,) span bin.
    """

    pos: np.ndarray
    heading: np.ndarray
    remaining: np.ndarray
    prev: np.ndarray
    span: np.ndarray


class Segments(NamedTuple):
    """Motion segments of ``R`` flown rows (mission x UAV), concatenated.

    row (S,), leg (S,), features (S, 4), ratio (S,) = sum U_rep / sum U_att,
    clearance (S,) minimum clearance / d0.
    """

    row: np.ndarray
    leg: np.ndarray
    features: np.ndarray
    ratio: np.ndarray
    clearance: np.ndarray


@dataclass(frozen=True)
class Symbolizer:
    """A fitted symbolizer: configuration plus the vocabularies learned from demonstrations.

    share_edges, span_edges, radial_edges: mission-word bin edges; feature_mean,
    feature_std (4,): motion feature scaling; centroids (K_mot, 4) standardised
    k-means centroids, letters ``0..K_att-1`` attractive, the rest repulsive.
    """

    config: SymbolizerConfig
    share_edges: np.ndarray
    span_edges: np.ndarray
    radial_edges: np.ndarray
    feature_mean: np.ndarray
    feature_std: np.ndarray
    centroids: np.ndarray

    def __post_init__(self) -> None:
        c = self.config
        for name, n in (("share_edges", c.share_bins), ("span_edges", c.span_bins),
                        ("radial_edges", c.radial_bins)):
            if np.asarray(getattr(self, name)).shape != (n - 1,):
                raise InputError(f"symbolizer {name} must have {n - 1} entries")
        if np.asarray(self.centroids).shape != (c.k_motion, N_FEATURES):
            raise InputError(f"symbolizer centroids must have shape ({c.k_motion}, {N_FEATURES})")

    # ------------------------------------------------------------------ vocabularies
    @property
    def letter_repulsive(self) -> np.ndarray:
        """(K_mot,) bool: which motion letters are repulsive."""
        k = self.config.attractive_letters
        return np.arange(self.config.k_motion) >= k

    @property
    def letter_centroids(self) -> np.ndarray:
        """(K_mot, 4) letter centroids in feature units (speed/v_max, rate/phi_max, curv*d0, clear/d0)."""
        return self.centroids * self.feature_std + self.feature_mean

    def mission_symbol_names(self) -> tuple[str, ...]:
        c = self.config
        names = [f"share{a}-span{b}-rad{r}" for a in range(c.share_bins)
                 for b in range(c.span_bins) for r in range(c.radial_bins)]
        return (*names, "EMPTY")

    def route_symbol_names(self) -> tuple[str, ...]:
        c = self.config
        return tuple(f"rank{r}-turn{t}-{'out' if o else 'in'}"
                     for r in range(c.rank_bins) for t in range(c.n_turn) for o in range(2))

    def motion_symbol_names(self) -> tuple[str, ...]:
        k = self.config.attractive_letters
        return tuple(f"A{i}" for i in range(k)) + tuple(
            f"R{i}" for i in range(self.config.repulsive_letters))

    def context_shapes(self) -> dict[str, tuple[int, ...]]:
        c = self.config
        return {
            "mission": CONTEXT_SHAPE,
            "route": (c.span_bins, c.n_remaining, c.k_route + 1),
            "motion": (c.k_route + 1, 2, c.k_motion + 1),
        }

    # ------------------------------------------------------------------ mission level
    def mission_words(self, feats: np.ndarray, empty: np.ndarray) -> np.ndarray:
        """Mission word indices from features (..., 3) and EMPTY flags (...)."""
        c = self.config
        share = np.digitize(feats[..., 0], self.share_edges)
        span = np.digitize(np.nan_to_num(feats[..., 1]), self.span_edges)
        rad = np.digitize(np.nan_to_num(feats[..., 2]), self.radial_edges)
        w = (share * c.span_bins + span) * c.radial_bins + rad
        return np.where(empty, c.k_mission - 1, w).astype(np.int32)

    def span_bin(self, span: np.ndarray) -> np.ndarray:
        return np.digitize(np.nan_to_num(span), self.span_edges).astype(np.int32)

    # ------------------------------------------------------------------ route level
    def route_events(
        self, g: MissionGeometry, rows: np.ndarray, orders: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ctx, sym, valid), each (B, L), of visiting orders (B, L) on missions ``rows`` (B,)."""
        c = self.config
        orders = np.asarray(orders)
        rows = np.asarray(rows)
        ok = orders >= 0
        n = g.targets.shape[1]
        member = np.zeros((orders.shape[0], n), dtype=bool)
        bi, li = np.nonzero(ok)
        member[bi, orders[bi, li]] = True
        span = subset_span(g.angle[rows], member) * g.n_uavs[rows] / (2 * np.pi)
        span_bin = self.span_bin(span)
        sym, remaining = route_symbols(g.depot[rows], g.targets[rows], orders, c.turn_edges,
                                       c.rank_bins)
        prev = np.concatenate([np.full((orders.shape[0], 1), c.k_route), sym[:, :-1]], axis=1)
        prev = np.where(prev < 0, c.k_route, prev)
        rem_bin = np.digitize(remaining, c.remaining_edges)
        ctx = np.ravel_multi_index(
            (np.broadcast_to(span_bin[:, None], sym.shape), rem_bin, prev),
            self.context_shapes()["route"])
        return (np.where(ok, ctx, 0).astype(np.int32), np.where(ok, sym, 0).astype(np.int32), ok)

    def route_start(self, g: MissionGeometry, member: np.ndarray) -> RouteState:
        """Initial :class:`RouteState` of subsets ``member`` (B, N) bool on one mission."""
        member = np.asarray(member, dtype=bool)
        b = member.shape[0]
        span = subset_span(np.broadcast_to(g.angle[0], member.shape), member) \
            * g.n_uavs[0] / (2 * np.pi)
        heading = start_heading(np.broadcast_to(g.depot[0], (b, 2)),
                                np.broadcast_to(g.targets[0], member.shape + (2,)), member)
        return RouteState(np.broadcast_to(g.depot[0], (b, 2)).copy(), heading, member.copy(),
                          np.full(b, self.config.k_route, dtype=np.int32), self.span_bin(span))

    def next_symbols(self, g: MissionGeometry, st: RouteState) -> np.ndarray:
        """(B, N) transition symbol each remaining city would emit if visited next; -1 otherwise."""
        c = self.config
        t = g.targets[0][None]  # (1, N, 2)
        d = t - st.pos[:, None, :]
        dist = np.sqrt((d**2).sum(-1))
        big = np.where(st.remaining, dist, np.inf)
        rank = (big[:, None, :] < dist[:, :, None]).sum(-1)
        turn = np.arctan2(st.heading[:, None, 0] * d[..., 1] - st.heading[:, None, 1] * d[..., 0],
                          st.heading[:, None, 0] * d[..., 0] + st.heading[:, None, 1] * d[..., 1])
        cur_r = np.sqrt(((st.pos - g.depot[0]) ** 2).sum(-1))
        out = g.radius[0][None] > cur_r[:, None] + 1e-9
        sym = route_symbol(rank, np.digitize(turn, c.turn_edges), out, c.rank_bins, c.n_turn)
        return np.where(st.remaining, sym, -1).astype(np.int32)

    def route_context_of(self, st: RouteState) -> np.ndarray:
        """(B,) flat route context of the next transition from state ``st``."""
        rem = np.digitize(st.remaining.sum(1), self.config.remaining_edges)
        return np.ravel_multi_index((st.span, rem, st.prev),
                                    self.context_shapes()["route"]).astype(np.int32)

    def route_advance(self, g: MissionGeometry, st: RouteState, city: np.ndarray,
                      sym: np.ndarray) -> RouteState:
        """State after visiting ``city`` (B,) that emitted ``sym`` (B,)."""
        city = np.asarray(city)
        new = g.targets[0][city]
        step = new - st.pos
        norm = np.sqrt((step**2).sum(-1, keepdims=True))
        heading = np.where(norm > 1e-9, step / np.maximum(norm, 1e-12), st.heading)
        remaining = st.remaining.copy()
        remaining[np.arange(city.shape[0]), city] = False
        return RouteState(new, heading, remaining, np.asarray(sym, dtype=np.int32), st.span)

    # ------------------------------------------------------------------ motion level
    def motion_letters(self, seg: Segments) -> np.ndarray:
        """Letter of each segment: nearest centroid within its label group, (S,) int32."""
        from scipy.cluster.vq import vq

        k = self.config.attractive_letters
        z = (seg.features - self.feature_mean) / self.feature_std
        rep = seg.ratio > self.config.rep_ratio
        out = np.empty(z.shape[0], dtype=np.int32)
        if (~rep).any():
            out[~rep] = vq(z[~rep], self.centroids[:k], check_finite=False)[0]
        if rep.any():
            out[rep] = vq(z[rep], self.centroids[k:], check_finite=False)[0] + k
        return out

    def motion_context(self, leg_symbol: np.ndarray, threat: np.ndarray,
                       prev_letter: np.ndarray) -> np.ndarray:
        """Flat motion context; leg_symbol K_route = return leg, prev_letter K_mot = START."""
        return np.ravel_multi_index(
            (np.asarray(leg_symbol), np.asarray(threat, dtype=int), np.asarray(prev_letter)),
            self.context_shapes()["motion"]).astype(np.int32)

    def motion_events(self, seg: Segments, leg_symbols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ctx, sym) of segments; ``leg_symbols`` (S,) is each segment's leg route symbol."""
        letters = self.motion_letters(seg)
        first = np.ones(letters.shape[0], dtype=bool)
        first[1:] = (seg.row[1:] != seg.row[:-1]) | (seg.leg[1:] != seg.leg[:-1])
        prev = np.where(first, self.config.k_motion, np.roll(letters, 1))
        threat = seg.clearance < self.config.threat_radius
        return self.motion_context(leg_symbols, threat, prev), letters

    # ------------------------------------------------------------------ files
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"share_edges": np.asarray(self.share_edges, dtype=np.float64),
                "span_edges": np.asarray(self.span_edges, dtype=np.float64),
                "radial_edges": np.asarray(self.radial_edges, dtype=np.float64),
                "feature_mean": np.asarray(self.feature_mean, dtype=np.float64),
                "feature_std": np.asarray(self.feature_std, dtype=np.float64),
                "centroids": np.asarray(self.centroids, dtype=np.float64)}

    def config_json(self) -> str:
        return json.dumps(self.config.to_json())


# ---------------------------------------------------------------------- pure encoders
def mission_features(g: MissionGeometry, rows: np.ndarray, assignment: np.ndarray,
                     n_uavs: int) -> tuple[np.ndarray, np.ndarray]:
    """Mission-word features (B, Q, 3) = (share, span, radial) and EMPTY flags (B, Q).

    ``assignment`` (B, N): UAV of each target of mission ``rows[b]`` (-1 = padding).
    """
    assignment = np.asarray(assignment)
    rows = np.asarray(rows)
    member = assignment[:, None, :] == np.arange(n_uavs)[None, :, None]  # (B, Q, N)
    cnt = member.sum(-1)
    n_t = g.n_targets[rows][:, None]
    q = g.n_uavs[rows][:, None]
    share = cnt * q / np.maximum(n_t, 1)
    ang = np.broadcast_to(g.angle[rows][:, None, :], member.shape)
    span = subset_span(ang, member) * q / (2 * np.pi)
    rad = np.where(member, g.radius[rows][:, None, :], 0.0).sum(-1) / np.maximum(cnt, 1)
    rad = rad / g.radius_scale[rows][:, None]
    return np.stack([share, span, rad], axis=-1), cnt == 0


def subset_span(angle: np.ndarray, member: np.ndarray) -> np.ndarray:
    """Smallest arc (rad) around the depot containing the members' bearings, (...,).

    0 for a single city, NaN for an empty subset. ``angle`` and ``member`` (..., N).
    """
    a = np.where(member, angle, np.nan)
    s = np.sort(a, axis=-1)
    cnt = member.sum(-1)
    gaps = np.diff(s, axis=-1)
    idx = np.arange(gaps.shape[-1])
    gaps = np.where(idx < (cnt[..., None] - 1), gaps, -np.inf)
    last = np.take_along_axis(s, np.maximum(cnt - 1, 0)[..., None], axis=-1)[..., 0]
    wrap = s[..., 0] + 2 * np.pi - last
    max_gap = np.maximum(gaps.max(-1, initial=-np.inf), wrap)
    span = 2 * np.pi - max_gap
    span = np.where(cnt == 1, 0.0, span)
    return np.where(cnt == 0, np.nan, np.maximum(span, 0.0))


def start_heading(depot: np.ndarray, targets: np.ndarray, member: np.ndarray) -> np.ndarray:
    """Unit direction depot -> subset centroid (B, 2); +x where undefined."""
    cnt = np.maximum(member.sum(-1, keepdims=True), 1)
    cen = np.where(member[..., None], targets, 0.0).sum(-2) / cnt
    d = cen - depot
    n = np.sqrt((d**2).sum(-1, keepdims=True))
    return np.where(n > 1e-9, d / np.maximum(n, 1e-12), np.array([1.0, 0.0]))


def route_symbol(rank: np.ndarray, turn_bin: np.ndarray, out: np.ndarray, rank_bins: int,
                 n_turn: int) -> np.ndarray:
    """Route transition symbol of a city: ``(min(rank, rank_bins - 1) * n_turn + turn_bin)
    * 2 + outward`` (the numba route kernel of the planner computes the same, tested)."""
    r = np.minimum(rank, rank_bins - 1)
    return (r * n_turn + turn_bin) * 2 + out.astype(int)


def route_symbols(depot: np.ndarray, targets: np.ndarray, orders: np.ndarray,
                  turn_edges: tuple[float, ...], rank_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Transition symbols (B, L) (-1 on padding) and remaining counts (B, L) of orders.

    depot (B, 2), targets (B, N, 2), orders (B, L) target indices, -1 padded at the end.
    """
    b, length = orders.shape
    n = targets.shape[1]
    ok = orders >= 0
    o = np.where(ok, orders, 0)
    bidx = np.arange(b)[:, None]
    pts = targets[bidx, o]  # (B, L, 2)
    cur = np.concatenate([depot[:, None, :], pts[:, :-1]], axis=1)
    prv = np.concatenate([depot[:, None, :], depot[:, None, :], pts[:, :-2]], axis=1)[:, :length]
    member = np.zeros((b, n), dtype=bool)
    bi, li = np.nonzero(ok)
    member[bi, orders[bi, li]] = True
    h0 = start_heading(depot, targets, member)
    h = cur - prv
    hn = np.sqrt((h**2).sum(-1, keepdims=True))
    h = np.where(hn > 1e-9, h / np.maximum(hn, 1e-12), h0[:, None, :])
    h[:, 0] = h0
    d = pts - cur
    turn = np.arctan2(h[..., 0] * d[..., 1] - h[..., 1] * d[..., 0],
                      h[..., 0] * d[..., 0] + h[..., 1] * d[..., 1])
    r_next = np.sqrt(((pts - depot[:, None]) ** 2).sum(-1))
    r_cur = np.sqrt(((cur - depot[:, None]) ** 2).sum(-1))
    out = r_next > r_cur + 1e-9
    # rank of the chosen city's distance among the remaining ones
    pos_in = np.full((b, n), length)
    pos_in[bi, orders[bi, li]] = li
    remaining = member[:, None, :] & (pos_in[:, None, :] >= np.arange(length)[None, :, None])
    dist = np.sqrt(((targets[:, None, :, :] - cur[:, :, None, :]) ** 2).sum(-1))  # (B, L, N)
    chosen = np.sqrt((d**2).sum(-1))
    rank = (remaining & (dist < chosen[..., None] - 1e-9)).sum(-1)
    n_rem = remaining.sum(-1)
    sym = route_symbol(rank, np.digitize(turn, turn_edges), out, rank_bins, len(turn_edges) + 1)
    return np.where(ok, sym, -1), np.where(ok, n_rem, 0)


def motion_segments(pos: np.ndarray, vel: np.ndarray, u_att: np.ndarray, u_rep: np.ndarray,
                    leg: np.ndarray, clearance: np.ndarray, dt: float, v_max: np.ndarray,
                    phi_max: np.ndarray, d0: np.ndarray, segment_steps: int) -> Segments:
    """Cut flown rows into segments and compute their features (see module docstring).

    pos, vel (R, T, 2); u_att, u_rep, leg, clearance (R, T) (clearance in metres);
    v_max, phi_max, d0 (R,). Steps with ``leg < 0`` (on the ground) are ignored.
    """
    r, t = leg.shape
    active = leg >= 0
    speed = np.sqrt((vel**2).sum(-1))
    heading = np.arctan2(vel[..., 1], vel[..., 0])
    dphi = np.zeros((r, t))
    dphi[:, 1:] = np.abs(wrap_angle(heading[:, 1:] - heading[:, :-1]))
    same = np.zeros((r, t), dtype=bool)
    same[:, 1:] = (leg[:, 1:] == leg[:, :-1]) & active[:, :-1]
    dphi = np.where(same & (speed > 1e-6), dphi, 0.0)
    start = active & ~same
    # flatten active steps in time order per row
    ri, ti = np.nonzero(active)
    st = start[ri, ti]
    run = np.cumsum(st) - 1
    run_len = np.bincount(run)
    run_first = np.flatnonzero(st)
    within = np.arange(ri.size) - run_first[run]
    nseg = np.maximum(1, np.rint(run_len / segment_steps)).astype(int)
    seg_in_run = (within * nseg[run]) // run_len[run]
    seg_start = st.copy()
    seg_start[1:] |= seg_in_run[1:] != seg_in_run[:-1]
    first = np.flatnonzero(seg_start)
    cnt = np.diff(np.append(first, ri.size))

    def seg_sum(x: np.ndarray) -> np.ndarray:
        return np.add.reduceat(x[ri, ti], first) if first.size else np.zeros(0)

    row = ri[first]
    mean_speed = seg_sum(speed) / cnt / v_max[row]
    rate = seg_sum(dphi) / cnt / dt / phi_max[row]
    length = seg_sum(speed * dt)
    curv = seg_sum(dphi) / np.maximum(length, 1e-6) * d0[row]
    clear = (np.minimum.reduceat(clearance[ri, ti], first) if first.size else np.zeros(0))
    clear = np.clip(clear / d0[row], 0.0, CLEARANCE_CAP)
    ratio = seg_sum(u_rep) / np.maximum(seg_sum(u_att), 1e-12)
    feats = np.stack([mean_speed, rate, curv, clear], axis=-1) if first.size else \
        np.zeros((0, N_FEATURES))
    return Segments(row, leg[ri, ti][first], feats, ratio, clear)


def step_clearance(pos: np.ndarray, leg: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Clearance (m) of every UAV at every sample: min distance to the other airborne UAVs
    and to static obstacle boundaries; ``pos`` (M, Q, T, 2), ``leg`` (M, Q, T),
    ``obstacles`` (M, K, 3) with radius <= 0 as padding. Returns (M, Q, T)."""
    active = leg >= 0
    d = np.sqrt(((pos[:, :, None] - pos[:, None, :]) ** 2).sum(-1))  # (M, Q, Q, T)
    q = pos.shape[1]
    pair = active[:, :, None] & active[:, None, :] & ~np.eye(q, dtype=bool)[None, :, :, None]
    out = np.where(pair, d, np.inf).min(axis=2)
    if obstacles.shape[1]:
        c = obstacles[:, None, None, :, :2]  # (M, 1, 1, K, 2)
        do = np.sqrt(((pos[:, :, :, None, :] - c) ** 2).sum(-1)) - obstacles[:, None, None, :, 2]
        do = np.where(obstacles[:, None, None, :, 2] > 0, do, np.inf).min(-1)
        out = np.minimum(out, do)
    return np.minimum(out, 1e9)


def quantile_edges(x: np.ndarray, n_bins: int) -> np.ndarray:
    """Interior quantile edges (n_bins - 1,) of the finite values of ``x``."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if n_bins == 1:
        return np.zeros(0)
    if x.size == 0:
        raise InputError("no demonstrations to fit the symbolizer's bins on")
    return np.quantile(x, np.arange(1, n_bins) / n_bins)


def fit_letters(seg: Segments, config: SymbolizerConfig, seed: int) -> tuple[np.ndarray, ...]:
    """k-means motion alphabet: (feature_mean, feature_std, centroids (K_mot, 4))."""
    from scipy.cluster.vq import kmeans2

    if seg.features.shape[0] == 0:
        raise InputError("the demonstrations hold no motion samples to fit motion letters on")
    rng = np.random.default_rng(seed)
    mean = seg.features.mean(0)
    std = np.maximum(seg.features.std(0), 1e-6)
    z = (seg.features - mean) / std
    rep = seg.ratio > config.rep_ratio
    groups = []
    for mask, k in ((~rep, config.attractive_letters), (rep, config.repulsive_letters)):
        pts = z[mask]
        if pts.shape[0] > config.kmeans_max_segments:
            pts = pts[rng.choice(pts.shape[0], config.kmeans_max_segments, replace=False)]
        if pts.shape[0] == 0:
            # no segment of this kind: letters exist but never occur (far from any data)
            cen = np.full((k, N_FEATURES), 0.0) + 10.0 * (1 + np.arange(k))[:, None]
        elif np.unique(pts, axis=0).shape[0] <= k:
            u = np.unique(pts, axis=0)
            cen = u[np.arange(k) % u.shape[0]] + 1e-3 * np.arange(k)[:, None]
        else:
            cen, _ = kmeans2(pts, k, iter=config.kmeans_iter, minit="++",
                             seed=np.random.default_rng(rng.integers(2**31)))
        cen = cen[np.lexsort((cen[:, 1], cen[:, 0]))]  # deterministic order: by speed
        groups.append(cen)
    return mean, std, np.vstack(groups)
