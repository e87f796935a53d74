"""Diagnostics of the site level (issue 10, item 5): the learned wind map, posterior
predictive checks of held-out leg times, and the latent field's convergence.

- :func:`wind_map`: per cell the posterior mean wind (vector, speed, direction) and its
  posterior sd per component, from the draws ``f_s(c)`` of :class:`~hgm.site_level.SiteLevel`.
- :func:`save_wind_map`: the map as a figure: quiver of the mean wind over its speed, the
  posterior sd beside it, and the true wind of a site as a third panel only when one is
  given (evaluation display: the truth is sampled at the cell centres with
  :func:`hgm.sim.site.wind_at`, never fed back into the model); :func:`map_rmse` the
  learned mean's RMSE against that truth.
- :func:`log_legs` / :func:`leg_time_check`: held-out flight logs cut into straight chunks
  of about ``span`` seconds between GNSS fixes; their observed durations against the
  level's predictive leg-time distribution (``SiteLevel.leg_times`` without its per-leg
  overhead: the chunks follow the flown track): median prediction,
  relative error and the share of observed durations inside the central 90 % interval.
- :func:`site_summary`: a small JSON-ready dict for ``summary.json`` (r_hat / bulk ESS /
  divergences of the latent field from the level's diagnostics, the map's ranges).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.flight_log import FlightLog


class WindMap(NamedTuple):
    """The learned wind per cell, arrays (ny, nx) over the cell centres ``x`` (nx,),
    ``y`` (ny,): posterior mean components ``u``, ``v`` (m/s), their posterior sd
    ``sd_u``, ``sd_v``, the mean's speed ``speed`` and direction ``direction_deg`` (deg,
    counter-clockwise from +x, the direction the wind blows to), and ``sd`` the sd of the
    wind vector ``sqrt(sd_u^2 + sd_v^2)``."""

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    sd_u: np.ndarray
    sd_v: np.ndarray
    speed: np.ndarray
    direction_deg: np.ndarray
    sd: np.ndarray


def wind_map(level: Any) -> WindMap:
    """The posterior mean and sd of every cell's wind over all chains and draws of
    ``level.field`` (chains, draws, C, 2), cells row-major over (y, x)."""
    g = level.grid
    flat = np.asarray(level.field, dtype=np.float64).reshape(-1, g.n_cells, 2)
    mean = flat.mean(axis=0).reshape(g.ny, g.nx, 2)
    sd = flat.std(axis=0, ddof=1 if flat.shape[0] > 1 else 0).reshape(g.ny, g.nx, 2)
    c = g.centres()
    u, v = mean[..., 0], mean[..., 1]
    return WindMap(c[: g.nx, 0], c[:: g.nx, 1], u, v, sd[..., 0], sd[..., 1], np.hypot(u, v),
                   np.degrees(np.arctan2(v, u)), np.hypot(sd[..., 0], sd[..., 1]))


def save_wind_map(level: Any, path: str | Path, truth: Any = None) -> WindMap:
    """Write the wind map of ``level`` as a PNG at ``path`` (atomically); ``truth`` a
    :class:`hgm.sim.site.Site` adds its wind at the cell centres as a third panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgm.fileio import atomic_path

    m = wind_map(level)
    panels = 2 if truth is None else 3
    fig, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.6))
    gx, gy = np.meshgrid(m.x, m.y)
    extent = (0.0, level.grid.area[0], 0.0, level.grid.area[1])
    vmax = float(m.speed.max())
    if truth is not None:
        tw = truth_at_centres(m, truth)
        vmax = max(vmax, float(np.hypot(tw[..., 0], tw[..., 1]).max()))
    _quiver(fig, axes[0], gx, gy, m.u, m.v, extent, vmax, "learned: posterior mean wind (m/s)")
    im = axes[1].imshow(m.sd, origin="lower", extent=extent, cmap="magma")
    fig.colorbar(im, ax=axes[1], label="posterior sd of the wind vector (m/s)")
    axes[1].set_title("posterior sd")
    if truth is not None:
        _quiver(fig, axes[2], gx, gy, tw[..., 0], tw[..., 1], extent, vmax,
                "truth: site wind at the cell centres (m/s)")
    for ax in axes:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return m


