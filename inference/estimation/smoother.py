"""GTSAM fixed-lag smoothing of the swarm: the EKF-style estimator of paper Fig. 3.

One ``IncrementalFixedLagSmoother`` holds every UAV's states ``[x, y, vx, vy]`` over a
short window (``EstimatorConfig.window`` control steps; older states are marginalised).

:meth:`FactorGraphSmoother.update` (the *correction*) adds, per UAV, the motion prior
from the previous state (C++ linear factor, :func:`hgm.inference.estimation.estimator.transition`:
commanded velocity plus actuation noise and wind, or constant velocity when no command
is known) and the position measurement (C++ linear factor; dropouts skipped; a delayed
measurement is attached to the state of the time it was taken). With
``EstimatorConfig.wind_sigma > 0`` the command is the air velocity flown and the
motion prior is the wind model (:func:`hgm.inference.estimation.estimator.wind_transition`:
the wind, ground minus air velocity, is a latent random walk).

:meth:`FactorGraphSmoother.plan` (the *prediction*) adds the next state of every UAV
with temporary factors: a kinematic/smoothness prior from the current state, the
attraction toward the reference point of the chosen motion word (``U_att``), the
paper's repulsion factors (eq. 3) to the other UAVs' next states and to static and
dynamic obstacles at the next time, only for pairs inside ``d0`` (gating), and soft
speed and heading-rate limits (eq. 2). Solving it gives a corrected velocity command
for the whole swarm at once. At the next :meth:`FactorGraphSmoother.update` the temporary factors are
removed and replaced by the motion prior of the command actually applied.

:meth:`FactorGraphSmoother.smoothed` reads, from the solution the last update computed, the
positions of a step ``lag`` steps back given every measurement since: the fixed-lag
smoothed estimate (for the record; the controller acts on the filtered one).

Numerical failures inside GTSAM (``RuntimeError``, e.g. an indeterminate system) are
caught and logged; the smoother restarts from its last good estimate, ``update``
returns the prediction and ``plan`` returns ``None`` (the caller falls back to the
potential-field command).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import gtsam
import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError
from hgm.inference.estimation.estimator import (
    Estimate,
    EstimatorConfig,
    check_positions,
    check_update,
    cv_predict,
    prior_estimate,
    start_mean,
    transition,
    wind_transition,
)
from hgm.inference.estimation.factors import (
    linear_factor,
    obstacle_repulsion_factor,
    speed_limit_factor,
    turn_limit_factor,
    uav_repulsion_factor,
)
from hgm.sim.mission import Mission

log = logging.getLogger(__name__)

_H_POS = np.hstack([np.eye(2), np.zeros((2, 2))])


@dataclass(frozen=True)
class PlanConfig:
    """Weights of the prediction (planning) factors.

    ``sigma_att``: attraction to the reference point (m). ``sigma_kin``: kinematic
    consistency ``p' = p + dt v'`` (m). ``accel``: smoothness, ``|v' - v| ~ accel dt``
    (m/s^2). ``k_rep``: repulsion gain of the factors (eq. 3; in units of the
    attraction's information, not the potential field's). ``margin_sigmas``: the
    repulsion distance is reduced by this many position standard deviations.
    ``speed_sigma`` (m/s), ``turn_sigma`` (rad): softness of the limits.
    ``iterations``: Gauss-Newton passes per plan. ``d0_scale``: the factors' safety
    distance is ``d0_scale * mission.d0`` (the potential field keeps the full ``d0``;
    a smaller value makes the factors a last guard near ``d_min`` and brakes less).
    """

    sigma_att: float = 0.5
    sigma_kin: float = 0.05
    accel: float = 40.0
    k_rep: float = 2.0e4
    margin_sigmas: float = 2.0
    speed_sigma: float = 0.2
    turn_sigma: float = 0.02
    iterations: int = 2
    d0_scale: float = 0.6

    def __post_init__(self) -> None:
        check_fields(self, "plan", "positive", ("sigma_att", "sigma_kin", "accel", "k_rep",
                                                "speed_sigma", "turn_sigma", "d0_scale"))
        if not (isinstance(self.margin_sigmas, int | float) and 0 <= self.margin_sigmas < 100):
            raise InputError(f"plan margin_sigmas must be in [0, 100), got {self.margin_sigmas!r}")
        if not (isinstance(self.iterations, int) and 1 <= self.iterations <= 20):
            raise InputError(f"plan iterations must be an integer in 1..20, got {self.iterations!r}")


class FactorGraphSmoother:
    """The GTSAM estimator (module docstring); implements
    :class:`hgm.inference.estimation.estimator.Estimator`."""

    def __init__(self, config: EstimatorConfig | None = None,
                 plan_config: PlanConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        self.plan_config = plan_config or PlanConfig()
        self.failures = 0
        self.factor_counts: dict[str, int] = {"uav_repulsion": 0, "obstacle_repulsion": 0}
        self._mission: Mission | None = None

    # ----------------------------------------------------------------- keys and state
    def _key(self, q: int, k: int) -> int:
        return k * self._q + q

    def _new_smoother(self) -> gtsam.IncrementalFixedLagSmoother:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(1e-3)
        params.relinearizeSkip = 1
        # Lag measured in control steps (timestamps are step indices).
        return gtsam.IncrementalFixedLagSmoother(float(self.config.window), params)

    def init(self, mission: Mission, pos0: np.ndarray, t0: float = 0.0,
             vel0: np.ndarray | None = None) -> Estimate:
        """Start at ``pos0`` (Q, 2) with the configured prior; see the protocol."""
        self._mission = mission
        self._q = mission.uavs
        self._u_prev = np.zeros((self._q, 2))
        est = prior_estimate(start_mean(mission, pos0, vel0), self.config, t0)
        self._start(est, k=0)
        return est

    def _start(self, est: Estimate, k: int) -> None:
        """(Re)start the smoother with priors ``est`` on the states of step ``k``."""
        self._smoother = self._new_smoother()
        self._k = k
        self._times = {k: est.t}
        self._solution: tuple[int, gtsam.Values] | None = None
        self._temp: list[int] = []
        self._pending = False
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps = {}
        for q in range(self._q):
            key = self._key(q, k)
            graph.add(linear_factor([key], [np.eye(4)], est.mean[q], est.cov[q]))
            values.insert(key, est.mean[q].copy())
            stamps[key] = float(k)
        self._smoother.update(graph, values, stamps)  # type: ignore[arg-type]
        self._last = est

    def _read(self, k: int) -> Estimate:
        values = self._smoother.calculateEstimate()
        self._solution = (k, values)
        mean = np.empty((self._q, 4))
        cov = np.empty((self._q, 4, 4))
        for q in range(self._q):
            key = self._key(q, k)
            mean[q] = values.atVector(key)
            cov[q] = self._smoother.marginalCovariance(key)
        return Estimate(mean, cov, self._times[k])

    def _fail(self, what: str, err: Exception, fallback: Estimate) -> Estimate:
        self.failures += 1
        msg = " ".join(str(err).split())[:160]
        log.warning("smoother %s failed at t=%.3f (%s: %s); restarting from the last estimate",
                    what, fallback.t, type(err).__name__, msg)
        inflated = fallback.cov + np.diag([1.0, 1.0, 0.5, 0.5])
        est = Estimate(fallback.mean, inflated, fallback.t)
        self._start(est, self._k + 2)
        return est

    def smoothed(self, lag: int) -> tuple[float, np.ndarray] | None:
        """The fixed-lag smoothed positions (Q, 2) of the step ``lag`` steps before the last
        update, and its time: that step's states given every measurement up to the last
        update (the window's solution the update computed; no extra solve). None when the
        step is not in the window (``lag`` >= ``window``, the first steps, right after a
        restart). The controller acts on the filtered estimate (lag 0); this is what the
        smoother knows of the recent past."""
        if isinstance(lag, bool) or not isinstance(lag, int | np.integer) or lag < 0:
            raise InputError(f"smoothed lag must be a non-negative integer, got {lag!r}")
        lag = int(lag)
        sol = self._solution
        if sol is None or lag >= self.config.window:
            return None
        k, values = sol
        j = k - lag
        if j not in self._times or not values.exists(self._key(0, j)):
            return None
        pos = np.array([values.atVector(self._key(q, j))[:2] for q in range(self._q)])
        return self._times[j], pos

    def observe(self, mission: Mission) -> None:
        """Replace the obstacle map the plan's repulsion factors see (same UAVs, e.g. with
        hidden obstacles sensed in flight)."""
        if self._mission is None:
            raise InputError("smoother.observe called before init")
        if mission.uavs != self._q:
            raise InputError(f"smoother.observe: mission has {mission.uavs} UAVs, not {self._q}")
        self._mission = mission

    @property
    def estimate(self) -> Estimate:
        """The last estimate returned by :meth:`FactorGraphSmoother.update`."""
        return self._last

    # --------------------------------------------------------------------- correction
    def update(self, meas: np.ndarray, t: float, command: np.ndarray | None = None,
               meas_time: float | None = None) -> Estimate:
        """Correction step (module docstring); returns the filtered estimate at ``t``."""
        if self._mission is None:
            raise InputError("smoother.update called before init")
        z, u = check_update(meas, command, self._q)
        t = float(t)
        prev = self._last
        dt = t - prev.t
        if not dt > 0:
            raise InputError(f"update time {t} must be after the previous one ({prev.t})")
        k_prev, k = self._k, self._k + 1
        if self._pending and not math.isclose(self._times[k], t, abs_tol=1e-9):
            raise InputError(f"update at t={t} does not match the planned step t={self._times[k]}")
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps: dict[int, float] = {}
        wind = u is not None and self.config.wind_sigma > 0
        if wind:
            f, g, qcov = wind_transition(dt, self.config)
        else:
            f, g, qcov = transition(dt, self.config, commanded=u is not None)
        du = None if u is None else (u - self._u_prev if wind else u)
        for q in range(self._q):
            ka, kb = self._key(q, k_prev), self._key(q, k)
            b = g @ du[q] if du is not None else np.zeros(4)
            graph.add(linear_factor([ka, kb], [-f, np.eye(4)], b, qcov))
            if not self._pending:
                values.insert(kb, f @ prev.mean[q] + b)
                stamps[kb] = float(k)
        self._times[k] = t
        u_old = self._u_prev
        if u is not None:
            self._u_prev = u.copy()
        km = self._meas_step(k, t if meas_time is None else float(meas_time))
        rcov = np.eye(2) * self.config.sigma_meas**2
        if km is not None:
            for q in np.flatnonzero(~np.isnan(z[:, 0])).tolist():
                graph.add(linear_factor([self._key(int(q), km)], [_H_POS], z[q], rcov))
        remove = self._temp
        try:
            self._smoother.update(graph, values, stamps, remove)  # type: ignore[arg-type]
            self._k = k
            self._pending = False
            self._temp = []
            est = self._read(k)
        except RuntimeError as err:
            pred = cv_predict(prev, t, self.config)
            if u is not None:  # in wind the latent wind (v - u) carries over
                v = u + (prev.vel - u_old) if wind else u
                pred = Estimate(np.hstack([pred.mean[:, :2], v]), pred.cov, t)
            est = self._fail("update", err, pred)
        self._times = {j: s for j, s in self._times.items() if j > self._k - self.config.window - 2}
        self._last = est
        return est

    def _meas_step(self, k: int, t_meas: float) -> int | None:
        """The step whose time is closest to ``t_meas`` inside the window, or None."""
        live = [j for j in self._times if j > k - self.config.window]
        best = min(live, key=lambda j: abs(self._times[j] - t_meas))
        steps = sorted(self._times.values())
        tol = 0.5 * (steps[-1] - steps[-2]) if len(steps) > 1 else 0.0
        return best if abs(self._times[best] - t_meas) <= tol + 1e-9 else None

    # --------------------------------------------------------------------- prediction
    def _motion_factors(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values,
                        stamps: dict[int, float], ref: np.ndarray, u_ref: np.ndarray,
                        dt: float, active: np.ndarray, turn: np.ndarray) -> None:
        """The next state of every UAV: kinematics, attraction to its reference point and,
        for flying UAVs, the speed (and, when moving, heading-rate) limits."""
        m, pc = self._mission, self.plan_config
        assert m is not None
        k, kn = self._k, self._k + 1
        i2, z2 = np.eye(2), np.zeros((2, 2))
        a_prev = -np.block([[i2, z2], [z2, i2]])
        a_next = np.block([[i2, -dt * i2], [z2, i2]])
        sdv = pc.accel * dt
        kin_cov = np.diag([pc.sigma_kin**2] * 2 + [sdv**2] * 2)
        att_cov = np.eye(2) * pc.sigma_att**2
        for q in range(self._q):
            ka, kb = self._key(q, k), self._key(q, kn)
            graph.add(linear_factor([ka, kb], [a_prev, a_next], np.zeros(4), kin_cov))
            graph.add(linear_factor([kb], [_H_POS], ref[q], att_cov))
            values.insert(kb, np.concatenate([ref[q], u_ref[q]]))
            stamps[kb] = float(kn)
            if active[q]:
                graph.add(speed_limit_factor(kb, m.v_max, pc.speed_sigma))
                if turn[q]:
                    graph.add(turn_limit_factor(ka, kb, m.phi_max * dt, pc.turn_sigma))

    def _uav_repulsion(self, graph: gtsam.NonlinearFactorGraph, now: np.ndarray,
                       ref: np.ndarray, sig: np.ndarray, repel: np.ndarray, gain: np.ndarray,
                       d0: float) -> int:
        """UAV-UAV repulsion factors between the ``repel`` UAVs closer than ``d0`` (plus
        their margins) now or at their reference points; returns how many."""
        pc, kn = self.plan_config, self._k + 1
        idx = np.flatnonzero(repel)
        n_uav = 0
        if idx.size > 1:
            d_now = np.linalg.norm(now[idx][:, None] - now[idx][None], axis=-1)
            d_nxt = np.linalg.norm(ref[idx][:, None] - ref[idx][None], axis=-1)
            marg = pc.margin_sigmas * np.hypot(sig[idx][:, None], sig[idx][None])
            near = (np.minimum(d_now, d_nxt) - marg) < d0
            for a, b in zip(*np.nonzero(np.triu(near, 1)), strict=True):
                qa, qb = int(idx[a]), int(idx[b])
                kr = pc.k_rep * max(gain[qa], gain[qb])
                graph.add(uav_repulsion_factor(self._key(qa, kn), self._key(qb, kn), d0, kr,
                                               float(marg[a, b])))
                n_uav += 1
        return n_uav

    def _obstacle_repulsion(self, graph: gtsam.NonlinearFactorGraph, ref: np.ndarray, sig: np.ndarray,
                            active: np.ndarray, gain: np.ndarray, d0: float,
                            t_next: float) -> int:
        """Obstacle repulsion factors of the flying UAVs whose reference point comes within
        ``d0`` (plus the margin) of an obstacle at ``t_next``; returns how many."""
        m, pc, kn = self._mission, self.plan_config, self._k + 1
        assert m is not None
        circles = m.obstacle_circles(t_next)
        n_obs = 0
        fly = np.flatnonzero(active)
        if circles.shape[0] and fly.size:
            d = (np.linalg.norm(ref[fly][:, None] - circles[None, :, :2], axis=-1)
                 - circles[None, :, 2] - pc.margin_sigmas * sig[fly][:, None])
            for a, o in zip(*np.nonzero(d < d0), strict=True):
                q = int(fly[a])
                graph.add(obstacle_repulsion_factor(self._key(q, kn), circles[o], d0,
                                                    pc.k_rep * gain[q],
                                                    float(pc.margin_sigmas * sig[q])))
                n_obs += 1
        return n_obs

    def plan(self, u_ref: np.ndarray, t_next: float, active: np.ndarray | None = None,
             repel: np.ndarray | None = None, gain: np.ndarray | None = None,
             turn: np.ndarray | None = None) -> np.ndarray | None:
        """Prediction step: corrected velocities (Q, 2) for the interval to ``t_next``.

        ``u_ref`` (Q, 2): the reference velocity of each UAV's motion word (e.g. the
        potential-field command); the reference point is ``p + dt u_ref``. ``active``:
        UAVs that fly (others get no nonlinear factors). ``repel``: UAVs that take part
        in UAV-UAV repulsion (default: ``active``). ``gain`` (Q,): multiplier of the
        repulsion gain per UAV (a repulsive motion word). ``turn``: UAVs whose heading
        is defined (moving), which get the heading-rate factor (default: estimated speed
        >= 1 m/s; a UAV at rest takes any heading). ``None`` on a GTSAM failure.
        """
        if self._mission is None:
            raise InputError("smoother.plan called before init")
        if self._pending:
            raise InputError("plan called twice without an update in between")
        m = self._mission
        pc = self.plan_config
        u_ref = check_positions(u_ref, self._q, "reference velocities")
        est = self._last
        dt = float(t_next) - est.t
        if not dt > 0:
            raise InputError(f"plan time {t_next} must be after the estimate time {est.t}")
        active = np.ones(self._q, bool) if active is None else np.asarray(active, bool)
        repel = active if repel is None else np.asarray(repel, bool) & active
        gain = np.ones(self._q) if gain is None else np.asarray(gain, dtype=float)
        moving = np.linalg.norm(self._last.vel, axis=1) >= 1.0
        turn = moving if turn is None else np.asarray(turn, bool)
        kn = self._k + 1
        d0 = pc.d0_scale * m.d0
        if d0 <= m.d_min:
            raise InputError(f"plan safety distance {d0} must exceed d_min ({m.d_min})")
        ref = est.pos + dt * u_ref
        sig = np.sqrt(np.maximum(est.cov[:, 0, 0] + est.cov[:, 1, 1], 0.0) / 2)
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps: dict[int, float] = {}
        self._motion_factors(graph, values, stamps, ref, u_ref, dt, active, turn)
        n_uav = self._uav_repulsion(graph, est.pos, ref, sig, repel, gain, d0)
        n_obs = self._obstacle_repulsion(graph, ref, sig, active, gain, d0, float(t_next))
        self.factor_counts = {"uav_repulsion": n_uav, "obstacle_repulsion": n_obs}
        try:
            self._smoother.update(graph, values, stamps)  # type: ignore[arg-type]
            self._temp = list(self._smoother.getISAM2Result().getNewFactorsIndices())
            self._pending = True
            self._times[kn] = float(t_next)
            for _ in range(pc.iterations - 1):
                self._smoother.update()
            sol = self._smoother.calculateEstimate()
            vel = np.array([sol.atVector(self._key(q, kn))[2:] for q in range(self._q)])
        except RuntimeError as err:
            self._fail("plan", err, est)
            return None
        if not np.all(np.isfinite(vel)):
            self._fail("plan", RuntimeError("non-finite solution"), est)
            return None
        return vel
