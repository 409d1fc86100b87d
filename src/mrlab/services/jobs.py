"""Durable jobs in the catalog: queued in the transaction that makes them necessary
(an ingest's commit queues its validation), claimed atomically with an owner (host:pid)
and a lease (`MRLAB_JOB_LEASE_S`), kept alive by the owner's heartbeat (`MRLAB_JOB_HEARTBEAT_S`), finished with a status (by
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
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from sqlalchemy.orm import Session

from mrlab.errors import MAX_DETAIL_CHARS, MrlabError, bounded, clip
from mrlab.settings import JOB_LEASE_S as LEASE_S
from mrlab.store.catalog import jobs as job_rows
from mrlab.store.catalog.db import Catalog
from mrlab.store.catalog.tables import Job

log = logging.getLogger(__name__)
# LEASE_S: the default lease of a running job (Settings.job_lease_s, `MRLAB_JOB_LEASE_S`)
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


def queue_job(s: Session, kind: str, *, run_id: str | None = None, upload_id: str | None = None,
              params: dict[str, Any] | None = None) -> Job:
    """Add a queued job to session `s` (committed with the caller's transaction)."""
    return job_rows.add_job(s, kind, run_id=run_id, upload_id=upload_id, params=params)


def claim(catalog: Catalog, job_id: str, *, who: str | None = None, lease_s: float = LEASE_S) -> bool:
    """Take a queued job (or one whose lease expired) for this process; atomic: one
    claimant wins. True if taken."""
    return job_rows.claim(catalog, job_id, who=who or owner(), lease_s=lease_s)


def claim_next(catalog: Catalog, *, who: str | None = None, kinds: tuple[str, ...] | None = None,
               min_queued_s: float = 0.0, lease_s: float = LEASE_S) -> str | None:
    """Take the oldest takeable job (queued for at least `min_queued_s`, or its lease
    expired) for this process; its id, or None (`store.catalog.jobs.claim_next`)."""
    return job_rows.claim_next(catalog, who=who or owner(), lease_s=lease_s, kinds=kinds, min_queued_s=min_queued_s)


def heartbeat(catalog: Catalog, job_ids: Iterable[str], *, who: str | None = None, lease_s: float = LEASE_S) -> int:
    """Renew the leases of the running jobs `job_ids` this process owns; how many."""
    return job_rows.renew(catalog, job_ids, who=who or owner(), lease_s=lease_s)


def finish(catalog: Catalog, job_id: str, status: str, *, run_id: str | None = None, error: JobError | None = None,
           who: str | None = None) -> bool:
    """Record the end of a job this process owns; False (nothing written) if another
    host took it over after this process's lease expired."""
    other = job_rows.record_end(catalog, job_id, status, who=who or owner(), run_id=run_id,
                                problem=error.to_json() if error is not None else None)
    if other is not None:
        log.warning("job %s is owned by %s now; this process's result (%s) is not recorded", job_id, other, status)
        return False
    return True


def pending_for_run(catalog: Catalog, run_id: str, kinds: tuple[str, ...] = POST_INGEST_KINDS) -> list[str]:
    """Ids of the run's queued post-ingest jobs, oldest first."""
    return job_rows.queued_of_run(catalog, run_id, kinds)


def cancel_queued(s: Session, run_id: str, reason: str) -> list[str]:
    """Fail the run's queued jobs (in session `s`, before anyone claims them) with `reason`
    (a `Conflict`); their ids. A claim is a conditional UPDATE, so each job is either
    claimed (running) or failed here, never both."""
    problem = json.dumps(JobError("Conflict", reason, {"run_id": run_id}).to_json())
    return job_rows.fail_queued(s, run_id, problem)


def running_of_run(s: Session, run_id: str) -> list[Job]:
    """The run's running jobs (in session `s`)."""
    return job_rows.running_of_run(s, run_id)


def jobs_of_run(catalog: Catalog, run_id: str, kind: str) -> list[Job]:
    return job_rows.jobs_of_run(catalog, run_id, kind)


@dataclass
class Resumption:
    """What a start found: jobs queued again (id, kind, why) and jobs given up."""

    resumed: list[tuple[str, str, str]]
    given_up: list[tuple[str, str]]


def requeue_interrupted(catalog: Catalog) -> Resumption:
    """Queue again every job a dead process left running; give up those started
    MAX_ATTEMPTS times; return them with the queued ones (all to run now)."""
    resumed: list[tuple[str, str, str]] = []
    given_up: list[tuple[str, str]] = []
    with catalog.session() as s:
        for job in job_rows.unfinished(s):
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


def queue_claimed(s: Session, kind: str, *, run_id: str, who: str | None = None) -> Job:
    """A job added to session `s` already claimed by this process (running, leased, one
    attempt), for work the caller runs right after the commit: no separate claim. If the
    process dies first, start-up (dead owner) or any host (expired lease) takes it."""
    return job_rows.add_claimed(s, kind, run_id=run_id, who=who or owner(), lease_s=LEASE_S)


def done_in(s: Session, job_id: str, *, who: str | None = None) -> bool:
    """Record a job this process owns as done inside the caller's transaction (the one
    saving the job's result); False (nothing written) if another host took it over."""
    return job_rows.done_in(s, job_id, who=who or owner())
