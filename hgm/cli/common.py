"""Options shared by subcommands."""

from __future__ import annotations

import argparse


def add_seed(p: argparse.ArgumentParser, default: int = 0) -> None:
    """``--seed S``: every random choice of the command derives from it."""
    p.add_argument("--seed", type=int, default=default, help=f"random seed (default {default})")


def add_output(p: argparse.ArgumentParser, required: bool = True, help: str = "output file") -> None:
    """``-o PATH`` and ``--force`` (overwrite an existing output)."""
    p.add_argument("-o", "--output", required=required, help=help)
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"expected a {what} integer, got {v}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1, "positive")


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_at_least(text, 0, "non-negative")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text}")
    return v
