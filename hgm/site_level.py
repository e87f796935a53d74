"""The site level of the world model (issue 10, item 5): predicted leg times from flight logs.

Three predictors share one interface, ``leg_times(points_from, points_to) -> (S, n)`` s
(one row per posterior sample) and ``tour_times(depot, targets, routes) -> (S, Q)``:

- :class:`SiteLevel`, the pooled model: a latent wind field over the cells with an HSGP
  spatial prior (:mod:`hgm.site_field`), fitted by NUTS to the smoothed winds of the logs;
  a leg's time under sample s sums length / ground speed over its per-cell segments
  (wind triangle, :mod:`hgm.site_grid`), the wind interpolated bilinearly between the cell
  winds ``f_s(c) + eps``, ``eps ~ N(0, obs_sd_s^2)`` per cell the pass-to-pass variation
  (posterior predictive); plus, when fitted with the routes the logs flew, the per-leg
  flight overhead (:mod:`hgm.leg_overhead`: slow-downs at targets, turns, detours,
  gusts), per sample its own posterior draw and independent per-leg noise.
  Its categorical operators over speed letters per (cell, heading sector) are the letter
  frequencies of the same predictive samples at the sector centres, as Dirichlet rows.
- :class:`FreeRows`, the baseline: counts of observed speed letters per context,
  ``Dir(1/2 + counts)`` rows with no pooling; rows without counts predict still air.
- :class:`StillAir`: ground speed = airspeed.

``fit_site_level(logs, area, config, tours=...)`` smooths every log
(:mod:`hgm.wind_smoother`), runs NUTS and fits the overhead (:func:`fit_leg_overhead`,
independent of NUTS); ``prior_site_level`` is the same model with no logs (planning
ablation; no overhead).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hgm.checks import check_fields
from hgm.errors import InputError
from hgm.flight_log import FlightLog
from hgm.flown_legs import leg_data, turn_angles
from hgm.leg_overhead import MIN_LEGS, LegOverhead, fit_overhead
from hgm.site_field import HYPER_NAMES, CellData, aggregate, draw_fields, run_nuts, sample_prior
from hgm.site_grid import SiteGrid, leg_wind_ratio, segment_legs, sum_by_route, tour_legs, wind_leg_times
from hgm.wind_smoother import SmoothedWind, SmootherConfig, smooth_wind

if TYPE_CHECKING:  # xarray is imported where a dataset is built (loading needs none)
    import xarray as xr

#: Schema tag of the serialised site level.
SCHEMA = "hgm-site-level-1"


def _controller_landing_radius() -> float:
    """The controller's landing circle (m): ``MotionConfig.acceptance_radius``'s default, so
    the fit's default follows the flight's (imported here, not at module load)."""
    from hgm.sim.motion import MotionConfig

    return float(MotionConfig().acceptance_radius)


@dataclass(frozen=True)
class SiteFitConfig:
    """How the site level is fitted: grid, sectors and letters, HSGP basis functions per
    axis, NUTS chains / warmup / samples per chain, predictive samples S, seed; the
    per-leg overhead's posterior draws, the pass radius (m) around a target in which a
    log's closest approach ends a leg and the landing radius (m) around the depot on whose
    circle a log's last leg ends (:mod:`hgm.flown_legs`; the controller's landing circle,
    :attr:`hgm.sim.motion.MotionConfig.acceptance_radius`, 10 m by default: at 0 a log's
    tour reads about 0.4 % long, measured on 30 demonstrations in each of breezy and valley)."""

    nx: int = 10
    ny: int = 10
    sectors: int = 8
    letters: int = 7
    letter_range: tuple[float, float] = (0.4, 1.6)
    basis: int = 6
    chains: int = 4
    warmup: int = 500
    samples: int = 500
    predictive: int = 200
    seed: int = 0
    target_accept: float = 0.9
    overhead_draws: int = 1000
    pass_radius: float = 60.0
    landing_radius: float = field(default_factory=lambda: _controller_landing_radius())
    # less temporal smoothing than the smoother's default: the site level averages many
    # passes itself, and a long smoothing window blurs the wind along the track (measured:
    # 90 % leg-time intervals covered 50 % of held-out legs at 0.2 m/s/sqrt(s), 84 % at 0.8)
    smoother: SmootherConfig = field(default_factory=lambda: SmootherConfig(wind_walk_sd=0.8))

    def __post_init__(self) -> None:
        for name in ("basis", "chains", "warmup", "samples", "predictive", "overhead_draws"):
            val = getattr(self, name)
            if int(val) != val or val < 1:
                raise InputError(f"site fit config: {name} must be a positive integer, got {val}")
        if not 0.5 <= self.target_accept < 1:
            raise InputError(f"site fit config: target_accept must be in [0.5, 1), got {self.target_accept}")
        if not (np.isfinite(self.pass_radius) and self.pass_radius > 0):
            raise InputError(f"site fit config: pass_radius must be positive, got {self.pass_radius}")
        check_fields(self, "site fit config", "non-negative", ("landing_radius",))

    def grid(self, area: tuple[float, float]) -> SiteGrid:
        return SiteGrid(area=area, nx=self.nx, ny=self.ny, sectors=self.sectors, letters=self.letters,
                        letter_range=self.letter_range)


class SiteDiagnostics(NamedTuple):
    """Convergence of the latent field: worst r_hat and bulk ESS over the hyperparameters
    and every cell's wind, NUTS divergences, and times (s). ``r_hat_max`` is the larger of
    numpyro's split R-hat and arviz's rank-normalised r_hat; with one chain arviz's is NaN
    and ``r_hat_max`` is the split R-hat of the chain's two halves alone."""

    r_hat_max: float
    ess_bulk_min: float
    divergences: int
    smooth_seconds: float
    nuts_seconds: float


