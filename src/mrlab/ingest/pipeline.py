"""The ingest converters: an accepted upload (`AcceptedUpload`, stored under uploads/)
becomes one run MCAP in a temp file, by its format: tabular files parsed in blocks
(pyarrow), MCAP checked (recovered if asked) and rewritten, DICOM analysed. Publishing
the file and cataloguing it is the service's (`services.ingest.Ingestor`, through
`services.publish`). The run id derives from the upload's SHA-256, so the same bytes
twice give the same run; the default clock epoch of a relative-time upload is the time
its bytes were first accepted, so a resumed ingest writes the same file.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, cast

from mrlab.errors import BadUpload, CorruptMcap
from mrlab.ingest import early
from mrlab.ingest.columns import Profile, map_columns
from mrlab.ingest.limits import DEFAULT as DEFAULT_LIMITS
from mrlab.ingest.limits import Limits
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.sources import TABULAR, open_source
from mrlab.ingest.tabular import TimeBase, iter_frames
from mrlab.readahead import prefetch
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.tables import Upload
from mrlab.store.catalog.uploads import add_upload
from mrlab.store.files import LocalStore
from mrlab.store.mcap.writer import RunMcapWriter
from mrlab.store.writeback import WritebackFile

if TYPE_CHECKING:
    from mrlab.validate.stream import RunDigest

# zstd level 1: on sensor doubles it compresses within a few % of level 3, twice as fast
COMPRESSION_LEVEL = 1
SUFFIXES = {"csv": ".csv", "parquet": ".parquet", "jsonl": ".jsonl", "mat": ".mat", "mcap": ".mcap", "dicom": ".dcm", "zip": ".zip"}


def run_id_for(sha256: str) -> str:
    """Run id of an uploaded file: stable, so a re-upload finds its run."""
    return f"run_{sha256[:20]}"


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
    return add_upload(s, sha256=up.sha256, filename=up.filename, content_type=up.content_type,
                      size_bytes=up.size_bytes, path=str(up.path.relative_to(data_dir)),
                      created_at=datetime.fromtimestamp(up.accepted_ns / 1e9, UTC))



def upload_meta(up: AcceptedUpload) -> dict[str, str]:
    """What a run file records of the upload it came from."""
    return {"upload_sha256": up.sha256, "upload_filename": up.filename, "upload_bytes": str(up.size_bytes)}


@dataclass
class Written:
    """A run file written to its temp path, not yet published: its finished writer (whose
    summary is the file's), the metadata the ingest adds and the upload's warnings."""

    writer: RunMcapWriter
    extra: dict[str, str]
    warnings: list[str] = field(default_factory=list)


def write_run_file(up: AcceptedUpload, meta: RunMeta, tmp: Path, *, store: LocalStore, catalog: Catalog,
                   default_epoch_ns: int, profile: Profile | None = None, recover: bool = False,
                   limits: Limits = DEFAULT_LIMITS, digest: RunDigest | None = None) -> Written:
    """Convert an accepted upload into a run MCAP at `tmp` (by its format); BadUpload
    (or CorruptMcap) naming file, row and field if it cannot become a run. A tabular
    upload's blocks also feed `digest` (the post-ingest validation's figures, so it need
    not read the file back)."""
    if up.fmt in TABULAR:
        return write_tabular(up, meta, profile, tmp, default_epoch_ns=default_epoch_ns, limits=limits, digest=digest)
    if up.fmt == "mcap":
        return write_mcap(up, meta, tmp, store=store, recover=recover, profile=profile, limits=limits)
    if up.fmt in ("dicom", "zip"):
        from mrlab.ingest.scan import (
            write_scan_file,  # deferred: start-up time (issue 19), loads scipy only when used; mrlab.scan (scipy) only for scan uploads
        )

        warnings: list[str] = []
        extra, writer = write_scan_file(up.path, up.filename, meta, tmp, catalog=catalog, store=store, limits=limits,
                                        warnings=warnings)
        return Written(writer, extra, warnings)
    raise BadUpload(f"format {up.fmt!r} is not ingested", file=up.filename)


def _fed(frames: Iterator[dict], digest: RunDigest | None, tb: TimeBase) -> Iterator[dict]:
    """The blocks, each fed to `digest` first (in the parse thread: off the writer's)."""
    for block in frames:
        if digest is not None:
            if digest.t0_ns is None:
                digest.t0_ns = tb.t0_ns  # decided by the first block
            digest.feed(block)
        yield block


def write_tabular(up: AcceptedUpload, meta: RunMeta, profile: Profile | None, tmp: Path, *, default_epoch_ns: int,
                  limits: Limits = DEFAULT_LIMITS, digest: RunDigest | None = None) -> Written:
    """CSV, Parquet, JSONL, MAT: parsed in blocks, columns mapped to topics, SI, written;
    each block fed to `digest` if given (its `metadata` set to the file's)."""
    # `mrlab ingest` may have parsed these very bytes ahead while the service started (`ingest.early`)
    source = early.take(up.sha256, up.fmt, up.filename, limits, profile)
    if source is None:
        source = open_source(up.path, up.fmt, up.filename, limits)
    maps = map_columns(source.names, file=up.filename, profile=profile)
    tb = TimeBase(meta.clock_epoch_ns, default_epoch_ns=default_epoch_ns)
    fields: dict[str, set[str]] = {}
    with open(tmp, "wb") as fh:
        # the disk writes the file as it grows: the publish's fsync waits for the tail only
        writer = RunMcapWriter(cast(BinaryIO, WritebackFile(fh)), compression_level=COMPRESSION_LEVEL, threads=2)
        # parse (pyarrow) and encode/compress (numpy, zstd) overlap on two cores
        for frames in prefetch(_fed(iter_frames(source, maps, file=up.filename, timebase=tb), digest, tb), depth=2):
            for topic, frame in frames.items():
                writer.register_topic(topic)
                fields.setdefault(topic, set()).update(frame.columns)
            writer.write_frames(frames)
        extra = {"format": up.fmt, "clock_epoch_ns": str(tb.t0_ns), "time_absolute": str(tb.absolute).lower()}
        extra.update({f"fields:{t}": ",".join(sorted(f)) for t, f in fields.items()})
        record = {**meta.as_metadata(), **upload_meta(up), **extra}
        writer.add_metadata("mrlab.run", record)
        writer.finish()
    if digest is not None:
        digest.metadata = dict(record)
    return Written(writer, extra)


def write_mcap(up: AcceptedUpload, meta: RunMeta, tmp: Path, *, store: LocalStore, recover: bool,
               profile: Profile | None = None, limits: Limits = DEFAULT_LIMITS) -> Written:
    """An MCAP upload: checked (recovered up to its last intact chunk if `recover`) and
    rewritten with the run's metadata; a ROS 2 bag mapped to the robot's topics by the rig
    profile (`ingest.ros2`)."""
    # MCAP's checker, copier and the ROS 2 mapping load for MCAP uploads only (not on a CSV's start)
    from mrlab.ingest.ros2 import is_ros2, read_bag  # deferred: start-up time (issue 19), MCAP uploads only
    from mrlab.store.mcap.copy import rewrite  # deferred: start-up time (issue 19), MCAP uploads only
    from mrlab.store.mcap.recover import check  # deferred: start-up time (issue 19), MCAP uploads only
    from mrlab.store.mcap.recover import (
        recover as recover_file,  # deferred: start-up time (issue 19), MCAP uploads only
    )

    source = up.path
    warnings: list[str] = []
    extra = {"format": "mcap"}
    try:
        check(source, require_summary=False)  # a complete file without a summary is valid MCAP
    except CorruptMcap as exc:
        if not recover:
            raise CorruptMcap(f"{exc.reason}; add recover=true to ingest the readable part", file=up.filename) from None
        fixed = store.temp_path(".recovered.mcap")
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
        if is_ros2(source):
            frames, ros_extra, ros_warnings = read_bag(source, profile, file=up.filename, limits=limits)
            extra.update(ros_extra)
            extra.update({f"fields:{t}": ",".join(sorted(f.columns)) for t, f in frames.items()})
            with open(tmp, "wb") as fh:
                writer = RunMcapWriter(fh, compression_level=COMPRESSION_LEVEL, threads=2)
                writer.write_frames(frames)
                writer.add_metadata("mrlab.run", {**meta.as_metadata(), **upload_meta(up), **extra})
                writer.finish()
            return Written(writer, extra, warnings + ros_warnings)
        with open(tmp, "wb") as fh:
            writer = RunMcapWriter(fh)
            copy = rewrite(source, writer)
            if copy.problems:
                raise BadUpload("; ".join(copy.problems), file=up.filename)
            writer.add_metadata("mrlab.run", {**meta.as_metadata(), **upload_meta(up), **extra})
            writer.finish()
    finally:
        if source != up.path:
            source.unlink(missing_ok=True)
    return Written(writer, extra, warnings)
