"""Persistent compilation caches for the command line (JAX's; numba's kernels use
``cache=True`` and keep their own next to the sources or in numba's user cache).

JAX compiles every jitted function of a planning level on first use (about 3 s for
``hgm plan``'s levels); with its persistent cache a later process loads the compiled
executables from disk instead. :func:`configure` turns the cache on through JAX's
environment variables, so it imports nothing and must run before JAX is imported.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path


def cache_dir(env: MutableMapping[str, str] = os.environ) -> Path:
    """The user cache folder of hgm's JAX executables: ``$XDG_CACHE_HOME/hgm/jax``
    (``~/.cache/hgm/jax`` when XDG_CACHE_HOME is unset or empty)."""
    base = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hgm" / "jax"


def configure(env: MutableMapping[str, str] = os.environ) -> None:
    """Turn on JAX's persistent compilation cache in ``env`` (default: this process's
    environment), leaving every variable the user set as it is.

    Sets ``JAX_COMPILATION_CACHE_DIR`` to :func:`cache_dir` (unless set) and caches
    every compiled function (``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0``,
    ``JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES=-1``: the levels' many small
    functions each compile in well under JAX's default 1 s threshold).
    """
    env.setdefault("JAX_COMPILATION_CACHE_DIR", str(cache_dir(env)))
    env.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    env.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "-1")
