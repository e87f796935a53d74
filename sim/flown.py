"""Tour times of a plan flown in the simulator (``hgm evaluate --site``).

A UAV's tour time is its landing time minus its take-off time
(:func:`hgm.sim.motion.launch_times`: UAVs take off ``launch_interval`` apart); the
completion time is the last landing, counted from the first take-off, as
:func:`hgm.sim.metrics.trajectory_metrics` defines it. A UAV with an empty route never
takes off (tour time 0); one that had not landed at the flight's time cap has no tour
time (None), and then neither has the plan a completion time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hgm.sim.metrics import trajectory_metrics
from hgm.sim.mission import Mission
from hgm.sim.motion import Flight, MotionConfig, fly, launch_times
from hgm.sim.site import Site, check_covers


def tour_times(mission: Mission, routes: Sequence[Sequence[int]], flight: Flight,
               config: MotionConfig) -> list[float | None]:
    """Landing minus take-off time (s) of every UAV of ``flight`` (0 for an empty route,
    None for a UAV that had not landed)."""
    launch = launch_times(mission, routes, config.launch_interval, config.launch_order)
    out: list[float | None] = []
    for q, route in enumerate(routes):
        done = float(flight.done[q])
        if len(route) == 0:
            out.append(0.0)
        elif np.isfinite(done):
            out.append(done - float(launch[q]))
        else:
            out.append(None)
    return out


def flight_completion(mission: Mission, flight: Flight) -> float | None:
    """The completion time (s) of ``flight``: the last landing counted from the first
    take-off (:func:`hgm.sim.metrics.trajectory_metrics`); None if a UAV had not landed."""
    c = trajectory_metrics(mission, flight.t, flight.pos, flight.done)["completion_time"]
    return float(c) if np.isfinite(c) else None


def flown_tours(mission: Mission, routes: Sequence[Sequence[int]], site: Site | None, seed: int,
                config: MotionConfig | None = None) -> dict[str, Any]:
    """Fly ``routes`` in ``site`` (refused with one line if it does not cover the mission)
    and return ``{"tour_times": [...], "completion_time": ..., "wind_limited_s": [...]}``
    (seconds; None where a UAV had not landed)."""
    return flown_flight(mission, routes, site, seed, config)[1]


def flown_flight(mission: Mission, routes: Sequence[Sequence[int]], site: Site | None, seed: int,
                 config: MotionConfig | None = None) -> tuple[Flight, dict[str, Any]]:
    """:func:`flown_tours` with the :class:`~hgm.sim.motion.Flight` itself (for figures)."""
    config = config or MotionConfig()
    if site is not None:
        check_covers(site, mission.area)
    routes = [list(r) for r in routes]
    flight = fly(mission, routes, config, site=site, seed=seed)
    tours = tour_times(mission, routes, flight, config)
    limited = (np.zeros(len(routes)) if flight.wind_limited_s is None else flight.wind_limited_s)
    return flight, {"tour_times": tours, "completion_time": flight_completion(mission, flight),
                    "wind_limited_s": [float(v) for v in limited]}
