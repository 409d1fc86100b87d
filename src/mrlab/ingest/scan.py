"""Scanner uploads: DICOM (file or zip) of one robot configuration becomes a scan run.

Images go into the MCAP as `foxglove.RawImage` on /scanner/image, the per-configuration
SNR and geometry as `mrlab.ScanSummary` on /scanner/summary (with the evidence the M
checks read, `scan.evidence`), the protocol fields as metadata. A robot configuration
(bedside, in bore, actuating) names its baseline run; the SNR change and distortion then
come from both scans, which must share one protocol. A validation, and a robot scan's
ingest, read a scan run's analysis back from its MCAP (`analysis_of_run`); only a file
written before the evidence was kept has its DICOM upload parsed again."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import threading
import time
import zipfile
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from mrlab import topic_names
from mrlab.errors import BadUpload, MrlabError
from mrlab.ingest.arrange import arrange
from mrlab.ingest.limits import DEFAULT as DEFAULT_LIMITS
from mrlab.ingest.limits import Limits
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.scan_record import scan_record
from mrlab.scan import analyse_scan, ensure_same_acquisition, load_dicom, scan_messages
from mrlab.scan.acquisition import Acquisition
from mrlab.scan.checks import CheckedScan
from mrlab.scan.evidence import ScanEvidence, from_message
from mrlab.schemas import registry
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import find_run
from mrlab.store.catalog.uploads import upload_by_id
from mrlab.store.mcap.reader import read_raw_messages
from mrlab.store.mcap.writer import RunMcapWriter

log = logging.getLogger(__name__)

ARCHIVE_MEMBERS = 20_000  # a zip's entries: its central directory is read whole


def check_archive(path, filename: str, limits: Limits = DEFAULT_LIMITS) -> None:
    """Refuse a zip whose members inflate past the byte or ratio bound, from its central
    directory alone (nothing inflated: Python's zipfile never reads a member past its
    stated size, so the stated sizes bound the work)."""
    with contextlib.ExitStack() as stack:
        if hasattr(path, "read"):  # an open binary file (tests, the validation re-read)
            fh = path
            stack.callback(fh.seek, fh.tell())
            fh.seek(0)
        else:
            fh = stack.enter_context(open(path, "rb"))
        head = fh.read(132)
        if not head.startswith(b"PK\x03\x04") or head[128:132] == b"DICM":  # DICOM magic wins (scan.dicom)
            return
        stored = max(1, fh.seek(0, 2))
        # the end record: the entry count before the directory is parsed (zipfile's private
        # helpers, which typeshed does not declare; the public API reads the whole directory)
        try:
            end = zipfile._EndRecData(fh)  # type: ignore[attr-defined]
        except OSError:
            end = None
        total = end[zipfile._ECD_ENTRIES_TOTAL] if end else 0  # type: ignore[attr-defined]
        if total > ARCHIVE_MEMBERS:
            raise BadUpload(f"zip holds {total} entries, more than {ARCHIVE_MEMBERS}", file=filename)
        try:
            infos = zipfile.ZipFile(fh).infolist()
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
            raise BadUpload(f"corrupt zip archive: {exc}", file=filename) from None
    limits.check_inflated(sum(i.file_size for i in infos), stored, file=filename, what="zip archive")
    for info in infos:
        limits.check_inflated(info.file_size, max(1, info.compress_size), file=f"{filename}:{info.filename}",
                              what="zip member")


def analyse_upload(path, filename: str, configuration: str, limits: Limits = DEFAULT_LIMITS):
    """Load, arrange and analyse one configuration's DICOM upload (scan.ScanAnalysis)."""
    return analyse_upload_full(path, filename, configuration, limits)[0]


