"""The ``hgm`` command line: a thin shell over library functions.

Each subcommand lives in its own module ``hgm.cli.<name>`` exposing
``add_parser(subparsers)`` and ``run(args) -> int``; :data:`COMMANDS` lists them in
help order. Every output (``-o``, ``--png``) is name-checked (not empty, not too
long, in a writable directory) and locked for the whole run
(:func:`hgm.fileio.output_lock`: a second run writing it exits 2 at once). Every
user error (:class:`~hgm.errors.InputError`, argparse misuse) exits with code 2 and
one line on stderr; an interrupted run (SIGINT, Ctrl-C) prints
one line, removes the temporary files of outputs not yet complete and exits 130 at
once (:func:`_interrupted`; its handler is installed before anything else loads);
an unexpected failure prints one line (set ``HGM_DEBUG=1`` for the traceback) and
exits 1.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from types import FrameType

from hgm import __version__
from hgm.errors import InputError
from hgm.jit_cache import configure as configure_jit_cache

#: Subcommand modules, in the order ``hgm --help`` lists them.
COMMANDS: list[str] = [
    "quickstart", "site", "demos", "expert", "evaluate", "fit", "diagnose", "plan", "simulate",
    "bench", "campaign",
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
    """Entry point of the ``hgm`` console script.

    The SIGINT handler is installed first, before the subcommands (and their heavy
    imports) load, so a Ctrl-C at any moment exits 130 with one line. The outputs
    (``-o`` and ``--png``) are locked for the whole run (:func:`_locked_outputs`).

    Run as the process's own command line (``argv`` None: the console script, ``python
    -m hgm``), it ends with :func:`gc.freeze`: the process is about to exit, and the
    interpreter's final garbage collections over numba's and llvmlite's heaps would
    cost 0.15 s, a sixth of a one-shot ``hgm plan`` (every output is closed by then;
    exit handlers still run). A caller passing ``argv`` keeps its collector as it was."""
    try:
        return _main(argv)
    finally:
        if argv is None:
            gc.freeze()


def _main(argv: Sequence[str] | None) -> int:
    note = ["no output was written or changed"]
    previous = _install_interrupt_handler(note)
    configure_jit_cache()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        note[0] = _interrupt_note(args.command)
        _signal_ready()
        with _locked_outputs(args):
            return int(args.run(args) or 0)
    except InputError as exc:
        sys.stderr.write(f"hgm: error: {exc}\n")
        return 2
    except KeyboardInterrupt:  # raised by code that installed its own handler
        sys.stderr.write(f"hgm: interrupted; {note[0]}\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - last-resort guard, never a traceback
        if os.environ.get("HGM_DEBUG"):
            raise
        sys.stderr.write(
            f"hgm: internal error: {type(exc).__name__}: {exc} (HGM_DEBUG=1 shows the traceback)\n"
        )
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _signal_ready() -> None:
    """Test hook: create the file named by ``HGM_READY_FILE`` (if set) once the command
    runs with its interrupt handler installed, so a test sends SIGINT without guessing."""
    path = os.environ.get("HGM_READY_FILE")
    if path:
        with contextlib.suppress(OSError), open(path, "a"):
            pass


@contextlib.contextmanager
def _locked_outputs(args: argparse.Namespace) -> Iterator[None]:
    """Check the outputs' names and directories, then hold each one's lock
    (:func:`hgm.fileio.output_lock`) while the command runs: a second run writing the
    same output is refused at once."""
    from hgm.fileio import check_output_name, check_parent_dir, output_lock

    outputs = [getattr(args, key, None) for key in ("output", "png")]
    with contextlib.ExitStack() as stack:
        paths = []
        for o in outputs:
            if o is None:
                continue
            check_output_name(o)
            check_parent_dir(o)
            paths.append(os.path.abspath(o))
        for out in sorted(set(paths)):
            stack.enter_context(output_lock(out))
        yield


def _interrupt_note(command: str) -> str:
    """What an interrupted ``command`` leaves behind."""
    if command == "demos":
        return "completed chunks are kept (run again with --resume)"
    if command == "campaign":
        return "the completed missions are kept (rerun with the same arguments to resume)"
    if command == "quickstart":
        return "the outputs of the steps completed so far are kept"
    if command in ("diagnose", "simulate", "bench"):
        return "the output directory was left as it was (no partial output)"
    return "no output was written or changed"


def _install_interrupt_handler(note: list[str]) -> signal.Handlers | None:
    """Make SIGINT exit at once through :func:`_interrupted` with the message ``note[0]``
    (main thread only); returns the previous handler to restore, or None when none was
    installed.

    Exiting without unwinding is deliberate: a KeyboardInterrupt raised inside JAX's
    or numba's callbacks is swallowed ("Exception ignored in ...") or leaves native
    threads that crash the interpreter's shutdown (a segfault after the message).
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return None  # someone (a test runner, an embedding program) handles it
    pid = os.getpid()

    def handler(signum: int, frame: FrameType | None) -> None:
        _interrupted(note[0], main_process=os.getpid() == pid)

    previous = signal.signal(signal.SIGINT, handler)
    return previous  # type: ignore[return-value]


def _interrupted(note: str, main_process: bool = True) -> None:
    """Stop the worker processes, remove incomplete outputs' temporary files, say so in
    one line, exit 130."""
    import multiprocessing

    from hgm.fileio import remove_pending

    if main_process:
        # pool workers survive SIGINT (the pool catches it per task) and would wait
        # for work forever once this process is gone
        children = multiprocessing.active_children()
        for child in children:
            child.kill()
        if children:
            # unlink the pool's semaphores as a normal exit would (else the resource
            # tracker warns that it had to clean them up)
            from multiprocessing import util

            with contextlib.suppress(Exception):
                util._run_finalizers(0)  # type: ignore[attr-defined]
    remove_pending()
    if main_process:
        sys.stdout.flush()
        sys.stderr.write(f"hgm: interrupted; {note}\n")
        sys.stderr.flush()
    os._exit(130)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
