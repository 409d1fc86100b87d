"""The alembic migrations build exactly the schema the models declare."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from mrlab.store.catalog import Catalog
from mrlab.store.catalog.tables import Base


def test_migrations_match_models(tmp_path):
    from mrlab.store.catalog.db import make_engine, migrate

    engine = make_engine(f"sqlite:///{tmp_path}/c.sqlite")
    migrate(engine, snapshot=False)  # the migrations themselves (a new Catalog takes the snapshot of them)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diff == [], f"models changed without a migration: {diff}"


def test_sqlite_catalog_runs_in_wal_mode(tmp_path):
    cat = Catalog(f"sqlite:///{tmp_path}/c.sqlite")
    with cat.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    cat.dispose()


def test_session_runs_get_their_session_id_column_on_upgrade(tmp_path):
    """0006: a session run catalogued before the column is found by it after the upgrade
    (filled from its metadata); other runs keep none."""
    import json

    from sqlalchemy import text

    from mrlab.store.catalog.db import make_engine, migrate
    from mrlab.store.catalog.runs import run_of_session

    url = f"sqlite:///{tmp_path}/old.sqlite"
    engine = make_engine(url)
    migrate(engine, "0005_run_audit")
    with engine.begin() as conn:
        for rid, source, meta in [("run_s", "session", {"session_id": "ses_1", "rig": "sim"}),
                                  ("run_u", "upload", {"session_id": "ses_2", "rig": "a"})]:
            conn.execute(text("INSERT INTO runs (id, source, rig, kind_detected, simulated, recovered, message_count, "
                              "mcap_path, mcap_bytes, metadata_json, created_at) VALUES (:id, :source, 'r', 0, 0, 0, "
                              "0, 'x.mcap', 0, :meta, '2026-01-01 00:00:00')"),
                         {"id": rid, "source": source, "meta": json.dumps(meta)})
    migrate(engine)
    engine.dispose()
    cat = Catalog(url)
    with cat.session() as s:
        assert run_of_session(s, "ses_1") == "run_s"
        assert run_of_session(s, "ses_2") is None  # only session runs are sessions' runs
        assert run_of_session(s, "ses_missing") is None
    cat.dispose()