def analyse_upload_full(path, filename: str, configuration: str, limits: Limits = DEFAULT_LIMITS):
    """(ScanAnalysis, warnings, notes): the archive's bounds checked, duplicates dropped
    and named, repeated acquisitions of one series split into the pair (`ingest.arrange`).
    An upload file's analysis is kept (a few, by file identity) for what still parses
    uploads: a retried ingest of the same bytes and the fallback of `analysis_of_run` for
    run files written before the evidence was kept (everything else reads the run file)."""
    key = _identity(path, filename, configuration, limits)
    hit = None
    if key is not None:
        with _ANALYSES_LOCK:
            hit = _ANALYSES.get(key)
            if hit is not None:
                _ANALYSES.move_to_end(key)
    if hit is not None:
        return hit[0], list(hit[1]), list(hit[2])
    check_archive(path, filename, limits)
    series, warnings, notes = arrange(load_dicom(path, name=filename))
    analysis = analyse_scan(series, configuration)
    if key is not None:
        with _ANALYSES_LOCK:
            _ANALYSES[key] = (analysis, tuple(warnings), tuple(notes))
            while len(_ANALYSES) > ANALYSES_KEPT:
                _ANALYSES.popitem(last=False)
    return analysis, warnings, notes


ANALYSES_KEPT = 4  # scan analyses kept in memory (each holds its series' pixels: a few MB)
_ANALYSES: OrderedDict[tuple, tuple] = OrderedDict()
_ANALYSES_LOCK = threading.Lock()


def _identity(path, filename: str, configuration: str, limits: Limits) -> tuple | None:
    """What an analysis depends on: the file (path, inode, size, mtime), its name (the
    warnings name it), the configuration and the bounds; None for an open file object."""
    if hasattr(path, "read"):
        return None
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (str(Path(path).resolve()), st.st_ino, st.st_size, st.st_mtime_ns, filename, configuration, limits)


def read_scan_evidence(mcap_path: Path) -> tuple[ScanEvidence | None, str]:
    """(the evidence kept in a scan run's /scanner/summary, "") or (None, why not): no
    readable summary message, or one written before the evidence was kept."""
    try:
        found = list(read_raw_messages(mcap_path, topic_names.SCANNER_SUMMARY))
    except MrlabError as exc:
        return None, f"its file has no readable {topic_names.SCANNER_SUMMARY}: {exc}"
    if not found:
        return None, f"its file has no {topic_names.SCANNER_SUMMARY} message"
    summary = registry().message_class("mrlab.ScanSummary").FromString(found[-1][1])
    evidence = from_message(summary)
    if evidence is None:
        return None, (f"its {topic_names.SCANNER_SUMMARY} was written without the scan evidence "
                      f"(version {summary.evidence.version}; a file from before it was kept)")
    return evidence, ""


def analysis_of_run(mcap_path: Path, configuration: str,
                    upload: Callable[[], tuple[Path, str]] | None) -> tuple[CheckedScan | None, str]:
    """What the M checks read of a scan run, and "" or why it came from elsewhere: the
    evidence kept in its MCAP; else (an older file) its DICOM upload analysed again
    (`upload()` fetches it: path, file name), logged with the reason; (None, reason) when
    there is neither."""
    evidence, why = read_scan_evidence(mcap_path)
    if evidence is not None:
        return evidence, ""
    if upload is None:
        return None, f"no scan analysis: {why}, and the run has no stored DICOM upload to analyse again"
    log.info("scan run file %s: %s; its DICOM upload is analysed again", Path(mcap_path).name, why)
    path, filename = upload()
    return analyse_upload(path, filename, configuration), f"{why}; its DICOM upload was analysed again"


