"""A light, read-only path into a SQLite catalog (stdlib `sqlite3`, no SQLAlchemy): the
CLI's `runs ls` and a cached `validate` start in a fraction of a second with it. It opens
only a catalog it can read as the full path would (the file exists, at the migration
heads, its identity the data folder's); otherwise `open_lite` gives None and the caller
takes the full path (which migrates, stamps or refuses with its own message). The queries
shared with the ORM path (the baseline rule) are SQL text here, used by both."""

from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
from collections.abc import Callable, Iterator, Mapping
from datetime import datetime
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from mrlab.errors import NotFound
from mrlab.store.catalog.heads import head_revisions

ID_FILE = "catalog-id"  # the data folder's half of the catalog identity (store.identity)
BASELINE_LENGTH_TOL_M = 0.1  # baselines pair with runs through the same line (G4 lengths are 5 ft apart)
# ORDER BY column of each sort key (store.catalog.runs.SORT_KEYS)
SORT_SQL = {"start": "start_ns", "duration": "(end_ns - start_ns)", "rig": "rig", "kind": "kind",
            "catalogued": "created_at", "id": "id"}

Scalar = Callable[[str, Mapping[str, Any]], Any]  # (SQL with :name parameters, values) -> first column or None


def folder_id(data_dir: Path) -> str | None:
    p = Path(data_dir) / ID_FILE
    return p.read_text().strip() or None if p.exists() else None


def meta_digest(meta: dict[str, str], kind: str | None, baseline_id: str | None) -> str:
    """SHA-256 of what a run's verdicts depend on besides its data and the spec: its
    catalog metadata, the kind it is validated as and its baseline run."""
    ident = json.dumps({"meta": meta, "kind": kind, "baseline": baseline_id}, sort_keys=True)
    return hashlib.sha256(ident.encode()).hexdigest()


def baseline_id(scalar: Scalar, run: Any, tags: set[str], meta: dict[str, str]) -> str | None:
    """The run named by `baseline_run`, else the newest same-rig, same-kind run tagged
    'baseline' through the same line length (within BASELINE_LENGTH_TOL_M); one with no
    length recorded only when none matches (a no-robot scan has no line). A run whose
    kind is not known yet (none given, not yet detected) has no baseline by rule: two
    unknown kinds are not the same kind, and pairing them would depend on which run a
    nightly validated first (its kind is detected then); once the kind is known the next
    validation pairs it. A named run that does not exist is NotFound. `scalar` runs the
    SQL (ORM session or sqlite3)."""
    named = meta.get("baseline_run")
    if named:
        if scalar("SELECT id FROM runs WHERE id = :id", {"id": named}) is None:

            raise NotFound(f"baseline run {named!r} of {run.id!r} does not exist")
        return named
    if "baseline" in tags or run.kind is None:
        return None
    base = ("SELECT id FROM runs WHERE rig = :rig AND kind = :kind AND id != :id "
            "AND id IN (SELECT run_id FROM run_tags WHERE tag = 'baseline') {length} "
            "ORDER BY start_ns DESC LIMIT 1")
    p = {"rig": run.rig, "kind": run.kind, "id": run.id}
    if run.tubing_length_m is None:
        return scalar(base.format(length=""), p)
    same = scalar(base.format(length="AND tubing_length_m BETWEEN :lo AND :hi"),
                  p | {"lo": run.tubing_length_m - BASELINE_LENGTH_TOL_M, "hi": run.tubing_length_m + BASELINE_LENGTH_TOL_M})
    return same if same is not None else scalar(base.format(length="AND tubing_length_m IS NULL"), p)


def _row(cur: sqlite3.Cursor, values: tuple) -> SimpleNamespace:
    """A row read by attribute name, its `*_at` columns as datetimes (as the ORM gives them)."""
    out = {}
    for (name, *_), v in zip(cur.description, values):
        out[name] = datetime.fromisoformat(v) if name.endswith("_at") and isinstance(v, str) else v
    return SimpleNamespace(**out)


