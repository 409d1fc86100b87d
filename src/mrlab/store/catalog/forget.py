"""Forgetting a run in the catalog (DELETE /api/v1/runs/{id}, `services.deletion`): its
rows (channels, tags, validations, verdicts, and its upload when nothing else needs it)
and one `deleted` row in its audit trail, which has no foreign key and outlives it."""

from __future__ import annotations

import json

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from mrlab.errors import Conflict, NotFound
from mrlab.store.catalog.jobs import running_of_run
from mrlab.store.catalog.tables import Job, Run, RunAudit, Upload, Validation, VerdictRow, utcnow

DELETED = "deleted"  # the audit field of a run's deletion


def run_exists(s: Session, run_id: str) -> None:
    """NotFound unless run `run_id` is catalogued."""
    if s.get(Run, run_id) is None:
        raise NotFound(f"no run {run_id!r}")


def forget_run(s: Session, run_id: str, *, who: str, token_id: str | None) -> tuple[list[str], bool]:
    """Remove the run's rows in session `s` (Conflict while a job on it runs), add its
    `deleted` audit row; (store keys of its MCAP and, if no other run or pending job needs
    it, its upload; whether the upload row went too)."""
    run = s.get(Run, run_id)
    if run is None:
        raise NotFound(f"no run {run_id!r}")
    running = running_of_run(s, run_id)
    if running:  # the session rolls back: the queued jobs stay queued
        j = running[0]
        raise Conflict(f"run {run_id!r} has a running {j.kind} job ({j.id}); delete it when the job has ended",
                       job_id=j.id)
    keys = [run.mcap_path]
    summary = {"rig": run.rig, "kind": run.kind, "source": run.source, "start_ns": run.start_ns,
               "end_ns": run.end_ns, "message_count": run.message_count, "mcap_path": run.mcap_path,
               "mcap_bytes": run.mcap_bytes, "upload_id": run.upload_id, "verdict": run.verdict,
               "created_at": run.created_at.isoformat() if run.created_at else None}
    s.add(RunAudit(run_id=run_id, at=utcnow(), who=who, token_id=token_id, field=DELETED,
                   old_value=json.dumps(summary, sort_keys=True), new_value=None))
    upload_id = run.upload_id
    validations = select(Validation.id).where(Validation.run_id == run_id)
    s.execute(delete(VerdictRow).where(VerdictRow.validation_id.in_(validations)))
    s.execute(delete(Validation).where(Validation.run_id == run_id))
    s.delete(run)  # channels and tags with it (ORM cascade)
    s.flush()
    upload_removed = False
    if upload_id is not None:
        upload = s.get(Upload, upload_id)
        other_run = s.scalar(select(Run.id).where(Run.upload_id == upload_id).limit(1))
        pending = s.scalar(select(Job.id).where(Job.upload_id == upload_id, Job.status.in_(("queued", "running")))
                           .limit(1))
        if upload is not None and other_run is None and pending is None:
            keys.append(upload.path)
            s.delete(upload)
            upload_removed = True
    return keys, upload_removed

