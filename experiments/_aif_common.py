"""Shared set-up of the planner figures: a world model at a default or the paper's size.

``--model``/``--demos`` reuse existing files; otherwise demonstrations are generated
and a model fitted into ``--workdir`` (cached: reruns and the other figure scripts
reuse them). Default size: 60 demonstrations of 50 targets and 5 UAVs (a few
minutes on 2 cores); ``--paper``: M = 5000 demonstrations of 50 targets (hours).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_args(p: argparse.ArgumentParser) -> None:
    """Options shared by the figure scripts."""
    p.add_argument("--model", default=None, help="existing model file (hgm fit)")
    p.add_argument("--demos", default=None, help="existing demonstrations (hgm demos)")
    p.add_argument("--workdir", default="runs/figures", help="where files are cached and written")
    p.add_argument("--paper", action="store_true", help="paper scale: M = 5000, 50 targets")
    p.add_argument("--missions", type=int, default=60, help="demonstrations at default size")
    p.add_argument("--seed", type=int, default=0)


def setup(args: argparse.Namespace) -> tuple[Any, str, Path]:
    """(world model, demos path, output directory)."""
    from hgm import load_model

    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    m = 5000 if args.paper else args.missions
    demos = Path(args.demos) if args.demos else work / f"demos-{m}.nc"
    if not demos.exists():
        from hgm.sim.demos import DemoConfig, generate_demos

        print(f"generating {m} demonstrations -> {demos}")
        generate_demos(demos, DemoConfig(missions=m, targets=50, uavs=5, seed=args.seed))
    model = Path(args.model) if args.model else work / f"model-{m}.nc"
    if not model.exists():
        from hgm.fit import FitConfig, fit_world_model
        from hgm.model_file import save_model
        from hgm.sim.demos import load_demos

        print(f"fitting the world model -> {model}")
        cfg = FitConfig() if args.paper else FitConfig(samples=64, chains=1, warmup=150, draws=150)
        save_model(fit_world_model(load_demos(demos), config=cfg, seed=args.seed, progress=print),
                   model)
    return load_model(model), str(demos), work
