"""Shared set-up of the planner figures: a world model at a default or the paper's size.

``--model``/``--demos`` reuse existing files; otherwise demonstrations are generated
and a model fitted into ``--workdir`` (cached: reruns and the other figure scripts
reuse them). Default size: 60 demonstrations of 50 targets and 5 UAVs (a few
minutes on 2 cores); ``--paper``: M = 5000 demonstrations of 50 targets (hours);
``--quick``: a smoke run (8 demonstrations of 10 targets and 3 UAVs, and missions of
that size in the figures: :func:`size`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import _results

#: (targets, UAVs) of the missions in a ``--quick`` run and of its model's demonstrations.
QUICK_SIZE = (10, 3)


def add_args(p: argparse.ArgumentParser) -> None:
    """Options shared by the figure scripts."""
    p.add_argument("--model", default=None, help="existing model file (hgm fit)")
    p.add_argument("--demos", default=None, help="existing demonstrations (hgm demos)")
    p.add_argument("--workdir", default="runs/figures", help="where files are cached and written")
    p.add_argument("--paper", action="store_true", help="paper scale: M = 5000, 50 targets")
    p.add_argument("--missions", type=int, default=60, help="demonstrations at default size")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help=f"smoke run: missions of {QUICK_SIZE[0]} targets and {QUICK_SIZE[1]} UAVs")
    _results.add_args(p)


def figure_main(argv: list[str] | None, script: str, doc: str, title: str,
                run: Callable[[argparse.Namespace], None]) -> int:
    """``main`` of a figure script: its options (:func:`add_args`) parsed from ``argv`` and
    ``run`` recorded on the result page (:func:`_results.record`)."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    add_args(p)
    return _results.record(p.parse_args(argv), argv, script, title, run)


def size(args: argparse.Namespace, targets: int, uavs: int) -> tuple[int, int]:
    """The figure's mission size, or the ``--quick`` one."""
    return QUICK_SIZE if args.quick else (targets, uavs)


def setup(args: argparse.Namespace) -> tuple[Any, str, Path]:
    """(world model, demos path, output directory)."""
    from hgm import load_model

    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    m = 5000 if args.paper else 8 if args.quick else args.missions
    tag = f"{m}-quick" if args.quick else f"{m}"
    demos = Path(args.demos) if args.demos else work / f"demos-{tag}.nc"
    if not demos.exists():
        from hgm.sim.demos import DemoConfig, generate_demos
        from hgm.sim.expert.garf import GARFConfig

        print(f"generating {m} demonstrations -> {demos}")
        n, q = size(args, 50, 5)
        garf = (GARFConfig(generations=10, population=8, offspring=8) if args.quick
                else GARFConfig.demo_default())
        generate_demos(demos, DemoConfig(missions=m, targets=n, uavs=q, seed=args.seed, garf=garf))
    model = Path(args.model) if args.model else work / f"model-{tag}.nc"
    if not model.exists():
        from hgm.fit import FitConfig, fit_world_model
        from hgm.model_file import save_model
        from hgm.sim.demos import load_demos

        print(f"fitting the world model -> {model}")
        cfg = (FitConfig() if args.paper else
               FitConfig(samples=16, chains=1, warmup=100, draws=100) if args.quick else
               FitConfig(samples=64, chains=1, warmup=150, draws=150))
        save_model(fit_world_model(load_demos(demos), config=cfg, seed=args.seed, progress=print),
                   model)
    return load_model(model), str(demos), work
