"""Surprise in flight: predicted against observed speed letters, in nats per leg.

The site level's categorical operators give, per context (cell, heading sector), a
Dirichlet row over speed letters (ground speed / airspeed bins,
:meth:`hgm.site_level.SiteLevel.letter_rows`). Along a leg a UAV's wind estimates ``w_j``
at ``p_j``, flying the track ``u_j``, fall in letters: the wind-triangle ground speed
along the centre of ``u_j``'s sector (the heading the row was built at) over the
airspeed (:func:`observed_letters`). The leg's surprise is the divergence of what it
saw from what the model predicted for the contexts it flew:

    S(leg) = KL(q || p) - (m - 1) / (2 n) = sum_k q_k log(q_k / p_k) - (m - 1) / (2 n),

``q`` the leg's observed letter frequencies over its ``n`` estimates (``m`` letters seen),
``p = mean_j E[theta | row(c_j, h_j)]`` the predicted letter distribution over the same
observations (each row's Dirichlet mean). The second term is the Miller-Madow correction
of the plug-in divergence's small-sample bias (``E[KL(q || p)] = (m - 1) / (2 n) + O(1 /
n^2)`` when the letters do follow ``p``), so a short leg flown as predicted is not
surprising on average; the value is floored at 0.
It is 0 when the letters fall where the rows put their mass, ``-log p_k`` when all of them
fall in one letter ``k``, and it grows as the day's wind moves letters to where the model
gave little mass. Above a threshold the remaining mission is re-planned
(:mod:`hgm.inference.control.online_flight`).
"""

from __future__ import annotations

import numpy as np

from hgm.errors import InputError
from hgm.site_grid import SiteGrid, ground_speed


def observed_letters(grid: SiteGrid, airspeed: float, points: np.ndarray, tracks: np.ndarray,
                     winds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contexts and letters of wind estimates: cells (n,), sectors (n,) of the tracks
    ``tracks`` (n, 2) and the letter (n,) of the ground speed the estimate ``winds``
    (n, 2) gives along each sector's centre heading (wind triangle)."""
    p, u, w = (np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in (points, tracks, winds))
    if not (len(p) == len(u) == len(w)):
        raise InputError(f"observed letters: {len(p)} points, {len(u)} tracks, {len(w)} winds")
    sector = grid.sector_of(u)
    c = grid.sector_units()[sector]
    w_par = np.sum(w * c, axis=1)
    w_perp = c[:, 0] * w[:, 1] - c[:, 1] * w[:, 0]
    g, _ = ground_speed(w_par, w_perp, airspeed)
    return grid.cell_of(p), sector, grid.letter_of(g / airspeed)


def leg_surprise(rows: np.ndarray, cells: np.ndarray, sectors: np.ndarray, letters: np.ndarray
                 ) -> float:
    """``KL(q || p)`` in nats of one leg's observed letters against the rows' predictions
    (module docstring); ``rows`` (C, H, K) Dirichlet concentrations; 0 for no observation."""
    letters = np.asarray(letters, dtype=np.int64)
    if letters.size == 0:
        return 0.0
    r = np.asarray(rows, dtype=np.float64)
    pred = r[cells, sectors]  # (n, K)
    p = (pred / pred.sum(-1, keepdims=True)).mean(0)
    q = np.bincount(letters, minlength=r.shape[-1]) / letters.size
    on = q > 0
    kl = float(np.sum(q[on] * np.log(q[on] / p[on])))
    return max(kl - (int(on.sum()) - 1) / (2 * letters.size), 0.0)
