"""The service wiring: catalog, run store, ingestor and background jobs, built from
Settings. Shared by the REST app and the CLI so both take the same code path."""

from __future__ import annotations

import functools

import json
import logging
import os
import threading
import uuid
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from sqlalchemy import select

from mrlab.errors import BadUpload, MrlabError, NotFound, bounded, clip
from mrlab.ingest.columns import Profile
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.pipeline import AcceptedUpload, IngestResult, Ingestor, upload_row
from mrlab.ingest.pool import IngestPool
from mrlab.settings import Settings
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.models import Job, Upload
from mrlab.store.catalog.tokens import create_token, list_tokens
from mrlab.store.files import open_store
from mrlab.store.runfile import verdicts_sidecar
from mrlab.validation import Validator

log = logging.getLogger(__name__)
INGEST_ATTEMPTS = 3  # starts of one durable ingest job; a job the service died in this often is refused


class Services:
    """Everything a request or a command needs, created once per process."""

    def __init__(self, settings: Settings) -> None:
        from mrlab.store.private import make_private

        self.settings = settings
        make_private(settings.data_dir)  # 0700/0600 for what exists and (umask 0077) all it creates
        self.store = open_store(settings.data_dir, settings.store_url)
        self.catalog = Catalog(settings.catalog_url)
        self.ingestor = Ingestor(self.catalog, self.store, on_run=self._after_ingest, limits=settings.ingest_limits())
        self._jobs = ThreadPoolExecutor(max_workers=2, thread_name_prefix="mrlab-job")
        self.ingest_pool = IngestPool(settings.ingest_workers, nice=settings.ingest_nice)  # uploads and jobs: at most this many at once
        self._lock = threading.Lock()
        self.validator = Validator(self.catalog, self.store)
        self._sessions = None
        self.post_ingest: list[Callable[[str], None]] = []
        if settings.auto_validate:
            self.post_ingest.append(self.auto_validate)

    @functools.cached_property
    def ticket_key(self) -> bytes:
        """The key signing viewer tickets (mrlab.api.tickets)."""
        from mrlab.api.tickets import load_key

        return load_key(self.settings.secret_key, self.settings.data_dir)

    # -- life cycle --------------------------------------------------------------

    def startup(self) -> dict:
        """Clean partial files of an interrupted process and resume accepted jobs."""
        removed = self.store.clean_tmp()
        if removed:
            self._record_recovery({"event": "cleaned_partial_files", "files": removed,
                                   "why": "left by an interrupted ingest or session (never catalogued)"})
        orphans = self._orphans()
        for key in orphans:
            self.store.remove(key)
        if orphans:
            self._record_recovery({"event": "removed_orphan_files", "files": orphans,
                                   "why": "published but never catalogued: the process died before the "
                                          "catalog commit, so no client was told of them"})
        resumed = []
        with self.catalog.session() as s:
            pending = s.scalars(select(Job).where(Job.status.in_(("queued", "running")), Job.kind == "ingest")).all()
            for job in pending:
                job.status = "queued"
                resumed.append(job.id)
        for jid in resumed:
            self._jobs.submit(self._run_ingest_job, jid)
        recovered = [run_id for _, run_id in self.recover_sessions()]
        return {"cleaned": removed, "orphans": orphans, "resumed_jobs": resumed, "recovered_sessions": recovered}

    def recover_sessions(self, by: str = "service start-up") -> list[tuple[str, str]]:
        """Sessions a killed process left (not live in any process): recovered up to their
        last flush, catalogued and validated, each recorded in recovery.log; (session, run) ids."""
        recovered = []
        for orphan in self.sessions.recover_orphans():
            run_id = self.catalogue_session(orphan.session_id, orphan.mcap_path, orphan.metadata)
            recovered.append((orphan.session_id, run_id))
            self._record_recovery({"event": "recovered_session", "session": orphan.session_id, "run": run_id,
                                   "from": str(orphan.source_path), "by": by,
                                   "why": "the process died during a live session; the file was recovered "
                                          "up to its last flushed chunk"})
        return recovered

    def _orphans(self) -> list[str]:
        """Local run and upload files that no catalog row (run, upload, pending job) names."""
        from mrlab.store.catalog.models import Run

        with self.catalog.session() as s:
            runs = {r for (r,) in s.execute(select(Run.mcap_path))}
            uploads = {u for (u,) in s.execute(select(Upload.path))}
        known = runs | uploads | {verdicts_sidecar(p) for p in runs}
        found = []
        for d in (self.store.runs_dir, self.store.uploads_dir):
            for p in d.iterdir():
                if p.is_file() and self.store.key_of(p) not in known:
                    found.append(self.store.key_of(p))
        return sorted(found)

    @property
    def sessions(self):
        """The live-session manager (one robot at a time), created on first use."""
        if self._sessions is None:
            from mrlab.session.manager import SessionManager

            self._sessions = SessionManager(self.store.runs_dir, on_finished=self.catalogue_session,
                                            heartbeat_timeout_s=self.settings.session_heartbeat_timeout_s)
        return self._sessions

    def catalogue_session(self, session_id: str, mcap_path: Path, metadata: dict[str, str]) -> str:
        """A finished (or recovered) session file becomes a run; called from the session thread."""
        from mrlab.simulation import new_run_id
        from mrlab.store.catalog.runs import catalog_run

        run_id = new_run_id()
        final = self.store.publish(Path(mcap_path), self.store.run_path(run_id))
        meta = {**metadata, "session_id": session_id}
        with self.catalog.session() as s:
            run = catalog_run(s, run_id, final, meta=meta, source="session", data_dir=self.store.data_dir)
            run.recovered = metadata.get("recovered") == "true"
        self._after_ingest(run_id)
        return run_id

    def run_of_session(self, session_id: str) -> str | None:
        """The run a finished session became, if any."""
        from mrlab.store.catalog.models import Run

        with self.catalog.session() as s:
            for run in s.scalars(select(Run).where(Run.source == "session")):
                if json.loads(run.metadata_json or "{}").get("session_id") == session_id:
                    return run.id
        return None

    def shutdown(self) -> None:
        if self._sessions is not None:
            self._sessions.shutdown()
        self._jobs.shutdown(wait=True, cancel_futures=False)
        self.ingest_pool.shutdown()
        self.catalog.dispose()

    def _record_recovery(self, entry: dict) -> None:
        entry = {"at": datetime.now(timezone.utc).isoformat(), **entry}
        with open(self.settings.data_dir / "recovery.log", "a") as fh:
            fh.write(json.dumps(entry) + "\n")
        log.warning("recovery: %s", entry)

    def ensure_admin_token(self) -> Path | None:
        """On a fresh catalog, create one admin token and write it to data/admin-token (0600)."""
        if list_tokens(self.catalog):
            return None
        bearer, _ = create_token(self.catalog, "admin", ["admin"])
        path = self.settings.data_dir / "admin-token"
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(bearer + "\n")
        os.chmod(path, 0o600)
        return path

    # -- ingest ------------------------------------------------------------------

    def auto_validate(self, run_id: str) -> None:
        """Validate a new run under the configured (or latest) spec; never fails the ingest."""
        try:
            self.validator.validate(run_id, spec_version=self.settings.spec_version)
        except MrlabError as exc:
            log.warning("automatic validation of %s failed: %s", run_id, exc)

    def _after_ingest(self, run_id: str) -> None:
        for hook in self.post_ingest:
            hook(run_id)

    def ingest_now(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None = None, *, recover: bool = False) -> IngestResult:
        """Ingest in this thread; on a bad upload the upload is discarded and the error raised."""
        try:
            return self.ingest_pool.run(lambda: self.ingestor.ingest(up, meta, profile=profile, recover=recover),
                                        size_bytes=up.size_bytes)
        except MrlabError:
            self.ingestor.discard(up)
            raise

    def ingest_later(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None = None, *, recover: bool = False) -> str:
        """Record the upload and a queued job (both durable), then ingest in the background."""
        job_id = f"job_{uuid.uuid4().hex[:16]}"
        params = {"meta": meta.model_dump(mode="json"), "recover": recover, "fmt": up.fmt,
                  "profile": None if profile is None else {"name": profile.name, "columns": profile.columns, "ignore": sorted(profile.ignore)}}
        with self.catalog.session() as s:
            upload = upload_row(s, up, self.store.data_dir)
            s.add(Job(id=job_id, kind="ingest", status="queued", upload_id=upload.id, params_json=json.dumps(params)))
        self._jobs.submit(self._run_ingest_job, job_id)
        return job_id

    def _run_ingest_job(self, job_id: str) -> None:
        with self.catalog.session() as s:
            job = s.get(Job, job_id)
            upload = s.get(Upload, job.upload_id)
            job.status = "running"
            job.updated_at = datetime.now(timezone.utc)
            params = json.loads(job.params_json)
            params["attempts"] = params.get("attempts", 0) + 1  # counted before the work: a crash still counts
            job.params_json = json.dumps(params)
        up = AcceptedUpload(self.store.local(upload.path), upload.filename, upload.content_type,
                            upload.sha256, upload.size_bytes, params["fmt"])
        prof = params.get("profile")
        profile = Profile(prof["name"], prof["columns"], frozenset(prof["ignore"])) if prof else None
        status, run_id, problem = "done", None, None
        try:
            if params["attempts"] > INGEST_ATTEMPTS:  # no crash loop on every restart
                raise BadUpload(f"the service stopped {INGEST_ATTEMPTS} times while ingesting this upload "
                                "(killed or out of memory); it is refused for good", file=upload.filename)
            result = self.ingest_pool.run(lambda: self.ingestor.ingest(
                up, RunMeta(**params["meta"]), profile=profile, recover=params["recover"]), size_bytes=up.size_bytes)
            run_id = result.run_id
        except MrlabError as exc:
            status, problem = "failed", exc.problem()
        except Exception as exc:  # a job must end with a status, whatever happened
            log.exception("ingest job %s crashed", job_id)
            status, problem = "failed", {"title": "Internal error", "status": 500,
                                         "detail": clip(f"{type(exc).__name__}: {exc}")}
        with self.catalog.session() as s:
            job = s.get(Job, job_id)
            job.status, job.run_id = status, run_id
            job.problem_json = json.dumps(bounded(problem, 2000)) if problem else None
            job.updated_at = datetime.now(timezone.utc)
            if status == "failed" and run_id is None:
                upload = s.get(Upload, job.upload_id)
                still_used = s.scalar(select(Job).where(Job.upload_id == upload.id, Job.status != "failed", Job.id != job_id))
                from mrlab.store.catalog.models import Run

                has_run = s.scalar(select(Run).where(Run.upload_id == upload.id))
                if not still_used and not has_run:
                    self.store.remove(upload.path)
                    s.delete(upload)

    def simulate(self, protocol: str, *, tubing_length_m: float | None = None, seed: int = 0, rate_hz: float = 1000.0,
                 rig: str = "sim", tags: list[str] | None = None) -> str:
        """A simulated run of `protocol` (through its bench line unless `tubing_length_m`
        says otherwise), catalogued and (if configured) validated."""
        from mrlab.simulation import simulate_run

        run_id = simulate_run(self.catalog, self.store, protocol, tubing_length_m=tubing_length_m, seed=seed,
                              rate_hz=rate_hz, rig=rig, tags=tags)
        self._after_ingest(run_id)
        return run_id

    def job(self, job_id: str) -> Job:
        with self.catalog.session() as s:
            job = s.get(Job, job_id)
            if job is None:
                raise NotFound(f"no job {job_id!r}")
            return job