def _tour_times(predictor, depot, targets, routes) -> np.ndarray:  # noqa: ANN001
    """(S, Q) tour times of closed tours depot -> targets[route] -> depot."""
    p0, p1, owner = tour_legs(depot, targets, routes)
    return sum_by_route(predictor.leg_times(p0, p1), owner, len(routes))


@dataclass(frozen=True)
class SiteLevel:
    """The pooled site level: posterior draws of the cell wind field.

    field: (chains, draws, C, 2) cell winds, m/s (cells row-major over (y, x));
    hyper: HYPER_NAMES -> (chains, draws) plus ``mean_wind`` (chains, draws, 2);
    kind: ``"posterior"`` (fitted to logs) or ``"prior"`` (no logs);
    overhead: the per-leg flight overhead fitted from the flown legs of the logs
    (:mod:`hgm.leg_overhead`), None for straight legs only (a prior, or an old model file).
    """

    grid: SiteGrid
    airspeed: float
    field: np.ndarray
    hyper: dict[str, np.ndarray]
    kind: str = "posterior"
    predictive: int = 200
    seed: int = 0
    diagnostics: SiteDiagnostics | None = None
    overhead: LegOverhead | None = None

    def __post_init__(self) -> None:
        if self.field.ndim != 4 or self.field.shape[2:] != (self.grid.n_cells, 2):
            raise InputError(f"site level: field must be (chains, draws, {self.grid.n_cells}, 2), "
                             f"got {self.field.shape}")
        if not np.all(np.isfinite(self.field)):
            raise InputError("site level: field holds non-finite values")
        if not (np.isfinite(self.airspeed) and self.airspeed > 0):
            raise InputError(f"site level: airspeed must be positive, got {self.airspeed}")
        for name in ("predictive", "seed"):
            val, least = getattr(self, name), 1 if name == "predictive" else 0
            if isinstance(val, bool) or not isinstance(val, int | np.integer) or val < least:
                raise InputError(f"site level: {name} must be an integer >= {least}, got {val!r}")

    def predictive_fields(self) -> np.ndarray:
        """(S, C, 2) posterior predictive cell winds: S draws taken evenly over all chains,
        each plus its within-cell variation ``N(0, obs_sd^2)`` per cell (seeded)."""
        flat = self.field.reshape((-1,) + self.field.shape[2:])
        pick = np.linspace(0, len(flat) - 1, min(self.predictive, len(flat))).round().astype(int)
        sd = self.hyper["obs_sd"].reshape(-1)[pick]
        rng = np.random.default_rng(self.seed)
        return flat[pick] + sd[:, None, None] * rng.standard_normal((len(pick),) + flat.shape[1:])

    def leg_times(self, points_from: np.ndarray, points_to: np.ndarray,
                  eps: np.ndarray | None = None) -> np.ndarray:
        """(S, n) predicted flown times (s) of the legs ``points_from[i] -> points_to[i]``:
        the straight leg through the wind, plus the per-leg overhead with the training
        legs' mean turn when the site level has one. ``eps`` (S, n): the overhead's
        standard-normal noise draws per sample and leg (None: the level's own seeded
        draws, one per position in the call; zeros: the expected overhead)."""
        return self._leg_times(points_from, points_to, None, eps)

    def mean_field(self) -> np.ndarray:
        """(C, 2) posterior mean of the cell winds (over every chain and draw)."""
        return self.field.reshape((-1,) + self.field.shape[2:]).mean(axis=0)

    def leg_wind(self, points_from: np.ndarray, points_to: np.ndarray) -> np.ndarray:
        """(n,) wind ratio of each leg (:func:`hgm.site_grid.leg_wind_ratio`) under the
        posterior mean field (:meth:`mean_field`: the same whatever the number of predictive
        samples): the regressor of the overhead's wind term, at the fit as in a prediction."""
        seg = segment_legs(self.grid, points_from, points_to)
        return leg_wind_ratio(seg, self.mean_field(), self.airspeed)

    def _leg_times(self, points_from: np.ndarray, points_to: np.ndarray,
                   theta: np.ndarray | None, eps: np.ndarray | None = None) -> np.ndarray:
        seg = segment_legs(self.grid, points_from, points_to)
        straight = wind_leg_times(seg, self.predictive_fields(), self.airspeed)
        if self.overhead is None:
            return straight
        wind = leg_wind_ratio(seg, self.mean_field(), self.airspeed)
        return self.overhead.apply(straight, seg.length, theta, eps, wind)

    def tour_times(self, depot: np.ndarray, targets: np.ndarray, routes: Sequence[Sequence[int]]
                   ) -> np.ndarray:
        """(S, Q) predicted times of the closed tours depot -> targets[route] -> depot; the
        overhead's turn term takes each leg's own heading change."""
        p0, p1, owner = tour_legs(depot, targets, [list(r) for r in routes])
        theta = np.zeros(len(p0))
        for q in np.unique(owner):
            on = owner == q
            theta[on] = turn_angles(p0[on], p1[on])
        return sum_by_route(self._leg_times(p0, p1, theta), owner, len(routes))

    def letter_rows(self) -> np.ndarray:
        """(C, sectors, letters) Dirichlet concentrations of the speed-letter operators:
        1/2 plus the letter counts of the S predictive samples at each sector's centre."""
        from hgm.site_grid import ground_speed

        f = self.predictive_fields()  # (S, C, 2)
        u = self.grid.sector_units()  # (H, 2)
        w_par = np.einsum("sck,hk->sch", f, u)
        w_perp = u[None, None, :, 0] * f[..., 1:2] - u[None, None, :, 1] * f[..., 0:1]
        g, _ = ground_speed(w_par, w_perp, self.airspeed)
        letter = self.grid.letter_of(g / self.airspeed)  # (S, C, H)
        counts = np.zeros((self.grid.n_cells, self.grid.sectors, self.grid.letters))
        c_idx, h_idx = np.indices(letter.shape[1:])
        for s in range(letter.shape[0]):
            np.add.at(counts, (c_idx, h_idx, letter[s]), 1.0)
        return 0.5 + counts

    def to_dataset(self) -> xr.Dataset:
        """The posterior draws in arviz conventions (``chain``, ``draw``), grid in attributes."""
        from hgm.site_io import site_to_dataset

        return site_to_dataset(self)

    def letters_dataset(self) -> xr.Dataset:
        """The derived speed-letter rows (cell_y, cell_x, sector, letter) as their own dataset."""
        from hgm.site_io import letters_to_dataset

        return letters_to_dataset(self)

    @staticmethod
    def from_dataset(ds: xr.Dataset) -> SiteLevel:
        """Inverse of :meth:`to_dataset`, validated (one-line InputError)."""
        from hgm.site_io import site_from_dataset

        return site_from_dataset(ds)


