"""Catalog engine: SQLite (WAL) in the data folder by default, any SQLAlchemy URL
(PostgreSQL) by `MRLAB_DATABASE_URL`. The schema is owned by alembic migrations.

Durability: SQLite runs WAL with `synchronous=FULL`, so every commit is fsynced to the
WAL before it returns (with NORMAL a commit acknowledged by a 201 could roll back at
power loss). PostgreSQL's default `synchronous_commit=on` gives the same guarantee."""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Iterator
from pathlib import Path

from sqlalchemy import create_engine, event, inspect, text
from sqlalchemy.engine import URL, Engine, make_url
from sqlalchemy.orm import Session, sessionmaker

from mrlab.extras import require
from mrlab.store.catalog.heads import MIGRATIONS, head_revisions

# pg_advisory_xact_lock key of schema migrations ("mrlabmig" as 8 bytes): one host migrates
# at a time, the others wait, then find the schema at head
MIGRATION_LOCK_KEY = int.from_bytes(b"mrlabmig", "big") & 0x7FFF_FFFF_FFFF_FFFF


def sqlite_pragmas(dbapi_conn, _record=None) -> None:
    """The catalog's SQLite settings, on every connection (the engine's and the snapshot's)."""
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=FULL")  # a commit is on disk when it returns
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA busy_timeout=10000")
    cur.close()


def make_engine(url: str) -> Engine:
    """An engine for `url`; SQLite gets WAL, foreign keys and a busy timeout."""
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})
        event.listen(engine, "connect", sqlite_pragmas)
        return engine
    if url.startswith("postgresql+psycopg:"):
        require("postgres", "psycopg")
    return create_engine(url, pool_pre_ping=True)


def at_head(engine: Engine) -> bool:
    """Whether the catalog's alembic_version already names exactly the heads."""
    heads = head_revisions()
    if not heads:
        return False
    with engine.connect() as conn:
        if not inspect(conn).has_table("alembic_version"):
            return False
        return {r[0] for r in conn.execute(text("SELECT version_num FROM alembic_version"))} == heads


def migrate(engine: Engine, revision: str = "head", *, snapshot: bool = True) -> None:
    """Bring the catalog schema up to `revision` with alembic, in one transaction (a no-op
    check without alembic when the catalog is already at the head; an empty SQLite file
    gets the stored schema snapshot of the heads if `snapshot`, `store.catalog.snapshot`,
    without alembic). On PostgreSQL under a
    transaction-scoped advisory lock, so N hosts starting at once on an empty database
    migrate one after the other (the later ones find it done). (A SQLite catalog is one
    host's file: its service starts once.)"""
    if revision == "head" and at_head(engine):
        return
    if revision == "head" and snapshot and _empty_sqlite_file(engine):
        from mrlab.store.catalog.snapshot import (
            create_from_snapshot,  # deferred: start-up time (issue 19), alembic and the snapshot only for a catalog not at head
        )

        if create_from_snapshot(str(engine.url.database)):
            return
    from alembic import (
        command,  # deferred: start-up time (issue 19), alembic and the snapshot only for a catalog not at head
    )
    from alembic.config import (
        Config,  # deferred: start-up time (issue 19), alembic and the snapshot only for a catalog not at head
    )

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    with engine.begin() as conn:
        if conn.dialect.name == "postgresql":
            conn.exec_driver_sql(f"SELECT pg_advisory_xact_lock({MIGRATION_LOCK_KEY})")
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)


def _empty_sqlite_file(engine: Engine) -> bool:
    """Whether `engine` is a plain SQLite file (no URL query) holding no schema yet."""
    url = engine.url
    if engine.dialect.name != "sqlite" or url.query or not url.database or url.database == ":memory:":
        return False
    with engine.connect() as conn:
        return not conn.exec_driver_sql("SELECT count(*) FROM sqlite_master").scalar()


def url_without_password(url: str) -> str:
    """`url` with no password in it (what may travel to a worker or appear in a message)."""

    if url.startswith("sqlite"):
        return url
    u = make_url(url)
    if u.password is None:
        return url
    return URL.create(u.drivername, username=u.username, host=u.host, port=u.port, database=u.database,
                      query=u.query).render_as_string(hide_password=False)


class Catalog:
    """The catalog database: an engine, migrated on open, and a session factory."""

    def __init__(self, url: str, *, run_migrations: bool = True) -> None:
        self.url = url
        self.engine = make_engine(url)
        if run_migrations:
            migrate(self.engine)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def describe(self) -> str:
        """The catalog's URL without its password (safe for logs and messages)."""
        return make_url(self.url).render_as_string(hide_password=True)

    def ping(self) -> None:
        """One round trip to the database (`SELECT 1`); raises what the driver raises."""
        with self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))

    @contextlib.contextmanager
    def session(self) -> Iterator[Session]:
        """A session committed on success and rolled back on error."""
        s = self._sessions()
        try:
            yield s
            s.commit()
        except BaseException:
            s.rollback()
            raise
        finally:
            s.close()

    @contextlib.contextmanager
    def locked(self, name: str) -> Iterator[None]:
        """An exclusive lock on `name` for every host of this catalog: a PostgreSQL session
        advisory lock on a connection of its own (no transaction held open), released on
        exit or when the connection dies. SQLite: nothing (one host; the store's flock)."""
        if self.engine.dialect.name != "postgresql":
            yield
            return
        key = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big", signed=True)
        with self.engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
            conn.exec_driver_sql(f"SELECT pg_advisory_lock({key})")
            try:
                yield
            finally:
                with contextlib.suppress(Exception):  # a lost connection has released it
                    conn.exec_driver_sql(f"SELECT pg_advisory_unlock({key})")

    @contextlib.contextmanager
    def try_locked(self, name: str) -> Iterator[bool]:
        """`locked(name)` without waiting: yields whether the lock was had (always True on
        SQLite)."""
        if self.engine.dialect.name != "postgresql":
            yield True
            return
        key = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big", signed=True)
        with self.engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
            got = bool(conn.exec_driver_sql(f"SELECT pg_try_advisory_lock({key})").scalar())
            try:
                yield got
            finally:
                if got:
                    with contextlib.suppress(Exception):
                        conn.exec_driver_sql(f"SELECT pg_advisory_unlock({key})")

    def dispose(self) -> None:
        self.engine.dispose()
