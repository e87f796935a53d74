"""Process pools whose workers die with their parent and leave Ctrl-C to it.

Every pool of the command line is made here (:func:`process_pool`): ``spawn`` processes
(the parent may already run JAX's threads, which ``fork`` would copy half-alive), each
killed when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; a worker whose
parent is already gone exits) and ignoring SIGINT. Ctrl-C reaches the whole process
group: the parent's handler kills the workers and prints one line, and a worker that
took the KeyboardInterrupt itself printed "Process SpawnProcess-1:" and a traceback
above it. Submit inside :func:`workers_start_ignoring_sigint`, so that workers started
by the submissions begin with SIGINT ignored too.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import threading
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any


def die_with_parent(parent: int) -> None:
    """Pool initializer: ignore SIGINT, die with the parent ``parent`` (module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the pid check below still runs
        pass
    if os.getppid() != parent:
        os._exit(1)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes set up by :func:`die_with_parent`."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=die_with_parent, initargs=(os.getpid(),))


@contextlib.contextmanager
def sigint_disposition(handler: Any) -> Iterator[None]:
    """SIGINT set to ``handler`` in this process for the block, then restored: what the
    processes started inside it begin with (exec keeps an ignored signal ignored and
    resets a handled one to its default, where Python installs its KeyboardInterrupt
    handler). Main thread only (elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def workers_start_ignoring_sigint() -> contextlib.AbstractContextManager[None]:
    """While a pool starts its workers (at the submissions): SIGINT ignored in this
    process (:func:`sigint_disposition`), so that spawned workers start with it ignored
    and a Ctrl-C during their start-up cannot reach them before the initializer runs.
    Keep the block to the submissions."""
    return sigint_disposition(signal.SIG_IGN)


__all__ = ["die_with_parent", "process_pool", "sigint_disposition", "workers_start_ignoring_sigint"]
