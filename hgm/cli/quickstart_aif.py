"""The planner's steps of ``hgm quickstart`` (owner E): plan a held-out mission on the
model's site level and in still air and fly both plans in the site, then fly a scenario
with a new target and a lost UAV. They run after the fit step (``ctx.results["model"]``,
default ``model.nc`` in the output directory). The planner gets only the model and the
mission; the site file (``ctx.results["site"]``) is read here only to fly the plans."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hgm.errors import InputError

#: Offset of the held-out mission's seed from the run's seed (not a demonstration's).
HELD_OUT_SEED = 10_000
#: The files :func:`simulate_step` writes into ``simulation/``.
SIMULATION_OUTPUTS = ("metrics.json", "trajectories.png", "abnormality.png", "animation.gif")


def load_quick_model(ctx: Any) -> Any:
    """The model the fit step wrote (``ctx.results["model"]``, else ``model.nc``)."""
    from hgm import load_model

    path = Path(ctx.results.get("model", ctx.out / "model.nc"))
    if not path.exists():
        raise InputError(f"quickstart: no model at {path} (the fit step must run first)")
    return load_model(path)


def _plan_record(mission: Any, p: Any, flown: dict[str, Any], label: str) -> dict[str, Any]:
    """plan.json's entry of one plan: routes, straight-leg metrics, flown tour times in
    the site, the planner's scores and choices."""
    from hgm.sim.metrics import plan_metrics

    return {"planner": label, "routes": p.routes, **plan_metrics(mission, p.routes),
            "flown_in_site": flown, **p.to_json()}


def _fmt(seconds: float | None) -> str:
    return "not completed" if seconds is None else f"{seconds:.0f} s"


def plan_step(ctx: Any) -> str:
    """A held-out mission (:data:`hgm.cli.quickstart.HELD_OUT`, another seed than the
    demonstrations') planned with the model
    on its site level's predicted leg times, and with the same model in still air
    (``use_site=False``); both plans flown in the true site (same gust seed) ->
    plan.json, plan.png (the two flights side by side)."""
    from hgm.cli.quickstart import HELD_OUT
    from hgm.fileio import write_json_atomic
    from hgm.inference.planning.planner import PlannerConfig, plan
    from hgm.sim.demos import DemoConfig
    from hgm.sim.demos.generate import make_mission
    from hgm.sim.flown import flown_flight
    from hgm.sim.site import load_site

    wm = load_quick_model(ctx)
    if wm.site is None:
        raise InputError("quickstart: the model has no site level (the fit step must fit one)")
    m = make_mission(DemoConfig(seed=ctx.seed + HELD_OUT_SEED, missions=1, **HELD_OUT), 0)
    site_plan = plan(m, wm, PlannerConfig(seed=ctx.seed))
    air_plan = plan(m, wm, PlannerConfig(seed=ctx.seed, use_site=False))
    truth = load_site(ctx.results.get("site", ctx.out / "site.nc"))  # the flights only
    flights = [flown_flight(m, p.routes, truth, ctx.seed) for p in (site_plan, air_plan)]
    predicted = float(site_plan.scores["site"]["predicted_completion"])
    rec = {"mission": {"seed": ctx.seed + HELD_OUT_SEED, "targets": m.n_targets,
                       "uavs": len(site_plan.routes)},
           "site_plan": _plan_record(m, site_plan, flights[0][1], "aif on the site level"),
           "still_air_plan": _plan_record(m, air_plan, flights[1][1], "aif in still air"),
           "predicted_completion_s": predicted}
    write_json_atomic(ctx.out / "plan.json", rec)
    done = [f[1]["completion_time"] for f in flights]
    _save_plans_png(m, [site_plan.routes, air_plan.routes], [f[0] for f in flights],
                    [f"model's plan (predicted leg times): flown {_fmt(done[0])}\n"
                     f"predicted {predicted:.0f} s",
                     f"still-air plan (same model, use_site=False): flown {_fmt(done[1])}"],
                    ctx.out / "plan.png")
    return (f"held-out {m.n_targets}-target mission flown in the site: model's plan "
            f"{_fmt(done[0])} (predicted {predicted:.0f} s), still-air plan {_fmt(done[1])}; "
            f"planned in {site_plan.timing['total'] * 1e3:.0f} ms -> plan.json, plan.png")


def _save_plans_png(mission: Any, routes: list[Any], flights: list[Any], titles: list[str],
                    path: Path) -> None:
    """The plans (dashed) and their flights in the site (solid), side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hgm.fileio import atomic_path
    from hgm.sim.plot import plot_plan

    fig, axes = plt.subplots(1, len(routes), figsize=(6.0 * len(routes), 6.0))
    for ax, r, f, title in zip(axes, routes, flights, titles, strict=True):
        plot_plan(mission, r, f, ax=ax)
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def simulate_step(ctx: Any) -> str:
    """Online run with events -> simulation/ (metrics, CSV, PNG, GIF)."""
    import numpy as np

    from hgm.fileio import write_json_atomic
    from hgm.inference.control.simulator import simulate
    from hgm.inference.figures import save_run_figures
    from hgm.sim.mission import random_mission
    from hgm.sim.scenario import Event, Scenario

    wm = load_quick_model(ctx)
    m = random_mission(ctx.seed + 20_000, 15, 3)
    far = m.targets[np.argmax(np.linalg.norm(m.targets - m.depot, axis=1))]
    new = tuple(float(v) for v in np.clip(m.area - far, 10.0, np.asarray(m.area) - 10.0))
    scn = Scenario(m, (Event(20.0, "new_target", position=new),
                       Event(35.0, "uav_lost", uav=2)), horizon=900.0, seed=ctx.seed)
    res = simulate(scn, wm)
    out = ctx.out / "simulation"
    out.mkdir(exist_ok=True)
    write_json_atomic(out / "metrics.json", res.metrics())
    save_run_figures(res, out)
    ev = res.events[0]
    return (f"new target absorbed by UAV {ev['uav']} in {ev['replan_seconds'] * 1e3:.1f} ms; "
            f"{int(np.isfinite(res.arrival).sum())}/{res.mission.n_targets} targets reached "
            f"-> simulation/")
