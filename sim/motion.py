"""Potential-field motion of the whole swarm (paper section 3.2, Motion Dictionary).

Every UAV follows the gradient flow of the total potential

    x' = -K grad(U_att + U_rep)

with the attractive potential ``U_att = 1/2 k_att ||x - p||^2`` toward its current
goal ``p`` and the repulsive potential of paper eq. 3 over the static and dynamic
obstacles (distance to the circle's boundary) and over the *other* airborne UAVs
(centre to centre). One :func:`step` advances all ``Q`` UAVs at once with array
operations on ``(Q, Q + K)`` source tables (2-D vectors held as complex numbers
``x + iy``); repulsion between UAVs is mutual. Pairs of UAVs in which either UAV is
inside the depot zone (``d0`` around the depot) do not repel each other: take-off
and landing are sequenced (the convention of :mod:`hgm.sim.metrics`), and
otherwise UAVs returning together would orbit the depot instead of landing.

Dynamics limits (paper eq. 2), applied to the commanded velocity ``v_cmd``:

1. heading: the heading (direction of the velocity) turns toward ``v_cmd`` by at
   most ``phi_max * dt`` per step; a UAV at rest (before take-off) takes the
   commanded heading directly;
2. speed: the new speed is the component of ``v_cmd`` along the new heading,
   clipped to ``[min_speed, v_max]`` (a UAV cannot fly faster than commanded in a
   direction it is not yet facing; the small floor keeps the heading defined);
3. position: semi-implicit Euler, ``x <- x + dt * v_new``.

Local-minimum guard: each repulsive term also pushes tangentially, with
``tangential`` times its repulsive magnitude, perpendicular to the line to its
source. Around UAVs the sense is fixed (counter-clockwise rotation of the
away-direction: both UAVs of a head-on pair keep right); around obstacles it is
the side on which the goal lies. The guard is not a potential: recorded
``U_rep`` is eq. 3 exactly.

Flight (:func:`fly`): all UAVs start at the depot and take off one every
``launch_interval`` seconds (staggered launches, so the UAV-UAV repulsion is never
singular at the depot), the longest planned route first (:func:`launch_order`: the
last to leave has the shortest tour, which shortens the flown completion time; over
2000 GA-RF demonstrations by 3 % against launching in UAV-index order). A UAV's goal
is the next target of its route; within
``acceptance_radius`` the target counts as reached and the next one becomes the
goal; after the last target the goal is the depot, and on reaching it the UAV
lands (inactive: it no longer moves, repels or is repelled). A UAV with an empty
route never takes off. The flight stops when every UAV has landed or at
``max_time`` (the targets still unreached are reported, never an endless loop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.sim.metrics import check_routes, route_lengths
from hgm.sim.mission import Mission
from hgm.sim.potential import EPS_DISTANCE

#: Take-off orders of :class:`MotionConfig` (see :func:`launch_order`).
LAUNCH_ORDERS = ("longest_first", "index")


@dataclass(frozen=True)
class MotionConfig:
    """Integration and controller settings of the potential-field motion.

    ``dt`` integration step (s); ``record_every`` steps between recorded samples
    (the recorded interval is ``dt * record_every``); ``gain`` is ``K`` of the
    gradient flow (1/s per unit ``k_att``); ``acceptance_radius`` (m) within
    which a goal counts as reached; ``launch_interval`` (s) between take-offs;
    ``launch_order``: ``"longest_first"`` (the longest planned tour takes off first,
    :func:`launch_order`) or ``"index"`` (UAV 0 first);
    ``max_time`` (s) cap of a flight, or ``None`` for ``time_factor`` times the
    straight-leg makespan plus the launches plus ``time_margin``;
    ``tangential`` gain of the local-minimum guard (0 disables it);
    ``min_speed`` (m/s) airborne speed floor.
    """

    dt: float = 0.1
    record_every: int = 10
    gain: float = 1.0
    acceptance_radius: float = 10.0
    launch_interval: float = 3.0
    max_time: float | None = None
    time_factor: float = 3.0
    time_margin: float = 120.0
    tangential: float = 0.5
    min_speed: float = 1.0
    launch_order: str = "longest_first"

    def __post_init__(self) -> None:
        if self.launch_order not in LAUNCH_ORDERS:
            raise InputError(f"motion config 'launch_order' must be one of "
                             f"{', '.join(LAUNCH_ORDERS)}, got {self.launch_order!r}")
        for key in ("dt", "gain", "acceptance_radius", "time_factor"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"motion config {key!r} must be a positive number, got {v!r}")
        for key in ("launch_interval", "time_margin", "tangential", "min_speed"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InputError(f"motion config {key!r} must be a non-negative number, got {v!r}")
        if isinstance(self.record_every, bool) or not isinstance(self.record_every, int) \
                or self.record_every < 1:
            raise InputError(f"motion config 'record_every' must be an integer >= 1, "
                             f"got {self.record_every!r}")
        if self.max_time is not None and not (
            isinstance(self.max_time, int | float) and math.isfinite(self.max_time)
            and self.max_time > 0
        ):
            raise InputError(f"motion config 'max_time' must be positive or None, got {self.max_time!r}")

    @property
    def record_dt(self) -> float:
        """Time between recorded samples (s)."""
        return self.dt * self.record_every

    def to_json(self) -> dict[str, Any]:
        """The configuration as a JSON-ready dict."""
        return asdict(self)

    def horizon(self, mission: Mission, routes: Sequence[Sequence[int]]) -> float:
        """The flight's time cap for ``routes`` on ``mission`` (see class docstring)."""
        if self.max_time is not None:
            return float(self.max_time)
        longest = float(route_lengths(mission, routes).max()) if len(routes) else 0.0
        launches = self.launch_interval * max(len(routes) - 1, 0)
        return self.time_factor * longest / mission.v_max + launches + self.time_margin


