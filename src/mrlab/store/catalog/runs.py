"""Run queries: catalogue an MCAP as a run (from its summary), list with filters and
pages, fetch one. Plain functions over a SQLAlchemy session; no HTTP here."""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from mrlab.errors import NotFound
from mrlab.store.catalog.models import Channel, Run, RunTag
from mrlab.store.mcap.reader import read_summary


def catalog_run(
    s: Session,
    run_id: str,
    mcap_path: Path,
    *,
    meta: dict[str, str],
    source: str,
    data_dir: Path,
    upload_id: str | None = None,
) -> Run:
    """Add a Run and its Channels, read from the MCAP summary, to session `s`."""
    summary = read_summary(mcap_path)
    channels = list(summary.channels.values())
    starts = [c.start_ns for c in channels if c.start_ns is not None]
    ends = [c.end_ns for c in channels if c.end_ns is not None]
    tubing = meta.get("tubing_length_m")
    run = Run(
        id=run_id,
        source=source,
        rig=meta.get("rig", "unknown"),
        kind=meta.get("kind"),
        tubing_length_m=float(tubing) if tubing else None,
        fluid=meta.get("fluid"),
        operator=meta.get("operator"),
        notes=meta.get("notes"),
        simulated=meta.get("simulated") == "true",
        start_ns=min(starts) if starts else None,
        end_ns=max(ends) if ends else None,
        message_count=sum(c.message_count for c in channels),
        mcap_path=str(mcap_path.resolve().relative_to(data_dir.resolve())),
        mcap_bytes=mcap_path.stat().st_size,
        upload_id=upload_id,
        metadata_json=json.dumps(meta, sort_keys=True),
    )
    s.add(run)
    for c in channels:
        s.add(Channel(run_id=run_id, channel_id=c.id, topic=c.topic, schema_name=c.schema_name,
                      message_encoding=c.message_encoding, message_count=c.message_count,
                      start_ns=c.start_ns, end_ns=c.end_ns))
    for tag in sorted({t.strip() for t in meta.get("tags", "").split(",") if t.strip()}):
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


def list_runs(s: Session, f: RunFilter, *, limit: int = 50, offset: int = 0) -> tuple[list[Run], int]:
    """One page of runs matching `f`, newest first, and the total count."""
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
        .order_by(Run.start_ns.desc().nulls_last(), Run.id)
        .limit(limit)
        .offset(offset)
    ).all()
    return list(rows), int(total)


def get_run(s: Session, run_id: str) -> Run:
    run = s.scalar(select(Run).where(Run.id == run_id).options(selectinload(Run.channels), selectinload(Run.tags)))
    if run is None:
        raise NotFound(f"no run {run_id!r}")
    return run


def run_metadata(run: Run) -> dict[str, str]:
    return json.loads(run.metadata_json or "{}")
