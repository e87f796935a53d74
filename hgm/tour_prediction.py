"""Predicted tour times of a plan from the site level (``hgm evaluate --model``).

The site level's ``tour_times`` gives (S, Q) posterior predictive tour times
(:meth:`hgm.site_level.SiteLevel.tour_times`: straight legs through the learned wind,
wind triangle at the mission's airspeed ``v_max``). Per UAV: the mean and the 5 % and
95 % quantiles over the S samples; the completion time of sample s is the last return,
``max_q (launch_q + tour_sq)`` with the take-off times of the flight's schedule
(:func:`hgm.sim.motion.launch_times`, the controller's own setting, not the site), as a flight
measures it, summarised the same way. Take-off intervals are not part of a tour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from hgm.errors import InputError

#: Quantiles of the predictive interval (a 90 % interval).
QUANTILES = (0.05, 0.95)


def check_area(site: Any, mission: Any) -> None:
    """Refuse a mission whose area reaches outside the area the site level was fitted on
    (both start at the origin); the message says by how much."""
    (w0, h0), (w, h) = site.grid.area, mission.area
    over = [f"{v:g} m {side}" for v, side in ((w - w0, "east"), (h - h0, "north")) if v > 1e-9]
    if over:
        raise InputError(f"mission area {w:g} x {h:g} m reaches outside the area the site level "
                         f"was fitted on ({w0:g} x {h0:g} m) by {', '.join(over)}")


def completion_times(mission: Any, routes: Sequence[Sequence[int]], tours: np.ndarray,
                     motion: Any = None) -> np.ndarray:
    """(S,) completion time per sample of tour times ``tours`` (S, Q): the last return
    ``max_q (launch_q + tour_sq)``, the take-offs scheduled by ``motion`` (a
    :class:`hgm.sim.motion.MotionConfig`; default settings when None)."""
    from hgm.sim.motion import MotionConfig, launch_times

    motion = motion or MotionConfig()
    launch = launch_times(mission, routes, motion.launch_interval, motion.launch_order)
    flies = np.array([len(r) > 0 for r in routes])
    return np.where(flies[None], launch[None] + np.asarray(tours), 0.0).max(axis=1)


def _summary(x: np.ndarray) -> tuple[Any, Any, Any]:
    lo, hi = np.quantile(x, QUANTILES, axis=0)
    return x.mean(axis=0), lo, hi


def predicted_tours(site: Any, mission: Any, routes: Sequence[Sequence[int]],
                    motion: Any = None) -> dict[str, Any]:
    """``{"tour_times", "tour_times_p05", "tour_times_p95", "completion_time",
    "completion_time_p05", "completion_time_p95"}`` (s) of ``routes`` on ``mission``, the
    take-offs scheduled by ``motion`` (a :class:`hgm.sim.motion.MotionConfig`; default
    settings when None)."""
    check_area(site, mission)
    level = replace(site, airspeed=float(mission.v_max))
    tours = np.asarray(level.tour_times(mission.depot, mission.targets, [list(r) for r in routes]))
    mean, lo, hi = _summary(tours)
    c_mean, c_lo, c_hi = _summary(completion_times(mission, routes, tours, motion))
    return {"tour_times": mean.tolist(), "tour_times_p05": lo.tolist(),
            "tour_times_p95": hi.tolist(), "completion_time": float(c_mean),
            "completion_time_p05": float(c_lo), "completion_time_p95": float(c_hi)}
