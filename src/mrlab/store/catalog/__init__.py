"""The run catalog: SQLAlchemy models, engine set-up with migrations, and queries."""

from mrlab.store.catalog import report_tables  # noqa: F401  (registers the reports table)
from mrlab.store.catalog.db import Catalog

__all__ = ["Catalog"]
