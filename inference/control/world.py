"""The truth side of the closed loop (:mod:`hgm.inference.control.loop`): the simulated world.

:class:`Truth` holds the true positions and velocities, the site (:class:`hgm.sim.site.Site`:
bilinear wind field, an OU gust per UAV, hidden obstacles), the obstacles that appear
during the flight (a scenario's obstacle events: present from their event time) and the
sensors' random streams. It only moves the UAVs (:func:`act`) and is measured
(:func:`sense`), which hands the controller an :class:`Observation`: GNSS fixes, the
onboard air velocity and the obstacles not on the map (hidden, or appeared) detected
within the sensing range. This is the one file of the loop
that reads the site (``tests/test_layering.py`` lists it); the controller
(:func:`hgm.inference.control.loop.control`) receives observations only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.inference.estimation.estimator import EstimatorConfig
from hgm.inference.estimation.sensing import Measurement, SensorConfig
from hgm.sim.mission import Mission, StaticObstacle
from hgm.sim.site import Site, check_covers, check_hidden_clear, gust_init, gust_step, wind_at

__all__ = ["Observation", "Site", "Truth", "act", "check_site", "init_truth", "present_off_map",
           "score", "sense", "truth_mission"]


class Truth(NamedTuple):
    """The simulated world: ``pos``, ``vel`` (ground), ``air`` (air velocity flown), ``gust``
    (Q, 2); ``site`` (None: still air); ``rng`` (actuation noise), ``gust_rng``,
    ``sense_rng`` and the latency ``queue`` of the GNSS sensor; ``appearing`` (M, 4)
    obstacles ``[x, y, radius, t_from]`` present from ``t_from`` s (scenario events)."""

    pos: np.ndarray
    vel: np.ndarray
    air: np.ndarray
    gust: np.ndarray
    site: Site | None
    rng: np.random.Generator
    gust_rng: np.random.Generator
    sense_rng: np.random.Generator
    queue: tuple[Measurement, ...]
    appearing: np.ndarray = np.zeros((0, 4))  # never written in place (every array is new)


class Observation(NamedTuple):
    """What reaches the controller in one step: the GNSS ``meas``, the onboard ``air``
    velocity (Q, 2), ``obstacles`` (M, 3) circles detected this step (hidden ones and
    those appeared by an event), and
    ``oracle`` (the true ``[pos, vel]`` (Q, 4), only for the oracle mode ``"truth"``)."""

    meas: Measurement
    air: np.ndarray
    obstacles: np.ndarray
    oracle: np.ndarray | None


def init_truth(depot: np.ndarray, q: int, site: Site | None, seed: int,
               appearing: np.ndarray | None = None) -> Truth:
    """Every UAV at ``depot``, at rest; ``site`` None or calm: still air. Random streams:
    actuation from ``seed``, the sensor its first child, the gusts its second.
    ``appearing``: (M, 4) ``[x, y, radius, t_from]`` obstacles present from ``t_from``
    (None: none)."""
    app = np.zeros((0, 4)) if appearing is None else np.array(appearing, dtype=float)
    if app.ndim != 2 or app.shape[1] != 4 or not np.isfinite(app).all() \
            or np.any(app[:, 2] <= 0):
        raise InputError("appearing obstacles must be an (M, 4) array of finite "
                         "[x, y, radius > 0, t_from]")
    rng = np.random.default_rng(seed)
    sense_rng = rng.spawn(1)[0]
    gust_rng = rng.spawn(1)[0]
    site = None if site is None or site.is_calm else site
    gust = np.zeros((q, 2)) if site is None else np.asarray(gust_init((q,), site, gust_rng),
                                                             dtype=float)
    pos = np.repeat(np.asarray(depot, dtype=float)[None, :], q, axis=0)
    return Truth(pos, np.zeros((q, 2)), np.zeros((q, 2)), gust, site, rng, gust_rng, sense_rng,
                 (), app)


def sense(truth: Truth, flying: np.ndarray, sensor: SensorConfig, sensing_range: float,
          oracle: bool, t: float) -> tuple[Truth, Observation]:
    """The sensors: GNSS fixes of the true positions (noise ``sigma``, dropouts, latency;
    the draws of :class:`hgm.inference.estimation.sensing.Sensor`), the onboard air
    velocity, and the obstacles off the map (the site's hidden ones, and those appeared
    by ``t``) some ``flying`` UAV is within ``sensing_range`` of (their boundary).
    ``oracle``: also hand over the true state (mode ``"truth"``)."""
    rng = truth.sense_rng
    z = truth.pos + rng.normal(0.0, sensor.sigma, truth.pos.shape)
    lost = rng.random(truth.pos.shape[0]) < sensor.dropout
    z[lost] = np.nan
    queue = (*truth.queue, Measurement(z, float(t)))
    if len(queue) > sensor.latency:
        meas, queue = queue[0], queue[1:]
    else:
        meas = Measurement(np.full_like(truth.pos, np.nan), float(t))
    seen = np.zeros((0, 3))
    h = present_off_map(truth, t)
    if h.shape[0]:
        gap = np.linalg.norm(truth.pos[flying][:, None] - h[None, :, :2], axis=-1) - h[None, :, 2]
        seen = h[(gap <= sensing_range).any(axis=0)].copy()
    full = np.hstack([truth.pos, truth.vel]) if oracle else None
    return truth._replace(queue=queue), Observation(meas, truth.air.copy(), seen, full)


def present_off_map(truth: Truth, t: float) -> np.ndarray:
    """(M, 3) circles present at ``t`` that no map shows: the site's hidden obstacles,
    then the appeared ones (``t_from <= t``) in event order."""
    hidden = np.zeros((0, 3)) if truth.site is None else truth.site.hidden
    app = truth.appearing
    return np.vstack([hidden, app[app[:, 3] <= t + 1e-9, :3]])


def act(truth: Truth, air_cmd: np.ndarray, flying: np.ndarray, noise: EstimatorConfig,
        dt: float) -> Truth:
    """The truth moves: air velocity = command + actuation noise (``sigma_u``), ground
    velocity = air + wind(position) + gust, position += dt ground + position noise
    (``sigma_w``; the estimators' noise model, :mod:`hgm.inference.estimation.estimator`);
    the gusts advance (OU, :func:`hgm.sim.site.gust_step`)."""
    q = truth.pos.shape[0]
    noise_v = truth.rng.normal(0.0, noise.sigma_u, (q, 2))
    noise_p = truth.rng.normal(0.0, noise.sigma_w * math.sqrt(dt), (q, 2))
    air = np.where(flying[:, None], air_cmd + noise_v, 0.0)
    ground, gust = air, truth.gust
    if truth.site is not None:
        ground = np.where(flying[:, None], air + wind_at(truth.site, truth.pos) + truth.gust, 0.0)
        gust = gust_step(truth.gust, dt, truth.site, truth.gust_rng)
    pos = truth.pos + np.where(flying[:, None], dt * ground + noise_p, 0.0)
    return truth._replace(pos=pos, vel=ground, air=air, gust=gust)


def score(truth: Truth, passed: tuple[tuple[int, int], ...], targets: np.ndarray, slack: float,
          reached: np.ndarray, arrival: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The evaluator: a leg ``(uav, target)`` the controller switched past counts as
    reached at ``t`` when the true position is within ``slack`` of the target. Returns
    new ``reached``, ``arrival`` arrays."""
    reached, arrival = reached.copy(), arrival.copy()
    for i, tgt in passed:
        if np.linalg.norm(truth.pos[i] - targets[tgt]) <= slack:
            reached[tgt], arrival[tgt] = True, t
    return reached, arrival


def check_site(site: Site | None, mission: Mission) -> None:
    """A site the loop can fly ``mission`` in: none, or covering the mission area with no
    hidden obstacle covering the depot or a target (:mod:`hgm.sim.site` checks)."""
    if site is not None:
        check_covers(site, mission.area)
        check_hidden_clear(site, mission.depot, mission.targets)


def truth_mission(mission: Mission, site: Site | None) -> Mission:
    """The mission with the site's hidden obstacles as static ones: what the evaluator
    measures clearances against (never given to the controller)."""
    if site is None or site.hidden.shape[0] == 0:
        return mission
    extra = tuple(StaticObstacle(center=(float(x), float(y)), radius=float(r))
                  for x, y, r in site.hidden)
    return mission.replace(static_obstacles=(*mission.static_obstacles, *extra))
