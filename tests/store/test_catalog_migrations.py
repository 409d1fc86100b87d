"""The alembic migrations build exactly the schema the models declare."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from mrlab.store.catalog import Catalog
from mrlab.store.catalog.models import Base


def test_migrations_match_models(tmp_path):
    cat = Catalog(f"sqlite:///{tmp_path}/c.sqlite")
    with cat.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    cat.dispose()
    assert diff == [], f"models changed without a migration: {diff}"


def test_sqlite_catalog_runs_in_wal_mode(tmp_path):
    cat = Catalog(f"sqlite:///{tmp_path}/c.sqlite")
    with cat.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    cat.dispose()
