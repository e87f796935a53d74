"""Safe file input and output shared by every command.

Output: every file the project writes goes through :func:`atomic_path` (a temporary
file beside the target, renamed over it once complete), every output directory
through :func:`new_output_dir` (built beside the target and swapped in with renames),
and every command holds :func:`output_lock` on its outputs, so two runs never mix
and an interrupted run never damages an existing output. Before any work
:func:`check_writable` / :func:`check_output_dir` refuse an output that exists
(without ``--force``; a dangling symlink counts), is not of its kind, has a name too
long for its directory or lies in a directory this process cannot write.
Temporary names carry the writer's pid; those of dead writers are removed by the
next run of the same output.

Input: :func:`read_input_text` refuses a missing, non-regular (device, pipe) or
oversized file before reading and reads at most its limit; :func:`load_structured`
parses JSON or TOML from it and refuses nesting deeper than :data:`MAX_DEPTH`.
:func:`dumps_json` is the one JSON writer (non-finite numbers become ``null``;
never bare ``NaN``/``Infinity``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import fnmatch
import json
import math
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from hgm.errors import InputError

#: Largest JSON or TOML input read (bytes); a mission of MAX_TARGETS targets is ~1 MB.
MAX_INPUT_BYTES = 64 * 2**20
#: Deepest nesting of lists and tables accepted in a JSON or TOML input.
MAX_DEPTH = 32
#: Room a temporary name needs beyond the output's own name (pid, random part, suffix).
_TEMP_ROOM = 40


# ---- input -------------------------------------------------------------------------------

def check_input_file(path: str | os.PathLike[str], what: str = "file",
                     limit: int | None = None) -> Path:
    """``path`` exists and is a regular file (not a directory, device or pipe) of at most
    ``limit`` bytes; return it as a Path."""
    p = Path(path)
    if not str(path).strip():
        raise InputError(f"{what}: the file name is empty")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} {p} not found") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    _check_regular(p, st, what, limit)
    return p


def _check_regular(p: Path, st: os.stat_result, what: str, limit: int | None) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{what} {p} is a directory")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} {p} is not a regular file (a device, pipe or socket)")
    if limit is not None and st.st_size > limit:
        raise InputError(f"{what} {p} is too large ({st.st_size} bytes; at most {limit})")


def read_input_text(path: str | os.PathLike[str], what: str = "file",
                    limit: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path``, read without blocking on a pipe and
    never more than ``limit`` + 1 bytes; one-line InputError otherwise."""
    p = check_input_file(path, what, limit)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    try:
        _check_regular(p, os.fstat(fd), what, limit)  # the file opened is the file checked
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise InputError(f"{what} {p} is too large (more than {limit} bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {p} is not UTF-8 text (byte {exc.start})") from None


