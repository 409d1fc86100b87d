"""Validating stored runs: load the MCAP, find the baseline, run the pure engine
(`mrlab.validate`), keep the result in the catalog and as verdict events in a sidecar
MCAP (`runs/<id>.verdicts.mcap`) that dashboards show at their time windows."""

from __future__ import annotations

import contextlib
import logging
import math
import threading
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy.orm import Session

from mrlab import topic_names
from mrlab.kinds import KINDS
from mrlab.schemas import registry
from mrlab.signals import RunSignals, TopicFrame
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.lite import baseline_id, meta_digest
from mrlab.store.catalog.records import validation_dict
from mrlab.store.catalog.runs import get_run, mended_fields, run_metadata, sql_scalar
from mrlab.store.catalog.tables import Run
from mrlab.store.catalog.uploads import upload_by_id
from mrlab.store.catalog.validations import cached_validation, save_validation
from mrlab.store.files import LocalStore
from mrlab.store.mcap.writer import RunMcapWriter
from mrlab.store.runfile import iter_run_blocks, load_run, verdicts_sidecar
from mrlab.validate.spec_files import file_digest

if TYPE_CHECKING:  # the spec and the verdicts load only when a validation runs
    from mrlab.validate.spec import Spec
    from mrlab.validate.stream import RunDigest, RunSummary
    from mrlab.validate.verdict import ValidationResult

log = logging.getLogger(__name__)
STREAM_BLOCK_NS = 300 * 10**9  # a re-validation reads the run five minutes at a time (~40 MB at 1 kHz, 4 topics)


def spec_digest(spec: Spec) -> str:
    """SHA-256 of the spec file text: a verdict is cached per (run, exact spec)."""
    return file_digest(spec.source) if spec.source else spec.version


@dataclass(frozen=True)
class Validation:
    """A run's validation as the service returns it: the stored validation's fields, its
    verdict rows (as their JSON records, `store.catalog.records.validation_dict`), whether
    it came from the cache and the baseline it was judged against (a new one only)."""

    id: int
    run_id: str
    spec_version: str
    spec_digest: str | None
    kind: str | None
    kind_detected: bool
    detection_reason: str | None
    status: str
    status_reason: str | None
    counts: dict[str, int]
    created_at: str
    verdicts: list[dict[str, Any]]
    cached: bool
    baseline_run: str | None = None

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Validation:
        """From the JSON record (a stored validation's, or the light path's cached one)."""
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})

    def to_json(self) -> dict[str, Any]:
        """The REST and CLI document (`ValidationOut`); `baseline_run` only when set."""
        out = asdict(self)
        if out["baseline_run"] is None:
            del out["baseline_run"]
        return out


def _mend(signals: RunSignals, meta: dict[str, str], mended: set[str]) -> None:
    """The catalog holds the run's metadata as mended; the file keeps what was uploaded."""
    signals.metadata.update({k: v for k, v in meta.items() if k in mended or k not in signals.metadata})
    for key in mended - set(meta):
        signals.metadata.pop(key, None)


