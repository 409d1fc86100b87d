"""The run catalog: SQLAlchemy models, engine set-up with migrations, and queries."""

from mrlab.store.catalog.db import Catalog

__all__ = ["Catalog"]
