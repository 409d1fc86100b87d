"""The ingest service: an accepted upload becomes one run in the catalog.

Accept: the received file is recognised by content and moved to uploads/<sha256>
(atomic). Ingest, under the run's lock (one writer per run id across threads,
processes and hosts): one catalog read (is the run there? when were these bytes first
accepted?), the converter writes the run file (`ingest.pipeline.write_run_file`), and
`services.publish.publish_run` publishes it and commits the upload row, the run, its
channels and its post-ingest jobs in one transaction. A failure leaves no half run. The
same bytes twice give the same run; a second writer waits for the lock, then finds it.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from mrlab.errors import BadUpload
from mrlab.faults import fault
from mrlab.ingest.columns import Profile
from mrlab.ingest.limits import DEFAULT as DEFAULT_LIMITS
from mrlab.ingest.limits import Limits
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.pipeline import SUFFIXES, AcceptedUpload, ns_of, run_id_for, upload_row, write_run_file
from mrlab.ingest.pool import TRIM_AFTER_BYTES, release_memory
from mrlab.ingest.sources import TABULAR, detect_format
from mrlab.services.publish import Published, publish_run
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import has_run
from mrlab.store.catalog.tables import Job, Run
from mrlab.store.catalog.uploads import upload_by_sha
from mrlab.store.files import LocalStore, quarantine_stamp, sha256_file
from mrlab.store.writeback import copy_with_writeback

log = logging.getLogger(__name__)


@dataclass
class IngestResult:
    """What an ingest did: the run, whether this call created it, the warnings for the
    reply (the upload's, a recovery's, a failed post-ingest validation's) and the
    post-ingest jobs its commit queued, claimed by this process (`on_run` runs them)."""

    run_id: str
    created: bool
    warnings: list[str] = field(default_factory=list)
    jobs: tuple[Job, ...] = ()
    digest: Any = None  # validate.stream.RunDigest of the blocks just written (from `digest_for`), if any


class Ingestor:
    """Turns uploads into runs; one per service, shared by REST, CLI and jobs.
    `post_ingest`: kinds of job queued in each new run's commit; `on_run(result)` runs
    after the run's lock is released (the service runs those jobs) and may add warnings.
    `digest_for(meta)`: a `validate.stream.RunDigest` a tabular upload's blocks feed as
    they are written (handed on in `IngestResult.digest`), or None."""

    def __init__(self, catalog: Catalog, store: LocalStore, *, post_ingest: Sequence[str] = (),
                 on_run: Callable[[IngestResult], list[str]] | None = None,
                 on_recovery: Callable[[dict[str, Any]], None] | None = None, limits: Limits = DEFAULT_LIMITS,
                 digest_for: Callable[[RunMeta], Any] | None = None) -> None:
        self.catalog = catalog
        self.digest_for = digest_for
        self.store = store
        self.limits = limits  # bounds on what one upload's content may cost
        self.post_ingest = post_ingest  # the service's list, not a copy
        self.on_run = on_run
        self.on_recovery = on_recovery or (lambda entry: log.warning("recovery: %s", entry))
        self._holds: Counter[str] = Counter()  # accepted uploads of this process not yet ingested
        self._holds_lock = threading.Lock()

    # -- accepting ---------------------------------------------------------------

    def existing_run(self, sha256: str) -> str | None:
        """The run of an upload with this checksum, if already ingested."""
        rid = run_id_for(sha256)
        with self.catalog.session() as s:
            return rid if has_run(s, rid) else None

    def accept(self, tmp: Path, *, filename: str, content_type: str | None, sha256: str | None = None) -> AcceptedUpload:
        """Move a fully received temp file to uploads/<sha256><suffix> (atomic); takes
        ownership of `tmp` (deleted if the content is refused)."""
        sha = sha256 or sha256_file(tmp)
        size = tmp.stat().st_size
        try:
            fmt = detect_format(tmp, filename, content_type)
        except BaseException:
            tmp.unlink(missing_ok=True)  # accept owns tmp: a refused file is not kept
            raise
        final = self.store.upload_path(sha, SUFFIXES.get(fmt, ""))
        with self._holds_lock:
            self._holds[sha] += 1
        if final.exists():  # a local copy is complete (published atomically, and after the bucket)
            tmp.unlink(missing_ok=True)
        else:
            try:  # create-if-absent: the same bytes already stored (another host, a retry) are kept
                self.store.publish(tmp, final)
            except BaseException:  # other bytes under a checksum's name (damage), or the store is down
                tmp.unlink(missing_ok=True)
                self.release_sha(sha)
                raise
        fault("upload.accepted")
        return AcceptedUpload(final, filename, content_type, sha, size, fmt)

    def release_sha(self, sha: str) -> None:
        with self._holds_lock:
            self._holds[sha] -= 1
            if self._holds[sha] <= 0:
                del self._holds[sha]

    def held(self) -> frozenset[str]:
        """Checksums of the uploads requests of this process are working on."""
        with self._holds_lock:
            return frozenset(self._holds)

    def release(self, up: AcceptedUpload) -> None:
        """This request is done with `up` (ingested, queued or refused)."""
        self.release_sha(up.sha256)

    def accept_path(self, path: Path) -> AcceptedUpload:
        """Copy a local file (CLI ingest) into the store, streaming, then accept it."""
        tmp = self.store.temp_path(".part")
        h = hashlib.sha256()
        with open(path, "rb") as src, open(tmp, "wb") as dst:
            copy_with_writeback(src, dst, h.update)  # the disk writes while we copy: the publish's fsync waits less
        return self.accept(tmp, filename=path.name, content_type=None, sha256=h.hexdigest())

    def discard(self, up: AcceptedUpload) -> bool:
        """Forget an upload whose request failed (never catalogued), unless another request
        of this process holds the same bytes (it will reach the same verdict) or a catalog
        row names it; best effort: True if the file (and its object) is gone. With the
        catalog or the store down, an S3 store's local copy is dropped and the object is
        left to the orphan sweep (`store.bucket_sweep`, after its grace period)."""
        with self._holds_lock:
            if self._holds.get(up.sha256):
                return False
        key = self.store.key_of(up.path)
        try:
            with self.store.locked(run_id_for(up.sha256)), self.catalog.locked(run_id_for(up.sha256)):
                with self.catalog.session() as s:
                    known = upload_by_sha(s, up.sha256)
                if known is None:
                    self.store.remove(key)
                    return True
                return False
        except Exception as exc:  # catalog or store down: which rows name it cannot be known now
            self.store.evict(key)
            self.on_recovery({"event": "left_upload_file", "files": [key], "why": "the request failed and its "
                              f"upload could not be removed ({type(exc).__name__}); no catalog row named it when "
                              "last asked: the orphan sweep removes it after its grace period"})
            return False

    # -- ingesting ---------------------------------------------------------------

    def ingest(self, up: AcceptedUpload, meta: RunMeta, *, profile: Profile | None = None, recover: bool = False) -> IngestResult:
        """Ingest an accepted upload; BadUpload (4xx) if it cannot become a run."""
        rid = run_id_for(up.sha256)
        # one writer per run id: across threads and processes (flock), and hosts (catalog lock)
        with self.store.locked(rid), self.catalog.locked(rid):
            exists, first_ns = self._prior(up, rid)
            if exists:
                return IngestResult(rid, created=False)
            digest = self.digest_for(meta) if self.digest_for is not None and up.fmt in TABULAR else None
            published, warnings = self._ingest_locked(rid, up, meta, profile, recover, first_ns, digest)
        self.store.evict(self.store.key_of(up.path))  # an S3 store keeps the upload in the bucket only
        if up.size_bytes >= TRIM_AFTER_BYTES:
            release_memory()  # the parse's freed blocks go back before post-ingest work (validation) reads the run
        result = IngestResult(rid, created=True, warnings=warnings, jobs=published.jobs, digest=digest)
        if self.on_run is not None:
            try:
                result.warnings += self.on_run(result)
            except Exception as exc:  # post-ingest work must never lose an accepted run
                log.exception("post-ingest work failed for %s", rid)
                result.warnings.append(f"post-ingest work failed: {type(exc).__name__}: {exc}")
        return result

    def _prior(self, up: AcceptedUpload, rid: str) -> tuple[bool, int]:
        """One read under the lock: whether the run exists, and t = 0 of a relative-time
        upload without `clock_epoch` (the second its bytes were first accepted: the upload
        row's time when it has one, so every writer of these bytes writes the same file)."""
        with self.catalog.session() as s:
            if has_run(s, rid):
                return True, 0
            row = upload_by_sha(s, up.sha256)
            at_ns = ns_of(row.created_at) if row is not None else up.accepted_ns
        return False, at_ns // 10**9 * 10**9

    def default_epoch_ns(self, up: AcceptedUpload) -> int:
        """t = 0 of a relative-time upload without `clock_epoch` (see `_prior`)."""
        return self._prior(up, "")[1]

    def _ingest_locked(self, rid: str, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, recover: bool,
                       first_ns: int, digest: Any = None) -> tuple[Published, list[str]]:
        if not up.path.exists() and self.store.exists(self.store.key_of(up.path)):
            self.store.local(self.store.key_of(up.path))  # evicted from the local cache: fetched again
        if not up.path.exists():
            raise BadUpload("the upload's file is gone: an identical upload sent at the same time was refused; "
                            "see that upload's error", file=up.filename)
        tmp = self.store.temp_path(".mcap.part")
        try:
            written = write_run_file(up, meta, tmp, store=self.store, catalog=self.catalog, default_epoch_ns=first_ns,
                                     profile=profile, recover=recover, limits=self.limits, digest=digest)
            extra = written.extra

            def rows(s: Session, run: Run) -> None:
                run.upload_id = upload_row(s, up, self.store.data_dir).id
                run.recovered = extra.get("recovered") == "true"

            source = "scan" if up.fmt in ("dicom", "zip") else "upload"
            published = publish_run(self.catalog, self.store, rid, tmp, meta=meta.as_metadata() | extra,
                                    source=source, written=written.writer, post_ingest=self.post_ingest,
                                    rows=rows, on_conflict=self._quarantine_conflict, claim=self.on_run is not None)
        finally:
            tmp.unlink(missing_ok=True)
        return published, written.warnings

    def _quarantine_conflict(self, final: Path) -> None:
        """Under the run's lock with no catalog row, a different file already at the run's
        name was left by a writer that died before its commit (no client was told of it):
        it is quarantined, not deleted, and ours takes its place."""
        key = self.store.key_of(final)
        moved = self.store.quarantine(key, quarantine_stamp())
        self.on_recovery({"event": "quarantined_files", "files": [key], "to": [moved],
                          "why": "an uncatalogued run file of an interrupted ingest held the name of the "
                                 "run being written again; kept in quarantine (see `mrlab fsck`)"})
