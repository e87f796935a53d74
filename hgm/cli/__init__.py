"""The ``hgm`` command line: a thin shell over library functions.

Each subcommand lives in its own module ``hgm.cli.<name>`` exposing
``add_parser(subparsers)`` and ``run(args) -> int``; :data:`COMMANDS` lists them in
help order. Every user error (:class:`~hgm.errors.InputError`, argparse misuse)
exits with code 2 and one line on stderr; an interrupted run exits 130; an
unexpected failure prints one line (set ``HGM_DEBUG=1`` for the traceback) and
exits 1.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from hgm import __version__
from hgm.errors import InputError

#: Subcommand modules, in the order ``hgm --help`` lists them.
COMMANDS: list[str] = [
    "quickstart", "demos", "expert", "evaluate", "fit", "diagnose", "plan", "simulate", "bench",
]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"hgm: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = _Parser(prog="hgm", description="Adaptive UAV-swarm trajectory design by active inference.")
    parser.add_argument("--version", action="version", version=f"hgm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"hgm.cli.{name}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hgm`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.run(args) or 0)
    except InputError as exc:
        sys.stderr.write(f"hgm: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("hgm: interrupted; completed chunks are kept (see --resume)\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - last-resort guard, never a traceback
        if os.environ.get("HGM_DEBUG"):
            raise
        sys.stderr.write(
            f"hgm: internal error: {type(exc).__name__}: {exc} (HGM_DEBUG=1 shows the traceback)\n"
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
