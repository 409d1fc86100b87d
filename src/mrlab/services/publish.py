"""The one publish path of a new run, whatever made it (an upload, a simulation, a live
session, a twin fit): the finished file becomes `runs/<id>.mcap` (atomic, create-if-absent)
and its catalog row, channels, the caller's own rows and the run's post-ingest jobs are
written in one transaction. If that transaction fails the file is removed again, unless
the run was committed after all (a failure after the commit) or the caller keeps it (a
session's recording is the only copy: start-up quarantines it, `mrlab fsck` re-catalogues).
The summary comes from the writer when the caller has it, so a new run is not re-read."""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.orm import Session

from mrlab.faults import fault
from mrlab.services import jobs
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import catalog_run, has_run
from mrlab.store.catalog.tables import Job, Run
from mrlab.store.files import LocalStore, PublishConflict
from mrlab.store.mcap.mcapfile import McapFile
from mrlab.store.mcap.reader import read_summary
from mrlab.store.mcap.summary import McapSummary
from mrlab.store.mcap.writer import RunMcapWriter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Published:
    """A committed run: its id, file, summary and its post-ingest jobs (claimed by this
    process if `claim` was asked, else queued)."""

    run_id: str
    path: Path
    summary: McapSummary
    jobs: tuple[Job, ...] = ()


def new_run_id() -> str:
    """The id of a run not made from an upload (an upload's derives from its checksum)."""
    return f"run_{uuid.uuid4().hex[:20]}"


def publish_run(
    catalog: Catalog,
    store: LocalStore,
    run_id: str,
    file: Path,
    *,
    meta: dict[str, str],
    source: str,
    written: RunMcapWriter | None = None,
    post_ingest: Sequence[str] = (),
    rows: Callable[[Session, Run], None] | None = None,
    on_conflict: Callable[[Path], None] | None = None,
    keep_file: bool = False,
    claim: bool = False,
) -> Published:
    """Publish `file` (finished; moved, not copied) as run `run_id` and commit its row.

    `written` is the finished writer of `file` (its summary is kept, not re-read);
    `rows(s, run)` adds the caller's rows to the run's transaction; `post_ingest` are the
    kinds of job queued with it (claimed by this process if `claim`: the caller runs them
    next, with no claim transaction of their own). A different file already under the run's name raises
    PublishConflict unless `on_conflict(final)` moves it aside (then ours takes its
    place). `keep_file` leaves the published file in place if the row fails."""
    final = store.run_path(run_id)
    try:
        store.publish(file, final)
    except PublishConflict:
        if on_conflict is None:
            raise
        on_conflict(final)
        store.publish(file, final)
    if written is not None:
        summary = written.summary()
        McapFile.remember(final, summary, written.channel_records())
    else:
        summary = read_summary(final)
    try:
        fault("ingest.published")
        with catalog.session() as s:
            run = catalog_run(s, run_id, final, meta=meta, source=source, data_dir=store.data_dir, summary=summary)
            if rows is not None:
                rows(s, run)
            s.flush()
            add = jobs.queue_claimed if claim else jobs.queue_job
            queued = tuple(add(s, kind, run_id=run_id) for kind in post_ingest)
            fault("ingest.commit")
        fault("ingest.committed")
    except BaseException:
        if not keep_file and not _committed(catalog, run_id):
            store.remove(store.key_of(final))
        raise
    return Published(run_id, final, summary, queued)


def _committed(catalog: Catalog, run_id: str) -> bool:
    """Whether the run's row exists after a failure; True (keep the file) if the catalog
    cannot say: an unnamed file is quarantined at the next start, never lost."""
    try:
        with catalog.session() as s:
            return has_run(s, run_id)
    except Exception as exc:
        log.warning("could not tell whether run %s was committed (%s: %s); its file is kept", run_id,
                    type(exc).__name__, exc)
        return True
