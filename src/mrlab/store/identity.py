"""The catalog and the data folder belong together: one id stamped in both (the
`catalog_identity` row and `data/catalog-id`). A start on a catalog that is not the data
folder's (another `MRLAB_DATABASE_URL`, a restored backup of the other half) refuses with
a clear message instead of treating every file as an orphan."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

from sqlalchemy.exc import IntegrityError

from mrlab.errors import CatalogMismatch
from mrlab.store.catalog.lite import ID_FILE, folder_id
from mrlab.store.catalog.stamp import stamp, stamped_id
from mrlab.store.files import FILE_MODE, fsync_dir


def catalog_id(catalog) -> str | None:
    with catalog.session() as s:
        return stamped_id(s)


def _holds_data(data_dir: Path) -> bool:
    """Whether the folder already holds run or upload files (not a fresh folder)."""
    for sub in ("runs", "uploads"):
        d = Path(data_dir) / sub
        if d.is_dir() and any(p.is_file() for p in d.iterdir()):
            return True
    return False


def _write_folder_id(data_dir: Path, cid: str) -> str:
    """Create data/catalog-id if absent (durably); the id it holds afterwards."""
    path = Path(data_dir) / ID_FILE
    tmp = path.with_name(f".{ID_FILE}.{uuid.uuid4().hex}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
    with os.fdopen(fd, "w") as fh:
        fh.write(cid + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    try:
        os.link(tmp, path)  # create-if-absent: a concurrent first start keeps one id
    except FileExistsError:
        pass
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(Path(data_dir))
    got = folder_id(data_dir)
    if got is None:
        raise CatalogMismatch(f"data folder {data_dir}: {ID_FILE} was written but does not read back")
    return got


def _write_catalog_id(catalog, cid: str) -> str:
    try:
        with catalog.session() as s:
            stamp(s, cid)
    except IntegrityError:
        pass  # a concurrent first start wrote it
    got = catalog_id(catalog)
    if got is None:
        raise CatalogMismatch(f"catalog {catalog.describe()}: its id was written but does not read back")
    return got


def ensure_identity(catalog, data_dir: Path) -> str:
    """Check (or, on a first start, write) the id in both halves; CatalogMismatch if they
    disagree. A folder without an id and without files adopts the catalog's (a new cache
    folder of an S3 store); a catalog without an id never adopts a stamped folder."""
    data_dir = Path(data_dir)
    in_db, in_dir = catalog_id(catalog), folder_id(data_dir)
    where = f"catalog {catalog.describe()} and data folder {data_dir}"
    if in_db is None and in_dir is None:
        cid = _write_catalog_id(catalog, f"cat_{uuid.uuid4().hex}")
        got = _write_folder_id(data_dir, cid)
        if got != cid:
            raise CatalogMismatch(f"{where}: a concurrent first start stamped {got}, the catalog {cid}")
        return cid
    if in_db is not None and in_dir is None:
        if _holds_data(data_dir):
            raise CatalogMismatch(
                f"{where}: the catalog is {in_db} but the data folder has run files and no {ID_FILE}; "
                f"if this folder really belongs to this catalog, write {in_db} to {data_dir / ID_FILE} "
                "and run `mrlab fsck`")
        return _write_folder_id(data_dir, in_db)
    if in_db is None:
        raise CatalogMismatch(
            f"{where}: the data folder belongs to catalog {in_dir}, but this catalog has no id (a new or "
            "another database?); point MRLAB_DATABASE_URL at the folder's catalog, or MRLAB_DATA_DIR at "
            "another folder. Nothing was changed.")
    if in_db != in_dir:
        raise CatalogMismatch(
            f"{where}: the catalog is {in_db} but the data folder belongs to {in_dir}; point "
            "MRLAB_DATABASE_URL and MRLAB_DATA_DIR at halves of the same installation. Nothing was changed.")
    return in_db
