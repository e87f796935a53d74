"""Result pages written by the experiments themselves: ``docs/results/<name>.md``.

Each benchmark and figure script records what it prints (:class:`Recorder`) and ends
with :func:`finish`, which writes the page through :func:`write_result`: a header with
the exact command, the git commit (``+dirty`` when tracked files differ from it), the
machine (platform, CPU count and model, memory) and the date (UTC), then the body (the
tables the script printed). Pages are written atomically (temporary file + rename), so
an interrupted run leaves the previous page intact. Nothing here is typed by hand.

Options added to every script by :func:`add_args`: ``--results-dir`` (default
``docs/results`` of this checkout) and ``--no-results``. Under pytest and for a
``--quick`` smoke run the default directory is never written (pass ``--results-dir``,
as the tests do with their temporary directory), so tests and smoke runs never
replace a real result page.

A script's ``main`` builds its parser, parses through :func:`parse` (which adds those two
options) and hands its ``run`` to :func:`record`: what the run prints becomes the page.
"""

from __future__ import annotations

import argparse
import datetime as dt
import io
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import TextIO

from hgm.fileio import write_text_atomic

#: The repository root (this file lives in ``experiments/``).
ROOT = Path(__file__).resolve().parents[1]
#: Where result pages go unless ``--results-dir`` says otherwise.
DEFAULT_DIR = ROOT / "docs" / "results"


def add_args(p: argparse.ArgumentParser) -> None:
    """The result-page options every experiment script takes."""
    p.add_argument("--results-dir", type=Path, default=None,
                   help=f"directory of the result page (default {DEFAULT_DIR.relative_to(ROOT)})")
    p.add_argument("--no-results", action="store_true", help="do not write a result page")


def parse(p: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """Add the result-page options (:func:`add_args`) to ``p`` and parse ``argv``."""
    add_args(p)
    return p.parse_args(argv)


def record(args: argparse.Namespace, argv: list[str] | None, script: str, title: str,
           run: Callable[[argparse.Namespace], int | None], *, fence: bool = True,
           name: str | None = None) -> int:
    """Run ``run(args)`` recording what it prints; when it succeeds (returns 0 or None),
    write the result page (:func:`finish`) of that text, as a code block unless
    ``fence`` is False (a run that prints markdown). Returns the exit code."""
    with Recorder() as rec:
        code = run(args) or 0
    if code == 0:
        finish(args, script, title, fenced(rec.text) if fence else rec.text, argv, name=name)
    return code


def command(script: str, argv: list[str] | None) -> str:
    """The command line that ran ``script`` (``sys.argv`` when ``argv`` is None)."""
    if argv is None:
        words = list(sys.argv)
    else:
        words = [script, *argv]
    path = Path(words[0])
    if path.is_absolute() and path.is_relative_to(ROOT):
        words[0] = str(path.relative_to(ROOT))
    return "python " + shlex.join(words)


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                             timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def commit() -> str:
    """``git rev-parse --short HEAD``, plus ``+dirty`` if tracked files were changed."""
    head = _git("rev-parse", "--short", "HEAD")
    if head is None:
        return "unknown (not a git checkout)"
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return head + ("+dirty" if dirty else "")


def _proc_field(path: str, key: str) -> str | None:
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            for line in f:
                name, _, value = line.partition(":")
                if name.strip() == key:
                    return value.strip()
    except OSError:
        return None
    return None


def machine() -> str:
    """One line: platform, CPU count, CPU model and total memory."""
    cpu = _proc_field("/proc/cpuinfo", "model name") or platform.processor() or "unknown CPU"
    mem = _proc_field("/proc/meminfo", "MemTotal")
    memory = f"{int(mem.split()[0]) / 2**20:.1f} GiB" if mem else "unknown memory"
    return f"{platform.platform()}, {os.cpu_count()} CPUs ({cpu}), {memory}"


def _load() -> str:
    try:
        return " / ".join(f"{x:.1f}" for x in os.getloadavg()) + " (1 / 5 / 15 min)"
    except OSError:
        return "unknown"


#: The commit and the load when the script started (imported this module): the code
#: that ran is the code at the start, whatever is edited while it runs.
_AT_START: dict[str, str] = {}


def started() -> dict[str, str]:
    """The commit and load average recorded at the first call (at import in scripts)."""
    if not _AT_START:
        _AT_START.update(commit=commit(), load=_load())
    return _AT_START


def header(argv_command: str) -> str:
    """The header lines of a result page (command, commit, machine, load, date)."""
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    start = started()
    return (f"- command: `{argv_command}`\n"
            f"- commit: `{start['commit']}`\n"
            f"- machine: {machine()}\n"
            f"- load average at the start: {start['load']}\n"
            f"- date (end of the run): {now}\n")


def write_result(name: str, title: str, body_markdown: str, argv: str | list[str] | None,
                 results_dir: str | os.PathLike[str] = DEFAULT_DIR) -> Path:
    """Write ``<results_dir>/<name>.md`` atomically and return its path.

    ``argv`` is the command as a string, a full ``sys.argv``-style list (program
    first), or None for ``sys.argv`` itself.
    """
    if not name or "/" in name or name.startswith("."):
        raise ValueError(f"result name must be a plain file stem, got {name!r}")
    if isinstance(argv, str):
        cmd = argv
    else:
        words = list(sys.argv if argv is None else argv)
        cmd = command(words[0], words[1:])
    out = Path(results_dir)
    out.mkdir(parents=True, exist_ok=True)
    text = (f"# {title}\n\n*Written by the script; do not edit by hand: run the command again.*\n\n"
            f"{header(cmd)}\n{body_markdown.rstrip()}\n")
    path = out / f"{name}.md"
    write_text_atomic(path, text)
    return path


def fenced(text: str) -> str:
    """Plain printed output as a markdown code block."""
    return "```\n" + text.rstrip() + "\n```\n"


def finish(args: argparse.Namespace, script: str, title: str, body_markdown: str,
           argv: list[str] | None, name: str | None = None) -> Path | None:
    """Write the script's result page as its options ask (None: not written)."""
    if args.no_results:
        return None
    target = args.results_dir
    if target is None:
        why = ("under pytest" if "PYTEST_CURRENT_TEST" in os.environ else
               "for a --quick smoke run" if getattr(args, "quick", False) else None)
        if why:
            print(f"results: not written to docs/results {why} (pass --results-dir)",
                  file=sys.stderr)
            return None
        target = DEFAULT_DIR
    path = write_result(name or Path(script).stem, title, body_markdown,
                        command(script, argv), target)
    print(f"results: wrote {path}", file=sys.stderr)
    return path


class Recorder:
    """Context manager: everything printed to stdout inside it is also kept in ``text``
    (readable inside the block too: a page finished there gets everything printed so far).

    Entering it also records the commit and load average of the run's start."""

    def __init__(self) -> None:
        started()
        self._buffer = io.StringIO()
        self._saved: TextIO | None = None

    @property
    def text(self) -> str:
        """Everything printed inside the block so far."""
        return self._buffer.getvalue()

    def __enter__(self) -> Recorder:
        self._saved = sys.stdout
        sys.stdout = _Tee(self._saved, self._buffer)  # type: ignore[assignment]
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._saved is not None:
            sys.stdout = self._saved


class _Tee(io.TextIOBase):
    def __init__(self, *streams: TextIO) -> None:
        self._streams = streams

    def write(self, s: str) -> int:
        for stream in self._streams:
            stream.write(s)
        return len(s)

    def flush(self) -> None:
        for stream in self._streams:
            stream.flush()
