"""The paper's Fig. 3: estimation-assisted correction and obstacle avoidance.

(a) prediction / correction around the closest obstacle encounter of one UAV: true
path, noisy measurements, the smoother's predicted positions (prediction step, from
the previous control step) and corrected (filtered) estimates with 2-sigma circles;
(b) the swarm's true trajectories with static (black) and dynamic (pink, with their
courses) obstacles, targets and depot.

    python experiments/fig_ekf_obstacles.py -o fig_ekf_obstacles.png [--seed 5] [--uavs 5]
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from hgm.errors import InputError  # noqa: E402
from hgm.fileio import atomic_path, check_writable  # noqa: E402
from hgm.inference.control.collision import obstacle_tracks  # noqa: E402
from hgm.inference.control.guarded_motion import (  # noqa: E402
    GuardConfig,
    GuardedFlight,
    flight_metrics,
    run_guarded,
    sector_routes,
)
from hgm.sim.mission import Mission  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _results import parse, record  # noqa: E402
from bench_motion import make_scenario  # noqa: E402


def _closest_encounter(m: Mission, f: GuardedFlight) -> tuple[int, int]:
    """(UAV, step) of the smallest airborne obstacle clearance."""
    circ = obstacle_tracks(m, f.t)
    clear = (np.linalg.norm(f.pos[:, None] - circ[None, :, :, :2], axis=-1)
             - circ[None, :, :, 2]).min(axis=1)
    clear = np.where(f.airborne, clear, np.inf)
    q, k = np.unravel_index(np.argmin(clear), clear.shape)
    return int(q), int(k)


def _frame(ax: Any, xlim: tuple[float, float], ylim: tuple[float, float], title: str,
           legend_at: str) -> None:
    """A panel's limits (equal aspect), title, legend and x label."""
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.legend(loc=legend_at, fontsize=8)
    ax.set_xlabel("x (m)")


def draw(m: Mission, f: GuardedFlight, path: str) -> dict:
    """Draw both panels to ``path`` (PNG, atomically); return the flight metrics."""
    met = flight_metrics(m, f)
    q, k = _closest_encounter(m, f)
    dt = float(f.t[1] - f.t[0])
    half = int(round(8.0 / dt))
    sl = slice(max(k - half, 0), min(k + half + 1, f.t.size))
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(13, 6.2))

    # (a) prediction / correction.
    t_k = float(f.t[k])
    n_static = len(m.static_obstacles)
    for i, c in enumerate(obstacle_tracks(m, np.array([t_k]))[:, 0]):
        col = "0.2" if i < n_static else "deeppink"
        ax_a.add_patch(Circle(c[:2], c[2], color=col, alpha=0.35))
        ax_a.add_patch(Circle(c[:2], c[2] + m.d_min, fill=False, ls=":", color=col))
    for d in m.dynamic_obstacles:
        ax_a.plot(*d.position(f.t[sl]).T, "--", color="deeppink", lw=1.0)
    ax_a.plot(*f.pos[q, sl].T, "-", color="k", lw=1.5, label="true path")
    ax_a.plot(*f.meas[q, sl].T, ".", color="0.55", ms=5, label="measurements")
    ax_a.plot(*f.pred[q, sl].T, "x", color="tab:orange", ms=5, label="predicted (plan)")
    ax_a.plot(*f.est[q, sl, :2].T, "o", mfc="none", color="tab:blue", ms=5,
              label="corrected (smoother)")
    for j in range(sl.start, sl.stop, 4):
        ax_a.add_patch(Circle(f.est[q, j, :2], 2 * f.est_sd[q, j], fill=False, lw=0.6,
                              color="tab:blue", alpha=0.6))
    centre = f.pos[q, k]
    span = 90.0
    _frame(ax_a, (centre[0] - span, centre[0] + span), (centre[1] - span, centre[1] + span),
           f"(a) prediction / correction, UAV {q} near t = {t_k:.1f} s "
           f"(obstacle at t, d_min dotted)\n"
           f"position RMSE {met['position_rmse']:.2f} m vs measurements "
           f"{met['measurement_rmse']:.2f} m", "lower left")
    ax_a.set_ylabel("y (m)")

    # (b) swarm with static and dynamic obstacles.
    for o in m.static_obstacles:
        ax_b.add_patch(Circle(o.center, o.radius, color="k", alpha=0.8))
    times = np.linspace(0.0, float(f.t[-1]), 5)
    for d in m.dynamic_obstacles:
        course = d.position(np.linspace(0.0, float(f.t[-1]), 100))
        ax_b.plot(*course.T, "--", color="deeppink", lw=0.8)
        for s in times:
            ax_b.add_patch(Circle(d.position(s), d.radius, color="deeppink",
                                  alpha=0.15 + 0.6 * s / max(times[-1], 1.0)))
    colors = plt.cm.tab10(np.arange(m.uavs) % 10)
    for i in range(m.uavs):
        air = f.airborne[i]
        ax_b.plot(*f.pos[i, air].T, "-", color=colors[i], lw=1.2)
    ax_b.plot(*m.targets.T, "^", color="tab:green", ms=6, label="targets")
    ax_b.plot(*m.depot, "s", color="k", ms=8, label="depot")
    ax_b.add_patch(Circle(f.pos[q, k], 25, fill=False, color="tab:orange", lw=1.5))
    _frame(ax_b, (0, m.area[0]), (0, m.area[1]),
           f"(b) {m.uavs} UAVs, static (black) and dynamic (pink) obstacles\n"
           f"collisions {met['collisions']}, min separation "
           f"{met['min_separation']:.1f} m, min clearance "
           f"{met['min_obstacle_clearance']:.1f} m", "upper right")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return met


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default="fig_ekf_obstacles.png")
    p.add_argument("--force", action="store_true")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--uavs", type=int, default=5)
    p.add_argument("--targets", type=int, default=15)
    p.add_argument("--max-time", type=float, default=None)
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 2 UAVs, 4 targets, a 15 s flight")
    a = parse(p, argv)
    if a.quick:
        a.uavs, a.targets, a.max_time = 2, 4, 15.0
    return record(a, argv, __file__,
                  "Paper Fig. 3: estimation-assisted correction and obstacle avoidance", run)


def run(a: argparse.Namespace) -> int:
    """The run the module docstring describes; prints its figures (exit code)."""
    try:
        check_writable(a.output, a.force)
        m = make_scenario(a.seed, a.uavs, a.targets)[0]
        f = run_guarded(m, sector_routes(m), GuardConfig(max_time=a.max_time), seed=a.seed)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    met = draw(m, f, a.output)
    print(f"wrote {a.output}: collisions {met['collisions']}, targets reached "
          f"{met['targets_reached']}/{m.n_targets}, position RMSE "
          f"{met['position_rmse']:.2f} m (measurements {met['measurement_rmse']:.2f} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
