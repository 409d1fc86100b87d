"""Durable jobs in the catalog: queued in the transaction that makes them necessary
(an ingest's commit queues its validation), claimed atomically with an owner (host:pid)
and a lease of LEASE_S, kept alive by the owner's heartbeat, finished with a status (by
its owner only). Any host takes a queued job or one whose lease expired (its owner died:
kill -9, power loss, a host gone), `SELECT ... FOR UPDATE SKIP LOCKED` on PostgreSQL and
a conditional UPDATE on SQLite, so each is run by one host at a time; a job started
MAX_ATTEMPTS times is given up, so a job that crashes its process cannot make a crash loop.
The host part of the owner is `MRLAB_HOST_ID` (default the host name): set it when two
hosts share a name. A failed job keeps why as a `JobError` (a domain error's type, message
and fields), never an HTTP body."""

from __future__ import annotations

import json
import logging
import os
import socket
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import and_, or_, select, update

from mrlab.errors import MAX_DETAIL_CHARS, MrlabError, bounded, clip
from mrlab.store.catalog.tables import Job

log = logging.getLogger(__name__)
LEASE_S = 60.0  # a running job's lease; its owner renews it every HEARTBEAT_S
HEARTBEAT_S = LEASE_S / 4
MAX_ATTEMPTS = 3
POST_INGEST_KINDS = ("validate",)
# the job runner's own failures (no domain error of the work itself says why)
CRASHED = "crashed"  # the work raised something that is not a domain error
GIVEN_UP = "given_up"  # started MAX_ATTEMPTS times, the process died each time
UNKNOWN_KIND = "unknown_kind"  # no runner for the job's kind
VALIDATION_FAILED = "validation_failed"  # a post-ingest validation gave no verdict