def truth_at_centres(m: WindMap, truth: Any) -> np.ndarray:
    """The true wind (ny, nx, 2) of the site ``truth`` at the map's cell centres
    (:func:`hgm.sim.site.wind_at`; evaluation and display only)."""
    from hgm.sim.site import wind_at

    gx, gy = np.meshgrid(m.x, m.y)
    return wind_at(truth, np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape + (2,))


def map_rmse(m: WindMap, truth: Any) -> float:
    """RMSE (m/s) of the learned mean wind vector against the true wind of ``truth`` over
    the cell centres: sqrt(mean over cells of |mean - true|^2)."""
    tw = truth_at_centres(m, truth)
    return float(np.sqrt(np.mean((m.u - tw[..., 0]) ** 2 + (m.v - tw[..., 1]) ** 2)))


def _quiver(fig: Any, ax: Any, gx: np.ndarray, gy: np.ndarray, u: np.ndarray, v: np.ndarray,
            extent: tuple[float, float, float, float], vmax: float, title: str) -> None:
    im = ax.imshow(np.hypot(u, v), origin="lower", extent=extent, cmap="viridis", vmin=0,
                   vmax=max(vmax, 1e-9))
    ax.quiver(gx, gy, u, v, color="white", pivot="mid")
    fig.colorbar(im, ax=ax, label="speed (m/s)")
    ax.set_title(title, fontsize=9)


class LegCheck(NamedTuple):
    """Posterior predictive check of n held-out legs: ``observed`` (n,) durations (s),
    the predictive ``median``, ``lo`` (5 %) and ``hi`` (95 %) per leg, ``inside`` (n,)
    bool, ``coverage`` (share inside) and ``median_abs_error`` (median |median / observed
    - 1|)."""

    observed: np.ndarray
    median: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    inside: np.ndarray
    coverage: float
    median_abs_error: float

    def to_json(self) -> dict[str, Any]:
        return {"n_legs": int(self.observed.size), "coverage_90": self.coverage,
                "median_abs_rel_error": self.median_abs_error}


class LogLegs(NamedTuple):
    """Chunks of held-out logs as polylines: sub-segment ``starts``, ``ends`` (m, 2) between
    fixes, the ``chunk`` (m,) each belongs to (sorted), and each chunk's logged ``durations`` (n,)."""

    starts: np.ndarray
    ends: np.ndarray
    chunk: np.ndarray
    durations: np.ndarray


def log_legs(logs: Sequence[FlightLog], span: float = 30.0, sub: float = 5.0) -> LogLegs:
    """Consecutive chunks of about ``span`` s of every log, fix to fix, each followed along
    its own fixes in sub-segments of about ``sub`` s (a chunk turns at targets: its chord
    would be shorter than the path flown), durations from the logs' own times."""
    if not (np.isfinite(span) and span > 0 and np.isfinite(sub) and 0 < sub <= span):
        raise InputError(f"leg check: span and sub-segment must be positive (sub <= span), got "
                         f"{span}, {sub}")
    starts, ends, chunk, durations = [], [], [], []
    n = 0
    for lg in logs:
        dt = float(np.median(lg.dt))
        inner = max(1, int(round(sub / dt)))
        step = inner * max(1, int(round(span / (inner * dt))))
        idx = np.arange(0, lg.n_fixes, step)
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            k = np.arange(a, b + 1, inner)
            starts.append(lg.gnss[k[:-1]])
            ends.append(lg.gnss[k[1:]])
            chunk.append(np.full(k.size - 1, n))
            durations.append(lg.t[b] - lg.t[a])
            n += 1
    if not durations:
        raise InputError(f"leg check: no log spans {span:g} s")
    return LogLegs(np.concatenate(starts), np.concatenate(ends), np.concatenate(chunk),
                   np.asarray(durations, dtype=np.float64))


