"""The catalog's half of the catalog identity (`store.identity`): the one
`catalog_identity` row, read and written once."""

from __future__ import annotations

from sqlalchemy.orm import Session

from mrlab.store.catalog.tables import CatalogIdentity

ROW_KEY = 1  # the table holds one row


def stamped_id(s: Session) -> str | None:
    """The id stamped in the catalog, if any."""
    row = s.get(CatalogIdentity, ROW_KEY)
    return row.catalog_id if row is not None else None


def stamp(s: Session, catalog_id: str) -> None:
    """Stamp `catalog_id` unless an id is there (a concurrent first start may still raise
    the driver's IntegrityError at commit: the caller reads the id back)."""
    if s.get(CatalogIdentity, ROW_KEY) is None:
        s.add(CatalogIdentity(key=ROW_KEY, catalog_id=catalog_id))