@dataclass(frozen=True)
class JobError:
    """Why a job failed: `error` is a domain error's type name (`mrlab.errors`) or one of
    the runner's own failures above; `message` and `fields` are what it said (bounded)."""

    error: str
    message: str
    fields: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, exc: MrlabError) -> JobError:
        return cls(type(exc).__name__, exc.detail, exc.fields)

    def to_json(self) -> dict[str, Any]:
        return {"error": self.error, "message": clip(self.message, MAX_DETAIL_CHARS),
                "fields": bounded(self.fields, MAX_DETAIL_CHARS)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> JobError:
        return cls(str(d.get("error", CRASHED)), str(d.get("message", "")), dict(d.get("fields") or {}))


def utcnow() -> datetime:
    return datetime.now(UTC)


def host_id() -> str:
    """This host's name among the hosts of one catalog."""
    return os.environ.get("MRLAB_HOST_ID") or socket.gethostname()


def owner() -> str:
    """Who runs a job: this host and process (computed per call: forks differ)."""
    return f"{host_id()}:{os.getpid()}"


def owner_alive(who: str | None, lease_expires_at: datetime | None) -> bool:
    """Whether a running job's owner may still be at work: a live pid on this host, or
    (another host) a lease not yet expired."""
    if not who:
        return False
    host, _, pid = who.rpartition(":")
    if host == host_id() and pid.isdigit():
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True
    if lease_expires_at is None:
        return False
    if lease_expires_at.tzinfo is None:
        lease_expires_at = lease_expires_at.replace(tzinfo=UTC)
    return lease_expires_at > utcnow()


def queue_job(s, kind: str, *, run_id: str | None = None, upload_id: str | None = None, params: dict | None = None) -> Job:
    """Add a queued job to session `s` (committed with the caller's transaction)."""
    job = Job(id=f"job_{uuid.uuid4().hex[:16]}", kind=kind, status="queued", run_id=run_id, upload_id=upload_id,
              params_json=json.dumps(params or {}), attempts=0)
    s.add(job)
    return job


def _takeable(now: datetime, queued_before: datetime | None = None):
    """Jobs any host may take: queued (before `queued_before`, if given), or running under
    an expired lease."""
    queued = Job.status == "queued" if queued_before is None else and_(Job.status == "queued",
                                                                       Job.updated_at < queued_before)
    return or_(queued, and_(Job.status == "running", Job.lease_expires_at < now))


def claim(catalog, job_id: str, *, who: str | None = None) -> bool:
    """Take a queued job (or one whose lease expired) for this process; atomic: one
    claimant wins. True if taken."""
    now = utcnow()
    with catalog.session() as s:
        res = s.execute(update(Job).where(Job.id == job_id, _takeable(now)).values(
            status="running", owner=who or owner(), lease_expires_at=now + timedelta(seconds=LEASE_S),
            attempts=Job.attempts + 1, updated_at=now).execution_options(synchronize_session=False))
        return res.rowcount == 1


def claim_next(catalog, *, who: str | None = None, kinds: tuple[str, ...] | None = None,
               min_queued_s: float = 0.0) -> str | None:
    """Take the oldest takeable job (queued for at least `min_queued_s`, or its lease
    expired) for this process; its id, or None. PostgreSQL: the row is locked `FOR UPDATE
    SKIP LOCKED`, so concurrent claimants on every host get different jobs without
    waiting; SQLite: a conditional UPDATE of the candidate (the next one if another won)."""
    now = utcnow()
    before = now - timedelta(seconds=min_queued_s) if min_queued_s > 0 else None
    for _ in range(20):
        with catalog.session() as s:
            q = select(Job.id).where(_takeable(now, before)).order_by(Job.created_at).limit(1)
            if kinds:
                q = q.where(Job.kind.in_(kinds))
            if s.bind.dialect.name == "postgresql":
                q = q.with_for_update(skip_locked=True)
            jid = s.scalar(q)
            if jid is None:
                return None
            res = s.execute(update(Job).where(Job.id == jid, _takeable(now, before)).values(
                status="running", owner=who or owner(), lease_expires_at=now + timedelta(seconds=LEASE_S),
                attempts=Job.attempts + 1, updated_at=now).execution_options(synchronize_session=False))
            if res.rowcount == 1:
                return jid
    return None


def heartbeat(catalog, job_ids, *, who: str | None = None) -> int:
    """Renew the leases of the running jobs `job_ids` this process owns; how many."""
    ids = list(job_ids)
    if not ids:
        return 0
    now = utcnow()
    with catalog.session() as s:
        res = s.execute(update(Job).where(Job.id.in_(ids), Job.status == "running", Job.owner == (who or owner()))
                        .values(lease_expires_at=now + timedelta(seconds=LEASE_S), updated_at=now)
                        .execution_options(synchronize_session=False))
        return res.rowcount


def finish(catalog, job_id: str, status: str, *, run_id: str | None = None, error: JobError | None = None,
           who: str | None = None) -> bool:
    """Record the end of a job this process owns; False (nothing written) if another
    host took it over after this process's lease expired."""
    with catalog.session() as s:
        job = s.get(Job, job_id, with_for_update=True)
        if job is None or (job.status == "running" and job.owner not in (None, who or owner())):
            log.warning("job %s is owned by %s now; this process's result (%s) is not recorded",
                        job_id, None if job is None else job.owner, status)
            return False
        job.status = status
        if run_id is not None:
            job.run_id = run_id
        job.problem_json = json.dumps(error.to_json()) if error is not None else None
        job.lease_expires_at = None
        job.updated_at = utcnow()
        return True


def pending_for_run(catalog, run_id: str, kinds: tuple[str, ...] = POST_INGEST_KINDS) -> list[str]:
    """Ids of the run's queued post-ingest jobs, oldest first."""
    with catalog.session() as s:
        return list(s.scalars(select(Job.id).where(Job.run_id == run_id, Job.kind.in_(kinds), Job.status == "queued")
                              .order_by(Job.created_at)))


def jobs_of_run(catalog, run_id: str, kind: str) -> list[Job]:
    with catalog.session() as s:
        return list(s.scalars(select(Job).where(Job.run_id == run_id, Job.kind == kind)))


@dataclass
class Resumption:
    """What a start found: jobs queued again (id, kind, why) and jobs given up."""

    resumed: list[tuple[str, str, str]]
    given_up: list[tuple[str, str]]


def requeue_interrupted(catalog) -> Resumption:
    """Queue again every job a dead process left running; give up those started
    MAX_ATTEMPTS times; return them with the queued ones (all to run now)."""
    resumed, given_up = [], []
    with catalog.session() as s:
        for job in s.scalars(select(Job).where(Job.status.in_(("queued", "running"))).order_by(Job.created_at)):
            if job.status == "running" and job.owner != owner() and owner_alive(job.owner, job.lease_expires_at):
                continue  # another live process is at it (at its start, this process runs nothing yet)
            why = "queued, never started" if job.status == "queued" else f"its process ({job.owner}) died while it ran"
            if job.kind != "ingest" and (job.attempts or 0) >= MAX_ATTEMPTS:  # ingests refuse themselves (service)
                job.status = "failed"
                job.problem_json = json.dumps(JobError(GIVEN_UP, f"started {job.attempts} times; the process "
                                                                 "died each time").to_json())
                job.updated_at = utcnow()
                given_up.append((job.id, job.kind))
                continue
            job.status, job.owner, job.lease_expires_at = "queued", None, None
            resumed.append((job.id, job.kind, why))
    return Resumption(resumed, given_up)


def queue_claimed(s, kind: str, *, run_id: str, who: str | None = None) -> Job:
    """A job added to session `s` already claimed by this process (running, leased, one
    attempt), for work the caller runs right after the commit: no separate claim. If the
    process dies first, start-up (dead owner) or any host (expired lease) takes it."""
    now = utcnow()
    job = queue_job(s, kind, run_id=run_id)
    job.status, job.owner, job.attempts = "running", who or owner(), 1
    job.lease_expires_at, job.updated_at = now + timedelta(seconds=LEASE_S), now
    return job


def done_in(s, job_id: str, *, who: str | None = None) -> bool:
    """Record a job this process owns as done inside the caller's transaction (the one
    saving the job's result); False (nothing written) if another host took it over."""
    job = s.get(Job, job_id, with_for_update=True)
    if job is None or (job.status == "running" and job.owner not in (None, who or owner())):
        return False
    job.status, job.problem_json, job.lease_expires_at, job.updated_at = "done", None, None, utcnow()
    return True