class Validator:
    """Validates catalogued runs; shared by REST, CLI, ingest hooks and nightly reports."""

    def __init__(self, catalog: Catalog, store: LocalStore) -> None:
        self.catalog = catalog
        self.store = store
        self._specs: dict[tuple[str | None, tuple[tuple[str, int], ...]], tuple[Spec, str]] = {}
        self._offered: dict[str, RunDigest] = {}  # run id -> the figures its ingest gathered (this thread's run)
        self._offered_lock = threading.Lock()

    # -- streamed validation (the ingest's blocks, no read of the file just written) --------
    def digest_for(self, kind: str | None, spec_version: str | None) -> RunDigest | None:
        """A digest for an ingest to feed: per-topic figures for the every-kind checks and
        the whole series of the topics the kind's checks read (`engine.whole_series_topics`);
        None when the kind is unknown (recognising it reads every signal)."""
        if kind not in KINDS:
            return None
        from mrlab.validate.engine import (
            whole_series_topics,  # deferred: start-up time (issue 19), the validate stack (kinematics, analysis, checks) loads on a command's first validation
        )
        from mrlab.validate.stream import (
            RunDigest,  # deferred: start-up time (issue 19), the validate stack (kinematics, analysis, checks) loads on a command's first validation
        )

        spec, digest = self.spec(spec_version)
        keep = whole_series_topics(spec, kind)
        topics = registry().topics

        def order(topic: str) -> list[str]:  # the reader's column order (the message's fields)
            return [f.name for f in topics[topic].fields] if topic in topics else []

        d = RunDigest(keep=keep if keep is not None else topics, field_order=order)
        d.plan = (kind, digest)  # type: ignore[attr-defined]  # what it was gathered for
        return d

    def _read_streamed(self, path: Path, spec_version: str | None, kind: str | None) -> tuple[RunSignals, RunSummary] | None:
        """The run file read block by block into a digest (bounded by a block, the kept
        topics and one interval per sample), for a run of known kind; else None."""
        d = self.digest_for(kind, spec_version)
        if d is None:
            return None
        events: list[dict[str, Any]] = []
        t0_ns, metadata = 0, {}
        for block in iter_run_blocks(path, block_ns=STREAM_BLOCK_NS):
            if d.t0_ns is None:
                t0_ns, metadata = block.t0_ns, block.metadata
                d.t0_ns = t0_ns
            d.feed(block.topics)
            events += block.events
        if d.t0_ns is None:  # no message at all: the whole read says what there is
            return None
        signals = RunSignals(topics=d.kept(), t0_ns=t0_ns, events=events, metadata=dict(metadata))

        def load_topic(topic: str) -> TopicFrame:
            return load_run(path, topics=[topic]).topics[topic]

        return signals, d.summary(load_topic)

    @contextlib.contextmanager
    def offered(self, run_id: str, digest: RunDigest | None) -> Iterator[None]:
        """While inside, a validation of `run_id` under the digest's spec and kind uses
        `digest` instead of reading the run's file."""
        if digest is None:
            yield
            return
        with self._offered_lock:
            self._offered[run_id] = digest
        try:
            yield
        finally:
            with self._offered_lock:
                self._offered.pop(run_id, None)

    def _streamed(self, run_id: str, digest: str, kind: str | None, meta: dict[str, str],
                  path: Path) -> tuple[RunSignals, RunSummary] | None:
        """(kept topics, summary) from the digest offered for this run if it was gathered
        under this spec for this kind; None to read the file."""
        with self._offered_lock:
            d = self._offered.pop(run_id, None)
        if d is None:
            return None
        want = kind if kind is not None else meta.get("kind")
        if getattr(d, "plan", None) != (want, digest) or d.metadata.get("kind") != meta.get("kind"):
            return None
        signals = RunSignals(topics=d.kept(), t0_ns=d.t0_ns or 0, metadata=dict(d.metadata))

        def load_topic(topic: str) -> TopicFrame:
            return load_run(path, topics=[topic]).topics[topic]

        return signals, d.summary(load_topic)

    def spec(self, version: str | None) -> tuple[Spec, str]:
        """(spec, digest) of `version` (latest if None), parsed once per file change."""
        from mrlab.validate import (
            specs_dir,  # deferred: start-up time (issue 19), the validate stack (kinematics, analysis, checks) loads on a command's first validation
        )

        d = specs_dir()
        stamp = tuple((p.name, p.stat().st_mtime_ns) for p in sorted(d.glob("v*.toml")))
        key = (version, stamp)
        hit = self._specs.get(key)
        if hit is None:
            from mrlab.validate import (
                load_spec,  # deferred: start-up time (issue 19), the validate stack (kinematics, analysis, checks) loads on a command's first validation
            )

            spec = load_spec(version)
            hit = self._specs[key] = (spec, spec_digest(spec))
        return hit

    def validate(self, run_id: str, *, spec_version: str | None = None, force: bool = False,
                 in_save: Callable[[Session], None] | None = None) -> Validation:
        """The run's validation under `spec_version` (latest if None); cached unless `force`
        (a cached verdict is returned without importing the checks and their scipy stack).
        `in_save(s)` adds to the transaction that saves a new validation (a job's end)."""
        spec, digest = self.spec(spec_version)
        with self.catalog.session() as s:
            run = get_run(s, run_id)
            meta = run_metadata(run)
            kind = run.kind if not run.kind_detected else None
            baseline_id = self._baseline_id(s, run, meta)
            inputs = meta_digest(meta, kind, baseline_id)
            if not force:
                hit = cached_validation(s, run_id, spec.version, digest, inputs)
                if hit is not None:
                    return Validation.from_json(validation_dict(hit) | {"cached": True})
            mended = mended_fields(s, run_id)
            source = self._source(s, run)  # read in this transaction: the run's file and upload
        streamed = None
        if source[1] is None:  # not a scan run: from the ingest's digest, else the file block by block
            streamed = self._streamed(run_id, digest, kind, meta, source[0]) or \
                self._read_streamed(source[0], spec_version, kind if kind is not None else meta.get("kind"))
        signals, summary = streamed if streamed is not None else (self._load(*source), None)
        _mend(signals, meta, mended)
        baseline = self._signals(baseline_id) if baseline_id is not None else None
        from mrlab.validate import (
            validate_run,  # deferred: start-up time (issue 19), the validate stack (kinematics, analysis, checks) loads on a command's first validation
        )
        from mrlab.validate.stream import (
            NotKept,  # deferred: start-up time (issue 19), the validate stack (kinematics, analysis, checks) loads on a command's first validation
        )

        try:
            result = validate_run(signals, spec, kind=kind, baseline=baseline, summary=summary)
        except NotKept as exc:  # a check read a series it does not declare: judged on the whole run instead
            log.warning("streamed validation of %s fell back to reading the run: %s", run_id, exc)
            signals = self._load(*source)
            _mend(signals, meta, mended)
            result = validate_run(signals, spec, kind=kind, baseline=baseline)
        self._write_sidecar(run_id, signals.t0_ns, result)
        with self.catalog.session() as s:
            v = save_validation(s, run_id, result, digest, inputs)
            s.flush()
            out = validation_dict(v)
            if in_save is not None:
                in_save(s)
        return Validation.from_json(out | {"cached": False, "baseline_run": baseline_id or None})

    def _signals(self, run_id: str) -> RunSignals:
        """The run's columns; a scan run also gets its image analysis attached (M1-M3)."""
        with self.catalog.session() as s:
            source = self._source(s, get_run(s, run_id))
        return self._load(*source)

    def _source(self, s: Session, run: Run) -> tuple[Path, tuple[str | None, str] | None, str]:
        """What loading `run` needs: its file, for a scan run its DICOM upload (store key
        or None, name; fetched only if its file predates the scan evidence) and its
        configuration."""
        scan = None
        if run.source == "scan":
            upload = upload_by_id(s, run.upload_id) if run.upload_id else None
            scan = (upload.path, upload.filename) if upload is not None else (None, "")
        return self.store.local(run.mcap_path), scan, run_metadata(run).get("configuration", "baseline")

    def _load(self, path: Path, scan: tuple[str | None, str] | None, configuration: str) -> RunSignals:
        """The run's columns; a scan run's analysis (M1-M3) is read back from its file
        (`ingest.scan.analysis_of_run`; its upload is parsed only for an older file)."""
        signals = load_run(path)
        if scan is not None:
            from mrlab.ingest.scan import (
                analysis_of_run,  # deferred: start-up time (issue 19), the DICOM stack (pydicom) for scan runs only
            )

            key, filename = scan
            fetch = (lambda: (self.store.local(key), filename)) if key is not None else None
            analysis, why = analysis_of_run(path, configuration, fetch)
            if analysis is not None:
                signals.attachments["scan_analysis"] = analysis
            else:
                signals.attachments["scan_analysis_missing"] = why
        return signals

    @staticmethod
    def _baseline_id(s: Session, run: Run, meta: dict[str, str]) -> str | None:
        """The run's baseline (the rule and its SQL: `store.catalog.lite.baseline_id`)."""
        return baseline_id(sql_scalar(s), run, {t.tag for t in run.tags}, meta)

    def _write_sidecar(self, run_id: str, t0_ns: int, result: ValidationResult) -> Path:
        """Verdicts as /validation/verdicts messages at their windows' start times."""
        reg = registry()
        cls = reg.message_class("mrlab.Verdict")
        final = verdicts_sidecar(self.store.run_path(run_id))
        with self.store.writing(final, replace=True) as fh:  # a re-validation replaces it
            w = RunMcapWriter(fh)
            cid = w.register_topic(topic_names.VALIDATION_VERDICTS)
            rows = []
            for v in result.verdicts:
                start = v.window_start_s if math.isfinite(v.window_start_s) else 0.0
                rows.append((t0_ns + int(round(start * 1e9)), cls(**v.message_fields()).SerializeToString()))
            for t, data in sorted(rows, key=lambda r: r[0]):
                w.write_message(cid, t, data)
            w.add_metadata("mrlab.validation", {"run_id": run_id, "spec_version": result.spec_version,
                                                "status": result.status})
            w.finish()
        return final