class SwarmState(NamedTuple):
    """Kinematic state of the swarm: ``pos`` (Q, 2) m, ``vel`` (Q, 2) m/s, time ``t`` s.

    The heading of UAV ``q`` is ``atan2(vel[q, 1], vel[q, 0])``; it is undefined
    (free) while the UAV is at rest.
    """

    pos: np.ndarray
    vel: np.ndarray
    t: float


class _Params(NamedTuple):
    """Scalars of one step, unpacked once per flight."""

    v_max: float
    phi_max: float
    d0: float
    k_att: float
    k_rep: float
    gain: float
    dt: float
    tangential: float
    min_speed: float


def _params(mission: Mission, config: MotionConfig) -> _Params:
    return _Params(float(mission.v_max), float(mission.phi_max), float(mission.d0),
                   float(mission.k_att), float(mission.k_rep), float(config.gain),
                   float(config.dt), float(config.tangential), float(config.min_speed))


def _as_complex(xy: np.ndarray) -> np.ndarray:
    """(..., 2) real -> (...) complex ``x + iy``."""
    return xy[..., 0] + 1j * xy[..., 1]


def _as_xy(z: np.ndarray) -> np.ndarray:
    """(...) complex -> (..., 2) real."""
    return np.stack([z.real, z.imag], axis=-1)


