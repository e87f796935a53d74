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
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from hgm.errors import InputError


def check_parent_dir(path: str | os.PathLike[str]) -> Path:
    """The directory ``path`` would be written into exists and is a directory; return ``path``."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise InputError(f"directory {parent} does not exist")
    if not parent.is_dir():
        raise InputError(f"{parent} is not a directory, so {p} cannot be written")
    return p


def check_writable(path: str | os.PathLike[str], force: bool) -> Path:
    """Refuse to overwrite an existing ``path`` unless ``force``; return it as a Path."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p} is a directory, not a file")
    if p.exists() and not p.is_file():
        raise InputError(f"{p} exists and is not a regular file (a device, pipe or socket); "
                         f"choose another output")
    if p.exists() and not force:
        raise InputError(f"{p} exists; pass --force to overwrite it")
    return check_parent_dir(p)


def check_output_dir(
    path: str | os.PathLike[str], outputs: Iterable[str] | None, force: bool,
    dirs: Iterable[str] = (),
) -> Path:
    """Check an output directory before any work: it is a directory or can be made
    (its parent exists), and none of ``outputs`` (file names inside it) or ``dirs``
    (sub-directory names) exists unless ``force``. With ``outputs=None`` an existing
    directory itself needs ``force``. Even with ``force`` every named output that
    exists must be of its kind: a file name must not be a directory, a sub-directory
    name must be a directory (else writing would fail only after the work)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a directory")
    check_parent_dir(out)
    if not out.exists():
        return out
    files, subdirs = list(outputs or ()), list(dirs)
    for name in subdirs:
        if (out / name).exists() and not (out / name).is_dir():
            raise InputError(f"{out / name} exists and is not a directory; remove it or choose "
                             f"another output directory")
    for name in files:
        if (out / name).is_dir():
            raise InputError(f"{out / name} is a directory, not a file; remove it or choose "
                             f"another output directory")
        if (out / name).exists() and not (out / name).is_file():
            raise InputError(f"{out / name} exists and is not a regular file; remove it or "
                             f"choose another output directory")
    if not force:
        if outputs is None:
            raise InputError(f"{out} exists; pass --force to write into it")
        for name in files + subdirs:
            if (out / name).exists():
                raise InputError(f"{out / name} exists; pass --force to overwrite it")
    return out


def check_distinct(inputs: Mapping[str, str | os.PathLike[str] | None],
                   outputs: Mapping[str, str | os.PathLike[str] | None]
                   | Iterable[str | os.PathLike[str]]) -> None:
    """Refuse an output that is one of the inputs or another output, before any work.

    ``inputs`` maps a description (``"mission"``) to a path, ``outputs`` likewise
    (``"--png output"``) or is a plain list of paths (each described as "output");
    ``None`` paths are skipped. Paths are compared as files (links and ``..``
    resolved), so ``-o mission.json`` with input ``./mission.json`` is caught.
    """
    pairs = outputs.items() if isinstance(outputs, Mapping) else (("output", p) for p in outputs)
    ins = [(what, Path(p)) for what, p in inputs.items() if p is not None]
    outs = [(what, Path(p)) for what, p in pairs if p is not None]
    for i, (what, p) in enumerate(outs):
        for in_what, q in ins:
            if _same_file(p, q):
                raise InputError(f"{what} {p} is the same file as the input {in_what} {q}")
        for other_what, q in outs[:i]:
            if _same_file(p, q):
                raise InputError(f"{what} {p} is the same file as the {other_what} {q}")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one does not exist (yet): compare the paths
        return a.resolve() == b.resolve()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched; while it
    exists it is listed for :func:`remove_pending` (the interrupt handler's cleanup).
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=directory)
    os.close(fd)
    tmp_path = Path(tmp)
    _PENDING.add(tmp_path)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise
    finally:
        _PENDING.discard(tmp_path)


#: Temporary files of :func:`atomic_path` not yet renamed or removed.
_PENDING: set[Path] = set()
#: Output directories this run created and removes unless it completes.
_PENDING_DIRS: set[Path] = set()


@contextlib.contextmanager
def new_output_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Create the output directory ``path`` if missing; if this run created it and does
    not complete (an exception, or an interrupt via :func:`remove_pending`), remove it
    again, so that a retry needs no ``--force``."""
    out = Path(path)
    created = not out.exists()
    out.mkdir(exist_ok=True)
    if created:
        _PENDING_DIRS.add(out)
    try:
        yield out
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        _PENDING_DIRS.discard(out)


def remove_pending() -> None:
    """Remove every temporary file :func:`atomic_path` has not renamed yet and every
    directory :func:`new_output_dir` created for an unfinished run (for a process
    about to exit without unwinding, e.g. on an interrupt)."""
    for tmp in list(_PENDING):
        with contextlib.suppress(OSError):
            tmp.unlink()
        _PENDING.discard(tmp)
    for d in list(_PENDING_DIRS):
        shutil.rmtree(d, ignore_errors=True)
        _PENDING_DIRS.discard(d)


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
    except ValueError as exc:  # e.g. an integer literal of more than 4300 digits
        raise InputError(f"{what} {p} holds a value that cannot be read: {exc}") from None
