"""The service wiring: catalog, run store, ingestor and background jobs, built from
Settings. Shared by the REST app and the CLI so both take the same code path."""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from mrlab import progress
from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.errors import BadUpload, MrlabError, NotFound, Unavailable, WorkerLost, clip
from mrlab.faults import fault
from mrlab.ingest.columns import Profile
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.pipeline import AcceptedUpload, ns_of, run_id_for, upload_row
from mrlab.ingest.pool import IngestPool
from mrlab.services import jobs
from mrlab.services.ingest import Ingestor, IngestResult
from mrlab.services.keys import load_key
from mrlab.services.publish import new_run_id, publish_run
from mrlab.services.recovery import Recovery
from mrlab.services.validator import Validator
from mrlab.settings import Settings
from mrlab.store.catalog import Catalog
from mrlab.store.catalog import jobs as job_rows
from mrlab.store.catalog.runs import find_run, run_of_session
from mrlab.store.catalog.tables import Job, Run
from mrlab.store.catalog.tokens import create_token, list_tokens
from mrlab.store.catalog.uploads import forget_upload, upload_by_id
from mrlab.store.files import open_store, quarantine_stamp
from mrlab.store.identity import ensure_identity
from mrlab.store.outage import outage
from mrlab.store.private import make_private

if TYPE_CHECKING:  # the session manager and the streamed validation load on first use
    from mrlab.services.ingest_workers import IngestProcesses
    from mrlab.services.rrd_ahead import RrdAhead
    from mrlab.session.manager import SessionManager
    from mrlab.store.bucket_sweep import BucketSweep
    from mrlab.validate.stream import RunDigest

if TYPE_CHECKING:  # the simulator loads on first use (Services.simulate)
    from mrlab.services.simulated_runs import SimulatedRun

log = logging.getLogger(__name__)
INGEST_ATTEMPTS = 3  # starts of one durable ingest job; a job the service died in this often is refused
JOB_THREADS = 2  # background jobs one process runs at once


