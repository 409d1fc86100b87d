"""The ingest pipeline: an accepted upload becomes one MCAP run in the catalog.

Steps: recognise the format by content; parse in blocks (tabular) or check and rewrite
(MCAP); write `runs/<id>.mcap` through a temp file (fsync, link create-if-absent, fsync
of the folder); then commit the catalog (upload, run, channels, post-ingest jobs) in one
transaction. A failure leaves no half run: the temp file is deleted and nothing in the
catalog changes. The same bytes twice give the same run (the run id derives from the
upload's SHA-256), also at once: one writer per run id holds its lock, the others then
find the run. The default clock epoch of a relative-time upload is the time its bytes
were first accepted (the upload row's `created_at`), so a resumed ingest writes the same.
"""

from __future__ import annotations

import contextvars
import hashlib
import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TypeVar

from sqlalchemy import select

from mrlab.errors import BadUpload, CorruptMcap
from mrlab.faults import fault
from mrlab.ingest.columns import Profile, map_columns
from mrlab.ingest.limits import DEFAULT as DEFAULT_LIMITS
from mrlab.ingest.limits import Limits
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.pool import TRIM_AFTER_BYTES, release_memory
from mrlab.ingest.sources import TABULAR, detect_format, open_source
from mrlab.ingest.tabular import TimeBase, iter_frames
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import catalog_run
from mrlab.store.catalog.tables import Run, Upload
from mrlab.store.files import LocalStore, PublishConflict, quarantine_stamp, sha256_file
from mrlab.store.mcap.copy import rewrite
from mrlab.store.mcap.recover import check
from mrlab.store.mcap.recover import recover as recover_file
from mrlab.store.mcap.writer import RunMcapWriter

log = logging.getLogger(__name__)
T = TypeVar("T")

# zstd level 1: on sensor doubles it compresses within a few % of level 3, twice as fast
COMPRESSION_LEVEL = 1
SUFFIXES = {"csv": ".csv", "parquet": ".parquet", "jsonl": ".jsonl", "mat": ".mat", "mcap": ".mcap", "dicom": ".dcm", "zip": ".zip"}


