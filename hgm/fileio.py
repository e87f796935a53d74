"""Atomic, overwrite-safe file output shared by every command.

Every file the project writes goes through :func:`atomic_path`: data is written to
a temporary file in the destination directory and renamed over the target only
once complete, so an interrupted run never leaves a truncated file and never
damages an existing one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from hgm.errors import InputError


def check_writable(path: str | os.PathLike[str], force: bool) -> Path:
    """Refuse to overwrite an existing ``path`` unless ``force``; return it as a Path."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p} is a directory, not a file")
    if p.exists() and not force:
        raise InputError(f"{p} exists; pass --force to overwrite it")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise InputError(f"directory {parent} does not exist")
    return p


def check_output_dir(
    path: str | os.PathLike[str], outputs: Iterable[str] | None, force: bool
) -> Path:
    """Check an output directory before any work: it is a directory or can be made
    (its parent exists), and none of ``outputs`` (names inside it) exists unless
    ``force``. With ``outputs=None`` an existing directory itself needs ``force``."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a directory")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.exists():
        raise InputError(f"directory {parent} does not exist")
    if out.exists() and not force:
        if outputs is None:
            raise InputError(f"{out} exists; pass --force to write into it")
        for name in outputs:
            if (out / name).exists():
                raise InputError(f"{out / name} exists; pass --force to overwrite it")
    return out


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched.
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=directory)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=False) + "\n")


def read_json(path: str | os.PathLike[str], what: str = "file") -> Any:
    """Read JSON from ``path`` with one-line errors for missing or malformed files."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise InputError(f"{what} {p} not found") from None
    except IsADirectoryError:
        raise InputError(f"{what} {p} is a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what} {p}: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{what} {p} is not valid JSON (line {exc.lineno}: {exc.msg})") from None
