"""Figure of the world model's symbols on one mission (README section of owner D).

    python experiments/fig_symbols.py -o symbols.png [--demos demos.nc] [--seed 0]

Left: city letters (polar sector from the mission's principal direction x ring around
the depot) and the expert's division, each UAV's mission word in the legend.
Middle: the route words: every leg labelled with its transition symbol
(rank of the next city among the remaining ones, turn bin, out/in).
Right: the flown trajectories coloured by motion letter (attractive letters A*, repulsive R*).
The symbolizer is fitted on ``--demos`` (default: 30 freshly generated demonstrations).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from _results import parse, record


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--demos")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 4 fresh demonstrations of 10 targets (without --demos)")
    return record(parse(p, argv), argv, __file__,
                  "The world model's symbols on one demonstration", run)


def run(args: argparse.Namespace) -> None:
    """The run the module docstring describes; prints its figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgm.fileio import atomic_path
    from hgm.letters import city_letters, mission_geometry
    from hgm.sim.demos import iter_demonstrations
    from hgm.symbolizer import mission_features

    ds, sc, raw, sym, words = _symbolized(args)
    demo = next(iter(iter_demonstrations(ds)))
    m, routes, flight = demo.mission, demo.routes, demo.flight
    g = mission_geometry(m)
    letters = city_letters(g, sc.n_sectors, sc.ring_edges)[0]
    assign = np.full((1, m.n_targets), -1)
    for q, r in enumerate(routes):
        assign[0, r] = q
    f, empty = mission_features(g, np.array([0]), assign, m.uavs)
    mwords = sym.mission_words(f, empty)[0]
    names = sym.mission_symbol_names()
    colors = plt.cm.tab10(np.arange(10))
    fig, ax = plt.subplots(1, 3, figsize=(18, 6.2))
    # --- letters and mission words
    d = m.depot
    ref = float(np.arctan2(*(np.sum((m.targets - d) / np.linalg.norm(m.targets - d, axis=1)[:, None],
                                    0)[::-1])))
    rmax = float(g.radius.max()) * 1.05
    for k in range(sc.n_sectors):
        a = ref - np.pi + 2 * np.pi * k / sc.n_sectors
        ax[0].plot([d[0], d[0] + rmax * np.cos(a)], [d[1], d[1] + rmax * np.sin(a)], color="0.85",
                   lw=0.8, zorder=0)
    for e in sc.ring_edges:
        t = np.linspace(0, 2 * np.pi, 200)
        rr = e * float(g.radius_scale[0])
        ax[0].plot(d[0] + rr * np.cos(t), d[1] + rr * np.sin(t), color="0.85", lw=0.8, zorder=0)
    for q, r in enumerate(routes):
        ax[0].scatter(*m.targets[r].T, color=colors[q], s=40,
                      label=f"UAV {q}: {names[mwords[q]]}")
    for i, (x, y) in enumerate(m.targets):
        ax[0].annotate(f"s{letters[i] // 3}r{letters[i] % 3}", (x, y), fontsize=6,
                       xytext=(3, 3), textcoords="offset points")
    ax[0].plot(*d, "k*", ms=14)
    ax[0].set_title("city letters (sector, ring) and mission words")
    ax[0].legend(fontsize=7, loc="lower left")
    # --- route words
    rs = words.route_sym[0]
    rnames = sym.route_symbol_names()
    for q, r in enumerate(routes):
        pts = np.vstack([d, m.targets[r], d])
        ax[1].plot(*pts.T, "-o", color=colors[q], ms=3, lw=1)
        for i in range(len(r)):
            mid = 0.5 * (pts[i] + pts[i + 1])
            ax[1].annotate(rnames[rs[q, i]].replace("rank", "r").replace("turn", "t"), mid,
                           fontsize=5.5, color=colors[q])
    ax[1].plot(*d, "k*", ms=14)
    ax[1].set_title("route words: transition symbols (rank, turn bin, out/in)")
    _motion_panel(ax[2], plt, m, flight, raw, sym, sc)
    ax[2].plot(*d, "k*", ms=14)
    ax[2].legend(fontsize=6, loc="lower left")
    ax[2].set_title("motion letters along the flown legs")
    for a in ax:
        a.set_aspect("equal")
    fig.tight_layout()
    with atomic_path(args.output, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    print(f"wrote {args.output}")


def _symbolized(args: argparse.Namespace):  # noqa: ANN202
    """(demos, symbolizer config, raw words, fitted symbolizer, encoded words)."""
    from hgm.demo_words import encode, extract, fit_symbolizer
    from hgm.sim.demos import DemoConfig, generate_demos, load_demos
    from hgm.sim.expert.garf import GARFConfig
    from hgm.symbolizer import SymbolizerConfig

    with tempfile.TemporaryDirectory() as tmp:
        path = args.demos
        if path is None:
            path = Path(tmp) / "demos.nc"
            m, n = (4, 10) if args.quick else (30, 30)
            generate_demos(path, DemoConfig(missions=m, targets=n, uavs=3, seed=args.seed,
                                            obstacles=3, chunk_size=30,
                                            garf=GARFConfig(generations=20)), workers=1)
        ds = load_demos(path)
    sc = SymbolizerConfig()
    raw = extract(ds, sc)
    sym = fit_symbolizer(raw, sc, args.seed)
    words = encode(raw, sym)
    return ds, sc, raw, sym, words


def _motion_panel(ax, plt, m, flight, raw, sym, sc) -> None:  # noqa: ANN001
    """The flown legs of mission 0 coloured by motion letter, with the letters' legend."""
    seg_row = raw.segments.row
    sel = seg_row < m.uavs  # segments of mission 0
    mot_letters = sym.motion_letters(raw.segments)[sel]
    seg = raw.segments
    cmap = plt.cm.viridis(np.linspace(0, 0.9, sc.attractive_letters))
    rcol = plt.cm.autumn(np.linspace(0, 0.8, sc.repulsive_letters))
    palette = np.vstack([cmap, rcol])
    for o in m.static_obstacles:
        ax.add_patch(plt.Circle(o.center, o.radius, color="0.6", alpha=0.5))
        ax.add_patch(plt.Circle(o.center, o.radius + m.d0, color="0.8", alpha=0.3, fill=False))
    for q in range(m.uavs):
        leg = flight.leg[q]
        active = np.flatnonzero(leg >= 0)
        segs_q = np.flatnonzero(seg.row[sel] == q)
        # segment boundaries follow the same cut as motion_segments: split each leg evenly
        pos = flight.pos[q, active]
        legs = leg[active]
        bounds = []
        for ell in np.unique(legs):
            idx = np.flatnonzero(legs == ell)
            ns = max(1, int(round(idx.size / sc.segment_steps)))
            bounds += [idx[(np.arange(idx.size) * ns) // idx.size == j] for j in range(ns)]
        for j, b in enumerate(bounds[: segs_q.size]):
            lt = mot_letters[segs_q[j]]
            ax.plot(*pos[np.r_[b, min(b[-1] + 1, len(pos) - 1)]].T, color=palette[lt], lw=2)
    for k, name in enumerate(sym.motion_symbol_names()):
        ax.plot([], [], color=palette[k], lw=3,
                label=f"{name}: v/vmax {sym.letter_centroids[k, 0]:.2f}, "
                      f"rate {sym.letter_centroids[k, 1]:.2f}, "
                      f"clear/d0 {sym.letter_centroids[k, 3]:.1f}")


if __name__ == "__main__":
    sys.exit(main())