def baseline_analysis(catalog: Catalog, store, baseline_run: str) -> CheckedScan:
    """The baseline scan run's analysis, from its run file (its upload, kept under
    uploads/, is analysed again only for a file from before the evidence was kept)."""
    with catalog.session() as s:
        run = find_run(s, baseline_run)
        if run is None or run.upload_id is None:
            raise BadUpload(f"baseline run {baseline_run!r} is not a stored scan upload", field="baseline_run")
        up = upload_by_id(s, run.upload_id)
        meta = json.loads(run.metadata_json or "{}")
        mcap_key = run.mcap_path
        up_key, up_name = (up.path, up.filename) if up is not None else (None, "")
    if meta.get("configuration") != "baseline":
        raise BadUpload(f"run {baseline_run!r} is a {meta.get('configuration')!r} scan, not a baseline", field="baseline_run")
    fetch = (lambda: (store.local(up_key), up_name)) if up_key is not None else None
    analysis, why = analysis_of_run(store.local(mcap_key), "baseline", fetch)
    if analysis is None:
        raise BadUpload(f"baseline run {baseline_run!r}: {why}", field="baseline_run")
    return analysis


def write_scan_run(path: Path, filename: str, meta: RunMeta, tmp: Path, *, catalog: Catalog, store,
                   limits: Limits = DEFAULT_LIMITS, warnings: list[str] | None = None) -> dict[str, str]:
    """Analyse the upload and write the scan run MCAP to `tmp`; returns extra metadata
    (with the results record as `scan_summary`, JSON) and appends the analysis's
    warnings (duplicates, by name) to `warnings`."""
    return write_scan_file(path, filename, meta, tmp, catalog=catalog, store=store, limits=limits,
                           warnings=warnings)[0]


def write_scan_file(path: Path, filename: str, meta: RunMeta, tmp: Path, *, catalog: Catalog, store,
                    limits: Limits = DEFAULT_LIMITS,
                    warnings: list[str] | None = None) -> tuple[dict[str, str], RunMcapWriter]:
    """`write_scan_run`, also handing back the finished writer (its summary is the file's)."""
    configuration = meta.configuration or "baseline"
    if configuration != "baseline" and not meta.baseline_run:
        raise BadUpload(f"a {configuration!r} scan needs baseline_run: the run id of the no-robot scan",
                        field="baseline_run", file=filename)
    analysis, found, notes = analyse_upload_full(path, filename, configuration, limits)
    if warnings is not None:
        warnings.extend(found)
    baseline = None
    if configuration != "baseline":
        baseline = baseline_analysis(catalog, store, meta.baseline_run)
        ensure_same_acquisition(baseline.series[0], analysis.series[0], what="baseline and robot scan")
    reg = registry()
    messages = scan_messages(analysis, baseline, fallback_t0_ns=meta.clock_epoch_ns or time.time_ns())
    proto = analysis.series[0].acquisition
    extra = {"format": "dicom", "kind": "mr_scan", "configuration": configuration,
             "clock_epoch_ns": str(min(t for _, t, _ in messages)),
             "scan_protocol": json.dumps(_plain(proto), sort_keys=True),
             "scan_summary": json.dumps(scan_record(analysis, baseline, warnings=found, notes=notes),
                                        allow_nan=False)}
    with open(tmp, "wb") as fh:
        w = RunMcapWriter(fh)
        for topic, t_ns, fields in messages:
            spec = reg.spec(topic)
            cls = reg.message_class(spec.message)
            if topic == topic_names.SCANNER_IMAGE:
                msg = cls(width=fields["width"], height=fields["height"], encoding=fields["encoding"],
                          step=fields["step"], data=fields["data"], frame_id=fields.get("frame_id", ""))
                msg.timestamp.FromNanoseconds(t_ns)
            else:
                known = {f.name for f in cls.DESCRIPTOR.fields}
                msg = cls(**{k: v for k, v in fields.items() if k in known and v is not None})
            w.write_message(w.register_topic(topic), t_ns, msg.SerializeToString())
        w.add_metadata("mrlab.run", {**meta.as_metadata(), **extra})
        w.finish()
    return extra, w


def _plain(acq: Acquisition) -> dict[str, object]:
    """The acquisition as JSON-ready fields (tuples as lists)."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(acq).items()}
