"""Which files of the data folder the catalog names: shared by the start-up sweep
(`Services.startup` quarantines the rest) and `mrlab fsck` (reports and repairs)."""

from __future__ import annotations

import os
import sys
from datetime import UTC, datetime
from pathlib import Path

from mrlab.ingest.pipeline import run_id_for
from mrlab.store.catalog.runs import catalogued_paths, has_run
from mrlab.store.files import LocalStore
from mrlab.store.runfile import verdicts_sidecar

if sys.platform != "win32":  # flock: POSIX only
    import fcntl


def named_keys(catalog) -> set[str]:
    """Keys the catalog names: run files, their verdict sidecars, upload files."""
    with catalog.session() as s:
        runs, uploads = catalogued_paths(s)
    return runs | uploads | {verdicts_sidecar(p) for p in runs}


def stored_keys(store: LocalStore) -> list[str]:
    """Keys of the files directly in runs/ and uploads/ (sessions' folders excluded)."""
    found = []
    for d in (store.runs_dir, store.uploads_dir):
        if d.is_dir():
            found += [store.key_of(p) for p in d.iterdir() if p.is_file()]
    return sorted(found)


def unnamed_files(catalog, store: LocalStore) -> list[str]:
    """Files in runs/ and uploads/ that no catalog row names."""
    known = named_keys(catalog)
    return [k for k in stored_keys(store) if k not in known]


def lock_name(key: str) -> str | None:
    """The run-id lock guarding a run or upload file of an ingest (None for others)."""
    name = Path(key).name
    if key.startswith("runs/"):
        return name.split(".", 1)[0]
    if key.startswith("uploads/"):
        sha = name.split(".", 1)[0]
        return run_id_for(sha) if len(sha) == 64 else None
    return None


def in_use(store: LocalStore, key: str) -> bool:
    """Whether a live ingest (any process) holds the lock of this file's run id."""
    name = lock_name(key)
    if name is None or sys.platform == "win32":
        return False
    path = store.locks_dir / f"{name}.lock"
    if not path.exists():
        return False
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def bucket_orphans(catalog, store, *, min_age_s: float = 600.0) -> list[str]:
    """Run objects of an S3 store's bucket that no catalog row names, older than
    `min_age_s` and not being written (no host holds their run's catalog lock): left by a
    writer that died between its publish and its catalog commit."""

    if not hasattr(store, "bucket_keys"):
        return []
    known = named_keys(catalog)
    found = []
    for key in store.bucket_keys("runs"):
        if key in known or not key.endswith(".mcap") or "/" in key[len("runs/"):]:
            continue
        head = store.client.head_object(Bucket=store.bucket, Key=store._key(key))
        if (datetime.now(UTC) - head["LastModified"]).total_seconds() < min_age_s:
            continue
        rid = Path(key).name.split(".", 1)[0]
        with catalog.try_locked(rid) as got:
            if not got:
                continue  # another host is ingesting it now
            with catalog.session() as s:
                if has_run(s, rid):
                    continue
            found.append(key)
    return found
