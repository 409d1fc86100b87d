"""Deleting a run (admin): its catalog row (channels, tags, validations, verdicts), its
files (the MCAP, the verdicts sidecar, its upload when no other run came from it, the
derived `.rrd` and Foxglove views under cache/), and one `deleted` row in the run's audit
trail, which outlives it. Refused while a job on the run is running; queued jobs on it fail.

Order: the catalog first (one transaction), then the files. A file whose removal fails
(a store outage after the commit) is named by no row: the next start quarantines it
(`Services.startup`), so nothing is left reachable and nothing is silently lost."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from mrlab.errors import Conflict, NotFound
from mrlab.services import jobs
from mrlab.store.cache import files_of_run
from mrlab.store.catalog.db import Catalog
from mrlab.store.catalog.tables import Job, Run, RunAudit, Upload, Validation, VerdictRow, utcnow
from mrlab.store.files import LocalStore
from mrlab.store.runfile import verdicts_sidecar

log = logging.getLogger(__name__)
DELETED = "deleted"  # the audit field of a run's deletion


@dataclass(frozen=True)
class Deletion:
    """What deleting a run removed: store keys, derived cache files, queued jobs failed."""

    run_id: str
    files: list[str]
    cache_files: list[str]
    cancelled_jobs: list[str]
    upload_removed: bool


def delete_run(catalog: Catalog, store: LocalStore, run_id: str, *, who: str, token_id: str | None = None) -> Deletion:
    """Delete run `run_id` (NotFound if unknown, Conflict while a job on it runs); see the
    module docstring. Holds the run's lock, so an ingest of the same file waits."""
    store.check()  # a store that is down answers 503 before anything is changed
    with catalog.session() as s:  # an unknown id is a 404 before any lock (file) is made for it
        if s.get(Run, run_id) is None:
            raise NotFound(f"no run {run_id!r}")
    with store.locked(run_id), catalog.locked(run_id):
        with catalog.session() as s:
            keys, cancelled, upload_removed = _forget(s, store, run_id, who=who, token_id=token_id)
        removed = []
        for key in keys:
            store.remove(key)
            removed.append(key)
        cache = []
        for p in files_of_run(store.data_dir / "cache", run_id):
            p.unlink(missing_ok=True)
            cache.append(store.key_of(p))
    log.info("run %s deleted by %s: %d files, %d cached files", run_id, who, len(removed), len(cache))
    return Deletion(run_id, removed, cache, cancelled, upload_removed)


def _forget(s: Session, store: LocalStore, run_id: str, *, who: str,
            token_id: str | None) -> tuple[list[str], list[str], bool]:
    """The catalog half, in session `s`: (store keys to remove, queued jobs failed, whether
    the upload row went too)."""
    run = s.get(Run, run_id)
    if run is None:
        raise NotFound(f"no run {run_id!r}")
    cancelled = jobs.cancel_queued(s, run_id, f"run {run_id!r} was deleted by {who}")
    running = jobs.running_of_run(s, run_id)
    if running:  # the session rolls back: the queued jobs stay queued
        j = running[0]
        raise Conflict(f"run {run_id!r} has a running {j.kind} job ({j.id}); delete it when the job has ended",
                       job_id=j.id)
    keys = [run.mcap_path]
    sidecar = str(verdicts_sidecar(run.mcap_path))
    if store.exists(sidecar):
        keys.append(sidecar)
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
    return keys, cancelled, upload_removed

