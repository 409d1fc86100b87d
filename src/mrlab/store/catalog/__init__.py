"""The run catalog: SQLAlchemy models, engine set-up with migrations, and queries; a light
read-only path (`lite`, stdlib sqlite3) for the CLI's quick reads. `Catalog` is exported
lazily (mrlab.lazy), so importing `store.catalog.lite` does not load SQLAlchemy."""

from typing import TYPE_CHECKING

from mrlab.lazy import exports

__getattr__, __dir__ = exports(__name__, {"Catalog": "db"})
__all__ = ["Catalog"]

if TYPE_CHECKING:
    from mrlab.store.catalog.db import Catalog
