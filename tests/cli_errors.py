"""The one stderr line a failed ``hgm`` command prints (shared by the CLI tests)."""

from __future__ import annotations

from typing import Any


def one_error_line(capsys: Any, quiet_stdout: bool = False) -> str:
    """The single stderr line of a failed command: asserts there is exactly one, that it
    starts with ``hgm: error:`` and, with ``quiet_stdout``, that nothing went to stdout."""
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hgm: error:"), err
    if quiet_stdout:
        assert cap.out == "", cap.out
    return err[0]
