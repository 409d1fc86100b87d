"""Run queries: catalogue an MCAP as a run (from its summary), list with filters and
pages, fetch one, mend its metadata with an audit row per change. Plain functions over a
SQLAlchemy session; no HTTP here. Metadata columns and tags follow `mrlab.runmeta`."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session, selectinload

from mrlab.errors import InvalidRequest, NotFound
from mrlab.runmeta import BY_KEY, STORED, from_text
from mrlab.store.catalog.tables import Channel, Run, RunAudit, RunTag, Upload, utcnow
from mrlab.store.mcap.reader import read_summary
from mrlab.store.mcap.summary import McapSummary

COLUMNS = tuple(f for f in STORED if f.column)  # metadata fields mirrored in a `runs` column


def catalog_run(
    s: Session,
    run_id: str,
    mcap_path: Path,
    *,
    meta: dict[str, str],
    source: str,
    data_dir: Path,
    upload_id: str | None = None,
    summary: McapSummary | None = None,
) -> Run:
    """Add a Run and its Channels, from the MCAP summary (`summary` if the caller has it,
    e.g. from the writer; else read from the file), to session `s`."""
    if summary is None:
        summary = read_summary(mcap_path)
    channels = list(summary.channels.values())
    starts = [c.start_ns for c in channels if c.start_ns is not None]
    ends = [c.end_ns for c in channels if c.end_ns is not None]
    values = from_text(meta)
    run = Run(
        id=run_id,
        source=source,
        rig=values.get("rig", "unknown"),
        start_ns=min(starts) if starts else None,
        end_ns=max(ends) if ends else None,
        message_count=sum(c.message_count for c in channels),
        mcap_path=str(mcap_path.resolve().relative_to(data_dir.resolve())),
        mcap_bytes=mcap_path.stat().st_size,
        upload_id=upload_id,
        metadata_json=json.dumps(meta, sort_keys=True),
        **{f.column: values.get(f.key, False if f.type is bool else None) for f in COLUMNS if f.column and f.key != "rig"},
    )
    s.add(run)
    for c in channels:
        s.add(Channel(run_id=run_id, channel_id=c.id, topic=c.topic, schema_name=c.schema_name,
                      message_encoding=c.message_encoding, message_count=c.message_count,
                      start_ns=c.start_ns, end_ns=c.end_ns))
    for tag in sorted(set(values.get("tags", []))):
        s.add(RunTag(run_id=run_id, tag=tag))
    return run


@dataclass
class RunFilter:
    rig: str | None = None
    kind: str | None = None
    tag: str | None = None
    verdict: str | None = None
    source: str | None = None
    start_after_ns: int | None = None
    start_before_ns: int | None = None
    created_after: datetime | None = None


SORT_KEYS = ("start", "duration", "rig", "kind", "catalogued", "id")


def _order(sort: str):
    """ORDER BY terms of `sort` (a SORT_KEYS name, '-' first for descending), the run id last
    so pages never overlap; an unknown key is refused naming the field."""
    key = sort.lstrip("-")
    cols = {"start": Run.start_ns, "duration": Run.end_ns - Run.start_ns, "rig": Run.rig, "kind": Run.kind,
            "catalogued": Run.created_at, "id": Run.id}
    if key not in cols or sort.count("-") > 1:

        raise InvalidRequest(f"unknown sort key {sort!r}; one of {', '.join(SORT_KEYS)}, '-' first for descending",
                             field="sort")
    col = cols[key]
    term = (col.desc() if sort.startswith("-") else col.asc()).nulls_last()
    return (term,) if key == "id" else (term, Run.id)


def list_runs(s: Session, f: RunFilter, *, limit: int = 50, offset: int = 0,
              sort: str = "-start") -> tuple[list[Run], int]:
    """One page of runs matching `f` in the order `sort` (default newest first), and the
    total count."""
    q = select(Run)
    if f.rig:
        q = q.where(Run.rig == f.rig)
    if f.kind:
        q = q.where(Run.kind == f.kind)
    if f.verdict:
        q = q.where(Run.verdict == f.verdict)
    if f.source:
        q = q.where(Run.source == f.source)
    if f.tag:
        q = q.where(Run.id.in_(select(RunTag.run_id).where(RunTag.tag == f.tag)))
    if f.start_after_ns is not None:
        q = q.where(Run.start_ns >= f.start_after_ns)
    if f.start_before_ns is not None:
        q = q.where(Run.start_ns < f.start_before_ns)
    if f.created_after is not None:
        q = q.where(Run.created_at >= f.created_after)
    total = s.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = s.scalars(
        q.options(selectinload(Run.channels), selectinload(Run.tags))
        .order_by(*_order(sort))
        .limit(limit)
        .offset(offset)
    ).all()
    return list(rows), int(total)


def get_run(s: Session, run_id: str) -> Run:
    run = s.scalar(select(Run).where(Run.id == run_id).options(selectinload(Run.channels), selectinload(Run.tags)))
    if run is None:
        raise NotFound(f"no run {run_id!r}")
    return run


def run_of_session(s: Session, session_id: str) -> str | None:
    """The id of the run a live session became, if any (runs.session_id is indexed)."""
    return s.scalar(select(Run.id).where(Run.session_id == session_id).limit(1))


def sql_scalar(s: Session) -> Callable[[str, Mapping[str, Any]], Any]:
    """Session `s` as the `scalar` of the SQL-text rules shared with the light path
    (`store.catalog.lite.baseline_id`): (SQL with :name parameters, values) -> first column or None."""
    return lambda sql, params: s.execute(text(sql), dict(params)).scalar()


def catalogued_paths(s: Session) -> tuple[set[str], set[str]]:
    """The store keys the catalog names: (run MCAPs, upload files)."""
    return set(s.scalars(select(Run.mcap_path))), set(s.scalars(select(Upload.path)))


def find_run(s: Session, run_id: str) -> Run | None:
    """The run row `run_id`, or None (a primary-key lookup; `get_run` raises and loads its channels)."""
    return s.get(Run, run_id)


def has_run(s: Session, run_id: str) -> bool:
    """Whether run `run_id` is catalogued (a primary-key lookup)."""
    return s.get(Run, run_id) is not None


def run_files(s: Session) -> list[tuple[str, str, int, int | None, int]]:
    """(id, store key of its MCAP, its bytes, start_ns, message_count) of every run (fsck's listing)."""
    q = select(Run.id, Run.mcap_path, Run.mcap_bytes, Run.start_ns, Run.message_count)
    return [(rid, key, size, start, count) for rid, key, size, start, count in s.execute(q)]


def run_metadata(run: Run) -> dict[str, str]:
    return json.loads(run.metadata_json or "{}")


def edit_run(s: Session, run_id: str, values: Mapping[str, Any], *, who: str,
             token_id: str | None = None) -> list[RunAudit]:
    """Set canonical metadata `values` (stored keys; None clears) of a run: its metadata,
    the mirroring columns and tags, and one audit row per field that changed (returned)."""
    run = get_run(s, run_id)
    meta = run_metadata(run)
    current = from_text(meta)
    changes: list[RunAudit] = []
    for key, value in values.items():
        f = BY_KEY[key]
        if key in current and f.same(value, current[key]):
            continue
        old = meta.get(key)
        if old is None and f.column is not None:  # e.g. a kind recognised from the signals
            old = f.to_text(getattr(run, f.column))
        if old is None and value in (None, []):
            continue
        new = f.to_text(value)
        if new is None:
            meta.pop(key, None)
        else:
            meta[key] = new
        if f.column is not None:
            setattr(run, f.column, None if value == [] else value)
        if key == "kind":
            run.kind_detected = False
        if key == "tags":
            _set_tags(s, run, value or [])
        row = RunAudit(run_id=run_id, at=utcnow(), who=who, token_id=token_id, field=key, old_value=old, new_value=new)
        s.add(row)
        changes.append(row)
    run.metadata_json = json.dumps(meta, sort_keys=True)
    return changes


def _set_tags(s: Session, run: Run, tags: list[str]) -> None:
    want = set(tags)
    for row in list(run.tags):
        if row.tag not in want:
            run.tags.remove(row)
    have = {t.tag for t in run.tags}
    for tag in sorted(want - have):
        run.tags.append(RunTag(run_id=run.id, tag=tag))


def run_audit(s: Session, run_id: str) -> list[RunAudit]:
    """The run's audit trail, oldest first: metadata changes and, for a deleted run, its
    deletion last (the trail outlives the run). NotFound for a run that never was."""
    rows = list(s.scalars(select(RunAudit).where(RunAudit.run_id == run_id).order_by(RunAudit.id)).all())
    if not rows:
        get_run(s, run_id)
    return rows


def mended_fields(s: Session, run_id: str) -> set[str]:
    """Keys of the run's metadata that were ever mended (the catalog, not the file, holds them)."""
    return set(s.scalars(select(RunAudit.field).where(RunAudit.run_id == run_id).distinct()).all())
