"""What flying some legs would teach the site level: expected information gain (nats).

The epistemic term of expected free energy (DESIGN.md, "The site"): a flight's logs
observe the wind of every cell it crosses, and the information those observations
bring about the site level's parameters is ``E_o KL(q(theta | o) || q(theta)) =
I(o; theta)``. For the pooled :class:`~hgm.site_level.SiteLevel` the parameters are the
cell winds ``f(c)`` (posterior draws, per component variance ``v_c``) and a pass
observes a cell's wind with the pass-to-pass noise ``obs_sd`` (the model's own
likelihood, :mod:`hgm.site_field`). Treating cells and components as independent
Gaussians, ``k_c`` passes through cell ``c`` bring

    I_c = 0.5 * log(1 + k_c * v_c / obs_sd^2)      per wind component,

so repeated passes through one cell bring less and less (the log), and a cell the
posterior already knows (``v_c`` small against ``obs_sd^2``) brings nothing. ``k_c`` is
the length flown in the cell over the cell's mean side, each pass counting at most 1.
Still air (:class:`~hgm.site_level.StillAir`) has no parameters: 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hgm.errors import InputError
from hgm.site_grid import segment_legs


def cell_passes(grid: Any, points_from: np.ndarray, points_to: np.ndarray) -> np.ndarray:
    """(C,) passes through each cell of the legs ``points_from[i] -> points_to[i]``: per
    leg, the length in the cell over the cell's mean side, capped at 1, summed over legs."""
    seg = segment_legs(grid, points_from, points_to)
    side = float(np.mean(grid.cell_size))
    per = np.zeros((len(seg.length), grid.n_cells))
    rows = np.repeat(np.arange(len(seg.length)), seg.cells.shape[1])
    np.add.at(per, (rows, seg.cells.ravel()), seg.lengths.ravel() / side)
    return np.minimum(per, 1.0).sum(0)


def cell_information(site: Any, passes: np.ndarray) -> np.ndarray:
    """(C,) expected information (nats) about each cell's wind from ``passes`` (C,)."""
    field = np.asarray(site.field, dtype=np.float64)
    flat = field.reshape((-1,) + field.shape[2:])  # (draws, C, 2)
    var = flat.var(axis=0)  # (C, 2): the posterior's spread of each cell wind
    noise = float(np.mean(np.asarray(site.hyper["obs_sd"], dtype=np.float64) ** 2))
    if not noise > 0:
        raise InputError("site level: obs_sd must be positive to weigh what a pass observes")
    k = np.asarray(passes, dtype=np.float64)[:, None]
    return 0.5 * np.log1p(k * var / noise).sum(1)


def information_gain(site: Any, points_from: np.ndarray, points_to: np.ndarray) -> float:
    """Expected information (nats) about the site level's parameters from flying the legs
    ``points_from[i] -> points_to[i]`` once each (module docstring); 0 for still air."""
    if not hasattr(site, "field"):
        if hasattr(site, "counts") or not hasattr(site, "airspeed"):
            raise InputError(f"no information gain is defined for a {type(site).__name__} site level")
        return 0.0  # still air: nothing to learn
    return float(cell_information(site, cell_passes(site.grid, points_from, points_to)).sum())
