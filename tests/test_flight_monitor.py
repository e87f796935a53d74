"""The in-flight hook of hgm.sim.motion.fly: unchanged when unused, log-only snapshots, re-routing."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.sim.flight_monitor import FlightMonitor, InFlight
from hgm.sim.mission import random_mission
from hgm.sim.motion import MotionConfig, fly
from hgm.sim.site import make_site

FIELDS = ("t", "pos", "vel", "u_att", "u_rep", "leg", "done", "reached", "arrival", "air",
          "air_mean", "wind_limited_s")
#: sha256 (first 16 hex) of the flights below computed with sim/motion.py of commit cb9d754
#: (before the hook existed): calm site, breezy site
BEFORE_HOOK = {"calm": "59cea57517d37ad4", "breezy": "e57c76e6eefc0d44"}


def _digest(f) -> str:  # noqa: ANN001
    h = hashlib.sha256()
    for n in FIELDS:
        h.update(np.ascontiguousarray(getattr(f, n)).tobytes())
    return h.hexdigest()[:16]


def _routes(m) -> list[list[int]]:  # noqa: ANN001
    rel = m.targets - m.depot
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))
    return [[int(i) for i in part] for part in np.array_split(order, m.uavs)]


def _mission():  # noqa: ANN202
    return random_mission(3, n_targets=12, uavs=3, n_static_obstacles=2, n_dynamic_obstacles=1)


@pytest.mark.parametrize("kind", ["calm", "breezy"])
def test_unmonitored_flight_is_bit_identical_to_before_the_hook(kind):
    """fly() without a monitor reproduces the pre-hook code's flight byte for byte (calm, breezy)."""
    m = _mission()
    assert _digest(fly(m, _routes(m), site=make_site(kind, 5), seed=7)) == BEFORE_HOOK[kind]


@pytest.mark.parametrize("kind", ["calm", "breezy"])
def test_passive_monitor_changes_nothing_and_sees_only_logs(kind):
    """A monitor returning None leaves the flight array-equal; its fixes are noisy positions."""
    m = _mission()
    site = make_site(kind, 5)
    seen: list[InFlight] = []

    def watch(s: InFlight) -> None:
        seen.append(s)

    plain = fly(m, _routes(m), site=site, seed=7)
    watched = fly(m, _routes(m), site=site, seed=7, monitor=FlightMonitor(watch, every=10.0, seed=1))
    for n in FIELDS:
        assert np.array_equal(getattr(plain, n), getattr(watched, n), equal_nan=True), n
    assert len(seen) >= 5 and all(s.t.size == 10 for s in seen)
    t = np.concatenate([s.t for s in seen])
    np.testing.assert_allclose(np.diff(t), 1.0)
    k = np.round(t / plain.t[1]).astype(int)
    err = np.concatenate([s.gnss for s in seen], axis=1) - plain.pos[:, k]
    sd = float(err.std())
    assert 2.7 < sd < 3.3  # the GNSS noise (3 m), not the truth
    am = np.concatenate([s.air_mean for s in seen], axis=1)
    np.testing.assert_allclose(am[:, 1:], plain.air_mean[:, k[1:] - 1], atol=1e-12)  # log's own
    assert not any("wind" in name for name in InFlight._fields)  # no onboard estimate leaves fly


def test_a_lengthening_reroute_raises_the_time_cap():
    """Handing every remaining target to UAV 0 at the first call (far past the initial routes'
    cap) still lands every UAV: the cap grows to the new routes' horizon."""
    m = random_mission(3, n_targets=12, uavs=3)
    config = MotionConfig(time_factor=1.0, time_margin=5.0)
    routes = _routes(m)
    cap = config.horizon(m, routes)

    def pile(s: InFlight) -> list[list[int]] | None:
        if s.t[-1] < 10.0:
            return None
        rest = [x for r in s.remaining for x in r]
        return [rest if u == 0 else [] for u in range(len(s.remaining))]

    f = fly(m, routes, config, monitor=FlightMonitor(pile, every=10.0))
    assert f.completed and np.nanmax(f.done) > cap


def test_monitor_reroutes_the_remaining_targets():
    """Reversing every UAV's remaining targets at the first call: all are reached, visited kept first."""
    m = _mission()
    site = make_site("breezy", 5)
    calls: list[InFlight] = []

    def reverse(s: InFlight) -> list[list[int]] | None:
        calls.append(s)
        return [r[::-1] for r in s.remaining] if len(calls) == 2 else None

    f = fly(m, _routes(m), site=site, seed=7, monitor=FlightMonitor(reverse, every=15.0))
    assert f.completed
    first = calls[1]
    for u, (done, rest) in enumerate(zip(first.visited, first.remaining, strict=True)):
        order = [int(i) for i in np.argsort(f.arrival) if i in set(done) | set(rest)]
        assert order == done + rest[::-1], u


def test_bad_reroutes_are_refused():
    """A monitor dropping a target or routing a wrong number of UAVs raises InputError."""
    m = _mission()
    with pytest.raises(InputError, match="exactly once"):
        fly(m, _routes(m), monitor=FlightMonitor(lambda s: [r[1:] for r in s.remaining]))
    with pytest.raises(InputError, match="routes for"):
        fly(m, _routes(m), monitor=FlightMonitor(lambda s: s.remaining[:2]))
    with pytest.raises(InputError, match="every"):
        FlightMonitor(lambda s: None, every=0.0)
