"""The motion word chosen by expected free energy over the predicted conflicts (paper
eq. 9, the motion-level selection; issue 13, build item 1).

Candidates (:data:`WORDS`): the two words the loop flies. The *attractive* word is the
potential field of eq. 3 as it is; the *repulsive* word scales the attraction by
``attraction_scale`` (and, in the loop, raises the smoother plan's repulsion gain).

Predicted outcomes, per flying UAV ``q`` and word ``a``, from the **estimate** (mean and
covariance; never the truth):

- the word's command ``v_a`` (Q, 2): one potential-field step under that word from the
  estimated state (eq. 3 with the eq. 2 limits, :func:`word_velocities`);
- the conflict ``o_c`` (coming below ``d_min`` of a UAV or an obstacle within the
  horizon): its probability ``p_a`` is the closed form of
  :func:`hgm.inference.control.collision.collision_risk` with UAV ``q`` flying ``v_a``
  and every other UAV its attractive command (the default word), the estimate's
  covariances propagated at constant velocity;
- the time lost ``tau_a`` (s): over the horizon ``H``, ``(min(d, H v_max) - progress)
  / v_max`` with ``progress = min(d, H v_a . e)``, ``d`` the distance to the goal and
  ``e`` its direction: the seconds of full-speed flight toward the goal the word gives up.

Preference ``C`` (:class:`WordPreference`), as log-probabilities: ``ln p~(conflict) =
-conflict_nats``, ``ln p~(conflict-free) = ln(1 - exp(-conflict_nats))``, and ``ln
p~(tau) = -time_nats * tau + const`` (an exponential preference over the time lost).

Expected free energy (DESIGN.md "Scoring over posterior samples": preferences over
outcomes enter as ``C``; ``G = risk + ambiguity``):

    G(a) = p_a conflict_nats - (1 - p_a) ln(1 - exp(-conflict_nats)) + time_nats tau_a,

the expected surprisal of the predicted outcomes under ``C``. The ambiguity, the
expected entropy of the conflict outcome given the state, is zero: whether a predicted
trajectory comes below ``d_min`` is determined by that trajectory. Written as
``KL(q(o | a) || p~(o)) + ambiguity`` the risk would subtract the outcome entropy
``H(p_a)`` (<= ln 2 nats), which here equals the information the conflict outcome gives
about the state; that epistemic part is left out (weight 0, the plug-in score of
DESIGN.md): it would reward uncertain conflicts and break the monotonicity of ``G`` in
``p_a`` below ``exp(-conflict_nats)``. With ``conflict_nats > ln 2`` ``G`` increases
strictly with ``p_a``.

Choice: ``argmin_a G(a)`` per UAV, ties to the attractive word (outside the repulsion
range ``d0`` and more than ``v_max / (attraction_scale k_att)`` from the goal the two
words command the same velocity, so the attractive word is flown). The repulsive word
therefore wins exactly when its predicted drop in conflict probability is worth its
time: ``(p_att - p_rep)(conflict_nats + ln(1 - exp(-conflict_nats))) > time_nats
(tau_rep - tau_att)``.

Why the Gaussian propagation and not the smoother's predictive graph: the smoother's
:meth:`~hgm.inference.estimation.smoother.FactorGraphSmoother.plan` adds one step to the
ISAM2 graph in place (it can run once per update, and ISAM2 cannot be copied cheaply),
so predicting each word with it would mean one graph per word and UAV; the closed form
under each word's predicted velocity costs two potential-field steps (three with the
plan's raised repulsion) and two collision predictions per control step (the second
skipped when no flying UAV's two predicted velocities differ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hgm.errors import InputError
from hgm.inference.control.collision import collision_risk
from hgm.inference.estimation.estimator import Estimate
from hgm.sim.mission import Mission
from hgm.sim.motion import MotionConfig, SwarmState
from hgm.sim.motion import step as field_step

#: Candidate motion words, in this order along the first axis of every per-word array.
WORDS = ("attractive", "repulsive")
ATTRACTIVE, REPULSIVE = 0, 1


@dataclass(frozen=True)
class WordPreference:
    """Preference ``C`` over a motion word's outcomes (module docstring), in nats.

    ``conflict_nats``: ``-ln p~(conflict)``, the surprisal of a predicted conflict (a
    conflict is very dispreferred: the default ``ln 1e4`` prefers a conflict-free outcome
    10^4 : 1); must exceed ``ln 2`` (a conflict less preferred than its absence).
    ``time_nats``: nats per second of progress toward the goal lost over the horizon
    (``ln p~(tau) = -time_nats tau``); >= 0.
    """

    conflict_nats: float = math.log(1.0e4)
    time_nats: float = 1.0

    def __post_init__(self) -> None:
        c = self.conflict_nats
        if not (isinstance(c, int | float) and math.isfinite(c) and c > math.log(2.0)):
            raise InputError(f"word preference conflict_nats must be a finite number > ln 2 "
                             f"(a conflict dispreferred), got {c!r}")
        k = self.time_nats
        if not (isinstance(k, int | float) and math.isfinite(k) and k >= 0):
            raise InputError(f"word preference time_nats must be a finite number >= 0, "
                             f"got {k!r}")

    @property
    def log_p_conflict(self) -> float:
        """``ln p~(conflict)``."""
        return -float(self.conflict_nats)

    @property
    def log_p_free(self) -> float:
        """``ln p~(conflict-free) = ln(1 - p~(conflict))``."""
        return math.log1p(-math.exp(-float(self.conflict_nats)))


class MotionChoice(NamedTuple):
    """The choice per UAV: ``repulsive`` (Q,) bool (the argmin is the repulsive word);
    per word (2, Q) along :data:`WORDS`: ``conflict`` probability, ``time_lost`` (s) and
    ``free_energy`` G (nats). Non-flying UAVs: attractive, G 0."""

    repulsive: np.ndarray
    conflict: np.ndarray
    time_lost: np.ndarray
    free_energy: np.ndarray

    @property
    def chosen_free_energy(self) -> np.ndarray:
        """G of the chosen word (Q,)."""
        return np.where(self.repulsive, self.free_energy[REPULSIVE], self.free_energy[ATTRACTIVE])

    @property
    def chosen_conflict(self) -> np.ndarray:
        """Predicted conflict probability of the chosen word (Q,)."""
        return np.where(self.repulsive, self.conflict[REPULSIVE], self.conflict[ATTRACTIVE])


def expected_free_energy(p_conflict: np.ndarray, time_lost: np.ndarray,
                         pref: WordPreference) -> np.ndarray:
    """``G = -p ln p~(conflict) - (1 - p) ln p~(conflict-free) + time_nats tau`` (module
    docstring; the ambiguity term is zero), elementwise."""
    p = np.asarray(p_conflict, dtype=float)
    tau = np.asarray(time_lost, dtype=float)
    if np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise InputError("conflict probabilities must lie in [0, 1]")
    if np.any(~np.isfinite(tau)) or np.any(tau < 0):
        raise InputError("time lost must be finite and >= 0")
    return -p * pref.log_p_conflict - (1.0 - p) * pref.log_p_free + pref.time_nats * tau


def time_lost(pos: np.ndarray, vel: np.ndarray, goals: np.ndarray, horizon: float,
              v_max: float) -> np.ndarray:
    """Seconds of full-speed progress toward the goal lost over ``horizon`` flying
    ``vel`` from ``pos`` (module docstring), (Q,), >= 0."""
    to_goal = goals - pos
    d = np.linalg.norm(to_goal, axis=1)
    e = to_goal / np.maximum(d, 1e-12)[:, None]
    progress = np.minimum(d, horizon * np.einsum("qi,qi->q", vel, e))
    return np.maximum(np.minimum(d, horizon * v_max) - progress, 0.0) / v_max


def word_velocities(est: Estimate, goals: np.ndarray, known: Mission, mcfg: MotionConfig,
                    flying: np.ndarray, extra: np.ndarray | None, attraction_scale: float,
                    t: float, repulsion_gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The command of each word (2, Q, 2) along :data:`WORDS`, and the velocity each word
    is predicted to fly (2, Q, 2): one potential-field step (eq. 3, eq. 2 limits) from the
    estimated state toward ``goals`` with the extra gradient ``extra`` (e.g. the goal
    relief), the repulsive word's attraction scaled by ``attraction_scale`` (an extra
    gradient ``(scale - 1) k_att (p - goal)``). The repulsive word also raises the
    smoother plan's repulsion gain to ``repulsion_gain`` (the loop's ``risk_gain``): its
    predicted velocity is the step with ``k_rep`` raised as much, so the prediction sees
    what the word does (with the gain left out, both words predict the same flight until
    the attraction scale shows, and a conflict inside ``d0`` goes unanswered)."""
    state = SwarmState(est.pos, est.vel, t)
    damp = (attraction_scale - 1.0) * known.k_att * (est.pos - goals)
    rep_extra = damp if extra is None else extra + damp
    att = field_step(state, goals, known, mcfg, flying, extra)[0].vel
    rep = field_step(state, goals, known, mcfg, flying, rep_extra)[0].vel
    commands = np.stack([att, rep])
    if repulsion_gain == 1.0:
        return commands, commands
    raised = known.replace(k_rep=known.k_rep * repulsion_gain)
    rep_flown = field_step(state, goals, raised, mcfg, flying, rep_extra)[0].vel
    return commands, np.stack([att, rep_flown])


