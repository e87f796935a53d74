"""The planner's steps of ``hgm quickstart`` (owner E): plan a fresh mission, then fly a
scenario with a new target, a new obstacle and a lost UAV. They run after the fit step
(``ctx.results["model"]``, default ``model.nc`` in the output directory)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hgm.errors import InputError

#: The files :func:`simulate_step` writes into ``simulation/``.
SIMULATION_OUTPUTS = ("metrics.json", "trajectories.png", "abnormality.png", "animation.gif")


def _model(ctx: Any) -> Any:
    from hgm import load_model

    path = Path(ctx.results.get("model", ctx.out / "model.nc"))
    if not path.exists():
        raise InputError(f"quickstart: no model at {path} (the fit step must run first)")
    return load_model(path)


def plan_step(ctx: Any) -> str:
    """Active-inference plan of a new random mission -> plan.json, plan.png."""
    from hgm.fileio import write_json_atomic
    from hgm.inference.figures import save_plan_png
    from hgm.inference.planning.planner import PlannerConfig, plan
    from hgm.sim.metrics import plan_metrics
    from hgm.sim.mission import random_mission

    wm = _model(ctx)
    m = random_mission(ctx.seed + 10_000, 20, 3)
    p = plan(m, wm, PlannerConfig(seed=ctx.seed))
    rec = {"routes": p.routes, **plan_metrics(m, p.routes), "planner": "aif", **p.to_json()}
    write_json_atomic(ctx.out / "plan.json", rec)
    save_plan_png(m, p.routes, ctx.out / "plan.png", title="active-inference plan")
    return (f"plan of a 20-target mission in {p.timing['total'] * 1e3:.0f} ms, completion "
            f"{rec['completion_time']:.0f} s -> plan.json, plan.png")


def simulate_step(ctx: Any) -> str:
    """Online run with events -> simulation/ (metrics, CSV, PNG, GIF)."""
    import numpy as np

    from hgm.fileio import write_json_atomic
    from hgm.inference.control.simulator import simulate
    from hgm.inference.figures import save_run_figures
    from hgm.sim.mission import random_mission
    from hgm.sim.scenario import Event, Scenario

    wm = _model(ctx)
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