class LiteCatalog:
    """Read-only queries on one SQLite catalog file."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn
        conn.row_factory = _row

    def scalar(self, sql: str, params: Mapping[str, Any]) -> Any:
        row = self.conn.execute(sql, dict(params)).fetchone()
        return None if row is None else next(iter(vars(row).values()))

    def run(self, run_id: str) -> SimpleNamespace | None:
        """A run row with its channels and tags, or None."""
        rows = self._with_children(self.conn.execute("SELECT * FROM runs WHERE id = :id", {"id": run_id}).fetchall())
        return rows[0] if rows else None

    def list_runs(self, *, rig: str | None = None, kind: str | None = None, tag: str | None = None,
                  verdict: str | None = None, source: str | None = None, limit: int = 50, offset: int = 0,
                  sort: str = "-start") -> tuple[list[SimpleNamespace], int] | None:
        """(page, total) as `store.catalog.runs.list_runs` orders it; None for a sort key it
        does not know (the full path refuses it naming the field)."""
        key = sort.lstrip("-")
        if key not in SORT_SQL or sort.count("-") > 1:
            return None
        where, p = [], {}
        for col, value in (("rig", rig), ("kind", kind), ("verdict", verdict), ("source", source)):
            if value:
                where.append(f"{col} = :{col}")
                p[col] = value
        if tag:
            where.append("id IN (SELECT run_id FROM run_tags WHERE tag = :tag)")
            p["tag"] = tag
        cond = f" WHERE {' AND '.join(where)}" if where else ""
        order = f"{SORT_SQL[key]} {'DESC' if sort.startswith('-') else 'ASC'} NULLS LAST"
        if key != "id":
            order += ", id ASC"
        total = int(self.scalar(f"SELECT count(*) FROM runs{cond}", p) or 0)
        page = self.conn.execute(f"SELECT * FROM runs{cond} ORDER BY {order} LIMIT :limit OFFSET :offset",
                                 p | {"limit": limit, "offset": offset}).fetchall()
        return self._with_children(page), total

    def _with_children(self, runs: list[SimpleNamespace]) -> list[SimpleNamespace]:
        if not runs:
            return runs
        ids = {r.id: r for r in runs}
        marks = ",".join("?" * len(ids))
        for r in runs:
            r.channels, r.tags = [], []
        for c in self.conn.execute(f"SELECT * FROM channels WHERE run_id IN ({marks}) ORDER BY topic, id", list(ids)):
            ids[c.run_id].channels.append(c)
        for t in self.conn.execute(f"SELECT * FROM run_tags WHERE run_id IN ({marks})", list(ids)):
            ids[t.run_id].tags.append(t)
        return runs

    def cached_validation(self, run_id: str, spec_version: str, spec_digest: str,
                          meta_digest_: str) -> SimpleNamespace | None:
        """The newest validation under exactly this spec text and metadata digest, with its
        verdict rows (store.catalog.validations.cached_validation)."""
        v = self.conn.execute(
            "SELECT * FROM validations WHERE run_id = :r AND spec_version = :v AND spec_digest = :d "
            "AND meta_digest = :m ORDER BY id DESC LIMIT 1",
            {"r": run_id, "v": spec_version, "d": spec_digest, "m": meta_digest_}).fetchone()
        if v is not None:
            v.verdicts = self.conn.execute("SELECT * FROM verdicts WHERE validation_id = :id ORDER BY id",
                                           {"id": v.id}).fetchall()
        return v


@contextlib.contextmanager
def open_lite(catalog_url: str, data_dir: Path) -> Iterator[LiteCatalog | None]:
    """The light catalog of a SQLite URL whose file exists, is at the migration heads and
    carries the data folder's identity; None otherwise (take the full path)."""
    path = catalog_url.removeprefix("sqlite:///") if catalog_url.startswith("sqlite:///") else ""
    if not path or path == ":memory:" or not Path(path).is_file():
        yield None
        return
    conn = sqlite3.connect(path, timeout=30)
    try:
        conn.execute("PRAGMA query_only=ON")
        conn.execute("PRAGMA busy_timeout=10000")
        if _readable(conn, data_dir):
            yield LiteCatalog(conn)
        else:
            yield None
    finally:
        conn.close()


def _readable(conn: sqlite3.Connection, data_dir: Path) -> bool:
    heads = head_revisions()
    try:
        revs = {r[0] for r in conn.execute("SELECT version_num FROM alembic_version")}
        ident = conn.execute("SELECT catalog_id FROM catalog_identity WHERE key = 1").fetchone()
    except sqlite3.DatabaseError:  # no such table (a catalog never migrated), not a database
        return False
    return bool(heads) and revs == heads and ident is not None and ident[0] == folder_id(data_dir)
