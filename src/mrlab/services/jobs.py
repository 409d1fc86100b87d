"""Durable jobs in the catalog: queued in the transaction that makes them necessary
(an ingest's commit queues its validation), claimed atomically with an owner (host:pid)
and a lease, finished with a status. A job whose owner died (kill -9, power loss) is
queued again at the next start; one that was started MAX_ATTEMPTS times is given up, so
a job that crashes its process cannot make a crash loop."""

from __future__ import annotations

import json
import os
import socket
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import select, update

from mrlab.store.catalog.models import Job

LEASE_S = 600.0
MAX_ATTEMPTS = 3
POST_INGEST_KINDS = ("validate",)


def utcnow() -> datetime:
    return datetime.now(UTC)


def owner() -> str:
    """Who runs a job: this host and process (computed per call: forks differ)."""
    return f"{socket.gethostname()}:{os.getpid()}"


def owner_alive(who: str | None, lease_expires_at: datetime | None) -> bool:
    """Whether a running job's owner may still be at work: a live pid on this host, or
    (another host) a lease not yet expired."""
    if not who:
        return False
    host, _, pid = who.rpartition(":")
    if host == socket.gethostname() and pid.isdigit():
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


def claim(catalog, job_id: str) -> bool:
    """Take a queued job for this process (atomic: one claimant wins); True if taken."""
    now = utcnow()
    with catalog.session() as s:
        res = s.execute(update(Job).where(Job.id == job_id, Job.status == "queued").values(
            status="running", owner=owner(), lease_expires_at=now + timedelta(seconds=LEASE_S),
            attempts=Job.attempts + 1, updated_at=now))
        return res.rowcount == 1


def finish(catalog, job_id: str, status: str, *, run_id: str | None = None, problem: dict | None = None) -> None:
    with catalog.session() as s:
        job = s.get(Job, job_id)
        job.status = status
        if run_id is not None:
            job.run_id = run_id
        job.problem_json = json.dumps(problem) if problem else None
        job.lease_expires_at = None
        job.updated_at = utcnow()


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
                job.problem_json = json.dumps({"title": "Job given up", "status": 500,
                                               "detail": f"started {job.attempts} times; the process died each time"})
                job.updated_at = utcnow()
                given_up.append((job.id, job.kind))
                continue
            job.status, job.owner, job.lease_expires_at = "queued", None, None
            resumed.append((job.id, job.kind, why))
    return Resumption(resumed, given_up)