@dataclass(frozen=True)
class FreeRows:
    """The no-pooling baseline: ``counts (C, sectors, letters)`` of observed speed letters."""

    grid: SiteGrid
    airspeed: float
    counts: np.ndarray
    predictive: int = 200
    seed: int = 0

    def leg_times(self, points_from: np.ndarray, points_to: np.ndarray) -> np.ndarray:
        """(S, n) leg times: per sample, a row ``theta ~ Dir(1/2 + counts)`` per context and a
        letter ``~ theta`` (ground speed at the letter's centre); empty rows fly at airspeed."""
        seg = segment_legs(self.grid, points_from, points_to)
        rng = np.random.default_rng(self.seed)
        c, h, k = self.counts.shape
        # Dir(a + n) by normalised gammas: exact and vectorised over contexts
        gam = rng.standard_gamma(0.5 + self.counts, size=(self.predictive, c, h, k))
        theta = gam / gam.sum(axis=-1, keepdims=True)
        cum = np.cumsum(theta, axis=-1)
        letter = np.minimum((rng.random((self.predictive, c, h, 1)) > cum).sum(-1), k - 1)
        ratio = self.grid.letter_centres()[letter]
        ratio = np.where(self.counts.sum(-1)[None] > 0, ratio, 1.0)  # (S, C, H)
        sector = self.grid.sector_of(seg.unit)  # (n,)
        r = ratio[:, seg.cells, sector[:, None]]  # (S, n, M)
        return np.sum(seg.lengths[None] / (r * self.airspeed), axis=2)

    def tour_times(self, depot: np.ndarray, targets: np.ndarray, routes: Sequence[Sequence[int]]
                   ) -> np.ndarray:
        return _tour_times(self, depot, targets, routes)


