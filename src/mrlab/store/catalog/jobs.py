"""The job queue's SQL: add a queued job, claim one atomically under an owner and a lease,
renew leases, record the end, and the lookups by run, upload and state. The policy (who
the owner is, how long a lease lasts, when a job is given up, why it failed) is the
service's (`mrlab.services.jobs`); this module only reads and writes `jobs` rows."""

from __future__ import annotations

import json
import uuid
from collections.abc import Iterable
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import ColumnElement, and_, func, or_, select, update
from sqlalchemy.orm import Session

from mrlab.store.catalog.db import Catalog
from mrlab.store.catalog.tables import Job, Run


def utcnow() -> datetime:
    return datetime.now(UTC)


def add_job(s: Session, kind: str, *, run_id: str | None = None, upload_id: str | None = None,
            params: dict[str, Any] | None = None) -> Job:
    """Add a queued job to session `s` (committed with the caller's transaction)."""
    job = Job(id=f"job_{uuid.uuid4().hex[:16]}", kind=kind, status="queued", run_id=run_id, upload_id=upload_id,
              params_json=json.dumps(params or {}), attempts=0)
    s.add(job)
    return job


def add_claimed(s: Session, kind: str, *, run_id: str, who: str, lease_s: float) -> Job:
    """A job added to session `s` already claimed by `who` (running, leased, one attempt)."""
    now = utcnow()
    job = add_job(s, kind, run_id=run_id)
    job.status, job.owner, job.attempts = "running", who, 1
    job.lease_expires_at, job.updated_at = now + timedelta(seconds=lease_s), now
    return job


def done_in(s: Session, job_id: str, *, who: str) -> bool:
    """Record a job `who` owns as done inside the caller's transaction; False (nothing
    written) if another owner took it over."""
    job = s.get(Job, job_id, with_for_update=True)
    if job is None or (job.status == "running" and job.owner not in (None, who)):
        return False
    job.status, job.problem_json, job.lease_expires_at, job.updated_at = "done", None, None, utcnow()
    return True


def _takeable(now: datetime, queued_before: datetime | None = None) -> ColumnElement[bool]:
    """Jobs any host may take: queued (before `queued_before`, if given), or running under
    an expired lease."""
    queued = Job.status == "queued" if queued_before is None else and_(Job.status == "queued",
                                                                       Job.updated_at < queued_before)
    return or_(queued, and_(Job.status == "running", Job.lease_expires_at < now))


def _take(s: Session, job_id: str, now: datetime, before: datetime | None, who: str, lease_s: float) -> bool:
    res = s.execute(update(Job).where(Job.id == job_id, _takeable(now, before)).values(
        status="running", owner=who, lease_expires_at=now + timedelta(seconds=lease_s),
        attempts=Job.attempts + 1, updated_at=now).execution_options(synchronize_session=False))
    return bool(getattr(res, "rowcount", 0) == 1)


def claim(catalog: Catalog, job_id: str, *, who: str, lease_s: float) -> bool:
    """Take a queued job (or one whose lease expired) for `who`; atomic: one claimant
    wins. True if taken."""
    with catalog.session() as s:
        return _take(s, job_id, utcnow(), None, who, lease_s)


def claim_next(catalog: Catalog, *, who: str, lease_s: float, kinds: tuple[str, ...] | None = None,
               min_queued_s: float = 0.0) -> str | None:
    """Take the oldest takeable job (queued for at least `min_queued_s`, or its lease
    expired) for `who`; its id, or None. PostgreSQL: the row is locked `FOR UPDATE
    SKIP LOCKED`, so concurrent claimants on every host get different jobs without
    waiting; SQLite: a conditional UPDATE of the candidate (the next one if another won)."""
    now = utcnow()
    before = now - timedelta(seconds=min_queued_s) if min_queued_s > 0 else None
    for _ in range(20):
        with catalog.session() as s:
            q = select(Job.id).where(_takeable(now, before)).order_by(Job.created_at).limit(1)
            if kinds:
                q = q.where(Job.kind.in_(kinds))
            if s.get_bind().dialect.name == "postgresql":
                q = q.with_for_update(skip_locked=True)
            jid = s.scalar(q)
            if jid is None:
                return None
            if _take(s, jid, now, before, who, lease_s):
                return jid
    return None


