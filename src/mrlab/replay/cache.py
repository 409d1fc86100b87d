"""`.rrd` cache: one file per run, keyed by the blueprint version, the exporter options,
the rerun-sdk version and the MCAP's size and mtime, so a re-written run or a new
dashboard layout builds afresh and stale files of that run are removed."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import re
from collections.abc import Iterator
from pathlib import Path

import rerun as rr

from mrlab.errors import NotFound
from mrlab.kinds import check_kind
from mrlab.replay.blueprints import BLUEPRINT_VERSION
from mrlab.replay.export import ExportOptions, export_comparison, export_run_file

_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


def _stamp(path: Path | None) -> tuple:
    """(size, mtime) of a file, or () when there is none: part of the cache key."""
    if path is None or not Path(path).is_file():
        return ()
    st = Path(path).stat()
    return (st.st_size, st.st_mtime_ns)


def cache_key(run_id: str, mcap_path: Path, kind: str, options: ExportOptions = ExportOptions(),
              verdicts_path: Path | None = None) -> str:
    ident = "|".join(map(str, (run_id, kind, BLUEPRINT_VERSION, rr.__version__, options,
                               _stamp(mcap_path), _stamp(verdicts_path))))
    return hashlib.sha256(ident.encode()).hexdigest()[:16]


@contextlib.contextmanager
def locked(lock_path: Path) -> Iterator[None]:
    with open(lock_path, "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def cached_rrd(run_id: str, mcap_path, kind: str, cache_dir, *, options: ExportOptions = ExportOptions(),
               verdicts_path=None) -> Path:
    """The run's `.rrd` with the dashboard of `kind` (and the verdicts of `verdicts_path`,
    the validation sidecar, if given), exported on first request and reused until the
    MCAP, the verdicts, the blueprint version or rerun-sdk changes. One process exports
    at a time per run (file lock); others wait and reuse its file."""
    if not _RUN_ID.match(run_id or ""):
        raise ValueError(f"run_id must be 1-64 letters, digits, '-' or '_', got {run_id!r}")
    check_kind(kind)
    mcap_path = Path(mcap_path)
    if not mcap_path.is_file():
        raise NotFound(f"run {run_id} has no MCAP file at {mcap_path}")
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = cache_key(run_id, mcap_path, kind, options, verdicts_path)
    out = cache_dir / f"{run_id}.{kind}.bp{BLUEPRINT_VERSION}.{key}.rrd"
    if out.is_file():
        return out
    with locked(cache_dir / f".{run_id}.lock"):
        if out.is_file():
            return out
        export_run_file(mcap_path, out, kind=kind, recording_id=f"run-{run_id}", verdicts_path=verdicts_path,
                        blueprint_version=BLUEPRINT_VERSION, options=options)
        for old in cache_dir.glob(f"{run_id}.*.rrd"):
            if old != out and old.name.split(".")[0] == run_id:
                old.unlink(missing_ok=True)
    return out


def cached_comparison(runs: list[tuple[str, Path, Path | None]], kind: str, cache_dir, *,
                      options: ExportOptions = ExportOptions()) -> Path:
    """Several runs (label, MCAP, verdicts sidecar) in one recording with the dashboard of
    `kind`, cached like `cached_rrd` under the key of all of them."""
    check_kind(kind)
    for label, mcap_path, _ in runs:
        if not _RUN_ID.match(label or ""):
            raise ValueError(f"label must be 1-64 letters, digits, '-' or '_', got {label!r}")
        if not Path(mcap_path).is_file():
            raise NotFound(f"run {label} has no MCAP file at {mcap_path}")
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha256("|".join(cache_key(lab, Path(m), kind, options, v) for lab, m, v in runs).encode()).hexdigest()[:16]
    name = "-vs-".join(lab for lab, _, _ in runs)
    out = cache_dir / f"cmp.{name}.{kind}.bp{BLUEPRINT_VERSION}.{key}.rrd"
    if out.is_file():
        return out
    with locked(cache_dir / f".cmp.{name}.lock"):
        if not out.is_file():
            export_comparison([(lab, Path(m), v) for lab, m, v in runs], out, kind, options=options)
    return out
