"""The uploads repository: one row per accepted upload's checksum (`uploads.sha256` is
unique, so every lookup by checksum is indexed), added once, read by the ingest (a
resumed or repeated upload), the upload clean-up and fsck."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from mrlab.store.catalog.tables import Upload


def upload_by_id(s: Session, upload_id: str) -> Upload | None:
    """The upload row `upload_id`, or None (a primary-key lookup)."""
    return s.get(Upload, upload_id)


def forget_upload(s: Session, upload: Upload) -> None:
    """Delete the upload row (its file is the caller's to remove)."""
    s.delete(upload)


def upload_by_sha(s: Session, sha256: str) -> Upload | None:
    """The upload row of these bytes, if catalogued."""
    return s.scalar(select(Upload).where(Upload.sha256 == sha256))


def add_upload(s: Session, *, sha256: str, filename: str, content_type: str | None, size_bytes: int, path: str,
               created_at: datetime | None = None) -> Upload:
    """The upload row of `sha256`, added (and flushed, so its id can be named) if new; an
    existing row is returned as it is (the first acceptance's name and time stay)."""
    row = upload_by_sha(s, sha256)
    if row is None:
        row = Upload(id=f"up_{sha256[:20]}", sha256=sha256, filename=filename, content_type=content_type,
                     size_bytes=size_bytes, path=path, **({"created_at": created_at} if created_at else {}))
        s.add(row)
        s.flush()
    return row


def upload_files(s: Session) -> list[tuple[str, str, int, str]]:
    """(id, store key, size in bytes, sha256) of every upload row (fsck's listing)."""
    return [(u.id, u.path, u.size_bytes, u.sha256) for u in s.scalars(select(Upload))]


def upload_named(s: Session, path: str) -> bool:
    """Whether an upload row names the file `path` (a store key)."""
    return s.scalar(select(Upload.id).where(Upload.path == path)) is not None
