"""Demonstrations file -> words on the three levels (the symbolizer applied to data).

Reads a demonstrations :class:`xarray.Dataset` (schema ``hgm.demos`` v1, written by
:mod:`hgm.sim.demos`) in chunks of missions, extracts the raw per-mission
quantities once (:func:`extract`), fits the symbolizer's vocabularies on them
(:func:`fit_symbolizer`) and turns them into (context, symbol) events
(:func:`encode`). Everything is vectorised numpy over the missions of a chunk.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.letters import CONTEXT_SHAPE, geometry
from hgm.symbolizer import (
    Segments,
    Symbolizer,
    SymbolizerConfig,
    fit_letters,
    mission_features,
    motion_segments,
    quantile_edges,
    route_symbols,
    step_clearance,
)

REQUIRED_VARS = ("depot", "targets", "n_targets", "n_uavs", "v_max", "phi_max", "d0",
                 "assignment", "route", "route_len", "motion_pos", "motion_vel", "motion_u_att",
                 "motion_u_rep", "motion_leg")


class RawDemos(NamedTuple):
    """Symbolizer-independent quantities of ``M`` demonstrations (Q = max UAVs, L = max stops).

    mission_ctx (M,); features (M, Q, 3) mission-word features; empty (M, Q); uav_ok (M, Q)
    (q < n_uavs); route_sym (M, Q, L) transition symbols (-1 pad); remaining (M, Q, L);
    span (M, Q) span ratio of each subset; route_len (M, Q); segments (row = m * Q + q).
    """

    mission_ctx: np.ndarray
    features: np.ndarray
    empty: np.ndarray
    uav_ok: np.ndarray
    route_sym: np.ndarray
    remaining: np.ndarray
    span: np.ndarray
    route_len: np.ndarray
    segments: Segments


class DemoWords(NamedTuple):
    """Events of every level; ``*_mission`` gives each event's mission index (for splits).

    mission_sym (M, Q) (-1 for absent UAVs); route_sym (M, Q, L) (-1 pad);
    levels: dict level -> (ctx (E,), sym (E,), mission (E,)); motion_word_id (E_mot,)
    groups motion events into legs (one motion word per leg).
    """

    mission_sym: np.ndarray
    route_sym: np.ndarray
    levels: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    motion_word_id: np.ndarray


def _check(ds: Any) -> None:
    missing = [v for v in REQUIRED_VARS if v not in ds.variables]
    if missing:
        raise InputError(f"demonstrations lack variable {missing[0]!r}")
    if ds.sizes.get("mission", 0) == 0:
        raise InputError("demonstrations file holds no missions")
    qmax = int(np.asarray(ds["n_uavs"]).max())
    if qmax > CONTEXT_SHAPE[0]:
        raise InputError(f"demonstrations have missions with {qmax} UAVs; the world model's "
                         f"vocabulary covers at most {CONTEXT_SHAPE[0]}")


def extract(ds: Any, config: SymbolizerConfig, chunk: int = 256) -> RawDemos:
    """Raw per-mission quantities of all demonstrations in ``ds`` (see :class:`RawDemos`)."""
    _check(ds)
    m_total = int(ds.sizes["mission"])
    dt = float(ds.attrs.get("dt", 1.0))
    parts: list[dict[str, Any]] = []
    seg_parts: list[Segments] = []
    q_all = int(ds.sizes["uav"])
    for lo in range(0, m_total, chunk):
        sl = slice(lo, min(lo + chunk, m_total))
        d = {k: np.asarray(ds[k].isel(mission=sl).values) for k in REQUIRED_VARS}
        obst = (np.asarray(ds["obstacles"].isel(mission=sl).values) if "obstacles" in ds
                else np.zeros((d["depot"].shape[0], 0, 3)))
        if "n_obstacles" in ds and obst.shape[1]:
            k_ok = np.arange(obst.shape[1])[None] < np.asarray(ds["n_obstacles"].isel(mission=sl))[:, None]
            obst = np.where(k_ok[..., None], obst, 0.0)
        obst = np.nan_to_num(obst)
        m = d["depot"].shape[0]
        n_t = d["n_targets"].astype(int)
        valid = np.arange(d["targets"].shape[1])[None] < n_t[:, None]
        tg = np.nan_to_num(d["targets"].astype(float))
        g = geometry(d["depot"], tg, valid, d["n_uavs"].astype(int), d["v_max"], d["phi_max"],
                     d["d0"])
        rows = np.arange(m)
        assign = np.where(valid, d["assignment"], -1).astype(int)
        feats, empty = mission_features(g, rows, assign, q_all)
        uav_ok = np.arange(q_all)[None] < d["n_uavs"][:, None]
        route = d["route"].astype(int)
        rl = d["route_len"].astype(int)
        route = np.where(np.arange(route.shape[2])[None, None] < rl[..., None], route, -1)
        flat = route.reshape(m * q_all, -1)
        mrow = np.repeat(rows, q_all)
        sym, rem = route_symbols(g.depot[mrow], g.targets[mrow], flat, config.turn_edges,
                                 config.rank_bins)
        span = feats[..., 1]
        parts.append(dict(ctx=g.context, feats=feats, empty=empty, uav_ok=uav_ok,
                          sym=sym.reshape(m, q_all, -1), rem=rem.reshape(m, q_all, -1), span=span,
                          rl=rl))
        pos = np.nan_to_num(d["motion_pos"].astype(float))
        leg = np.where(np.isfinite(d["motion_u_att"]), d["motion_leg"], -1).astype(int)
        clear = step_clearance(pos, leg, obst)
        t = pos.shape[2]
        seg = motion_segments(
            pos.reshape(m * q_all, t, 2), np.nan_to_num(d["motion_vel"].astype(float)).reshape(
                m * q_all, t, 2),
            np.nan_to_num(d["motion_u_att"].astype(float)).reshape(m * q_all, t),
            np.nan_to_num(d["motion_u_rep"].astype(float)).reshape(m * q_all, t),
            leg.reshape(m * q_all, t), clear.reshape(m * q_all, t), dt,
            np.repeat(g.v_max, q_all), np.repeat(g.phi_max, q_all), np.repeat(g.d0, q_all),
            config.segment_steps)
        seg_parts.append(seg._replace(row=seg.row + lo * q_all))
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k not in ("sym", "rem")}
    lmax = max(p["sym"].shape[2] for p in parts)

    def pad(a: np.ndarray, fill: int) -> np.ndarray:
        return np.pad(a, ((0, 0), (0, 0), (0, lmax - a.shape[2])), constant_values=fill)

    sym = np.concatenate([pad(p["sym"], -1) for p in parts])
    rem = np.concatenate([pad(p["rem"], 0) for p in parts])
    segs = Segments(*(np.concatenate([getattr(s, f) for s in seg_parts])
                      for f in Segments._fields))
    return RawDemos(cat["ctx"], cat["feats"], cat["empty"], cat["uav_ok"], sym, rem, cat["span"],
                    cat["rl"], segs)


def fit_symbolizer(raw: RawDemos, config: SymbolizerConfig, seed: int = 0) -> Symbolizer:
    """Fit the mission-word bin edges and the motion alphabet on raw demonstrations."""
    ok = raw.uav_ok & ~raw.empty
    f = raw.features[ok]
    mean, std, cen = fit_letters(raw.segments, config, seed)
    return Symbolizer(config, quantile_edges(f[:, 0], config.share_bins),
                      quantile_edges(f[:, 1], config.span_bins),
                      quantile_edges(f[:, 2], config.radial_bins), mean, std, cen)


def encode(raw: RawDemos, sym: Symbolizer) -> DemoWords:
    """(context, symbol) events of every level from raw demonstrations."""
    c = sym.config
    m, q, length = raw.route_sym.shape
    words = sym.mission_words(raw.features, raw.empty)
    words = np.where(raw.uav_ok, words, -1)
    mi = np.broadcast_to(np.arange(m)[:, None], (m, q))
    ok = raw.uav_ok
    msn = (np.broadcast_to(raw.mission_ctx[:, None], (m, q))[ok], words[ok], mi[ok])
    # route events
    span_bin = sym.span_bin(raw.span)
    rs = raw.route_sym
    prev = np.concatenate([np.full((m, q, 1), c.k_route), rs[..., :-1]], axis=2)
    prev = np.where(prev < 0, c.k_route, prev)
    rem_bin = np.digitize(raw.remaining, c.remaining_edges)
    valid = (rs >= 0) & ok[..., None]
    ctx = np.ravel_multi_index((np.broadcast_to(span_bin[..., None], rs.shape), rem_bin,
                                np.where(valid, prev, 0)), sym.context_shapes()["route"])
    mi3 = np.broadcast_to(np.arange(m)[:, None, None], rs.shape)
    rte = (ctx[valid], rs[valid], mi3[valid])
    # motion events
    seg = raw.segments
    mm, qq = np.divmod(seg.row, q)
    leg = seg.leg
    rl = raw.route_len[mm, qq]
    inner = leg < rl
    leg_sym = np.where(inner, rs[mm, qq, np.minimum(leg, length - 1)], c.k_route)
    leg_sym = np.where(leg_sym < 0, c.k_route, leg_sym)
    mctx, msym = sym.motion_events(seg, leg_sym)
    first = np.ones(seg.row.shape[0], dtype=bool)
    first[1:] = (seg.row[1:] != seg.row[:-1]) | (seg.leg[1:] != seg.leg[:-1])
    word_id = np.cumsum(first) - 1
    levels = {"mission": tuple(np.asarray(a, dtype=np.int32) for a in msn),
              "route": tuple(np.asarray(a, dtype=np.int32) for a in rte),
              "motion": (mctx, msym, mm.astype(np.int32))}
    return DemoWords(words, np.where(valid, rs, -1), levels, word_id)  # type: ignore[arg-type]