def prefetch(items: Iterator[T], depth: int = 2) -> Iterator[T]:
    """Run `items` in a worker thread, `depth` items ahead (bounded memory); errors
    raised by the producer are re-raised here, in order."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def produce() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put((True, item), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((True, done))
        except BaseException as exc:  # handed to the consumer
            q.put((False, exc))

    # the caller's context goes along, so the parser's `mrlab.progress` reports reach its listener
    ctx = contextvars.copy_context()
    worker = threading.Thread(target=ctx.run, args=(produce,), name="mrlab-parse", daemon=True)
    worker.start()
    try:
        while True:
            ok, item = q.get()
            if not ok:
                raise item
            if item is done:
                return
            yield item
    finally:
        stop.set()
        worker.join()


def run_id_for(sha256: str) -> str:
    """Run id of an uploaded file: stable, so a re-upload finds its run."""
    return f"run_{sha256[:20]}"


@dataclass
class IngestResult:
    run_id: str
    created: bool
    warnings: list[str] = field(default_factory=list)


@dataclass
class AcceptedUpload:
    """An upload stored under uploads/ (not yet catalogued if `upload_id` is None)."""

    path: Path
    filename: str
    content_type: str | None
    sha256: str
    size_bytes: int
    fmt: str
    accepted_ns: int = field(default_factory=time.time_ns)  # Unix ns this process accepted it


def ns_of(t: datetime) -> int:
    """Unix ns of a catalog time (SQLite hands back naive UTC)."""
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    return int(t.timestamp()) * 10**9 + t.microsecond * 1000


def upload_row(s, up: AcceptedUpload, data_dir: Path) -> Upload:
    """The catalog row of an accepted upload (one per checksum), added if new."""
    upload = s.scalar(select(Upload).where(Upload.sha256 == up.sha256))
    if upload is None:
        upload = Upload(id=f"up_{up.sha256[:20]}", sha256=up.sha256, filename=up.filename,
                        content_type=up.content_type, size_bytes=up.size_bytes,
                        path=str(up.path.relative_to(data_dir)),
                        created_at=datetime.fromtimestamp(up.accepted_ns / 1e9, UTC))
        s.add(upload)
        s.flush()
    return upload

class Ingestor:
    """Turns uploads into runs; one per service, shared by REST, CLI and jobs."""

    def __init__(self, catalog: Catalog, store: LocalStore, *, on_run: Callable[[str], list[str] | None] | None = None,
                 on_commit: Callable[[object, str], None] | None = None,
                 on_recovery: Callable[[dict], None] | None = None, limits: Limits = DEFAULT_LIMITS) -> None:
        self.catalog = catalog
        self.store = store
        self.limits = limits  # bounds on what one upload's content may cost
        self.on_run = on_run  # after each new run, outside the lock (post-ingest jobs); returns warnings
        self.on_commit = on_commit  # (session, run id) inside the run's commit (queues its jobs)
        self.on_recovery = on_recovery or (lambda entry: log.warning("recovery: %s", entry))
        self._holds: Counter[str] = Counter()  # accepted uploads of this process not yet ingested
        self._holds_lock = threading.Lock()

    # -- accepting ---------------------------------------------------------------

    def existing_run(self, sha256: str) -> str | None:
        """The run of an upload with this checksum, if already ingested."""
        rid = run_id_for(sha256)
        with self.catalog.session() as s:
            return rid if s.get(Run, rid) is not None else None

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

    def release(self, up: AcceptedUpload) -> None:
        """This request is done with `up` (ingested, queued or refused)."""
        self.release_sha(up.sha256)

    def accept_path(self, path: Path) -> AcceptedUpload:
        """Copy a local file (CLI ingest) into the store, streaming, then accept it."""
        tmp = self.store.temp_path(".part")
        h = hashlib.sha256()
        with open(path, "rb") as src, open(tmp, "wb") as dst:
            while chunk := src.read(1 << 20):
                h.update(chunk)
                dst.write(chunk)
        return self.accept(tmp, filename=path.name, content_type=None, sha256=h.hexdigest())

    def discard(self, up: AcceptedUpload) -> None:
        """Forget an upload that was rejected (never catalogued), unless another request
        of this process holds the same bytes (it will reach the same verdict)."""
        with self._holds_lock:
            if self._holds.get(up.sha256):
                return
        key = self.store.key_of(up.path)
        try:
            with self.store.locked(run_id_for(up.sha256)), self.catalog.locked(run_id_for(up.sha256)):
                with self.catalog.session() as s:
                    known = s.scalar(select(Upload).where(Upload.sha256 == up.sha256))
                if known is None:
                    self.store.remove(key)
        except Exception as exc:  # catalog or store down: the file stays, `mrlab fsck` finds it unnamed
            self.on_recovery({"event": "left_upload_file", "files": [key], "why": "the request was refused but "
                              f"its upload could not be removed ({type(exc).__name__}); no catalog row names it"})

    # -- ingesting ---------------------------------------------------------------

    def ingest(self, up: AcceptedUpload, meta: RunMeta, *, profile: Profile | None = None, recover: bool = False) -> IngestResult:
        """Ingest an accepted upload; BadUpload (4xx) if it cannot become a run."""
        rid = run_id_for(up.sha256)
        # one writer per run id: across threads and processes (flock), and hosts (catalog lock)
        with self.store.locked(rid), self.catalog.locked(rid):
            if self.existing_run(up.sha256):
                return IngestResult(rid, created=False)
            warnings = self._ingest_locked(rid, up, meta, profile, recover)
        self.store.evict(self.store.key_of(up.path))  # an S3 store keeps the upload in the bucket only
        if up.size_bytes >= TRIM_AFTER_BYTES:
            release_memory()  # the parse's freed blocks go back before post-ingest work (validation) reads the run
        if self.on_run is not None:
            try:
                warnings += self.on_run(rid) or []
            except Exception as exc:  # post-ingest work must never lose an accepted run
                log.exception("post-ingest work failed for %s", rid)
                warnings.append(f"post-ingest work failed: {type(exc).__name__}: {exc}")
        return IngestResult(rid, created=True, warnings=warnings)

    def default_epoch_ns(self, up: AcceptedUpload) -> int:
        """t = 0 of a relative-time upload without `clock_epoch`: the second its bytes were
        first accepted (the upload row's time when it has one), fixed by the first writer."""
        with self.catalog.session() as s:
            row = s.scalar(select(Upload).where(Upload.sha256 == up.sha256))
            at_ns = ns_of(row.created_at) if row is not None else up.accepted_ns
        return at_ns // 10**9 * 10**9

    def _ingest_locked(self, rid: str, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, recover: bool) -> list[str]:
        if not up.path.exists() and self.store.exists(self.store.key_of(up.path)):
            self.store.local(self.store.key_of(up.path))  # evicted from the local cache: fetched again
        if not up.path.exists():
            raise BadUpload("the upload's file is gone: an identical upload sent at the same time was refused; "
                            "see that upload's error", file=up.filename)
        final = self.store.run_path(rid)
        tmp = self.store.temp_path(".mcap.part")
        warnings: list[str] = []
        extra: dict[str, str] = {}
        try:
            if up.fmt in TABULAR:
                extra = self._write_tabular(up, meta, profile, tmp)
            elif up.fmt == "mcap":
                extra, warnings = self._write_mcap(up, meta, tmp, recover=recover)
            elif up.fmt in ("dicom", "zip"):
                from mrlab.ingest.scan import write_scan_run

                extra = write_scan_run(up.path, up.filename, meta, tmp, catalog=self.catalog, store=self.store,
                                       limits=self.limits, warnings=warnings)
            else:
                raise BadUpload(f"format {up.fmt!r} is not ingested", file=up.filename)
            self._publish_run(tmp, final)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        try:
            fault("ingest.published")
            self._commit(rid, up, meta, final, extra)
        except BaseException:
            if not self.existing_run(up.sha256):
                self.store.remove(self.store.key_of(final))
            raise
        return warnings

    def _publish_run(self, tmp: Path, final: Path) -> None:
        """Publish create-if-absent. Under the run's lock with no catalog row, a different
        file already there was left by a writer that died before its commit (no client was
        told of it): it is quarantined, not deleted, and ours takes its place."""
        try:
            self.store.publish(tmp, final)
        except PublishConflict:
            key = self.store.key_of(final)
            moved = self.store.quarantine(key, quarantine_stamp())
            self.on_recovery({"event": "quarantined_files", "files": [key], "to": [moved],
                              "why": "an uncatalogued run file of an interrupted ingest held the name of the "
                                     "run being written again; kept in quarantine (see `mrlab fsck`)"})
            self.store.publish(tmp, final)

    def _write_tabular(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, tmp: Path) -> dict[str, str]:
        source = open_source(up.path, up.fmt, up.filename, self.limits)
        maps = map_columns(source.names, file=up.filename, profile=profile)
        tb = TimeBase(meta.clock_epoch_ns, default_epoch_ns=self.default_epoch_ns(up))
        fields: dict[str, set[str]] = {}
        with open(tmp, "wb") as fh:
            writer = RunMcapWriter(fh, compression_level=COMPRESSION_LEVEL, threads=2)
            # parse (pyarrow) and encode/compress (numpy, zstd) overlap on two cores
            for frames in prefetch(iter_frames(source, maps, file=up.filename, timebase=tb), depth=2):
                for topic, frame in frames.items():
                    writer.register_topic(topic)
                    fields.setdefault(topic, set()).update(frame.columns)
                writer.write_frames(frames)
            extra = {"format": up.fmt, "clock_epoch_ns": str(tb.t0_ns), "time_absolute": str(tb.absolute).lower()}
            extra.update({f"fields:{t}": ",".join(sorted(f)) for t, f in fields.items()})
            writer.add_metadata("mrlab.run", {**meta.as_metadata(), **self._upload_meta(up), **extra})
            writer.finish()
        return extra

    def _write_mcap(self, up: AcceptedUpload, meta: RunMeta, tmp: Path, *, recover: bool) -> tuple[dict[str, str], list[str]]:
        source = up.path
        warnings: list[str] = []
        extra = {"format": "mcap"}
        try:
            check(source, require_summary=False)  # a complete file without a summary is valid MCAP
        except CorruptMcap as exc:
            if not recover:
                raise CorruptMcap(f"{exc.reason}; add recover=true to ingest the readable part", file=up.filename) from None
            fixed = self.store.temp_path(".recovered.mcap")
            try:
                report = recover_file(source, fixed)
            except CorruptMcap as exc2:
                fixed.unlink(missing_ok=True)
                raise CorruptMcap(f"not recoverable: {exc2.reason}", file=up.filename) from None
            if report.messages == 0:
                fixed.unlink(missing_ok=True)
                raise CorruptMcap(f"not recoverable: no intact message ({report.describe()})", file=up.filename) from None
            warnings.append(report.describe())
            extra.update(recovered="true", recovery_reason=str(report.reason)[:2000],
                         recovery_chunks_dropped=str(report.chunks_dropped),
                         recovery_messages_dropped=str(report.messages_dropped),
                         recovery_bytes_dropped=str(report.bytes_dropped))
            source = fixed
        try:
            with open(tmp, "wb") as fh:
                writer = RunMcapWriter(fh)
                copy = rewrite(source, writer)
                if copy.problems:
                    raise BadUpload("; ".join(copy.problems), file=up.filename)
                writer.add_metadata("mrlab.run", {**meta.as_metadata(), **self._upload_meta(up), **extra})
                writer.finish()
        finally:
            if source != up.path:
                source.unlink(missing_ok=True)
        return extra, warnings

    @staticmethod
    def _upload_meta(up: AcceptedUpload) -> dict[str, str]:
        return {"upload_sha256": up.sha256, "upload_filename": up.filename, "upload_bytes": str(up.size_bytes)}

    def _commit(self, rid: str, up: AcceptedUpload, meta: RunMeta, final: Path, extra: dict[str, str]) -> None:
        """Upload, run, channels and the run's post-ingest jobs in one transaction."""
        with self.catalog.session() as s:
            upload = upload_row(s, up, self.store.data_dir)
            source = "scan" if up.fmt in ("dicom", "zip") else "upload"
            run = catalog_run(s, rid, final, meta=meta.as_metadata() | extra, source=source,
                              data_dir=self.store.data_dir, upload_id=upload.id)
            run.recovered = extra.get("recovered") == "true"
            if self.on_commit is not None:
                s.flush()
                self.on_commit(s, rid)
            fault("ingest.commit")
        fault("ingest.committed")
