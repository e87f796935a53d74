"""Running many demonstrations: a process pool or Ray, written in chunks, resumable.

Writing is chunked: finished chunks go to ``<output>.parts/`` (each file written
atomically and labelled with the run's identity ``run_id``, a hash of the
configuration and seed, its chunk number and its mission indices; the run's
configuration is in ``config.json``); the output file is assembled from the chunks
at the end and the directory removed. ``resume`` continues an interrupted run,
refusing if the configuration differs or a chunk belongs to another run or another
place in this one; at most the chunks in flight are lost. The whole run holds the
output's lock (:func:`hgm.fileio.output_lock`), so two runs never mix. Pool workers
die with their parent (``PR_SET_PDEATHSIG`` on Linux, and a parent-pid check).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hgm.errors import InputError
from hgm.fileio import (
    check_parent_dir,
    check_writable,
    output_lock,
    read_json,
    write_json_atomic,
)
from hgm.sim.demos.generate import DemoConfig, check_site, demonstrate, make_mission
from hgm.sim.demos.schema import (
    LOG_VARIABLES,
    PAD_DIMS,
    SCHEMA,
    SCHEMA_VERSION,
    VARIABLES,
    open_loaded,
    pad_dataset,
    stack_records,
    write_dataset,
)
from hgm.sim.mission import MAX_WORKERS
from hgm.worker_pool import process_pool, workers_start_ignoring_sigint

if TYPE_CHECKING:
    import xarray as xr

@dataclass(frozen=True)
class DemosSummary:
    """Outcome of :func:`generate_demos`."""

    path: Path
    missions: int
    generated: int
    resumed_chunks: int
    seconds: float




def run_id(cfg_json: dict[str, Any]) -> str:
    """Identity of a run: a hash of everything that determines its content (the
    configuration, with the seed, and the chunk size)."""
    return hashlib.sha256(json.dumps(cfg_json, sort_keys=True).encode()).hexdigest()[:20]


def _attrs(config: DemoConfig) -> dict[str, Any]:
    attrs: dict[str, Any] = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "seed": int(config.seed),
        "config": json.dumps(config.to_json(), sort_keys=True),
        "dt": float(config.motion.record_dt),
        "motion_dt": float(config.motion.dt),
        "title": "hgm expert demonstrations tau_m = {D_m, A_m, P_m, M_m}",
    }
    if config.site is not None:  # provenance of the logs; the site's content stays out
        attrs.update(gnss_sigma=float(config.gnss_sigma), gnss_rate=float(config.gnss_rate),
                     expert=config.expert, daily=int(config.daily), site=config.site.path,
                     site_sha256=config.site.sha256)
    return attrs


def _expected_variables(config: DemoConfig) -> list[str]:
    """Every variable a chunk of this run holds (the logs only in a site)."""
    return list(VARIABLES) + (list(LOG_VARIABLES) if config.site is not None else [])


def _chunk_attrs(attrs: dict[str, Any], rid: str, c: int, missions: range) -> dict[str, Any]:
    """The file's attributes plus the chunk's label: its run, its number, its missions."""
    return {**attrs, "run_id": rid, "chunk": c, "mission_start": missions.start,
            "mission_stop": missions.stop}


def parts_dir(path: str | os.PathLike[str]) -> Path:
    """Directory holding the finished chunks of an unfinished run writing ``path``."""
    p = Path(path)
    if not p.name or p.name in (".", ".."):
        raise InputError(f"{str(path)!r} is not a file name; give one such as demos.nc")
    return p.with_name(p.name + ".parts")


def _chunk_path(parts: Path, c: int) -> Path:
    return parts / f"chunk-{c:06d}.nc"



def _checked_demonstrate(parent: int, config: DemoConfig, index: int) -> dict[str, Any]:
    """:func:`demonstrate` in a worker that first checks its parent is still alive."""
    if os.getppid() != parent:
        os._exit(1)
    return demonstrate(config, index)


def _local_results(config: DemoConfig, indices: Sequence[int], workers: int
                   ) -> Iterator[dict[str, Any]]:
    """Records of ``indices`` in order, computed in a process pool (or in-process)."""
    if workers <= 1 or len(indices) <= 1:
        for m in indices:
            yield demonstrate(config, m)
        return
    parent = os.getpid()
    pool = process_pool(workers)
    futures: list[Future[dict[str, Any]]] = []
    try:
        with workers_start_ignoring_sigint():
            futures = [pool.submit(_checked_demonstrate, parent, config, m) for m in indices]
        for f in futures:
            yield f.result()
    finally:
        for f in futures:
            f.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _ray_results(config: DemoConfig, indices: Sequence[int], address: str
                 ) -> Iterator[dict[str, Any]]:
    """Records of ``indices`` in order, computed as Ray tasks on the cluster at ``address``
    (connects and submits at once, so a missing Ray or cluster fails here)."""
    try:
        import ray  # type: ignore[import-not-found]
    except ImportError:
        raise InputError("--ray needs Ray: pip install 'hgm[ray]' (or run without --ray)") from None
    try:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    except Exception as exc:  # noqa: BLE001 - ray raises several types; report one line
        raise InputError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from None
    task = ray.remote(demonstrate)
    refs = [task.remote(config, m) for m in indices]

    def results() -> Iterator[dict[str, Any]]:
        try:
            for ref in refs:
                yield ray.get(ref)
        finally:
            for ref in refs:
                ray.cancel(ref)

    return results()


def generate_demos(
    path: str | os.PathLike[str],
    config: DemoConfig,
    *,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    ray_address: str | None = None,
    callback: Callable[[int, int], None] | None = None,
) -> DemosSummary:
    """Generate ``config.missions`` demonstrations into the netCDF file ``path``.

    ``workers`` processes (default: all cores; 1 runs in-process, at most
    :data:`MAX_WORKERS`), or Ray tasks on ``ray_address``. ``resume`` continues the
    unfinished run of ``path`` (same configuration required; it may replace ``path``
    when that run was started with ``force``); without it an existing output or
    unfinished run is refused unless ``force``. ``callback(done, total)`` after every
    mission. The output's lock is held throughout: a concurrent run of the same
    output is refused at once.

    Everything is checked before the parts directory is made: the options, the first
    mission (e.g. that its obstacles can be placed), Ray, and on ``resume`` that every
    finished chunk opens and belongs to this run at its place (a damaged or foreign
    one is reported by name, to be deleted and regenerated by the next ``resume``). A
    parts directory this run made is removed again if the run fails (an exception, not
    an interruption) before finishing a chunk.
    """
    t0 = time.perf_counter()
    out = Path(path)
    parts = parts_dir(out)
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise InputError(f"workers must be from 1 to {MAX_WORKERS} (4 per core, at least 64), "
                         f"got {workers}")
    if out.is_dir():
        raise InputError(f"{out} is a directory; give a file name such as {out / 'demos.nc'}")
    check_parent_dir(out)
    with output_lock(out):
        return _generate_locked(out, parts, config, workers, resume, force, ray_address,
                                callback, t0)


def _check_start(out: Path, parts: Path, cfg_json: dict[str, Any], resume: bool,
                 force: bool) -> None:
    """Refuse a start that would lose data or resume the wrong run."""
    manifest = parts / "config.json"
    if os.path.lexists(parts) and not parts.is_dir():
        raise InputError(f"{parts} exists and is not a directory (hgm demos keeps the chunks of "
                         f"an unfinished run of {out} there): move or delete it")
    if resume:
        if not manifest.exists():
            if os.path.lexists(out):
                raise InputError(f"nothing to resume: {out} is complete (use --force to "
                                 f"regenerate it)")
            raise InputError(f"nothing to resume: no unfinished run of {out} ({parts} is missing)")
        if out.exists() and not out.is_file():
            check_writable(out, True)
        try:
            old = read_json(manifest, "the unfinished run's configuration")
        except InputError as exc:
            raise InputError(f"cannot resume: {exc}; use --force to start over") from None
        if old != cfg_json:
            key, was, now = _first_difference(old, cfg_json)
            raise InputError(f"cannot resume {out}: the unfinished run has {key}={was!r}, this "
                             f"run {key}={now!r} (use the same options, or --force to start over)")
        return
    if os.path.lexists(out):
        check_writable(out, force)  # refuses an existing output, or one not a regular file
    if parts.exists() and not force:
        raise InputError(f"an unfinished run of {out} exists ({parts}); pass --resume to "
                         f"continue it or --force to start over")


def _generate_locked(out: Path, parts: Path, config: DemoConfig, workers: int | None,
                     resume: bool, force: bool, ray_address: str | None,
                     callback: Callable[[int, int], None] | None, t0: float) -> DemosSummary:
    """:func:`generate_demos` once the output's lock is held."""
    cfg_json = {"config": config.to_json(), "chunk_size": int(config.chunk_size)}
    _check_start(out, parts, cfg_json, resume, force)
    rid = run_id(cfg_json)
    n_chunks = math.ceil(config.missions / config.chunk_size)
    chunks = [range(c * config.chunk_size, min((c + 1) * config.chunk_size, config.missions))
              for c in range(n_chunks)]
    todo = [c for c in range(n_chunks) if not (resume and _chunk_path(parts, c).exists())]
    names = _expected_variables(config)
    for c in sorted(set(range(n_chunks)) - set(todo)):
        _read_chunk(_chunk_path(parts, c), rid, c, chunks[c], names, load=False)
    indices = [m for c in todo for m in chunks[c]]
    if indices:  # fails fast, e.g. when the obstacles cannot be placed or the site is bad
        check_site(config, make_mission(config, indices[0]))
    if ray_address is not None:
        results = _ray_results(config, indices, ray_address)
    else:
        results = _local_results(config, indices, workers or os.cpu_count() or 1)
    created, written = not resume, 0
    done = sum(len(chunks[c]) for c in range(n_chunks) if c not in set(todo))
    attrs = _attrs(config)
    try:
        if created:
            if parts.exists():
                shutil.rmtree(parts)
            parts.mkdir()
            write_json_atomic(parts / "config.json", cfg_json)
        if callback:
            callback(done, config.missions)
        for c in todo:
            records = []
            for _ in chunks[c]:
                records.append(next(results))
                done += 1
                if callback:
                    callback(done, config.missions)
            write_dataset(stack_records(records), _chunk_path(parts, c),
                          _chunk_attrs(attrs, rid, c, chunks[c]))
            written += 1
    except Exception:
        if created and written == 0:  # nothing worth resuming: leave no unfinished run behind
            shutil.rmtree(parts, ignore_errors=True)
        raise
    finally:
        close = getattr(results, "close", None)
        if close:
            close()
    _merge(parts, rid, chunks, out, attrs, names)
    shutil.rmtree(parts)
    return DemosSummary(out, config.missions, len(indices), n_chunks - len(todo),
                        time.perf_counter() - t0)