def nesting_depth(data: Any) -> int:
    """Deepest nesting of lists/tuples and dicts in ``data`` (a scalar: 0), iteratively."""
    deepest, stack = 0, [(data, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children: Iterable[Any] = node.values()
        elif isinstance(node, list | tuple):
            children = node
        else:
            continue
        deepest = max(deepest, depth + 1)
        stack.extend((c, depth + 1) for c in children)
    return deepest


def load_structured(path: str | os.PathLike[str], what: str, fmt: str,
                    limit: int = MAX_INPUT_BYTES) -> Any:
    """Parse the JSON (``fmt="JSON"``) or TOML (``"TOML"``) file ``path`` through
    :func:`read_input_text`, refusing nesting deeper than :data:`MAX_DEPTH`."""
    import tomllib

    text = read_input_text(path, what, limit)
    p = Path(path)
    try:
        data = json.loads(text) if fmt == "JSON" else tomllib.loads(text)
    except RecursionError:
        raise InputError(f"{what} {p} is nested too deeply (at most {MAX_DEPTH} levels)") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{what} {p} is not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer literal of > 4300 digits
        raise InputError(f"{what} {p} is not valid {fmt} ({exc})") from None
    if nesting_depth(data) > MAX_DEPTH:
        raise InputError(f"{what} {p} is nested too deeply (at most {MAX_DEPTH} levels)")
    return data


def read_json(path: str | os.PathLike[str], what: str = "file") -> Any:
    """Read JSON from ``path`` with one-line errors (see :func:`load_structured`)."""
    return load_structured(path, what, "JSON")


# ---- output checks -----------------------------------------------------------------------

def _parent(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


def check_output_name(path: str | os.PathLike[str]) -> Path:
    """Refuse an empty or blank output name, or one naming no entry (``.``, ``..``)."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError("the output name is empty; give a file or directory name")
    p = Path(text)
    if p.name in ("", ".", ".."):
        raise InputError(f"{text!r} is not a file name; give one such as out.json")
    return p


def check_parent_dir(path: str | os.PathLike[str]) -> Path:
    """The directory ``path`` would be written into exists, is a directory this process
    can create files in, and takes ``path``'s name; return ``path``."""
    p = Path(path)
    parent = _parent(p)
    if not parent.exists():
        raise InputError(f"directory {parent} does not exist")
    if not parent.is_dir():
        raise InputError(f"{parent} is not a directory, so {p} cannot be written")
    _check_name_length(parent, p.name)
    _probe(parent, p)
    return p


def _check_name_length(directory: Path, name: str) -> None:
    try:
        most = os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError):
        most = 255
    size = len(os.fsencode(name))
    if size + _TEMP_ROOM > most:
        raise InputError(f"the output name {name[:40]}... is too long ({size} bytes; at most "
                         f"{most - _TEMP_ROOM} in {directory}, leaving room for temporary names)")


def _probe(directory: Path, target: Path) -> None:
    """Create and remove a temporary file in ``directory`` (a read-only directory or file
    system fails here, before any work)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".hgm-probe.{os.getpid()}.", dir=directory)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise InputError(f"cannot write {target}: directory {directory} is not writable "
                         f"({exc.strerror or exc})") from None


def _check_replaceable(p: Path) -> None:
    """An existing regular file ``p`` can be renamed over (not immutable or append-only)."""
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return
    try:
        buf = bytearray(8)
        fcntl.ioctl(fd, 0x80086601, buf)  # FS_IOC_GETFLAGS (Linux)
        flags = int.from_bytes(buf[:4], "little")
    except OSError:
        return  # the file system keeps no such flags
    finally:
        os.close(fd)
    if flags & 0x30:  # FS_IMMUTABLE_FL | FS_APPEND_FL
        raise InputError(f"{p} is immutable or append-only and cannot be replaced; "
                         f"choose another output")


def check_writable(path: str | os.PathLike[str], force: bool) -> Path:
    """Refuse to overwrite an existing ``path`` (a dangling symlink counts) unless
    ``force``, and any output that could not be written; return it as a Path."""
    p = check_output_name(path)
    if p.is_dir():
        raise InputError(f"{p} is a directory, not a file")
    if p.exists() and not p.is_file():
        raise InputError(f"{p} exists and is not a regular file (a device, pipe or socket); "
                         f"choose another output")
    if os.path.lexists(p) and not force:
        what = "exists" if p.exists() else "exists (a symbolic link to nothing)"
        raise InputError(f"{p} {what}; pass --force to overwrite it")
    check_parent_dir(p)
    if p.is_file():
        _check_replaceable(p)
    return p


def check_output_dir(
    path: str | os.PathLike[str], outputs: Iterable[str] | None, force: bool,
    dirs: Iterable[str] = (),
) -> Path:
    """Check an output directory before any work: it is a directory or can be made
    (its parent exists and is writable), and none of ``outputs`` (file names inside it)
    or ``dirs`` (sub-directory names) exists unless ``force``. With ``outputs=None`` an
    existing directory itself needs ``force``. Even with ``force`` every named output
    that exists must be of its kind: a file name must not be a directory, a
    sub-directory name must be a directory (else writing would fail only after the
    work)."""
    out = check_output_name(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a directory")
    if os.path.lexists(out) and not out.exists():
        raise InputError(f"{out} is a symbolic link to nothing; remove it or choose another "
                         f"output directory")
    check_parent_dir(out)
    if not out.exists():
        return out
    files, subdirs = list(outputs or ()), list(dirs)
    for name in subdirs:
        if os.path.lexists(out / name) and not (out / name).is_dir():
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
            if os.path.lexists(out / name):
                raise InputError(f"{out / name} exists; pass --force to overwrite it")
    _probe(out, out)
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
    except OSError:  # one does not exist (yet) or is a symlink loop: compare the paths
        try:
            return a.resolve() == b.resolve()
        except (OSError, RuntimeError):  # a symlink loop (RuntimeError before Python 3.13)
            return os.path.abspath(a) == os.path.abspath(b)


# ---- locks and stale temporaries ---------------------------------------------------------

#: Outputs this process holds the lock of -> (lock file descriptor, depth).
_LOCKS: dict[Path, list[int]] = {}


def lock_path(path: str | os.PathLike[str]) -> Path:
    """The lock file of the output ``path``: ``.<name>.lock`` beside it."""
    p = Path(path)
    return _parent(p) / f".{p.name}.lock"


@contextlib.contextmanager
def output_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive lock on the output ``path`` (and its companions, such as the
    ``.parts`` folder of hgm demos) for the whole run; another run holding it makes
    this one refuse at once: InputError "another hgm run is writing NAME". Re-entrant
    within a process. Stale temporaries of dead writers are removed once it is held."""
    p = Path(os.path.abspath(path))
    if p in _LOCKS:
        _LOCKS[p][1] += 1
        try:
            yield
        finally:
            _LOCKS[p][1] -= 1
        return
    fd = _acquire(lock_path(p), Path(path).name)
    _LOCKS[p] = [fd, 1]
    try:
        remove_stale(p)
        yield
    finally:
        del _LOCKS[p]
        with contextlib.suppress(OSError):
            os.unlink(lock_path(p))  # unlinked while held: a later run makes a new one
        os.close(fd)


def _acquire(lock: Path, name: str) -> int:
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InputError(f"cannot lock {name}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise InputError(f"another hgm run is writing {name}") from None
        try:  # the file locked is still the lock file (not one unlinked by its last holder)
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _temp_prefix(name: str) -> str:
    return f".{name}.{os.getpid()}.hgm"


_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.hgm[^.]*(?:\..*)?\.(?:tmp|new|old)$")


def remove_stale(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files and staging directories of ``path`` (``.<name>.<pid>.*``
    beside it) whose writer process is dead; restore a directory a dead writer had
    moved aside mid-swap. Returns what was removed or restored."""
    p = Path(path)
    directory = _parent(p)
    gone = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            m = _TEMP_RE.match(entry.name)
            if not m or m["name"] != p.name or _pid_alive(int(m["pid"])):
                continue
            q = Path(entry.path)
            if q.name.endswith(".old") and not os.path.lexists(p):
                os.rename(q, p)  # a swap stopped between its two renames
            elif entry.is_dir(follow_symlinks=False):
                shutil.rmtree(q, ignore_errors=True)
            else:
                q.unlink(missing_ok=True)
            gone.append(q)
    return gone


# ---- atomic writing ----------------------------------------------------------------------

@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched; while it
    exists it is listed for :func:`remove_pending` (the interrupt handler's cleanup).
    Its name ``.<name>.<pid>.<random><suffix>.tmp`` lets a later run remove it if this
    process dies (:func:`remove_stale`).
    """
    target = Path(path)
    directory = _parent(target)
    remove_stale(target)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(target.name), suffix=suffix + ".tmp",
                               dir=directory)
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
#: Staging directories of :func:`new_output_dir` not yet swapped in -> the target and the
#: name the old directory is moved to during the swap.
_PENDING_DIRS: dict[Path, tuple[Path, Path]] = {}


@contextlib.contextmanager
def new_output_dir(path: str | os.PathLike[str], owned: Iterable[str] = ()) -> Iterator[Path]:
    """Yield a staging directory beside ``path`` to write the outputs into; on success it
    replaces ``path`` by renames, so that ``path`` always holds one complete run.

    If ``path`` exists (the caller checked ``--force``), the staging directory first
    receives hard links of the entries of the old one that do not match ``owned`` (glob
    patterns of the command's own outputs): other files in the directory are kept,
    while old outputs of the command the new run does not write are dropped (the
    directory never mixes two runs). On any exception or interrupt
    (:func:`remove_pending`) the staging directory is removed and ``path`` untouched.
    """
    out = Path(path)
    patterns = list(owned)
    remove_stale(out)
    stage = Path(tempfile.mkdtemp(prefix=_temp_prefix(out.name), suffix=".new", dir=_parent(out)))
    os.chmod(stage, 0o777 & ~_umask())
    aside = stage.with_name(stage.name[: -len(".new")] + ".old")
    _PENDING_DIRS[stage] = (out, aside)
    try:
        if out.is_dir():
            _link_entries(out, stage, lambda n: any(fnmatch.fnmatch(n, pat) for pat in patterns))
        yield stage
        _swap(stage, out, aside)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:
        _PENDING_DIRS.pop(stage, None)


def _link_entries(src: Path, dst: Path, skip: Callable[[str], bool]) -> None:
    for entry in os.scandir(src):
        if skip(entry.name):
            continue
        if entry.is_dir(follow_symlinks=False):
            shutil.copytree(entry.path, dst / entry.name, symlinks=True, copy_function=_link)
        else:
            _link(entry.path, dst / entry.name)


def _link(src: str, dst: str | os.PathLike[str]) -> None:
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EXDEV, errno.EMLINK, errno.ENOTSUP):
            raise
        shutil.copy2(src, dst, follow_symlinks=False)


def _swap(stage: Path, out: Path, aside: Path) -> None:
    if out.is_dir():
        os.rename(out, aside)
        os.rename(stage, out)
        shutil.rmtree(aside, ignore_errors=True)
    else:
        os.rename(stage, out)


def remove_pending() -> None:
    """Remove every temporary file :func:`atomic_path` has not renamed yet and every
    staging directory of :func:`new_output_dir` (restoring a directory moved aside
    mid-swap), and the lock files of the outputs held, for a process about to exit
    without unwinding (an interrupt; the locks themselves end with the process)."""
    for tmp in list(_PENDING):
        with contextlib.suppress(OSError):
            tmp.unlink()
        _PENDING.discard(tmp)
    for stage, (out, aside) in list(_PENDING_DIRS.items()):
        if aside.exists() and not os.path.lexists(out):
            with contextlib.suppress(OSError):
                os.rename(aside, out)
        shutil.rmtree(stage, ignore_errors=True)
        _PENDING_DIRS.pop(stage, None)
    for held in list(_LOCKS):  # held until exit; the lock files go with this run
        with contextlib.suppress(OSError):
            os.unlink(lock_path(held))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ---- JSON writing ------------------------------------------------------------------------

def _finite(data: Any) -> Any:
    """``data`` with every non-finite float replaced by None (JSON ``null``) and every
    path (``os.PathLike``, e.g. a parsed ``--results-dir``) by its string."""
    if isinstance(data, os.PathLike):
        return os.fspath(data)
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: _finite(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [_finite(v) for v in data]
    if hasattr(data, "dtype") and hasattr(data, "tolist"):  # numpy scalars and arrays
        return _finite(data.tolist())
    return data


def dumps_json(data: Any, indent: int | None = 1) -> str:
    """The one JSON encoder of the project: standard JSON only (``allow_nan=False``),
    non-finite numbers written as ``null``."""
    return json.dumps(_finite(data), indent=indent, sort_keys=False, allow_nan=False)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented standard JSON to ``path`` atomically (:func:`dumps_json`)."""
    write_text_atomic(path, dumps_json(data) + "\n")