def interval_check(predicted: np.ndarray, observed: np.ndarray) -> LegCheck:
    """The check of ``observed`` (n,) against predictive samples ``predicted`` (S, n):
    central 90 % interval by the 5th and 95th percentiles (numpy's linear rule)."""
    pred = np.asarray(predicted, dtype=np.float64)
    obs = np.asarray(observed, dtype=np.float64)
    if pred.ndim != 2 or pred.shape[1:] != obs.shape or obs.ndim != 1 or obs.size == 0:
        raise InputError(f"leg check: predictions (S, n) and observations (n,) disagree: "
                         f"{pred.shape} vs {obs.shape}")
    lo, med, hi = np.percentile(pred, [5, 50, 95], axis=0)
    inside = (obs >= lo) & (obs <= hi)
    return LegCheck(obs, med, lo, hi, inside, float(inside.mean()),
                    float(np.median(np.abs(med / obs - 1))))


def leg_time_check(level: Any, logs: Sequence[FlightLog], span: float = 30.0) -> LegCheck:
    """Predicted against observed durations of the held-out ``logs``' chunks (:func:`log_legs`),
    through the wind alone: a chunk follows the flown track (its turns and detours are in
    its sub-segments), so the per-leg overhead of a planned leg does not apply to it."""
    from dataclasses import replace

    if getattr(level, "overhead", None) is not None:
        level = replace(level, overhead=None)
    legs = log_legs(logs, span)
    sub = np.asarray(level.leg_times(legs.starts, legs.ends), dtype=np.float64)  # (S, m)
    first = np.flatnonzero(np.r_[True, np.diff(legs.chunk) > 0])
    return interval_check(np.add.reduceat(sub, first, axis=1), legs.durations)


def save_leg_check(check: LegCheck, path: str | Path) -> None:
    """Predicted (median, 90 % interval) against observed leg durations as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgm.fileio import atomic_path

    fig, ax = plt.subplots(figsize=(5, 5))
    colour = ["C0" if ok else "C3" for ok in check.inside]
    ax.vlines(check.observed, check.lo, check.hi, colors=colour, lw=0.6, alpha=0.5)
    ax.scatter(check.observed, check.median, c=colour, s=6)
    lim = [float(min(check.observed.min(), check.lo.min())),
           float(max(check.observed.max(), check.hi.max()))]
    ax.plot(lim, lim, "k:", lw=0.8)
    ax.set_xlabel("observed leg duration (s)")
    ax.set_ylabel("predicted: median and 90 % interval (s)")
    ax.set_title(f"held-out legs: {check.coverage:.0%} inside the 90 % interval "
                 f"(n = {check.observed.size})", fontsize=9)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)


def _overhead_summary(ov: Any) -> dict[str, Any] | None:
    """Posterior means of the per-leg overhead (:mod:`hgm.leg_overhead`), None without one."""
    if ov is None:
        return None
    from hgm.leg_overhead import TERMS

    return {**{k: float(v) for k, v in zip(TERMS, ov.coef.mean(axis=0), strict=True)},
            "noise_sd": float(ov.noise_sd.mean()),
            "noise_offset": None if np.isinf(ov.noise_offset) else float(ov.noise_offset),
            "legs": int(ov.n_legs), "flights": int(ov.n_tours)}


def site_summary(level: Any, check: LegCheck | None = None) -> dict[str, Any]:
    """The ``site`` section of ``summary.json``: kind, grid, airspeed, the latent field's
    convergence (worst r_hat, least bulk ESS, divergences, NUTS seconds; None for a prior
    level), the map's mean speed range and largest sd, the per-leg overhead's posterior
    means (None without one) and the leg check if given."""
    m = wind_map(level)
    d = level.diagnostics
    conv = None if d is None else {"r_hat_max": float(d.r_hat_max),
                                   "ess_bulk_min": float(d.ess_bulk_min),
                                   "divergences": int(d.divergences),
                                   "nuts_seconds": float(d.nuts_seconds)}
    out: dict[str, Any] = {
        "kind": level.kind, "cells": [int(level.grid.nx), int(level.grid.ny)],
        "airspeed": float(level.airspeed), "convergence": conv,
        "mean_speed_min": float(m.speed.min()), "mean_speed_max": float(m.speed.max()),
        "sd_max": float(m.sd.max()), "overhead": _overhead_summary(getattr(level, "overhead", None)),
    }
    if check is not None:
        out["leg_check"] = check.to_json()
    return out
