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

Stall escape: between two obstacles closer than about ``2 d0`` with the goal beyond
the gap, the goal-side senses point into the gap from both sides and cancel, the
repulsion outweighs the attraction, and the field holds the UAV still (measured: a
valley-site flight hovering 130 m short of its target for 340 s, 32 m from each
obstacle edge of a 40 m gap). A UAV that has come no closer than
:data:`STALL_PROGRESS` m to its goal for :data:`STALL_SECONDS` s (while flying,
outside the acceptance radius) turns every obstacle in one sense, counter-clockwise,
with :data:`ESCAPE_GAIN` times the usual tangential push (so it slides along the gap and
round one of the obstacles instead of into the gap), and in the other sense each time it
stalls again, until it has come :data:`STALL_PROGRESS` m closer than its best before the
stall, or its goal changes (the next leg, or a monitor's new route). Only the obstacles'
tangential guard changes, so a UAV stalled for any other reason (a headwind beyond
``v_max``, far from obstacles) flies as before, and a flight in which no UAV stalls is
exactly the flight without the rule. Measured by
flying the GA-RF demonstrations' routes again (150 missions each, 3 static obstacles,
N = 50, Q = 5, same gusts): breezy site, 2 UAVs that never landed now land and no other
flight changes; valley site, 1 of 2 now lands (the other still hovers 33 m from the edge
of a single obstacle between it and its target: a minimum the rule does not leave), and
the valley-site hover above lands 155 s after take-off. A target within ``d0`` of the
obstacles around it stays unreachable for the field, with the rule as without it.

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