def _step_complex(
    z: np.ndarray,
    w: np.ndarray,
    g: np.ndarray,
    active: np.ndarray,
    cz: np.ndarray,
    cr: np.ndarray,
    depot: complex,
    p: _Params,
    extra: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The vectorised step kernel on complex coordinates (``x + iy``); see :func:`step`.

    ``z``, ``w``, ``g`` (Q,) positions, velocities, goals; ``cz``, ``cr`` (K,) obstacle
    centres and radii; ``extra`` (Q,) extra gradient or None.
    Returns new positions, new velocities, ``U_att`` and ``U_rep`` (Q,).
    """
    q = z.shape[0]
    # Attraction toward the goals.
    to_goal = g - z
    u_att = 0.5 * p.k_att * (to_goal.real**2 + to_goal.imag**2)
    # Repulsion (eq. 3): sources are the UAVs (radius 0) then the obstacle circles.
    diff = z[:, None] - np.concatenate((z, cz))[None, :]  # (Q, Q + K), away from each source
    dc = np.abs(diff)
    d = np.maximum(dc - np.concatenate((np.zeros(q), cr))[None, :], EPS_DISTANCE)
    s = np.maximum(1.0 / d - 1.0 / p.d0, 0.0)
    away = active & (np.abs(z - depot) >= p.d0)  # UAV pairs inside the depot zone do not repel
    mask = np.empty(s.shape, dtype=bool)
    mask[:, :q] = away[:, None] & away[None, :]
    np.fill_diagonal(mask, False)
    mask[:, q:] = active[:, None]
    s = s * mask
    u_rep = 0.5 * p.k_rep * np.sum(s * s, axis=1)
    fe = (p.k_rep * s / (d * d * np.maximum(dc, EPS_DISTANCE))) * diff  # |dU/dd| * unit vector
    force = np.sum(fe, axis=1)  # -grad U_rep
    # Local-minimum guard: push along 1j * e (CCW of the away-direction) around UAVs,
    # toward the goal's side around obstacles.
    if cz.shape[0]:
        toward = (1j * fe[:, q:]).real * to_goal.real[:, None] \
            + (1j * fe[:, q:]).imag * to_goal.imag[:, None]
        fe[:, q:] = np.where(toward >= 0.0, fe[:, q:], -fe[:, q:])
    force = force + (p.tangential * 1j) * np.sum(fe, axis=1)
    v_cmd = p.gain * (p.k_att * to_goal + force)
    if extra is not None:
        v_cmd = v_cmd - p.gain * extra
    # Heading-rate limit (eq. 2): rotate the heading toward v_cmd by at most phi_max * dt.
    speed_old = np.abs(w)
    moving = speed_old > 0.0
    lim = p.phi_max * p.dt
    dh = np.clip(np.angle(v_cmd * np.conj(w)), -lim, lim)
    heading_old = np.where(moving, w, 1.0) / np.where(moving, speed_old, 1.0)
    cmd_abs = np.abs(v_cmd)
    heading_cmd = np.where(cmd_abs > 0.0, v_cmd, 1.0) / np.where(cmd_abs > 0.0, cmd_abs, 1.0)
    u = np.where(moving, heading_old * np.exp(1j * dh), heading_cmd)
    # Speed limit: the commanded velocity's component along the new heading.
    speed = np.clip((v_cmd * np.conj(u)).real, p.min_speed, p.v_max) * active
    w_new = speed * u
    return z + p.dt * w_new, w_new, u_att, u_rep


def step(
    state: SwarmState,
    goals: np.ndarray,
    mission: Mission,
    config: MotionConfig,
    active: np.ndarray,
    extra_grad: np.ndarray | None = None,
) -> tuple[SwarmState, np.ndarray, np.ndarray]:
    """One gradient-flow step ``x' = -K grad(U_att + U_rep)`` of the whole swarm.

    ``goals`` (Q, 2) attractive goal per UAV; ``active`` (Q,) bool: airborne UAVs
    (inactive ones keep their position, get zero velocity and neither repel nor
    are repelled; UAV pairs inside the depot zone do not repel); ``extra_grad``
    (Q, 2) an optional extra potential gradient added to ``grad(U_att + U_rep)``
    (e.g. a planner's motion-word bias). Obstacles are
    the mission's static and dynamic circles at ``state.t``. Speed <= ``v_max`` and
    heading change <= ``phi_max * dt`` (paper eq. 2; see the module docstring).

    Returns the new state at ``t + dt`` and ``U_att``, ``U_rep`` (Q,) evaluated at
    the input state (the values that drove the step).
    """
    pos = np.asarray(state.pos, dtype=float)
    vel = np.asarray(state.vel, dtype=float)
    goals = np.asarray(goals, dtype=float)
    active = np.asarray(active, dtype=bool)
    q = pos.shape[0]
    if pos.shape != (q, 2) or vel.shape != (q, 2) or goals.shape != (q, 2) or active.shape != (q,):
        raise InputError(
            f"step needs pos, vel, goals of shape (Q, 2) and active (Q,); got "
            f"{pos.shape}, {vel.shape}, {goals.shape}, {active.shape}"
        )
    if extra_grad is not None:
        extra_grad = np.asarray(extra_grad, dtype=float)
        if extra_grad.shape != (q, 2):
            raise InputError(f"step extra_grad must have shape ({q}, 2), got {extra_grad.shape}")
    circles = mission.obstacle_circles(float(state.t))
    z, w, u_att, u_rep = _step_complex(
        _as_complex(pos), _as_complex(vel), _as_complex(goals), active, _as_complex(circles[:, :2]),
        circles[:, 2], complex(*mission.depot), _params(mission, config),
        None if extra_grad is None else _as_complex(extra_grad),
    )
    return SwarmState(_as_xy(z), _as_xy(w), float(state.t) + config.dt), u_att, u_rep


@dataclass(frozen=True)
class Flight:
    """Recorded flight of a swarm (the motion part ``M_m`` of a demonstration).

    Samples every ``config.record_dt`` seconds from take-off of the first UAV:
    ``t`` (T,); ``pos``, ``vel`` (Q, T, 2); ``u_att``, ``u_rep`` (Q, T) potentials
    at the sample (0 on the ground); ``leg`` (Q, T) int: index of the leg being
    flown (leg ``i`` ends at the route's ``i``-th target, the last leg at the depot),
    -1 on the ground (before take-off and after landing); ``done`` (Q,) landing
    time (NaN if the UAV had not landed at the time cap); ``reached`` (N,) bool and
    ``arrival`` (N,) time each target was reached (NaN if never).
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    u_att: np.ndarray
    u_rep: np.ndarray
    leg: np.ndarray
    done: np.ndarray
    reached: np.ndarray
    arrival: np.ndarray

    @property
    def n_unreached(self) -> int:
        """Number of targets never reached (non-zero only when the time cap hit)."""
        return int(np.sum(~self.reached))

    @property
    def completed(self) -> bool:
        """Every target reached and every UAV landed."""
        return bool(self.reached.all() and np.all(np.isfinite(self.done)))


def launch_order(mission: Mission, routes: Sequence[Sequence[int]],
                 rule: str = "longest_first") -> np.ndarray:
    """UAV indices in take-off order. ``"longest_first"``: the longest planned
    (straight-leg) tour first, ties by index, UAVs with an empty route last (they never
    take off); ``"index"``: UAV 0 first."""
    if rule == "index":
        return np.arange(len(routes), dtype=np.int64)
    if rule != "longest_first":
        raise InputError(f"launch order must be one of {', '.join(LAUNCH_ORDERS)}, got {rule!r}")
    lengths = route_lengths(mission, routes)
    empty = np.array([len(r) == 0 for r in routes], dtype=bool)
    return np.lexsort((np.arange(len(routes)), -lengths, empty)).astype(np.int64)


def launch_times(mission: Mission, routes: Sequence[Sequence[int]], interval: float,
                 rule: str = "longest_first") -> np.ndarray:
    """Take-off time of each UAV (Q,): ``interval`` apart in :func:`launch_order`."""
    out = np.zeros(len(routes))
    out[launch_order(mission, routes, rule)] = interval * np.arange(len(routes), dtype=float)
    return out


def fly(
    mission: Mission,
    routes: Sequence[Sequence[int]],
    config: MotionConfig | None = None,
) -> Flight:
    """Fly ``routes`` (one list of 0-based target indices per UAV) on ``mission``.

    Deterministic: no randomness is involved. See the module docstring for the
    launch, goal switching, landing and time-cap rules.
    """
    config = config or MotionConfig()
    routes = check_routes(mission, list(routes))
    q = mission.uavs
    p = _params(mission, config)
    horizon = config.horizon(mission, routes)
    every = config.record_every
    n_steps = int(math.ceil(horizon / config.dt / every - 1e-9)) * every
    static = np.asarray([[*o.center, o.radius] for o in mission.static_obstacles],
                        dtype=float).reshape(-1, 3)
    dyn = mission.dynamic_obstacles
    wps = [np.asarray(o.waypoints, dtype=float) for o in dyn]
    cz = _as_complex(np.vstack([static[:, :2], np.zeros((len(dyn), 2))]))
    cr = np.concatenate([static[:, 2], [o.radius for o in dyn]])
    n_static = static.shape[0]

    depot = complex(*mission.depot)
    lens = np.array([len(r) for r in routes])
    # goal table: row q holds the route's targets then the depot
    table = np.full((q, int(lens.max()) + 1), depot, dtype=complex)
    for i, r in enumerate(routes):
        table[i, : len(r)] = _as_complex(mission.targets[r])
    launch = launch_times(mission, routes, config.launch_interval, config.launch_order)

    z = np.full(q, depot, dtype=complex)
    w = np.zeros(q, dtype=complex)
    leg = np.zeros(q, dtype=int)
    landed = lens == 0
    done = np.where(landed, 0.0, np.nan)
    reached = np.zeros(mission.n_targets, dtype=bool)
    arrival = np.full(mission.n_targets, np.nan)
    accept = config.acceptance_radius
    rows = np.arange(q)
    rec: list[tuple[np.ndarray, ...]] = []

    k = 0
    while True:
        t = k * config.dt
        flying = (~landed) & (launch <= t + 1e-9)
        for j, wp in enumerate(wps):  # dynamic obstacles at time t
            cz[n_static + j] = complex(np.interp(t, wp[:, 0], wp[:, 1]),
                                       np.interp(t, wp[:, 0], wp[:, 2]))
        goals = table[rows, leg]
        z_new, w_new, u_att, u_rep = _step_complex(z, w, goals, flying, cz, cr, depot, p, None)
        on_grid = k % every == 0
        if on_grid:
            rec.append((z, w, u_att * flying, u_rep * flying, np.where(flying, leg, -1)))
            if landed.all() or k >= n_steps:
                break
        z, w = z_new, w_new
        k += 1
        # goal switching / landing on the new positions
        near = flying & (np.abs(z - goals) <= accept)
        if near.any():
            t_new = k * config.dt
            for u in np.flatnonzero(near).tolist():
                if leg[u] < lens[u]:
                    tgt = routes[u][leg[u]]
                    reached[tgt] = True
                    arrival[tgt] = t_new
                    leg[u] += 1
                else:
                    landed[u] = True
                    done[u] = t_new
                    w[u] = 0.0
    zs, ws, ua, ur, lg = (np.stack(c, axis=1) for c in zip(*rec, strict=True))
    return Flight(
        t=np.arange(len(rec)) * config.record_dt,
        pos=_as_xy(zs),
        vel=_as_xy(ws),
        u_att=ua,
        u_rep=ur,
        leg=lg,
        done=done,
        reached=reached,
        arrival=arrival,
    )
