"""A new SQLite catalog created from a stored snapshot of the migrated schema instead of
replaying every alembic migration (~0.4 s of CPU and the alembic import on a first
`mrlab ingest`). The snapshot is what the migrations build (sqlite_master statements and
the alembic_version row, taken from a catalog alembic migrated), stamped with the heads
it was taken at: it is used only on an empty SQLite file while those are still the heads,
else alembic migrates as before. tests/store/test_schema_snapshot.py checks it equals a
migrated catalog. Regenerate after adding a migration:

    .venv/bin/python -m mrlab.store.catalog.snapshot
"""

from __future__ import annotations

import json
import sqlite3
import tempfile
from pathlib import Path
from typing import Any

from mrlab.store.catalog.db import make_engine, migrate, sqlite_pragmas
from mrlab.store.catalog.heads import MIGRATIONS, head_revisions

SNAPSHOT = MIGRATIONS / "schema_snapshot.json"


def schema_of(conn: sqlite3.Connection) -> dict[str, Any]:
    """A catalog's schema statements (creation order) and every table's rows."""
    stmts = [r[0] for r in conn.execute("SELECT sql FROM sqlite_master WHERE sql IS NOT NULL ORDER BY rowid")]
    tables = [r[0] for r in conn.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name")]
    rows = {}
    for t in tables:
        got = [list(r) for r in conn.execute(f'SELECT * FROM "{t}" ORDER BY 1')]
        if got:
            rows[t] = got
    return {"statements": stmts, "rows": rows}


def load() -> dict[str, Any] | None:
    """The stored snapshot, or None if there is none."""
    try:
        return json.loads(SNAPSHOT.read_text())
    except FileNotFoundError:
        return None


def create_from_snapshot(path: str) -> bool:
    """Build the schema of an empty SQLite catalog file at `path` from the snapshot, in one
    IMMEDIATE transaction (a concurrent starter waits, then finds it non-empty); False
    (nothing done) if the file already has a schema or the snapshot was not taken at the
    current migration heads (alembic migrates then)."""
    snap = load()
    if snap is None or set(snap["heads"]) != head_revisions():
        return False
    conn = sqlite3.connect(path, timeout=30, isolation_level=None)
    try:
        sqlite_pragmas(conn)
        conn.execute("BEGIN IMMEDIATE")
        try:
            if conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]:
                conn.execute("ROLLBACK")
                return False
            for stmt in snap["statements"]:
                conn.execute(stmt)
            for table, rows in snap["rows"].items():
                for row in rows:
                    conn.execute(f'INSERT INTO "{table}" VALUES ({", ".join("?" * len(row))})', row)
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise
    finally:
        conn.close()
    return True


def take(path: Path) -> dict[str, Any]:
    """Migrate a new SQLite file at `path` with alembic and return its snapshot."""

    engine = make_engine(f"sqlite:///{path}")
    migrate(engine, snapshot=False)
    engine.dispose()
    conn = sqlite3.connect(path)
    try:
        return {"heads": sorted(head_revisions()), **schema_of(conn)}
    finally:
        conn.close()


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        snap = take(Path(d) / "c.sqlite")
    SNAPSHOT.write_text(json.dumps(snap, indent=1) + "\n")
    print(f"wrote {SNAPSHOT} at heads {', '.join(snap['heads'])}")


if __name__ == "__main__":
    main()
