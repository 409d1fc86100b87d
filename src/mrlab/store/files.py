"""The run file store on a local folder: durable, create-if-absent publishing.

Layout under the data folder (0700, files 0600): `runs/<run_id>.mcap`,
`uploads/<sha256><suffix>`, `tmp/` for partial files (cleaned at start-up, never read
as runs), `quarantine/<stamp>/<key>` for files start-up found but no catalog row names
(kept, never deleted; `mrlab fsck` reports them), `locks/` for per-run ingest locks.

A publish fsyncs the file, hard-links it to its final name (never replacing a file
already there: identical bytes converge on the first writer's file, different bytes
raise PublishConflict) and fsyncs the folder, so a catalog row committed after it
names a file that survives power loss.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import sys
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO

if sys.platform != "win32":  # flock: POSIX only
    import fcntl

from mrlab.errors import StoreUnavailable
from mrlab.store.cache import CACHE_MAX_BYTES, trim

DIR_MODE = 0o700
FILE_MODE = 0o600


class PublishConflict(FileExistsError):
    """A different file already holds the final name; it is kept, the new one is not."""


def fsync_dir(path: Path) -> None:
    """Make a rename, link or unlink inside `path` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_file(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def private_dir(path: Path) -> Path:
    """Create `path` (and parents) readable by the service's user only."""
    path.mkdir(parents=True, exist_ok=True, mode=DIR_MODE)
    with contextlib.suppress(OSError):
        os.chmod(path, DIR_MODE)
    return path


def same_bytes(a: Path, b: Path) -> bool:
    """Whether two files hold the same bytes (size first, then SHA-256)."""
    return a.stat().st_size == b.stat().st_size and sha256_file(a) == sha256_file(b)


def atomic_publish(tmp: Path, final: Path, *, replace: bool = False) -> Path:
    """Make `tmp` the file at `final`, all or nothing, durable before it returns.

    Create-if-absent unless `replace`: if `final` exists with the same bytes the existing
    file is kept (and `tmp` removed); with other bytes PublishConflict is raised (`tmp`
    is left to the caller). `replace=True` is for derived files (verdict sidecars)."""
    tmp, final = Path(tmp), Path(final)
    os.chmod(tmp, FILE_MODE)
    fsync_file(tmp)
    private_dir(final.parent)
    if replace:
        os.replace(tmp, final)
    else:
        try:
            os.link(tmp, final)
        except FileExistsError:
            if not same_bytes(tmp, final):
                raise PublishConflict(f"{final.name} already exists with other bytes") from None
        except OSError as exc:  # a file system without hard links
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
                raise
            fd = os.open(final, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)  # FileExistsError if taken
            with os.fdopen(fd, "wb") as out, open(tmp, "rb") as src:
                shutil.copyfileobj(src, out, 1 << 20)
                out.flush()
                os.fsync(out.fileno())
        tmp.unlink(missing_ok=True)
        fsync_dir(tmp.parent)
    fsync_dir(final.parent)
    return final


class LocalStore:
    """Run files in a local data folder; the default store.

    Files are named by keys relative to the data folder (`runs/<id>.mcap`). `publish`
    places a finished temp file under its key atomically; `local(key)` is the path to
    read it from. Other stores (`store.s3.S3Store`) keep the same local layout as
    staging and read cache, and publish to where the data really lives.
    """

    def __init__(self, data_dir: Path, *, cache_max_bytes: int = CACHE_MAX_BYTES) -> None:
        self.data_dir = Path(data_dir)
        self.cache_max_bytes = cache_max_bytes  # bound of the derived files under cache/ (exports)
        self.runs_dir = self.data_dir / "runs"
        self.uploads_dir = self.data_dir / "uploads"
        self.tmp_dir = self.data_dir / "tmp"
        self.quarantine_dir = self.data_dir / "quarantine"
        self.locks_dir = self.data_dir / "locks"
        for d in (self.data_dir, self.runs_dir, self.uploads_dir, self.tmp_dir, self.locks_dir):
            private_dir(d)

    def describe(self) -> str:
        return f"file://{self.data_dir.resolve()}"

    def key_of(self, path: Path) -> str:
        """The key of a path inside the data folder."""
        return Path(path).resolve().relative_to(self.data_dir.resolve()).as_posix()

    def temp_path(self, suffix: str = "") -> Path:
        return self.tmp_dir / f"{uuid.uuid4().hex}{suffix}"

    def publish(self, tmp: Path, final: Path, *, replace: bool = False) -> Path:
        """Make `tmp` the file at `final` (inside the data folder), all or nothing,
        create-if-absent unless `replace` (see `atomic_publish`)."""
        return atomic_publish(tmp, final, replace=replace)

    def local(self, key: str | Path) -> Path:
        """A local path holding the file of `key` (a key or a path in the data folder)."""
        return self.data_dir / key

    def reader(self, key: str | Path):
        """What an indexed reader opens for `key`: a local path (S3: a ranged reader of
        the object unless a copy is cached)."""
        return self.local(key)

    def check(self) -> None:
        """Raise StoreUnavailable unless the store answers (for /health)."""
        if not self.runs_dir.is_dir():

            raise StoreUnavailable(f"the data folder {self.data_dir} has no runs/ folder")

    def trim_cache(self, keep: Path | None = None) -> list[Path]:
        """Evict least recently used exports under cache/ until they fit `cache_max_bytes`
        (the run and upload files of a local store are the data, never evicted)."""
        return trim([self.data_dir / "cache"], self.cache_max_bytes, keep=keep)

    def evict(self, key: str | Path) -> None:
        """Drop a cached copy of `key` (a local store keeps its files: they are the data)."""

    def exists(self, key: str | Path) -> bool:
        return (self.data_dir / key).exists()

    def remove(self, key: str | Path) -> None:
        (self.data_dir / key).unlink(missing_ok=True)

    @contextlib.contextmanager
    def writing(self, final: Path, *, replace: bool = False) -> Iterator[BinaryIO]:
        """Write to a temp file; publish atomically to `final` on success, delete on error."""
        tmp = self.temp_path(Path(final).suffix + ".part")
        try:
            with open(tmp, "wb") as fh:
                yield fh
            self.publish(tmp, Path(final), replace=replace)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def run_path(self, run_id: str) -> Path:
        return self.runs_dir / f"{run_id}.mcap"

    def upload_path(self, sha256: str, suffix: str) -> Path:
        return self.uploads_dir / f"{sha256}{suffix}"

    def clean_tmp(self) -> list[str]:
        """Delete partial files left by an interrupted process; return their names."""
        removed = []
        for p in self.tmp_dir.iterdir():
            if p.is_file():
                p.unlink()
                removed.append(p.name)
            elif p.is_dir():
                shutil.rmtree(p)
                removed.append(p.name)
        return removed


    def quarantine(self, key: str, stamp: str) -> str:
        """Move the file of `key` to quarantine/<stamp>/<key> (durably); its new key."""
        src = self.data_dir / key
        dst = self.quarantine_dir / stamp / key
        private_dir(dst.parent)
        os.replace(src, dst)
        fsync_dir(dst.parent)
        fsync_dir(src.parent)
        return self.key_of(dst)

    def quarantined(self) -> list[str]:
        """Keys of every quarantined file, oldest stamp first."""
        if not self.quarantine_dir.is_dir():
            return []
        return sorted(self.key_of(p) for p in self.quarantine_dir.rglob("*") if p.is_file())

    @contextlib.contextmanager
    def locked(self, name: str) -> Iterator[None]:
        """An exclusive lock on `name` across threads and processes sharing this folder
        (flock on locks/<name>.lock): one writer per run id at a time."""
        path = self.locks_dir / f"{name}.lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT, FILE_MODE)
        try:
            if sys.platform != "win32":
                fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock


def quarantine_stamp() -> str:
    """A folder name for one start-up's quarantine: UTC time, sortable."""
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")


def open_store(data_dir: Path, store_url: str | None, *, cache_max_bytes: int = CACHE_MAX_BYTES) -> LocalStore:
    """The store for `MRLAB_STORE_URL`: none or file:// -> local folder; s3://bucket/prefix -> S3."""
    if not store_url or store_url.startswith("file://"):
        return LocalStore(Path(store_url[len("file://"):]) if store_url else data_dir, cache_max_bytes=cache_max_bytes)
    if store_url.startswith("s3://"):
        from mrlab.store.s3 import S3Store  # deferred: import cycle store.files -> store.s3 -> store.files

        return S3Store(data_dir, store_url, cache_max_bytes=cache_max_bytes)
    raise ValueError(f"MRLAB_STORE_URL must be file://... or s3://bucket/prefix, got {store_url!r}")


def sha256_file(path: Path, block: int = 1 << 20) -> str:
    """Hex SHA-256 of a file, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            h.update(chunk)
    return h.hexdigest()
