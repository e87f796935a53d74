"""Options shared by subcommands."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TypeVar

from hgm.sim.mission import MAX_OBSTACLES, MAX_SEED, MAX_TARGETS, MAX_UAVS, MAX_WORKERS

#: Largest magnitude of a weight option (--lambda, --beta, --mix-weight, ...): far beyond
#: any useful value, small enough that no score overflows to infinity.
MAX_WEIGHT = 1.0e6
#: Longest time option (s).
MAX_SECONDS = 1.0e7
_T = TypeVar("_T")
__all__ = ["MAX_OBSTACLES", "MAX_SEED", "MAX_TARGETS", "MAX_UAVS", "MAX_WORKERS"]


def add_seed(p: argparse.ArgumentParser, default: int = 0) -> None:
    """``--seed S``: every random choice of the command derives from it (0 to 2**63 - 1)."""
    p.add_argument("--seed", type=int_range(0, MAX_SEED), default=default,
                   help=f"random seed, 0 to 2**63 - 1 (default {default})")


def add_output(p: argparse.ArgumentParser, required: bool = True, help: str = "output file") -> None:
    """``-o PATH`` and ``--force`` (overwrite an existing output)."""
    p.add_argument("-o", "--output", required=required, help=help)
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def _parsed(text: str, kind: Callable[[str], _T], what: str) -> _T:
    """``kind(text)``, or the argparse error "expected <what>, got '<text>'"."""
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def int_range(low: int, high: int) -> Callable[[str], int]:
    """argparse type: an integer in [``low``, ``high``]; the error names both limits."""

    def parse(text: str) -> int:
        v = _parsed(text, int, "an integer")
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"expected an integer from {low} to {high}, got {v}")
        return v

    return parse


def add_workers(p: argparse.ArgumentParser) -> None:
    """``--workers N``: worker processes, 1 to :data:`MAX_WORKERS` (4 per core, at least 64)."""
    p.add_argument("--workers", type=int_range(1, MAX_WORKERS), default=None,
                   help=f"worker processes, at most {MAX_WORKERS} (4 per core, at least 64; "
                        f"default: all cores)")


def number(low: float, high: float) -> Callable[[str], float]:
    """argparse type: a finite number in [``low``, ``high``] (``nan``, ``inf`` and values
    that overflow, such as ``1e309``, refused); the error names both limits."""

    def parse(text: str) -> float:
        v = _parsed(text, float, "a number")
        if not (math.isfinite(v) and low <= v <= high):
            raise argparse.ArgumentTypeError(f"expected a finite number from {low:g} to "
                                             f"{high:g}, got {text}")
        return v

    return parse


#: argparse type: a finite number from 0 to MAX_SECONDS.
non_negative_float = number(0.0, MAX_SECONDS)
#: argparse type: a weight, a finite number of magnitude at most MAX_WEIGHT.
weight = number(-MAX_WEIGHT, MAX_WEIGHT)
