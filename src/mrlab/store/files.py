"""The run file store on a local folder: atomic writes (temp file, fsync, rename).

Layout under the data folder: `runs/<run_id>.mcap`, `uploads/<sha256><suffix>`,
`tmp/` for partial files (cleaned at start-up, never read as runs).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import uuid
from pathlib import Path
from typing import BinaryIO, Iterator


def fsync_dir(path: Path) -> None:
    """Make a rename inside `path` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_publish(tmp: Path, final: Path) -> Path:
    """fsync `tmp`, rename it to `final`, fsync the folder: all or nothing."""
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    final.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, final)
    fsync_dir(final.parent)
    return final


class LocalStore:
    """Run files in a local data folder; the default store.

    Files are named by keys relative to the data folder (`runs/<id>.mcap`). `publish`
    places a finished temp file under its key atomically; `local(key)` is the path to
    read it from. Other stores (`store.s3.S3Store`) keep the same local layout as
    staging and read cache, and publish to where the data really lives.
    """

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self.runs_dir = self.data_dir / "runs"
        self.uploads_dir = self.data_dir / "uploads"
        self.tmp_dir = self.data_dir / "tmp"
        for d in (self.runs_dir, self.uploads_dir, self.tmp_dir):
            d.mkdir(parents=True, exist_ok=True)

    def describe(self) -> str:
        return f"file://{self.data_dir.resolve()}"

    def key_of(self, path: Path) -> str:
        """The key of a path inside the data folder."""
        return Path(path).resolve().relative_to(self.data_dir.resolve()).as_posix()

    def temp_path(self, suffix: str = "") -> Path:
        return self.tmp_dir / f"{uuid.uuid4().hex}{suffix}"

    def publish(self, tmp: Path, final: Path) -> Path:
        """Make `tmp` the file at `final` (inside the data folder), all or nothing."""
        return atomic_publish(tmp, final)

    def local(self, key: str | Path) -> Path:
        """A local path holding the file of `key` (a key or a path in the data folder)."""
        return self.data_dir / key

    def exists(self, key: str | Path) -> bool:
        return (self.data_dir / key).exists()

    def remove(self, key: str | Path) -> None:
        (self.data_dir / key).unlink(missing_ok=True)

    @contextlib.contextmanager
    def writing(self, final: Path) -> Iterator[BinaryIO]:
        """Write to a temp file; publish atomically to `final` on success, delete on error."""
        tmp = self.temp_path(Path(final).suffix + ".part")
        try:
            with open(tmp, "wb") as fh:
                yield fh
            self.publish(tmp, Path(final))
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


def open_store(data_dir: Path, store_url: str | None) -> LocalStore:
    """The store for `MRLAB_STORE_URL`: none or file:// -> local folder; s3://bucket/prefix -> S3."""
    if not store_url or store_url.startswith("file://"):
        return LocalStore(Path(store_url[len("file://"):]) if store_url else data_dir)
    if store_url.startswith("s3://"):
        from mrlab.store.s3 import S3Store

        return S3Store(data_dir, store_url)
    raise ValueError(f"MRLAB_STORE_URL must be file://... or s3://bucket/prefix, got {store_url!r}")


def sha256_file(path: Path, block: int = 1 << 20) -> str:
    """Hex SHA-256 of a file, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            h.update(chunk)
    return h.hexdigest()
