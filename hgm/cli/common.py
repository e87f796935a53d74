"""Options shared by subcommands."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from hgm.sim.mission import MAX_OBSTACLES, MAX_SEED, MAX_TARGETS, MAX_UAVS

#: Most worker processes a command starts.
MAX_WORKERS = 1_024
__all__ = ["MAX_OBSTACLES", "MAX_SEED", "MAX_TARGETS", "MAX_UAVS", "MAX_WORKERS"]


def add_seed(p: argparse.ArgumentParser, default: int = 0) -> None:
    """``--seed S``: every random choice of the command derives from it (0 to 2**63 - 1)."""
    p.add_argument("--seed", type=int_range(0, MAX_SEED), default=default,
                   help=f"random seed, 0 to 2**63 - 1 (default {default})")


def add_output(p: argparse.ArgumentParser, required: bool = True, help: str = "output file") -> None:
    """``-o PATH`` and ``--force`` (overwrite an existing output)."""
    p.add_argument("-o", "--output", required=required, help=help)
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def int_range(low: int, high: int) -> Callable[[str], int]:
    """argparse type: an integer in [``low``, ``high``]; the error names both limits."""

    def parse(text: str) -> int:
        v = _int(text)
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"expected an integer from {low} to {high}, got {v}")
        return v

    return parse


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    v = _float(text)
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text}")
    return v