class Services:
    """Everything a request or a command needs, created once per process."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        make_private(settings.data_dir)  # 0700/0600 for what exists and (umask 0077) all it creates
        self.store = open_store(settings.data_dir, settings.store_url, cache_max_bytes=settings.cache_max_bytes)
        self.catalog = Catalog(settings.catalog_url)
        try:  # refuse a catalog and a data folder that do not belong together
            self.catalog_id = ensure_identity(self.catalog, self.store.data_dir)
        except MrlabError:
            self.catalog.dispose()
            raise
        # kinds of durable job queued with each new run, in its commit, and run after it
        self.post_ingest: list[str] = ["validate"] if settings.auto_validate else []
        self.ingestor = Ingestor(self.catalog, self.store, post_ingest=self.post_ingest, on_run=self._ingested,
                                 on_recovery=self._record_recovery, limits=settings.ingest_limits(),
                                 digest_for=self._digest_for)
        self._jobs = ThreadPoolExecutor(max_workers=JOB_THREADS, thread_name_prefix="mrlab-job")
        self._running: set[str] = set()  # jobs this process has claimed and not finished (heartbeat)
        self._running_lock = threading.Lock()
        self._keeper_stop = threading.Event()
        self._keeper: threading.Thread | None = None
        self._sweeper: threading.Thread | None = None
        self.bucket_orphan_age_s = settings.orphan_grace_s  # a bucket object this old with no row is an orphan
        self.job_lease_s = settings.job_lease_s
        self.job_heartbeat_s = settings.job_heartbeat_s  # how often this host renews its jobs' leases
        self.job_poll_s = settings.job_poll_s  # how often takeable jobs are looked for
        self.job_progress: dict[str, progress.Progress] = {}  # job id -> the last progress heard (this process)
        self.ingest_pool = IngestPool(settings.ingest_workers, nice=settings.ingest_nice,  # uploads and jobs: at most this many at once
                                      queue=settings.ingest_queue)
        self.ingest_procs: IngestProcesses | None = None  # worker processes (`mrlab serve`), else this process's threads
        if settings.ingest_processes:
            from mrlab.services.ingest_workers import (
                IngestProcesses,  # deferred: start-up time (issue 19), loaded when the service first needs it
            )

            self.ingest_procs = IngestProcesses(settings.model_copy(update={"ingest_processes": False}),
                                                settings.ingest_workers, settings.ingest_nice)
        self._lock = threading.Lock()
        self.validator = Validator(self.catalog, self.store)
        self.rrd_ahead: RrdAhead | None = None  # a new upload's .rrd exported after its validation (`mrlab serve`)
        if settings.rrd_ahead:
            from mrlab.services.rrd_ahead import (
                RrdAhead,  # deferred: start-up time (issue 19), loaded when the service first needs it
            )

            # at normal priority: the work a GET's miss would do in its request thread, one at a
            # time and only while no other upload is in flight (niced, a loaded machine made it slower
            # than the miss it spares)
            self.rrd_ahead = RrdAhead(self, processes=bool(settings.ingest_processes), nice=0)
        self._sessions: SessionManager | None = None

    @functools.cached_property
    def ticket_key(self) -> bytes:
        """The key signing viewer tickets (mrlab.api.tickets)."""
        return load_key(self.settings.secret_key, self.settings.data_dir)

    # -- life cycle --------------------------------------------------------------

    def startup(self) -> Recovery:
        """Recover from an interrupted process: clean partial temp files, quarantine run
        and upload files no catalog row names (never delete them), resume interrupted
        jobs (ingests, validations) and killed live sessions; each step in recovery.log."""
        removed = self.store.clean_tmp()
        if removed:
            self._record_recovery({"event": "cleaned_partial_files", "files": removed,
                                   "why": "left by an interrupted ingest or session (never catalogued)"})
        orphans = self._orphans()
        moved = self._quarantine(orphans)
        swept = self.sweep_bucket()
        if swept is not None:
            moved += [q for _, q in swept.quarantined]
        res = jobs.requeue_interrupted(self.catalog)
        if res.given_up:
            self._record_recovery({"event": "gave_up_jobs", "jobs": [{"id": j, "kind": k} for j, k in res.given_up],
                                   "why": f"started {jobs.MAX_ATTEMPTS} times, the process died each time"})
        if res.resumed:
            self._record_recovery({"event": "resumed_jobs",
                                   "jobs": [{"id": j, "kind": k, "why": w} for j, k, w in res.resumed],
                                   "why": "accepted work of an interrupted process, run again"})
        for jid, _, _ in res.resumed:
            self.start_job(jid)
        self._keeper = threading.Thread(target=self._keep_jobs, name="mrlab-job-keeper", daemon=True)
        self._keeper.start()
        if self.settings.sweep_interval_s > 0:
            self._sweeper = threading.Thread(target=self._sweep_periodically, name="mrlab-sweeper", daemon=True)
            self._sweeper.start()
        recovered = [run_id for _, run_id in self.recover_sessions()]
        return Recovery(cleaned=removed, orphans=orphans, quarantined=moved,
                        removed_upload_objects=[] if swept is None else swept.removed,
                        resumed_jobs=[j for j, _, _ in res.resumed], gave_up_jobs=[j for j, _ in res.given_up],
                        recovered_sessions=recovered)

    def sweep_bucket(self) -> BucketSweep | None:
        """One pass of the orphan sweep (`store.bucket_sweep`): upload objects of failed
        requests removed, run objects of dead writers quarantined, abandoned multipart
        uploads aborted, each recorded; None for a store with no bucket, or when the store or
        the catalog is down (the next pass sweeps)."""
        from mrlab.store.s3 import S3Store  # deferred: start-up time (issue 19), loaded when the service first needs it

        if not isinstance(self.store, S3Store):
            return None
        from mrlab.store.bucket_sweep import (
            sweep_bucket,  # deferred: start-up time (issue 19), loaded when the service first needs it
        )

        try:
            done = sweep_bucket(self.catalog, self.store, min_age_s=self.bucket_orphan_age_s,
                                stamp=quarantine_stamp(), held_shas=self.ingestor.held())
        except Exception as exc:  # down now: the next pass (or start) sweeps it
            log.warning("bucket sweep skipped: %s: %s", type(exc).__name__, exc)
            return None
        age = f"older than {self.bucket_orphan_age_s:.0f} s, no catalog row names them and no host is writing them"
        if done.removed:
            self._record_recovery({"event": "removed_upload_objects", "files": done.removed,
                                   "why": f"upload objects of requests that failed before their catalog commit ({age}); "
                                          "never acknowledged, so removed"})
        if done.quarantined:
            self._record_recovery({"event": "quarantined_objects", "files": [k for k, _ in done.quarantined],
                                   "to": [q for _, q in done.quarantined],
                                   "why": f"run objects published by a writer that died before its catalog commit ({age}); "
                                          "kept in quarantine/"})
        if done.aborted:
            self._record_recovery({"event": "aborted_multipart_uploads", "files": done.aborted,
                                   "why": f"unfinished multipart uploads of a writer that died or failed ({age})"})
        return done

    def sweep_temp(self) -> list[str]:
        """Remove temp files not written for the orphan grace period (a failed or dead
        request's), recorded; live requests write to theirs as they go."""
        from mrlab.store.bucket_sweep import (
            stale_temp_files,  # deferred: start-up time (issue 19), loaded when the service first needs it
        )

        gone = []
        for p in stale_temp_files(self.store, min_age_s=self.bucket_orphan_age_s):
            p.unlink(missing_ok=True)
            gone.append(p.name)
        if gone:
            self._record_recovery({"event": "cleaned_partial_files", "files": gone,
                                   "why": f"temp files not written for {self.bucket_orphan_age_s:.0f} s: left by a "
                                          "request that failed or died (never catalogued)"})
        return gone

    def _sweep_periodically(self) -> None:
        while not self._keeper_stop.wait(self.settings.sweep_interval_s):
            try:
                self.sweep_temp()
            except OSError as exc:
                log.warning("temp sweep: %s", exc)
            self.sweep_bucket()

    def _quarantine(self, keys: list[str]) -> list[str]:
        """Move unnamed files to quarantine/<stamp>/ with the reason in recovery.log."""
        if not keys:
            return []
        stamp = quarantine_stamp()
        moved = [self.store.quarantine(k, stamp) for k in keys]
        self._record_recovery({"event": "quarantined_files", "files": keys, "to": f"quarantine/{stamp}",
                               "why": "no catalog row names them: published by a process that died before its "
                                      "catalog commit, or the catalog lost rows (restored, rolled back); kept, "
                                      "not deleted: `mrlab fsck` reports them, --recatalogue or --remove"})
        return moved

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
        """Local run and upload files that no catalog row names, except those a live
        ingest of another process is writing (it holds their run's lock)."""
        from mrlab.store.sweep import (  # deferred: start-up time (issue 19), loaded when the service first needs it
            in_use,
            unnamed_files,
        )

        return [k for k in unnamed_files(self.catalog, self.store) if not in_use(self.store, k)]

    @property
    def sessions(self) -> SessionManager:
        """The live-session manager (one robot at a time), created on first use."""
        if self._sessions is None:
            from mrlab.session.manager import (
                SessionManager,  # deferred: start-up time (issue 19), loaded when the service first needs it
            )
            from mrlab.session.realtime import (
                RtOptions,  # deferred: start-up time (issue 19), loaded when the service first needs it
            )

            self._sessions = SessionManager(self.store.runs_dir, on_finished=self.catalogue_session,
                                            heartbeat_timeout_s=self.settings.session_heartbeat_timeout_s,
                                            rt=RtOptions.parse(self.settings.session_rt))
        return self._sessions

    def catalogue_session(self, session_id: str, mcap_path: Path, metadata: dict[str, str]) -> str:
        """A finished (or recovered) session file becomes a run (`services.publish`), then
        its post-ingest jobs run; called from the session thread. If the row fails the file
        is kept (the recording's only copy): start-up quarantines it, `mrlab fsck` lists it."""
        run_id = new_run_id()

        def rows(s: Session, run: Run) -> None:
            run.session_id = session_id
            run.recovered = metadata.get("recovered") == "true"

        published = publish_run(self.catalog, self.store, run_id, Path(mcap_path),
                                meta={**metadata, "session_id": session_id}, source="session",
                                post_ingest=self.post_ingest, rows=rows, keep_file=True, claim=True)
        self._after_ingest(run_id, published.jobs)
        return run_id

    def keep_leases(self) -> None:
        """Renew the leases of the jobs this process runs, claiming none (an ingest worker)."""
        self.job_poll_s = float("inf")
        self._keeper = threading.Thread(target=self._keep_jobs, name="mrlab-job-keeper", daemon=True)
        self._keeper.start()

    def run_of_session(self, session_id: str) -> str | None:
        """The run a finished session became, if any (an indexed column, no scan)."""
        with self.catalog.session() as s:
            return run_of_session(s, session_id)

    def _keep_jobs(self) -> None:
        """Renew the leases of this process's running jobs every `job_heartbeat_s`; every
        `job_poll_s`, take queued jobs and jobs whose owner's lease expired (a host that
        died) while this process has a free job thread."""
        tick = min(self.job_heartbeat_s, self.job_poll_s)
        next_beat, next_poll = time.monotonic() + self.job_heartbeat_s, time.monotonic() + self.job_poll_s
        while not self._keeper_stop.wait(max(0.0, min(next_beat, next_poll) - time.monotonic())):
            now = time.monotonic()
            try:
                with self._running_lock:
                    mine = set(self._running)
                if now >= next_beat:
                    next_beat = now + self.job_heartbeat_s
                    jobs.heartbeat(self.catalog, mine, lease_s=self.job_lease_s)
                if now >= next_poll:
                    next_poll = now + self.job_poll_s
                    self._claim_free(mine)
            except Exception as exc:  # the catalog is down: try again at the next tick
                log.warning("job keeper: %s: %s", type(exc).__name__, exc)
                next_beat = min(next_beat, now + tick)

    def start_job(self, job_id: str) -> None:
        """Claim and run a queued durable job in a background job thread."""
        self._jobs.submit(self.run_job, job_id)

    def _claim_free(self, mine: set[str]) -> None:
        while len(mine) < JOB_THREADS and not self._keeper_stop.is_set():
            # queued jobs are left a poll period to the process that queued them
            jid = jobs.claim_next(self.catalog, min_queued_s=self.job_poll_s, lease_s=self.job_lease_s)
            if jid is None:
                break
            self._hold(jid)
            mine.add(jid)
            self._jobs.submit(self._run_claimed, jid)

    def _hold(self, job_id: str) -> None:
        with self._running_lock:
            self._running.add(job_id)

    def shutdown(self) -> None:
        self._keeper_stop.set()
        for t in (self._keeper, self._sweeper):
            if t is not None:
                t.join(timeout=10)
        if self._sessions is not None:
            self._sessions.shutdown()
        self._jobs.shutdown(wait=True, cancel_futures=False)
        if self.rrd_ahead is not None:
            self.rrd_ahead.shutdown()
        self.ingest_pool.shutdown()
        if self.ingest_procs is not None:
            self.ingest_procs.shutdown()
        self.catalog.dispose()

    def _record_recovery(self, entry: dict[str, object]) -> None:
        entry = {"at": datetime.now(UTC).isoformat(), **entry}
        fd = os.open(self.settings.data_dir / "recovery.log", os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        with os.fdopen(fd, "a") as fh:
            fh.write(json.dumps(entry) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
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

    def auto_validate(self, run_id: str, in_save: Callable[[Session], None] | None = None) -> list[str]:
        """Validate a new run under the configured (or latest) spec; never fails the
        ingest: a validation error comes back as a warning (for the upload's reply).
        `in_save(s)` joins the transaction that saves the validation."""
        try:
            self.validator.validate(run_id, spec_version=self.settings.spec_version, in_save=in_save)
        except MrlabError as exc:
            log.warning("automatic validation of %s failed: %s", run_id, exc)
            return [f"automatic validation failed: {exc.detail}"]
        return []

    def prepare_ingest(self, meta: RunMeta) -> None:
        """Load ahead what an ingest of `meta` will load first (its automatic validation's
        spec and stack, `_digest_for`): `mrlab ingest` does it while its early copy parses."""
        self._digest_for(meta)

    def _digest_for(self, meta: RunMeta) -> RunDigest | None:
        """What an ingest's blocks feed for its automatic validation (no re-read of the file)."""
        if "validate" not in self.post_ingest:
            return None
        return self.validator.digest_for(meta.kind, self.settings.spec_version)

    def _ingested(self, result: IngestResult) -> list[str]:
        """A new run: its post-ingest jobs, the validation from the ingest's digest."""
        with self.validator.offered(result.run_id, result.digest):
            return self._after_ingest(result.run_id, result.jobs)

    def _after_ingest(self, run_id: str, claimed: tuple[Job, ...] | None = None) -> list[str]:
        """Run the run's post-ingest jobs now, in this thread: `claimed` (committed with the
        run, already this process's), else those queued in the catalog; their warnings."""
        warnings: list[str] = []
        if claimed is not None:
            for job in claimed:
                self._hold(job.id)
                warnings += self._run_claimed(job.id, job)
            return warnings
        for jid in jobs.pending_for_run(self.catalog, run_id):
            warnings += self.run_job(jid)
        return warnings

    def resume_post_ingest(self, run_id: str) -> list[str]:
        """On a re-upload of a known run: finish post-ingest work a crash left queued, or
        queue it if the run never had any (catalogued before jobs were durable)."""
        if "validate" in self.post_ingest and not jobs.jobs_of_run(self.catalog, run_id, "validate"):
            with self.catalog.session() as s:
                run = find_run(s, run_id)
                if run is not None and run.verdict is None:
                    jobs.queue_job(s, "validate", run_id=run_id)
        return self._after_ingest(run_id)

    def run_job(self, job_id: str) -> list[str]:
        """Claim and run one durable job; its warnings (none if another process took it)."""
        if not jobs.claim(self.catalog, job_id, lease_s=self.job_lease_s):
            return []
        self._hold(job_id)
        return self._run_claimed(job_id)

    def _run_claimed(self, job_id: str, job: Job | None = None) -> list[str]:
        """Run a job this process has claimed (its lease renewed meanwhile by the keeper);
        `job` is its row if the caller has it."""
        try:
            return self._run_job_body(job if job is not None else self.job(job_id))
        finally:
            with self._running_lock:
                self._running.discard(job_id)

    def _run_job_body(self, job: Job) -> list[str]:
        job_id = job.id
        if job.kind == "ingest":
            try:
                with progress.listening(lambda p: self.job_progress.__setitem__(job_id, p)):
                    self._run_ingest_job(job_id)
            finally:
                self.job_progress.pop(job_id, None)
            return []
        if job.kind == "validate":
            fault("validate.running")
            ended: list[bool] = []  # the job's end, if written with the validation it saved
            if job.run_id is None:  # queued without its run: nothing to validate
                warning = "automatic validation failed: the job names no run"
                jobs.finish(self.catalog, job_id, "failed", error=jobs.JobError(jobs.VALIDATION_FAILED, warning))
                return [warning]
            try:
                warnings = self.auto_validate(job.run_id, in_save=lambda s: ended.append(jobs.done_in(s, job_id)))
            except Exception as exc:  # a job must end with a status, whatever happened
                log.exception("validation job %s crashed", job_id)
                jobs.finish(self.catalog, job_id, "failed",
                            error=jobs.JobError(jobs.CRASHED, f"{type(exc).__name__}: {exc}"))
                return [f"automatic validation failed: {type(exc).__name__}"]
            if warnings:
                jobs.finish(self.catalog, job_id, "failed", error=jobs.JobError(jobs.VALIDATION_FAILED, warnings[0]))
            elif not ended:  # a cached verdict: nothing was saved
                jobs.finish(self.catalog, job_id, "done")
            return warnings
        if job.kind in ("reproduce", "fit"):
            from mrlab.services import (
                reproductions as rjobs,  # deferred: start-up time (issue 19), loaded when the service first needs it
            )

            rjobs.run(self, job)
            return []
        jobs.finish(self.catalog, job_id, "failed",
                    error=jobs.JobError(jobs.UNKNOWN_KIND, f"no runner for job kind {job.kind!r}"))
        return []

    def ingest_now(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None = None, *, recover: bool = False) -> IngestResult:
        """Ingest in this thread; on a bad upload the upload is discarded and the error raised."""
        try:
            result = self.ingest_pool.run(lambda: self.ingestor.ingest(up, meta, profile=profile, recover=recover),
                                          size_bytes=up.size_bytes)
        except BaseException:  # refused, or the catalog or store failed mid-request: not kept (best effort)
            self.ingestor.release(up)
            self.ingestor.discard(up)
            raise
        self.ingestor.release(up)
        if not result.created:
            result.warnings += self.resume_post_ingest(result.run_id)
        return result

    async def ingest_upload(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None = None, *,
                            recover: bool = False) -> IngestResult | str:
        """An accepted upload ingested off the request path: in a worker process when the
        service has them, else in the ingest pool's threads; a worker lost mid-ingest
        leaves the upload accepted, queued as a durable ingest job: its id is returned."""
        if self.ingest_procs is None:
            result = await self.ingest_pool.call(self.ingest_now, up, meta, profile, recover=recover)
            self._export_ahead(result.run_id, result.created, mine=1)
            return result
        try:
            run_id, created, warnings = await self.ingest_procs.call(up, meta, profile, recover)
        except WorkerLost as exc:
            log.warning("%s; the upload %s is queued as an ingest job", exc.detail, up.sha256[:12])
            return self.ingest_later(up, meta, profile, recover=recover)
        except BaseException:  # refused, or the catalog or store failed: not kept (best effort)
            self.ingestor.release(up)
            self.ingestor.discard(up)
            raise
        self.ingestor.release(up)
        self._export_ahead(run_id, created, mine=1)
        return IngestResult(run_id, created=created, warnings=warnings)

    def _export_ahead(self, run_id: str | None, created: bool, *, mine: int) -> None:
        """Offer a new run's `.rrd` export to the worker (`rrd_ahead`), dropped while uploads
        besides the `mine` answering are in flight; returns at once."""
        if self.rrd_ahead is None or run_id is None or not created:
            return
        self.rrd_ahead.offer(run_id, others_waiting=self.ingest_pool.admitted_now > mine)

    def ingest_later(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None = None, *, recover: bool = False) -> str:
        """Record the upload and a queued job (both durable), then ingest in the background."""
        params = {"meta": meta.model_dump(mode="json"), "recover": recover, "fmt": up.fmt,
                  "profile": None if profile is None else {"name": profile.name, "columns": profile.columns, "ignore": sorted(profile.ignore)}}
        try:
            job_id = self._queue_ingest(up, params)
        except BaseException:  # the catalog failed: nothing queued, the upload is not kept (best effort)
            self.ingestor.release(up)
            self.ingestor.discard(up)
            raise
        self.ingestor.release(up)
        fault("ingest.queued")
        self.start_job(job_id)
        return job_id

    def _queue_ingest(self, up: AcceptedUpload, params: dict[str, object]) -> str:
        """The upload row (if new) and a queued ingest job, in one transaction. Another host
        accepting the same bytes at the same moment may insert the row first: the unique
        checksum refuses ours, and the second try finds theirs."""
        for attempt in range(2):
            try:
                with self.store.locked(run_id_for(up.sha256)), self.catalog.session() as s:
                    upload = upload_row(s, up, self.store.data_dir)
                    return jobs.queue_job(s, "ingest", upload_id=upload.id, params=params).id
            except IntegrityError:
                if attempt:
                    raise
        raise AssertionError("unreachable")

    def _run_ingest_job(self, job_id: str) -> None:
        """The body of a claimed ingest job: ingest the upload, then its post-ingest work."""
        with self.catalog.session() as s:
            job = job_rows.job_row(s, job_id)
            upload = None if job is None or job.upload_id is None else upload_by_id(s, job.upload_id)
            if job is None or upload is None:
                raise NotFound(f"no ingest job {job_id!r} with its upload")
            params = json.loads(job.params_json)
            params["attempts"] = params.get("attempts", 0) + 1  # counted before the work: a crash still counts
            job.params_json = json.dumps(params)
        up = AcceptedUpload(self.store.local(upload.path), upload.filename, upload.content_type,
                            upload.sha256, upload.size_bytes, params["fmt"], accepted_ns=ns_of(upload.created_at))
        prof = params.get("profile")
        profile = Profile(prof["name"], prof["columns"], frozenset(prof["ignore"])) if prof else None
        status, run_id, error = "done", None, None
        try:
            if params["attempts"] > INGEST_ATTEMPTS:  # no crash loop on every restart
                raise BadUpload(f"the service stopped {INGEST_ATTEMPTS} times while ingesting this upload "
                                "(killed or out of memory); it is refused for good", file=upload.filename)
            if self.ingest_procs is not None:  # in a worker process, post-ingest work included
                run_id = self.ingest_procs.run(up, RunMeta(**params["meta"]), profile, params["recover"])[0]
            else:
                result = self.ingest_pool.run(lambda: self.ingestor.ingest(
                    up, RunMeta(**params["meta"]), profile=profile, recover=params["recover"]), size_bytes=up.size_bytes)
                run_id = result.run_id
                if not result.created:
                    self.resume_post_ingest(run_id)
        except Exception as exc:  # a job must end with a status, whatever happened, unless a component is down

            down = exc if isinstance(exc, Unavailable) else outage(exc)
            if down is not None:  # accepted work is not failed for an outage: not finished, its lease runs
                log.warning("ingest job %s: %s; taken again when its lease runs out", job_id, down.detail)
                return  # out and a host (this one too) claims it again
            if isinstance(exc, MrlabError):
                status, error = "failed", jobs.JobError.of(exc)
            else:
                log.exception("ingest job %s crashed", job_id)
                status, error = "failed", jobs.JobError(jobs.CRASHED, clip(f"{type(exc).__name__}: {exc}"))
        jobs.finish(self.catalog, job_id, status, run_id=run_id, error=error)
        if status == "done":
            self._export_ahead(run_id, True, mine=0)
        if status == "failed" and run_id is None:
            with self.catalog.session() as s:
                upload = upload_by_id(s, job.upload_id) if job.upload_id else None
                if upload is not None and not job_rows.upload_in_use(s, upload.id, besides_job=job_id):
                    self.store.remove(upload.path)
                    forget_upload(s, upload)

    def simulate(self, protocol: str, *, tubing_length_m: float | None = None, seed: int = 0, rate_hz: float = DEFAULT_RATE_HZ,
                 rig: str = "sim", tags: list[str] | None = None) -> SimulatedRun:
        """A simulated run of `protocol` (through its bench line unless `tubing_length_m`
        says otherwise), catalogued and (if configured) validated; its post-ingest
        warnings (a failed validation) in the result."""
        from mrlab.services.simulated_runs import (
            simulate_run,  # deferred: start-up time (issue 19), loaded when the service first needs it
        )

        run = simulate_run(self.catalog, self.store, protocol, tubing_length_m=tubing_length_m, seed=seed,
                           rate_hz=rate_hz, rig=rig, tags=tags, post_ingest=self.post_ingest)
        return dataclasses.replace(run, warnings=tuple(self._after_ingest(run.run_id)))

    def job(self, job_id: str) -> Job:
        with self.catalog.session() as s:
            job = job_rows.job_row(s, job_id)
            if job is None:
                raise NotFound(f"no job {job_id!r}")
            return job
