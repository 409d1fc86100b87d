"""The ingest pipeline: an accepted upload becomes one MCAP run in the catalog.

Steps: recognise the format by content; parse in blocks (tabular) or check and rewrite
(MCAP); write `runs/<id>.mcap` through a temp file (fsync, rename); then commit the
catalog (upload, run, channels) in one transaction. A failure leaves no half run: the
temp file is deleted and nothing in the catalog changes. The same bytes twice give the
same run (the run id derives from the upload's SHA-256).
"""

from __future__ import annotations

import hashlib
import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, TypeVar

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from mrlab.errors import BadUpload
from mrlab.ingest.columns import Profile, map_columns
from mrlab.ingest.limits import DEFAULT as DEFAULT_LIMITS, Limits
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.sources import TABULAR, detect_format, open_source
from mrlab.ingest.tabular import TimeBase, iter_frames
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.models import Run, Upload
from mrlab.store.catalog.runs import catalog_run
from mrlab.store.files import LocalStore, sha256_file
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

    worker = threading.Thread(target=produce, name="mrlab-parse", daemon=True)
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



def upload_row(s, up: AcceptedUpload, data_dir: Path) -> Upload:
    """The catalog row of an accepted upload (one per checksum), added if new."""
    upload = s.scalar(select(Upload).where(Upload.sha256 == up.sha256))
    if upload is None:
        upload = Upload(id=f"up_{up.sha256[:20]}", sha256=up.sha256, filename=up.filename,
                        content_type=up.content_type, size_bytes=up.size_bytes,
                        path=str(up.path.relative_to(data_dir)))
        s.add(upload)
        s.flush()
    return upload

class Ingestor:
    """Turns uploads into runs; one per service, shared by REST, CLI and jobs."""

    def __init__(self, catalog: Catalog, store: LocalStore, *, on_run: Callable[[str], None] | None = None,
                 limits: Limits = DEFAULT_LIMITS) -> None:
        self.catalog = catalog
        self.store = store
        self.limits = limits  # bounds on what one upload's content may cost
        self.on_run = on_run  # called with the run id after each new run (auto-validation)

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
        if self.store.exists(self.store.key_of(final)):
            tmp.unlink(missing_ok=True)
        else:
            self.store.publish(tmp, final)
        return AcceptedUpload(final, filename, content_type, sha, size, fmt)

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
        """Forget an upload that was rejected (never catalogued)."""
        with self.catalog.session() as s:
            known = s.scalar(select(Upload).where(Upload.sha256 == up.sha256))
        if known is None:
            self.store.remove(self.store.key_of(up.path))

    # -- ingesting ---------------------------------------------------------------

    def ingest(self, up: AcceptedUpload, meta: RunMeta, *, profile: Profile | None = None, recover: bool = False) -> IngestResult:
        """Ingest an accepted upload; BadUpload (4xx) if it cannot become a run."""
        rid = run_id_for(up.sha256)
        if self.existing_run(up.sha256):
            return IngestResult(rid, created=False)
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
            self.store.publish(tmp, final)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        try:
            created = self._commit(rid, up, meta, final, extra)
        except BaseException:
            if not self.existing_run(up.sha256):
                self.store.remove(self.store.key_of(final))
            raise
        if created and self.on_run is not None:
            try:
                self.on_run(rid)
            except Exception as exc:  # validation must never lose an accepted run
                log.exception("post-ingest hook failed for %s", rid)
                warnings.append(f"automatic validation failed: {exc}")
        return IngestResult(rid, created=created, warnings=warnings)

    def _write_tabular(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, tmp: Path) -> dict[str, str]:
        source = open_source(up.path, up.fmt, up.filename, self.limits)
        maps = map_columns(source.names, file=up.filename, profile=profile)
        tb = TimeBase(meta.clock_epoch_ns, default_epoch_ns=time.time_ns() // 10**9 * 10**9)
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
        from mrlab.errors import CorruptMcap
        from mrlab.store.mcap.copy import rewrite
        from mrlab.store.mcap.recover import check, recover as recover_file

        source = up.path
        warnings: list[str] = []
        extra = {"format": "mcap"}
        try:
            check(source)
        except CorruptMcap as exc:
            if not recover:
                raise CorruptMcap(f"{exc.reason}; add recover=true to ingest the readable part", file=up.filename) from None
            fixed = self.store.temp_path(".recovered.mcap")
            try:
                report = recover_file(source, fixed)
            except CorruptMcap as exc2:
                fixed.unlink(missing_ok=True)
                raise CorruptMcap(f"not recoverable: {exc2.reason}", file=up.filename) from None
            warnings.append(f"recovered {report.messages} messages; dropped {report.bytes_dropped} bytes: {report.reason}")
            extra.update(recovered="true", recovery_reason=str(report.reason))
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

    def _commit(self, rid: str, up: AcceptedUpload, meta: RunMeta, final: Path, extra: dict[str, str]) -> bool:
        try:
            with self.catalog.session() as s:
                upload = upload_row(s, up, self.store.data_dir)
                source = "scan" if up.fmt in ("dicom", "zip") else "upload"
                run = catalog_run(s, rid, final, meta=meta.as_metadata() | extra, source=source,
                                  data_dir=self.store.data_dir, upload_id=upload.id)
                run.recovered = extra.get("recovered") == "true"
            return True
        except IntegrityError:
            if self.existing_run(up.sha256):  # a concurrent upload of the same bytes won
                return False
            raise