def _first_difference(a: Any, b: Any, prefix: str = "") -> tuple[str, Any, Any]:
    """Dotted name and both values of the first key where two JSON configs differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
    return prefix.rstrip(".").removeprefix("config.") or "configuration", a, b


def _read_chunk(path: Path, rid: str, c: int, missions: range, names: Sequence[str],
                load: bool = True) -> xr.Dataset | None:
    """The chunk file at ``path`` (loaded, checksums verified, if ``load``), after
    checking that it opens, belongs to the run ``rid`` as its chunk ``c`` and holds the
    missions ``missions`` with every variable of ``names``; one-line InputError otherwise."""
    fix = "delete it and rerun with --resume to regenerate it"
    try:
        ds = open_loaded(path, "chunk", load=load)
    except InputError:
        raise InputError(f"the finished chunk {path} cannot be read (corrupted or truncated): "
                         f"{fix}") from None
    a = ds.attrs
    label = (str(a.get("run_id")), _int_attr(a, "chunk"), _int_attr(a, "mission_start"),
             _int_attr(a, "mission_stop"))
    ok = ds.sizes.get("mission") == len(missions) and all(v in ds for v in names)
    data = ds if load and ok else None
    if label[0] != rid:
        raise InputError(f"the finished chunk {path} belongs to another run (another seed or "
                         f"configuration): {fix}")
    if label[1:] != (c, missions.start, missions.stop):
        raise InputError(f"the finished chunk {path} holds chunk {label[1]} (missions "
                         f"{label[2]}..{label[3]}), not chunk {c} (missions {missions.start}.."
                         f"{missions.stop}): {fix}")
    if not ok:
        raise InputError(f"the finished chunk {path} does not hold its {len(missions)} missions "
                         f"with every demos variable: {fix}")
    return data


def _int_attr(attrs: Any, key: str) -> int | None:
    v = attrs.get(key)
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


def _merge(parts: Path, rid: str, chunks: Sequence[range], out: Path,
           attrs: dict[str, Any], names: Sequence[str]) -> None:
    """Concatenate the chunk files into ``out`` (atomically)."""
    import xarray as xr

    chunk_ds = []
    for c, missions in enumerate(chunks):
        ds = _read_chunk(_chunk_path(parts, c), rid, c, missions, names)
        assert ds is not None
        chunk_ds.append(ds)
    sizes = {d: max(ds.sizes.get(d, 0) for ds in chunk_ds) for d in PAD_DIMS}
    merged = xr.concat([pad_dataset(ds, sizes) for ds in chunk_ds], dim="mission")
    merged.attrs.clear()  # the chunks' labels; the file gets the run's attributes
    write_dataset(merged, out, attrs)
