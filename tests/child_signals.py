"""Children that take the tests' Ctrl-C (shared by the interrupt tests)."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator


@contextlib.contextmanager
def sigint_handled() -> Iterator[None]:
    """SIGINT handled in this process while the block starts children, so they start with
    it at its default (exec resets a handled signal, keeps an ignored one) and their
    interpreter installs its Ctrl-C handler. A suite started in the background by a shell
    without job control (``cmd &`` in a script) inherits SIGINT ignored, which Python
    keeps: a child would then ignore the test's Ctrl-C, as a background job should
    (measured: such a run hung here until the 300 s bound). Not ``preexec_fn``: it runs
    the fork hooks, and JAX's warns of a fork (an error under the suite's filters)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