Flight in a site (:mod:`hgm.sim.site`, ``fly(..., site=...)``): the velocity the
field asks for is a *ground* velocity; the UAV commands an *air* velocity through
the wind triangle (:func:`wind_triangle`) on its own wind estimate, a first-order
low-pass (``MotionConfig.wind_time_constant``) of observed ground velocity minus
flown air velocity (never the site's truth); the limits above act on the air
velocity (airspeed <= ``v_max``, heading of the air velocity); the ground velocity
is air velocity + wind(position) + the UAV's OU gust. Time during which the wind
cannot be compensated is reported (``Flight.wind_limited_s``). Hidden obstacles
repel as static ones once a UAV has come within ``MotionConfig.sensing_range``.
A calm site flies through the still-air kernel, exactly as ``site=None``
(``tests/test_motion_wind.py`` also checks that the wind path with zero wind gives
the same trajectories array-equal).

Pausing a flight (``fly(..., monitor=...)``, :mod:`hgm.sim.flight_monitor`): every
``monitor.every`` seconds a callback sees what the UAVs' logs hold since its last call
(noisy GNSS fixes, commanded air velocities, targets visited and remaining; never the
truth, nor the autopilot's truth-derived wind estimate) and may return new remaining
routes, flown from where the UAVs are; the time cap then grows to the new routes' cap
(never shrinks). Without a monitor the flight is byte-identical to the flight before the hook
existed (``tests/test_flight_monitor.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError
from hgm.sim.flight_monitor import FlightMonitor, Monitoring
from hgm.sim.metrics import check_routes, route_lengths
from hgm.sim.mission import Mission
from hgm.sim.potential import EPS_DISTANCE
from hgm.sim.site import Site, check_hidden_clear, gust_init, gust_step, wind_at_complex

#: Take-off orders of :class:`MotionConfig` (see :func:`launch_order`).
LAUNCH_ORDERS = ("longest_first", "index")
#: Stall escape (module docstring): seconds without :data:`STALL_PROGRESS` m of progress.
STALL_SECONDS = 10.0
#: Stall escape: metres closer to the goal that count as progress.
STALL_PROGRESS = 5.0
#: Stall escape: the obstacles' tangential guard of an escaping UAV, times its usual one.
ESCAPE_GAIN = 3.0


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
    ``min_speed`` (m/s) airborne speed floor (airspeed in wind);
    ``wind_time_constant`` (s): time constant of each UAV's onboard wind estimate, a
    first-order low-pass of (observed ground velocity - flown air velocity) that the
    wind-triangle guidance uses (shorter follows gusts, longer averages them out);
    ``sensing_range`` (m): a hidden obstacle of the site repels once some UAV has come
    this close to its boundary (and from then on for the whole swarm).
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
    wind_time_constant: float = 2.0
    sensing_range: float = 150.0

    def __post_init__(self) -> None:
        if self.launch_order not in LAUNCH_ORDERS:
            raise InputError(f"motion config 'launch_order' must be one of "
                             f"{', '.join(LAUNCH_ORDERS)}, got {self.launch_order!r}")
        check_fields(self, "motion config", "positive",
                     ("dt", "gain", "acceptance_radius", "time_factor", "wind_time_constant"))
        check_fields(self, "motion config", "non-negative",
                     ("launch_interval", "time_margin", "tangential", "min_speed", "sensing_range"))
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


def _field_velocity(
    z: np.ndarray,
    g: np.ndarray,
    active: np.ndarray,
    cz: np.ndarray,
    cr: np.ndarray,
    depot: complex,
    p: _Params,
    extra: np.ndarray | None,
    seen: np.ndarray | None = None,
    escape: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The velocity the potential field asks for, ``-K grad(U_att + U_rep)`` plus the
    local-minimum guard, on complex coordinates; see :func:`step`.

    ``z``, ``g`` (Q,) positions and goals; ``cz``, ``cr`` (K,) obstacle centres and
    radii; ``extra`` (Q,) extra gradient or None; ``seen`` (K,) bool: obstacles that
    repel (None: all); ``escape`` (Q,) +1 / -1: the UAV's obstacle guard turns every
    obstacle counter-clockwise / clockwise (the stall escape of the module docstring),
    0 or None: the goal side. Returns ``v_cmd``, ``U_att`` and ``U_rep`` (Q,).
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
    mask[:, q:] = active[:, None] if seen is None else active[:, None] & seen[None, :]
    s = s * mask
    u_rep = 0.5 * p.k_rep * np.sum(s * s, axis=1)
    fe = (p.k_rep * s / (d * d * np.maximum(dc, EPS_DISTANCE))) * diff  # |dU/dd| * unit vector
    force = np.sum(fe, axis=1)  # -grad U_rep
    # Local-minimum guard: push along 1j * e (CCW of the away-direction) around UAVs,
    # toward the goal's side around obstacles.
    if cz.shape[0]:
        sense = escape[:, None] if escape is not None and escape.any() else None
        plain = fe[:, q:].copy() if sense is not None else None
        toward = (1j * fe[:, q:]).real * to_goal.real[:, None] \
            + (1j * fe[:, q:]).imag * to_goal.imag[:, None]
        fe[:, q:] = np.where(toward >= 0.0, fe[:, q:], -fe[:, q:])
        if sense is not None and plain is not None:
            fe[:, q:] = np.where(sense != 0, ESCAPE_GAIN * sense * plain, fe[:, q:])
    force = force + (p.tangential * 1j) * np.sum(fe, axis=1)
    v_cmd = p.gain * (p.k_att * to_goal + force)
    if extra is not None:
        v_cmd = v_cmd - p.gain * extra
    return v_cmd, u_att, u_rep


def _limit(w: np.ndarray, v_cmd: np.ndarray, active: np.ndarray, p: _Params) -> np.ndarray:
    """The dynamics limits (eq. 2) on complex velocities: the heading of ``w`` turns
    toward ``v_cmd`` by at most ``phi_max * dt``; the speed is ``v_cmd``'s component
    along the new heading clipped to ``[min_speed, v_max]``; inactive UAVs get 0."""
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
    return speed * u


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
    escape: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The vectorised still-air step kernel on complex coordinates (``x + iy``); see
    :func:`step`. Returns new positions, new velocities, ``U_att`` and ``U_rep`` (Q,).
    """
    v_cmd, u_att, u_rep = _field_velocity(z, g, active, cz, cr, depot, p, extra, escape=escape)
    w_new = _limit(w, v_cmd, active, p)
    return z + p.dt * w_new, w_new, u_att, u_rep


def wind_triangle(v_des: np.ndarray, wind: np.ndarray, v_max: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Air velocity (Q,) complex that flies the asked ground velocity ``v_des`` (Q,)
    in the wind estimate ``wind`` (Q,), airspeed at most ``v_max``.

    Where ``|v_des - wind| <= v_max`` the air velocity is ``v_des - wind`` (the asked
    ground velocity exactly). Otherwise the cross-track component ``c`` of the wind
    (relative to the direction of ``v_des``) is cancelled and the rest of the airspeed,
    ``sqrt(v_max^2 - c^2)``, is put along track (the ground speed is then less than
    asked): the air velocity points that way, with the magnitude ``|v_des - wind|``
    (over-asked, as the field's still-air command is, so that the speed limit of
    :func:`_limit` gives ``v_max`` once the heading is there and during most of a
    turn); with no cross wind ``v_des - wind`` is left to the speed limit as it is.
    Also returns ``limited`` (Q,) bool: the wind cannot be compensated, ``|c| >= v_max``
    or no forward ground speed (``sqrt(v_max^2 - c^2) + wind_along <= 0``).
    """
    s = np.abs(v_des)
    ut = np.where(s > 0.0, v_des, 1.0) / np.where(s > 0.0, s, 1.0)
    rel = wind * np.conj(ut)
    c = rel.imag
    a2 = v_max * v_max - c * c
    along = np.sqrt(np.maximum(a2, 0.0))
    limited = (a2 <= 0.0) | (along + rel.real <= 0.0)
    air = v_des - wind
    fix = (np.abs(air) > v_max) & (c != 0.0)
    if fix.any():
        crab = (along - 1j * np.clip(c, -v_max, v_max)) * ut  # |crab| = v_max
        air = np.where(fix, (np.abs(air) / v_max) * crab, air)
    return air, limited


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

    In a site (wind), ``vel`` is the ground velocity; ``air`` (Q, T, 2) the air
    velocity flown (commanded, after the dynamics limits) at each sample; ``air_mean``
    (Q, T, 2) its mean over the interval from each sample to the next (0 after the last
    sample), so that ``pos[:, k+1] = pos[:, k] + record_dt * (air_mean[:, k] + mean
    wind)`` (what a flight log records); ``wind_limited_s`` (Q,) seconds during which
    the wind could not be compensated within ``v_max`` (see :func:`wind_triangle`);
    ``hidden_sensed`` (K,) time each hidden obstacle was first sensed (NaN if never).
    In still air ``air`` equals ``vel`` and ``wind_limited_s`` is 0. ``None`` only in
    flights built by other code before these fields existed.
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
    air: np.ndarray | None = None
    air_mean: np.ndarray | None = None
    wind_limited_s: np.ndarray | None = None
    hidden_sensed: np.ndarray | None = None

    @property
    def wind_limited(self) -> bool:
        """Some UAV met a wind it could not compensate within ``v_max``."""
        return bool(self.wind_limited_s is not None and np.any(self.wind_limited_s > 0))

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


class _Course(NamedTuple):
    """The per-flight tables of :func:`fly`: goal ``table`` (Q, L) (route targets then
    the depot), route lengths ``lens``, take-off times ``launch`` (Q,), obstacle
    centres ``cz`` and radii ``cr`` (static, dynamic, then the site's hidden ones),
    dynamic waypoints ``wps`` (their rows start at ``n_static``), recorded steps cap."""

    table: np.ndarray
    lens: np.ndarray
    launch: np.ndarray
    cz: np.ndarray
    cr: np.ndarray
    n_static: int
    wps: list[np.ndarray]
    n_steps: int


def _course(mission: Mission, routes: list[list[int]], config: MotionConfig,
            hidden: np.ndarray) -> _Course:
    horizon = config.horizon(mission, routes)
    every = config.record_every
    n_steps = int(math.ceil(horizon / config.dt / every - 1e-9)) * every
    static = np.asarray([[*o.center, o.radius] for o in mission.static_obstacles],
                        dtype=float).reshape(-1, 3)
    dyn = mission.dynamic_obstacles
    wps = [np.asarray(o.waypoints, dtype=float) for o in dyn]
    cz = _as_complex(np.vstack([static[:, :2], np.zeros((len(dyn), 2)), hidden[:, :2]]))
    cr = np.concatenate([static[:, 2], [o.radius for o in dyn], hidden[:, 2]])
    table, lens = _goal_table(mission, routes)
    launch = launch_times(mission, routes, config.launch_interval, config.launch_order)
    return _Course(table, lens, launch, cz, cr, static.shape[0], wps, n_steps)


class _WindFlight:
    """Wind side of a flight in a site: true wind + OU gust move the UAVs, each UAV's
    onboard wind estimate ``est`` (low-pass, ``wind_time_constant``, of the noise-free
    ground minus air velocity) drives the wind-triangle guidance, hidden obstacles repel
    once sensed (module docstring of :mod:`hgm.sim.site`). ``est`` is the truth side
    flying the UAV: it never leaves :func:`fly` (a monitor does not see it).
    """

    def __init__(self, site: Site, q: int, n_known: int, config: MotionConfig, seed: int) -> None:
        self.site = site
        self.rng = np.random.default_rng(seed)
        self.gust = np.ascontiguousarray(gust_init((q,), site, self.rng))  # (Q, 2) real
        self.est = np.zeros(q, dtype=complex)
        self.alpha = -math.expm1(-config.dt / config.wind_time_constant)
        self.hz, self.hr = _as_complex(site.hidden[:, :2]), site.hidden[:, 2]
        self.seen = np.concatenate([np.ones(n_known, dtype=bool), np.zeros(self.hr.size, bool)])
        self.sensed = np.full(self.hr.size, np.nan)
        self.limited_s = np.zeros(q)
        self.range = float(config.sensing_range)

    def step(self, z: np.ndarray, a: np.ndarray, goals: np.ndarray, flying: np.ndarray,
             c: _Course, p: _Params, depot: complex, t: float, escape: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One step: new positions, air velocities, ground velocities, ``U_att``, ``U_rep``
        (``escape``: the stall escape's senses, :func:`_field_velocity`)."""
        if self.hr.size and not self.seen[self.seen.size - self.hr.size:].all():
            near = np.abs(z[flying][:, None] - self.hz[None, :]) - self.hr[None, :] <= self.range
            new = near.any(axis=0) & np.isnan(self.sensed)
            self.sensed[new] = t
            self.seen[self.seen.size - self.hr.size:] = np.isfinite(self.sensed)
        v_des, u_att, u_rep = _field_velocity(z, goals, flying, c.cz, c.cr, depot, p, None,
                                              self.seen, escape)
        air_cmd, limited = wind_triangle(v_des, self.est, p.v_max)
        a_new = _limit(a, air_cmd, flying, p)
        true = wind_at_complex(self.site, z.real, z.imag) + self.gust.view(np.complex128)[:, 0]
        g_new = a_new + true * flying
        self.est = np.where(flying, self.est + self.alpha * (g_new - a_new - self.est), self.est)
        self.gust = gust_step(self.gust, p.dt, self.site, self.rng)
        self.limited_s += p.dt * (limited & flying)
        return z + p.dt * g_new, a_new, g_new, u_att, u_rep


class _StallEscape:
    """The stall escape's state per UAV (module docstring): its goal, the closest it has
    come to it (in steps of :data:`STALL_PROGRESS`), since when, and its escape sense (0:
    none) with the distance that ends it."""

    def __init__(self, q: int) -> None:
        self.best = np.full(q, np.inf)
        self.since = np.zeros(q)
        self.sense = np.zeros(q)
        self.until = np.full(q, -np.inf)
        self.goal = np.full(q, np.nan, dtype=complex)

    def update(self, z: np.ndarray, goals: np.ndarray, flying: np.ndarray, t: float,
               radius: float) -> np.ndarray | None:
        """Advance to time ``t`` (positions ``z``, goals, who flies); the senses to fly
        the next step with, None while no UAV escapes (the field exactly as without it).
        A new goal (the next leg, or a monitor's new route) starts the UAV afresh."""
        d = np.abs(z - goals)
        reset = (goals != self.goal) | ~flying
        self.goal = goals.copy()
        self.best[reset], self.since[reset], self.sense[reset] = np.inf, t, 0.0
        closer = d < self.best - STALL_PROGRESS
        self.best[closer], self.since[closer] = d[closer], t
        done = (self.sense != 0) & (d < self.until)
        self.sense[done] = 0.0
        stalled = flying & (d > radius) & (t - self.since >= STALL_SECONDS)
        again = stalled & (self.sense != 0)  # stalled in the escape too: the other sense
        first = stalled & (self.sense == 0)
        self.sense[again] = -self.sense[again]
        self.sense[first], self.until[first] = 1.0, self.best[first] - STALL_PROGRESS
        self.since[stalled] = t
        return self.sense if self.sense.any() else None


def fly(
    mission: Mission,
    routes: Sequence[Sequence[int]],
    config: MotionConfig | None = None,
    *,
    site: Site | None = None,
    seed: int = 0,
    monitor: FlightMonitor | None = None,
) -> Flight:
    """Fly ``routes`` (one list of 0-based target indices per UAV) on ``mission``,
    in still air or in ``site`` (its wind as given: pass :func:`hgm.sim.site.wind_of_day`
    for a day's wind).

    In still air (``site=None`` or a calm site) deterministic, no randomness. In a
    site the potential field asks for a ground velocity, the guidance turns it into an
    air velocity with the wind triangle (:func:`wind_triangle`) on the UAV's own wind
    estimate, the dynamics limits (eq. 2) apply to the air velocity, and the ground
    velocity is air velocity + wind(pos) + gust; the gusts draw from ``seed``. A hidden
    obstacle covering the depot or a target is an :class:`InputError`
    (:func:`hgm.sim.site.check_hidden_clear`, as for static obstacles). See the
    module docstring for the launch, goal switching, landing and time-cap rules.

    ``monitor`` (:class:`hgm.sim.flight_monitor.FlightMonitor`): called every
    ``monitor.every`` s with what the UAVs' logs hold (never the truth); it may return new
    remaining routes, which the UAVs fly from where they are. Without one (None) the
    flight is exactly the unmonitored one. When a monitor changes the routes the time cap
    becomes the larger of the current cap and :meth:`MotionConfig.horizon` of the new
    full routes (visited + remaining), so a lengthening replan is not cut short.
    """
    config = config or MotionConfig()
    checked = check_routes(mission, list(routes))
    if site is not None:
        check_hidden_clear(site, mission.depot, mission.targets)
    return _fly(mission, checked, config, None if site is None or site.is_calm else site, seed,
                monitor)


def _goal_table(mission: Mission, routes: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Goal table (Q, L) (route targets, then the depot) and route lengths (Q,)."""
    lens = np.array([len(r) for r in routes])
    table = np.full((mission.uavs, int(lens.max()) + 1), complex(*mission.depot), dtype=complex)
    for i, r in enumerate(routes):
        table[i, : len(r)] = _as_complex(mission.targets[r])
    return table, lens


def _rerouted(c: _Course, mission: Mission, routes: list[list[int]], config: MotionConfig
              ) -> _Course:
    """The course with new full routes: their goal table, and the time cap raised to
    theirs when it is longer (a replan that lengthens the routes is flown to the end)."""
    table, lens = _goal_table(mission, routes)
    every = config.record_every
    steps = int(math.ceil(config.horizon(mission, routes) / config.dt / every - 1e-9)) * every
    return c._replace(table=table, lens=lens, n_steps=max(c.n_steps, steps))


def _fly(mission: Mission, routes: list[list[int]], config: MotionConfig,
         site: Site | None, seed: int, monitor: FlightMonitor | None = None) -> Flight:
    """The flight loop of :func:`fly`; ``site=None`` takes the still-air kernel."""
    q, p, every = mission.uavs, _params(mission, config), config.record_every
    mon = None if monitor is None else Monitoring(monitor, q, config.record_dt)
    routes = [list(r) for r in routes]
    c = _course(mission, routes, config, np.zeros((0, 3)) if site is None else site.hidden)
    wind = None if site is None else _WindFlight(site, q, c.cz.size - site.hidden.shape[0],
                                                 config, seed)
    depot, rows = complex(*mission.depot), np.arange(q)
    stall = _StallEscape(q)
    z = np.full(q, depot, dtype=complex)
    a = np.zeros(q, dtype=complex)  # air velocity (the state the limits act on)
    g, acc = a.copy(), a.copy()  # ground velocity; air velocity summed over the interval
    leg = np.zeros(q, dtype=int)
    landed = c.lens == 0
    done = np.where(landed, 0.0, np.nan)
    reached = np.zeros(mission.n_targets, dtype=bool)
    arrival = np.full(mission.n_targets, np.nan)
    rec: list[tuple[np.ndarray, ...]] = []
    k = 0
    while True:
        t = k * config.dt
        flying = (~landed) & (c.launch <= t + 1e-9)
        for j, wp in enumerate(c.wps):  # dynamic obstacles at time t
            c.cz[c.n_static + j] = complex(np.interp(t, wp[:, 0], wp[:, 1]),
                                           np.interp(t, wp[:, 0], wp[:, 2]))
        goals = c.table[rows, leg]
        escape = stall.update(z, goals, flying, t, config.acceptance_radius)
        if wind is None:
            z_new, a_new, u_att, u_rep = _step_complex(z, a, goals, flying, c.cz, c.cr, depot, p,
                                                       None, escape)
            g_new = a_new
        else:
            z_new, a_new, g_new, u_att, u_rep = wind.step(z, a, goals, flying, c, p, depot, t,
                                                          escape)
        if k % every == 0:
            a_mean = acc / every
            rec.append((z, g, a, a_mean, u_att * flying, u_rep * flying,
                        np.where(flying, leg, -1)))
            acc = np.zeros(q, dtype=complex)
            if landed.all() or k >= c.n_steps:
                break
            if mon is not None:
                mon.sample(t, z, a, a_mean, flying)
                new = mon.call(routes, leg, landed) if mon.due() else None
                if new is not None:
                    routes = [r[: int(leg[u])] + new[u] for u, r in enumerate(routes)]
                    c = _rerouted(c, mission, routes, config)
        z, a, g = z_new, a_new, g_new
        acc = acc + a_new
        k += 1
        near = flying & (np.abs(z - goals) <= config.acceptance_radius)
        for u in np.flatnonzero(near).tolist():  # goal switching / landing
            if leg[u] < c.lens[u]:
                reached[routes[u][leg[u]]] = True
                arrival[routes[u][leg[u]]] = k * config.dt
                leg[u] += 1
            else:
                landed[u], done[u] = True, k * config.dt
                a[u] = g[u] = 0.0
    zs, gs, as_, means, ua, ur, lg = (np.stack(x, axis=1) for x in zip(*rec, strict=True))
    means = np.concatenate([means[:, 1:], np.zeros((q, 1), dtype=complex)], axis=1)
    return Flight(
        t=np.arange(len(rec)) * config.record_dt, pos=_as_xy(zs), vel=_as_xy(gs), u_att=ua,
        u_rep=ur, leg=lg, done=done, reached=reached, arrival=arrival, air=_as_xy(as_),
        air_mean=_as_xy(means), wind_limited_s=np.zeros(q) if wind is None else wind.limited_s,
        hidden_sensed=np.zeros(0) if wind is None else wind.sensed,
    )
