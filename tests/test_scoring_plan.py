"""The scores a plan reports (paper eq. 4 per level, eq. 11's total) against Monte Carlo
over Dirichlet posterior samples of the fitted operator rows (the word first, the row
second)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp

from hgm.dirichlet import kl
from hgm.inference.planning.planner import PlannerConfig, plan
from hgm.inference.planning.scoring import DEFAULT_EPS, smooth
from hgm.sim.mission import random_mission
from hgm.sim.routes import assignment_from_routes, pad_routes

#: Posterior draws per operator row for the Monte Carlo oracle.
N_DRAWS = 4000


def _log_dirichlet(alpha: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``log theta`` (n, K) of ``theta ~ Dir(alpha)``, drawn in log space (Gamma(a + 1)
    U^(1/a) for small ``a``) so that no entry underflows to ``log 0``."""
    log_g = np.log(rng.gamma(alpha + 1.0, size=(n, alpha.size))) + np.log(rng.random((n, alpha.size))) / alpha
    return log_g - logsumexp(log_g, axis=1, keepdims=True)


def _mc_event_kl(alpha: np.ndarray, events: list[tuple[int, int, float]],
                 rng: np.random.Generator) -> tuple[float, float, float]:
    """Monte Carlo over ``theta_s ~ Dir(alpha[c])`` (one draw per row and sample, shared by
    the events of that row) of ``sum_e w_e KL(q_{k_e} || theta_s[c_e])``: (mean, its
    standard error, the plug-in sum at the posterior mean)."""
    k = alpha.shape[1]
    q = smooth(np.eye(k), DEFAULT_EPS)
    total = np.zeros(N_DRAWS)
    plug = 0.0
    for c in sorted({e[0] for e in events}):
        log_theta = _log_dirichlet(alpha[c], N_DRAWS, rng)  # (S, K)
        tb = alpha[c] / alpha[c].sum()
        for c2, sym, w in events:
            if c2 == c:
                total += w * np.sum(q[sym] * (np.log(q[sym]) - log_theta), axis=1)
                plug += w * float(kl(q[sym], tb))
    return float(total.mean()), float(total.std(ddof=1) / np.sqrt(N_DRAWS)), plug


def _plan_events(wm, mission, p):  # noqa: ANN001, ANN202
    """(context, symbol, weight) events of the plan per level, as the planner encodes them;
    motion events weighted by the threat belief of their leg (eq. 9's mixture)."""
    g = wm.geometry(mission)
    routes = p.routes
    ctx, sym, valid = wm.mission_events(g, assignment_from_routes(routes, mission.n_targets)[None])
    out = {"mission": [(int(c), int(s), 1.0) for c, s, v in zip(ctx.ravel(), sym.ravel(), valid.ravel(),
                                                               strict=True) if v]}
    ctx, sym, valid = wm.route_events(g, pad_routes(routes))
    out["route"] = [(int(c), int(s), 1.0) for c, s, v in zip(ctx.ravel(), sym.ravel(), valid.ravel(),
                                                            strict=True) if v]
    k_rte, k_mot = wm.config.k_route, wm.config.k_motion
    motion = []
    for u, r in enumerate(routes):
        legs = [int(x) for x in sym[u, : len(r)]] + [k_rte] if r else []
        for leg, choice in zip(legs, p.motion[u], strict=True):
            word = [int(x) for x in choice.chosen]
            prev = [k_mot, *word[:-1]]
            pt = float(choice.extra["p_threat"])
            for threat, w in ((0, 1.0 - pt), (1, pt)):
                cs = np.asarray(wm.motion_context(np.full(len(word), leg), np.full(len(word), threat),
                                                  np.asarray(prev)))
                motion += [(int(c), s, w) for c, s in zip(cs, word, strict=True)]
    out["motion"] = motion
    return out


def test_plan_scores_are_the_monte_carlo_mean_of_kl_q_theta(aif_model):
    """Per level, the plan's abnormality (lambda = 1) equals mean_s KL(q || theta_s) summed
    over the plan's events within 4 Monte Carlo standard errors (4000 seeded draws per
    row), its risk equals the plug-in KL(q || theta_bar) (1e-6), and its info is >= 0."""
    mission = random_mission(21, n_targets=14, uavs=3)
    p = plan(mission, aif_model, PlannerConfig(seed=3, proposals=8, generations=1))
    assert p.scores["total"]["lambda"] == 1.0
    rng = np.random.default_rng(11)
    for lvl, events in _plan_events(aif_model, mission, p).items():
        alpha = np.asarray(aif_model.levels[lvl].concentration, np.float64)
        mean, se, plug = _mc_event_kl(alpha, events, rng)
        s = p.scores[lvl]
        assert s["risk"] == pytest.approx(plug, rel=1e-6), lvl
        assert s["info"] >= 0.0, lvl
        assert s["abnormality"] == pytest.approx(s["risk"] + s["info"], rel=1e-9), lvl
        assert abs(s["abnormality"] - mean) < 4.0 * se, (lvl, s, mean, se)