@dataclass(frozen=True)
class StillAir:
    """Ground speed = airspeed: one deterministic sample."""

    airspeed: float

    def leg_times(self, points_from: np.ndarray, points_to: np.ndarray) -> np.ndarray:
        d = np.asarray(points_to, dtype=np.float64) - np.asarray(points_from, dtype=np.float64)
        return (np.linalg.norm(d, axis=1) / self.airspeed)[None]

    def tour_times(self, depot: np.ndarray, targets: np.ndarray, routes: Sequence[Sequence[int]]
                   ) -> np.ndarray:
        return _tour_times(self, depot, targets, routes)


def _airspeed(logs: Sequence[FlightLog]) -> float:
    speeds = np.array([lg.airspeed for lg in logs])
    if not np.allclose(speeds, speeds[0], rtol=1e-6):
        raise InputError(f"site fit: logs of different airspeeds ({speeds.min():g}-{speeds.max():g} m/s)")
    return float(speeds[0])


def smooth_logs(logs: Sequence[FlightLog], config: SiteFitConfig, workers: int = 1) -> list[SmoothedWind]:
    """The smoother on every log, in ``workers`` processes (one-line InputError when there is none)."""
    if not logs:
        raise InputError("site fit: no flight logs")
    if workers <= 1 or len(logs) < 2 * workers:
        return [smooth_wind(lg, config.smoother) for lg in logs]
    from functools import partial

    from hgm.worker_pool import process_pool, workers_start_ignoring_sigint

    with process_pool(workers) as pool:
        with workers_start_ignoring_sigint():
            results = pool.map(partial(smooth_wind, config=config.smoother), logs,
                               chunksize=max(1, len(logs) // (8 * workers)))
        return list(results)


def free_rows(logs: Sequence[FlightLog], area: tuple[float, float], config: SiteFitConfig,
              smoothed: Sequence[SmoothedWind] | None = None) -> FreeRows:
    """Letter counts per (cell, sector) of every smoothed interval's ground speed / airspeed."""
    grid = config.grid(area)
    smoothed = smoothed if smoothed is not None else smooth_logs(logs, config)
    v = _airspeed(logs)
    counts = np.zeros((grid.n_cells, grid.sectors, grid.letters))
    for sw in smoothed:
        gv = sw.ground_velocity
        np.add.at(counts, (grid.cell_of(sw.midpoint), grid.sector_of(gv),
                           grid.letter_of(np.linalg.norm(gv, axis=1) / v)), 1.0)
    return FreeRows(grid, v, counts, config.predictive, config.seed)


def _diagnose(draws: dict[str, np.ndarray], divergences: int, t_smooth: float, t_nuts: float
              ) -> SiteDiagnostics:
    import xarray as xr
    from numpyro.diagnostics import split_gelman_rubin

    from hgm import arviz_io

    ds = xr.Dataset({k: (("chain", "draw") + tuple(f"{k}_dim{i}" for i in range(v.ndim - 2)), v)
                     for k, v in draws.items()})
    one_chain = next(iter(draws.values())).shape[0] == 1
    summ = arviz_io.diagnostics(arviz_io.build({"posterior": ds}), list(draws), one_chain_ok=one_chain)
    r_hat = max(float(np.max(split_gelman_rubin(v))) for v in draws.values())
    if not one_chain:  # arviz's rank-normalised r_hat is NaN for one chain: split R-hat alone
        r_hat = max(r_hat, float(summ["r_hat"].max()))
    return SiteDiagnostics(r_hat, float(summ["ess_bulk"].min()), divergences, t_smooth, t_nuts)


def fit_site_level(logs: Sequence[FlightLog], area: tuple[float, float],
                   config: SiteFitConfig | None = None,
                   smoothed: Sequence[SmoothedWind] | None = None,
                   tours: Sequence[tuple[np.ndarray, np.ndarray]] | None = None) -> SiteLevel:
    """Smooth every log, aggregate per cell, NUTS on the field's hyperparameters and an
    exact field draw per hyper-draw. ``smoothed`` reuses smoother output of ``logs``.
    ``tours[i] = (depot, stops)``, the route log ``i`` flew, adds the per-leg overhead
    (:func:`fit_leg_overhead`); without them the site level predicts straight legs only."""
    config = config or SiteFitConfig()
    grid = config.grid(area)
    t0 = time.perf_counter()
    smoothed = smoothed if smoothed is not None else smooth_logs(logs, config)
    t_smooth = time.perf_counter() - t0
    data: CellData = aggregate(grid, smoothed)
    post = run_nuts(grid, data, config.basis, config.chains, config.warmup, config.samples,
                    config.seed, config.target_accept)
    fld, mean_wind = draw_fields(grid, config.basis, data, post.draws, config.seed + 1)
    hyper = {k: post.draws[k] for k in HYPER_NAMES} | {"mean_wind": mean_wind}
    diag = _diagnose({**hyper, "field": fld}, int(post.diverging.sum()), t_smooth, post.seconds)
    site = SiteLevel(grid, _airspeed(logs), fld, hyper, "posterior", config.predictive, config.seed, diag)
    return site if tours is None else fit_leg_overhead(site, logs, tours, config)


def fit_leg_overhead(site: SiteLevel, logs: Sequence[FlightLog],
                     tours: Sequence[tuple[np.ndarray, np.ndarray]],
                     config: SiteFitConfig | None = None) -> SiteLevel:
    """``site`` with the per-leg overhead fitted to the flown legs of ``logs`` (flying
    ``tours[i] = (depot, stops)``) against ``site``'s own straight-leg predictions
    (:mod:`hgm.leg_overhead`; independent of NUTS: any field draws will do). With fewer
    than :data:`~hgm.leg_overhead.MIN_LEGS` legs there is nothing to learn it from: ``site``
    without an overhead (straight legs; the model file then has no ``site_overhead``)."""
    config = config or SiteFitConfig()
    legs = leg_data(replace(site, overhead=None), logs, tours, config.pass_radius,
                    config.landing_radius)
    if legs.flown.size < MIN_LEGS:
        return replace(site, overhead=None)
    ov = fit_overhead(legs.straight, legs.flown, legs.theta, legs.tour, config.overhead_draws,
                      config.seed, wind=legs.wind)
    return replace(site, overhead=ov)


def prior_site_level(area: tuple[float, float], airspeed: float,
                     config: SiteFitConfig | None = None) -> SiteLevel:
    """The same model with no logs: exact prior draws (chains x samples of them, one chain)."""
    config = config or SiteFitConfig()
    grid = config.grid(area)
    post = sample_prior(grid, config.basis, config.chains * config.samples, config.seed)
    none = CellData(np.zeros(grid.n_cells, dtype=int), np.zeros((grid.n_cells, 2)),
                    np.zeros(grid.n_cells), np.ones(grid.n_cells))
    fld, mean_wind = draw_fields(grid, config.basis, none, post.draws, config.seed + 1)
    hyper = {k: post.draws[k] for k in HYPER_NAMES} | {"mean_wind": mean_wind}
    return SiteLevel(grid, float(airspeed), fld, hyper, "prior", config.predictive, config.seed)
