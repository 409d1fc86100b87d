"""A new SQLite catalog built from the stored schema snapshot is the catalog the alembic
migrations build (statements, columns, indexes, foreign keys, rows), and the snapshot is
used only while it names the current heads on an empty file."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

from sqlalchemy import text

from mrlab.store.catalog import Catalog, snapshot
from mrlab.store.catalog.db import make_engine, migrate
from mrlab.store.catalog.heads import head_revisions


def _shape(path) -> dict:
    """Everything of a catalog's schema SQLite reports, and its rows."""
    conn = sqlite3.connect(path)
    try:
        master = sorted(conn.execute("SELECT type, name, tbl_name, sql FROM sqlite_master"))
        tables = [r[1] for r in master if r[0] == "table"]
        pragmas = {}
        for t in tables:
            pragmas[t] = {
                "columns": list(conn.execute(f'PRAGMA table_xinfo("{t}")')),
                "indexes": sorted(conn.execute(f'PRAGMA index_list("{t}")')),
                "fks": list(conn.execute(f'PRAGMA foreign_key_list("{t}")')),
            }
        for name in [r[1] for r in master if r[0] == "index"]:
            pragmas[name] = list(conn.execute(f'PRAGMA index_xinfo("{name}")'))
        return {"master": master, "pragmas": pragmas, **snapshot.schema_of(conn)}
    finally:
        conn.close()


def _migrated(path) -> None:
    engine = make_engine(f"sqlite:///{path}")
    migrate(engine, snapshot=False)
    engine.dispose()


def test_snapshot_names_the_current_heads():
    snap = snapshot.load()
    assert snap is not None
    assert set(snap["heads"]) == head_revisions(), (
        "a migration was added: regenerate the snapshot with `.venv/bin/python -m mrlab.store.catalog.snapshot`")


def test_a_catalog_from_the_snapshot_equals_the_migrated_one(tmp_path):
    _migrated(tmp_path / "alembic.sqlite")
    Catalog(f"sqlite:///{tmp_path}/snap.sqlite").dispose()
    want, got = _shape(tmp_path / "alembic.sqlite"), _shape(tmp_path / "snap.sqlite")
    assert got["rows"]["alembic_version"] == [[h] for h in sorted(head_revisions())]
    assert got == want
    assert len(got["master"]) > 20  # the whole schema, not an empty pair


def test_a_new_catalog_is_built_without_alembic(tmp_path):
    code = ("import sys\nfrom mrlab.store.catalog import Catalog\n"
            f"Catalog('sqlite:///{tmp_path}/c.sqlite').dispose()\n"
            "print(','.join(m for m in sys.modules if m.split('.')[0] == 'alembic'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
    assert (tmp_path / "c.sqlite").is_file()


def test_a_stale_snapshot_is_not_used(tmp_path, monkeypatch):
    snap = snapshot.load()
    stale = {**snap, "heads": ["0001_initial_catalog"],
             "statements": ["CREATE TABLE wrong (x INTEGER)"], "rows": {}}
    monkeypatch.setattr(snapshot, "load", lambda: stale)
    assert not snapshot.create_from_snapshot(str(tmp_path / "x.sqlite"))
    Catalog(f"sqlite:///{tmp_path}/c.sqlite").dispose()  # alembic migrates
    _migrated(tmp_path / "alembic.sqlite")
    assert _shape(tmp_path / "c.sqlite") == _shape(tmp_path / "alembic.sqlite")


def test_a_catalog_with_a_schema_is_migrated_not_replaced(tmp_path):
    url = f"sqlite:///{tmp_path}/old.sqlite"
    engine = make_engine(url)
    migrate(engine, "0005_run_audit")
    engine.dispose()
    path = str(tmp_path / "old.sqlite")
    assert not snapshot.create_from_snapshot(path)  # not empty: left alone
    Catalog(url).dispose()  # upgraded by alembic
    _migrated(tmp_path / "fresh.sqlite")
    old, fresh = _shape(path), _shape(tmp_path / "fresh.sqlite")
    assert old["rows"] == fresh["rows"]
    assert {r[1] for r in old["master"]} == {r[1] for r in fresh["master"]}


def test_a_failed_snapshot_leaves_the_file_empty(tmp_path, monkeypatch):
    snap = snapshot.load()
    broken = {**snap, "statements": [*snap["statements"][:3], "CREATE TABLE ("]}
    monkeypatch.setattr(snapshot, "load", lambda: broken)
    path = tmp_path / "c.sqlite"
    try:
        snapshot.create_from_snapshot(str(path))
    except sqlite3.Error:
        pass
    else:
        raise AssertionError("a broken statement must raise")
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0
    conn.close()
    monkeypatch.undo()
    cat = Catalog(f"sqlite:///{path}")
    with cat.engine.connect() as conn2:
        assert conn2.execute(text("SELECT count(*) FROM runs")).scalar() == 0
    cat.dispose()
