"""Deleting a run (admin): its catalog row (channels, tags, validations, verdicts), its
files (the MCAP, the verdicts sidecar, its upload when no other run came from it, the
derived `.rrd` and Foxglove views under cache/), and one `deleted` row in the run's audit
trail, which outlives it. Refused while a job on the run is running; queued jobs on it fail.

Order: the catalog first (one transaction), then the files. A file whose removal fails
(a store outage after the commit) is named by no row: the next start quarantines it
(`Services.startup`), so nothing is left reachable and nothing is silently lost."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from mrlab.services import jobs
from mrlab.store.cache import files_of_run
from mrlab.store.catalog.db import Catalog
from mrlab.store.catalog.forget import forget_run, run_exists
from mrlab.store.files import LocalStore
from mrlab.store.runfile import verdicts_sidecar

log = logging.getLogger(__name__)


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
        run_exists(s, run_id)
    reason = f"run {run_id!r} was deleted by {who}"
    with store.locked(run_id), catalog.locked(run_id):
        with catalog.session() as s:
            cancelled = jobs.cancel_queued(s, run_id, reason)
            keys, upload_removed = forget_run(s, run_id, who=who, token_id=token_id)
        sidecar = str(verdicts_sidecar(keys[0]))
        if store.exists(sidecar):
            keys.insert(1, sidecar)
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
