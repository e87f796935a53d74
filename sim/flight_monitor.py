"""Pausing a flight: a monitor that sees what the UAVs' logs hold and may re-route them.

:func:`hgm.sim.motion.fly` with ``monitor=FlightMonitor(callback, every)`` calls
``callback(InFlight)`` every ``every`` seconds of flight time (on the recorded samples).
The snapshot holds only what the UAVs' own logs hold since the previous call, never the
site's truth: per recorded sample (every ``record_dt`` s) the GNSS fix (the flown position
plus ``N(0, gnss_sigma^2)`` per component, drawn from the monitor's own seed, so the
flight's gust stream is untouched), the commanded air velocity and its mean over the
interval ending at the sample, who was airborne; and per UAV the targets visited so far
and its planned remaining targets. The autopilot's own wind estimate (the low-pass of
true ground minus air velocity the guidance flies on, inside :func:`~hgm.sim.motion.fly`)
is the truth side moving the UAV and is never handed to the monitor: a learner estimates
the wind from the fixes and air velocities itself
(:mod:`hgm.inference.control.online_flight`).

The callback returns None (carry on) or new remaining routes, one list per UAV that
together hold every target not yet visited exactly once; a UAV that has landed gets none
(:func:`check_remaining`). Each UAV keeps the targets it visited and flies its new
remaining route from where it is (a UAV not yet launched from the depot at its launch
time). Without a monitor :func:`~hgm.sim.motion.fly` is unchanged (same code path).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError


class InFlight(NamedTuple):
    """What the logs hold since the previous call (module docstring): ``t`` (n,) sample
    times (s); ``gnss``, ``air`` (Q, n, 2) fixes and commanded air velocities, ``air_mean``
    (Q, n, 2) the mean air velocity over the interval ending at each sample (0 at t = 0);
    ``airborne`` (Q, n) bool;
    ``visited`` per UAV the targets reached in order; ``remaining`` per UAV its planned
    targets still ahead; ``landed`` (Q,) bool at the last sample."""

    t: np.ndarray
    gnss: np.ndarray
    air: np.ndarray
    air_mean: np.ndarray
    airborne: np.ndarray
    visited: list[list[int]]
    remaining: list[list[int]]
    landed: np.ndarray


@dataclass(frozen=True)
class FlightMonitor:
    """``callback(InFlight) -> new remaining routes | None`` every ``every`` seconds;
    ``gnss_sigma`` (m) noise of the fixes it sees, drawn from ``seed``."""

    callback: Callable[[InFlight], Sequence[Sequence[int]] | None]
    every: float = 10.0
    gnss_sigma: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        from hgm.sim.demos.flight_log import check_gnss_sigma

        check_fields(self, "flight monitor", "positive", ("every",))
        check_gnss_sigma(self.gnss_sigma)


def check_remaining(new: Sequence[Sequence[int]], unvisited: set[int], landed: np.ndarray
                    ) -> list[list[int]]:
    """``new`` as lists of ints, refused (InputError) unless it has one route per UAV, holds
    every target of ``unvisited`` exactly once and gives no target to a landed UAV."""
    routes = [[int(x) for x in r] for r in new]
    if len(routes) != len(landed):
        raise InputError(f"monitor returned {len(routes)} routes for {len(landed)} UAVs")
    flat = [x for r in routes for x in r]
    if len(flat) != len(set(flat)) or set(flat) != unvisited:
        raise InputError(f"monitor's remaining routes must hold the {len(unvisited)} unvisited "
                         f"targets exactly once, got {len(flat)} entries")
    for u, r in enumerate(routes):
        if r and landed[u]:
            raise InputError(f"monitor gave targets to UAV {u}, which has landed")
    return routes


class Monitoring:
    """The monitor's side of one flight: buffers the log samples, calls back on time."""

    def __init__(self, monitor: FlightMonitor, q: int, record_dt: float) -> None:
        self.monitor = monitor
        self.rng = np.random.default_rng([int(monitor.seed), 29])
        self.every_samples = max(1, int(round(monitor.every / record_dt)))
        self.buf: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.q = q

    def sample(self, t: float, z: np.ndarray, a: np.ndarray, a_mean: np.ndarray,
               flying: np.ndarray) -> None:
        """One recorded sample of the logs (complex positions, air velocities, their mean
        over the interval ending at ``t``); no wind estimate: the monitor never sees one."""
        fix = z + self.monitor.gnss_sigma * (self.rng.standard_normal(self.q)
                                             + 1j * self.rng.standard_normal(self.q))
        self.buf.append((t, fix, a.copy(), a_mean.copy(), flying.copy()))

    def due(self) -> bool:
        return len(self.buf) >= self.every_samples

    def call(self, routes: list[list[int]], leg: np.ndarray, landed: np.ndarray
             ) -> list[list[int]] | None:
        """Call back with the buffered samples; the new remaining routes (checked) or None."""
        t, fix, a, am, fly = (np.array(x) for x in zip(*self.buf, strict=True))
        self.buf = []

        def xy(v: np.ndarray) -> np.ndarray:
            return np.stack([v.real.T, v.imag.T], axis=-1)  # (n, Q) complex -> (Q, n, 2)

        visited = [r[: int(leg[u])] for u, r in enumerate(routes)]
        remaining = [r[int(leg[u]):] for u, r in enumerate(routes)]
        new = self.monitor.callback(InFlight(t, xy(fix), xy(a), xy(am), fly.T.copy(), visited,
                                             remaining, landed.copy()))
        if new is None:
            return None
        unvisited = {x for r in remaining for x in r}
        return check_remaining(new, unvisited, landed)
