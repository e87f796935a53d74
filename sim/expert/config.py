"""GA-RF's parameters (:class:`GARFConfig`), apart from the solver so that reading
them (e.g. for the command line's defaults) does not load the numba kernels."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hgm.errors import InputError

OBJECTIVES = ("makespan", "total", "mixed")


@dataclass(frozen=True)
class GARFConfig:
    """GA-RF parameters (validated; see the module docstring for their roles)."""

    objective: str = "makespan"
    mix_weight: float = 0.5
    population: int = 20
    offspring: int = 20
    generations: int = 100
    stall_generations: int | None = None
    restart_generations: int = 30
    elite: int = 2
    mutation_rate: float = 0.3
    sweep_starts: int = 8
    time_limit: float | None = None
    use_all_uavs: bool = True
    repulsion_weight: float = 100.0

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise InputError(f"GA-RF objective must be one of {', '.join(OBJECTIVES)}, "
                             f"got {self.objective!r}")
        _check_int("population", self.population, 2)
        _check_int("offspring", self.offspring, 1)
        _check_int("generations", self.generations, 0)
        _check_int("restart_generations", self.restart_generations, 1)
        _check_int("elite", self.elite, 1)
        _check_int("sweep_starts", self.sweep_starts, 0)
        if self.stall_generations is not None:
            _check_int("stall_generations", self.stall_generations, 1)
        if self.elite > self.population:
            raise InputError(f"GA-RF elite ({self.elite}) must not exceed the population "
                             f"({self.population})")
        for key, lo, hi in (("mix_weight", 0.0, 1.0), ("mutation_rate", 0.0, 1.0)):
            v = getattr(self, key)
            if not _is_real(v) or not lo <= v <= hi:
                raise InputError(f"GA-RF {key} must be a number in [{lo}, {hi}], got {v!r}")
        if not _is_real(self.repulsion_weight) or not (
                0 <= self.repulsion_weight < float("inf")):
            raise InputError(f"GA-RF repulsion_weight must be a finite number >= 0, "
                             f"got {self.repulsion_weight!r}")
        if self.time_limit is not None and (
                not _is_real(self.time_limit) or not 0 < self.time_limit < float("inf")):
            raise InputError(f"GA-RF time_limit must be a positive number of seconds or None, "
                             f"got {self.time_limit!r}")
        if not isinstance(self.use_all_uavs, bool):
            raise InputError("GA-RF use_all_uavs must be true or false")

    @classmethod
    def demo_default(cls) -> GARFConfig:
        """The deterministic preset for making demonstrations: 60 generations of 20
        children (about 0.5 s of GA per mission with 50 targets and 5 UAVs on one
        core, see experiments/bench_expert.py); no wall-clock limit."""
        return cls(generations=60)

    def to_json(self) -> dict[str, Any]:
        """The configuration as a JSON-ready dict."""
        return asdict(self)


def _check_int(key: str, v: Any, lo: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
        raise InputError(f"GA-RF {key} must be an integer >= {lo}, got {v!r}")


def _is_real(v: Any) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)