def choose_word(est: Estimate, known: Mission, t: float, goals: np.ndarray,
                velocities: np.ndarray, pref: WordPreference, horizon: float,
                active: np.ndarray, n_times: int = 11) -> MotionChoice:
    """The motion word of each ``active`` UAV by expected free energy (module docstring):
    ``velocities`` (2, Q, 2) the words' predicted velocities (:func:`word_velocities`), outcomes
    predicted from ``est`` on the obstacle map ``known`` over ``horizon`` s."""
    q = known.uavs
    velocities = np.asarray(velocities, dtype=float)
    if velocities.shape != (len(WORDS), q, 2):
        raise InputError(f"word velocities must have shape ({len(WORDS)}, {q}, 2), got "
                         f"{velocities.shape}")
    active = np.asarray(active, dtype=bool)
    p_att = collision_risk(est, known, t, horizon, n_times=n_times, active=active,
                           velocity=velocities[ATTRACTIVE]).probability
    p_rep = p_att  # the same command predicts the same outcome: skip the second prediction
    if np.any(active & np.any(velocities[REPULSIVE] != velocities[ATTRACTIVE], axis=1)):
        p_rep = collision_risk(est, known, t, horizon, n_times=n_times, active=active,
                               velocity=velocities[REPULSIVE],
                               others=velocities[ATTRACTIVE]).probability
    p = np.clip(np.stack([p_att, p_rep]), 0.0, 1.0)
    lost = np.stack([time_lost(est.pos, v, goals, horizon, known.v_max) for v in velocities])
    p, lost = np.where(active, p, 0.0), np.where(active, lost, 0.0)
    g = np.where(active, expected_free_energy(p, lost, pref), 0.0)
    repulsive = active & (g[REPULSIVE] < g[ATTRACTIVE])
    return MotionChoice(repulsive, p, lost, g)


__all__ = ["ATTRACTIVE", "REPULSIVE", "WORDS", "MotionChoice", "WordPreference", "choose_word",
           "choose_word_by_threshold", "expected_free_energy", "time_lost", "word_velocities"]


def choose_word_by_threshold(est: Estimate, known: Mission, t: float, threshold: float,
                             horizon: float, active: np.ndarray, n_times: int = 11) -> MotionChoice:
    """The loop's default rule (``GuardConfig.word_rule = "threshold"``): the repulsive word
    for each ``active`` UAV whose conflict probability, predicted at its estimated velocity
    over ``horizon`` s, exceeds ``threshold`` (eq. 9's switch with a fixed bar). Both
    words carry that probability; time lost and G are not computed (NaN)."""
    active = np.asarray(active, dtype=bool)
    p = collision_risk(est, known, t, horizon, n_times=n_times, active=active).probability
    p = np.where(active, np.clip(p, 0.0, 1.0), 0.0)
    nan = np.full((len(WORDS), known.uavs), np.nan)
    return MotionChoice(active & (p > threshold), np.stack([p, p]), nan, nan)