def renew(catalog: Catalog, job_ids: Iterable[str], *, who: str, lease_s: float) -> int:
    """Renew the leases of the running jobs `job_ids` that `who` owns; how many."""
    ids = list(job_ids)
    if not ids:
        return 0
    now = utcnow()
    with catalog.session() as s:
        res = s.execute(update(Job).where(Job.id.in_(ids), Job.status == "running", Job.owner == who)
                        .values(lease_expires_at=now + timedelta(seconds=lease_s), updated_at=now)
                        .execution_options(synchronize_session=False))
        return int(getattr(res, "rowcount", 0))


def record_end(catalog: Catalog, job_id: str, status: str, *, who: str, run_id: str | None = None,
               problem: dict[str, Any] | None = None) -> str | None:
    """Record the end of a job `who` owns. None if written; else who owns it now (or
    'absent' for no such job), and nothing is written."""
    with catalog.session() as s:
        job = s.get(Job, job_id, with_for_update=True)
        if job is None:
            return "absent"
        if job.status == "running" and job.owner not in (None, who):
            return job.owner or "?"
        job.status = status
        if run_id is not None:
            job.run_id = run_id
        job.problem_json = json.dumps(problem) if problem is not None else None
        job.lease_expires_at = None
        job.updated_at = utcnow()
        return None


def queued_of_run(catalog: Catalog, run_id: str, kinds: tuple[str, ...]) -> list[str]:
    """Ids of the run's queued jobs of `kinds`, oldest first."""
    with catalog.session() as s:
        return list(s.scalars(select(Job.id).where(Job.run_id == run_id, Job.kind.in_(kinds), Job.status == "queued")
                              .order_by(Job.created_at)))


def jobs_of_run(catalog: Catalog, run_id: str, kind: str) -> list[Job]:
    with catalog.session() as s:
        return list(s.scalars(select(Job).where(Job.run_id == run_id, Job.kind == kind)))


def job_row(s: Session, job_id: str) -> Job | None:
    """The job row `job_id`, or None (a primary-key lookup)."""
    return s.get(Job, job_id)


def unfinished(s: Session) -> list[Job]:
    """Queued and running jobs, oldest first (rows of session `s`, to update in it)."""
    return list(s.scalars(select(Job).where(Job.status.in_(("queued", "running"))).order_by(Job.created_at)))


def upload_in_use(s: Session, upload_id: str, *, besides_job: str) -> bool:
    """Whether an upload still backs something: a run made from it, or a job other than
    `besides_job` that has not failed (indexed: ix_jobs_upload_id, ix_runs_upload_id)."""
    job = s.scalar(select(Job.id).where(Job.upload_id == upload_id, Job.status != "failed",
                                        Job.id != besides_job).limit(1))
    return job is not None or s.scalar(select(Run.id).where(Run.upload_id == upload_id).limit(1)) is not None


def page(catalog: Catalog, *, status: str | None = None, kind: str | None = None, run_id: str | None = None,
         limit: int = 50, offset: int = 0) -> tuple[list[Job], int]:
    """One page of jobs, newest first, and the count of all that match."""
    q = select(Job)
    if status:
        q = q.where(Job.status == status)
    if kind:
        q = q.where(Job.kind == kind)
    if run_id:
        q = q.where(Job.run_id == run_id)
    with catalog.session() as s:
        total = s.scalar(select(func.count()).select_from(q.subquery())) or 0
        rows = list(s.scalars(q.order_by(Job.created_at.desc(), Job.id).limit(limit).offset(offset)))
    return rows, int(total)


def fail_queued(s: Session, run_id: str, problem_json: str) -> list[str]:
    """Mark the run's queued jobs failed with `problem_json` (in session `s`); their ids."""
    ids = list(s.scalars(select(Job.id).where(Job.run_id == run_id, Job.status == "queued")))
    if ids:
        s.execute(update(Job).where(Job.id.in_(ids), Job.status == "queued")
                  .values(status="failed", problem_json=problem_json, updated_at=utcnow())
                  .execution_options(synchronize_session=False))
    return ids


def running_of_run(s: Session, run_id: str) -> list[Job]:
    """The run's running jobs, oldest first (in session `s`)."""
    return list(s.scalars(select(Job).where(Job.run_id == run_id, Job.status == "running").order_by(Job.created_at)))
