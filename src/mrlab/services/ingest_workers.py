"""Uploads ingested in worker processes (`mrlab serve`): each worker is a spawned
interpreter with its own `Services` over the same data folder and catalog, so parsing,
encoding and the post-ingest validation never hold the interpreter lock that the request
threads need (with threads, a niced ingest thread holding it makes every request wait for
it to be scheduled again). The worker runs at the pool's niceness and renews the leases of
the validation jobs it runs. A worker that dies (killed, out of memory) breaks the pool:
a fresh one is started for the next upload, and the caller gets WorkerLost (the upload
stays accepted: the service queues it as a durable ingest job)."""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING

from mrlab.errors import MrlabError, WorkerLost
from mrlab.store.outage import outage

if TYPE_CHECKING:
    from mrlab.ingest.columns import Profile
    from mrlab.ingest.meta import RunMeta
    from mrlab.ingest.pipeline import AcceptedUpload
    from mrlab.services.container import Services
    from mrlab.settings import Settings

log = logging.getLogger(__name__)
Outcome = tuple[str, bool, list[str]]  # run id, created by this call, warnings for the reply
_worker: Services | None = None  # the Services of this worker process


PARENT_POLL_S = 1.0  # how often a worker looks whether the service that started it is still there


def _exit_with_parent(parent_pid: int) -> None:
    """A worker whose service died (kill -9) exits too: no one could take its answer, and
    its upload stays accepted (the next start cleans the partial file)."""
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(0)


def worker_process_start(watch_name: str, nice: int) -> None:
    """What every worker process of the service does first (ingest and .rrd pools): ignore
    SIGINT (the service stops it), exit when the service dies, lower its priority by `nice`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), name=watch_name, daemon=True).start()
    if nice > 0:
        try:
            os.nice(nice)
        except OSError:  # not permitted: normal priority
            pass


def _init(settings: Settings, nice: int) -> None:
    """Worker start: normal SIGINT ignored (the service stops its workers), exit with the
    service, the process niced, its Services built once, and a keeper renewing its jobs'
    leases (it claims none)."""
    global _worker
    worker_process_start("mrlab-ingest-watch", nice)
    from mrlab.services.container import (
        Services,  # deferred: start-up time (issue 19), loads mcap, pydantic, sqlalchemy only when used
    )

    svc = Services(settings)
    svc.keep_leases()
    _worker = svc


def _ingest(up: AcceptedUpload, meta: RunMeta, profile: Profile | None, recover: bool) -> Outcome:
    """In a worker: ingest one accepted upload and run its post-ingest work (validation);
    an error that is not a domain error goes back as one (the catalog or store down:
    Unavailable; else a RuntimeError naming it; the traceback is logged here)."""
    assert _worker is not None, "not an ingest worker process"
    svc = _worker
    try:
        result = svc.ingest_pool.run(lambda: svc.ingestor.ingest(up, meta, profile=profile, recover=recover),
                                     size_bytes=up.size_bytes)
        if not result.created:
            result.warnings += svc.resume_post_ingest(result.run_id)
    except MrlabError:
        raise
    except Exception as exc:

        down = outage(exc)
        if down is not None:
            raise down from None
        log.exception("ingest worker: %s failed", up.filename)
        raise RuntimeError(f"{type(exc).__name__}: {exc}") from None
    return result.run_id, result.created, list(result.warnings)


class IngestProcesses:
    """A pool of `workers` spawned ingest processes, started on first use."""

    def __init__(self, settings: Settings, workers: int, nice: int) -> None:
        self.settings, self.workers, self.nice = settings, workers, nice
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_init, initargs=(self.settings, self.nice))
            return self._pool

    def _broken(self, pool: ProcessPoolExecutor) -> None:
        """Drop a broken pool (a worker died); the next call starts a fresh one."""
        with self._lock:
            if self._pool is pool:
                self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    def submit(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, recover: bool) -> tuple[Future[Outcome], ProcessPoolExecutor]:
        pool = self._executor()
        try:
            return pool.submit(_ingest, up, meta, profile, recover), pool
        except BrokenProcessPool:
            self._broken(pool)
            raise WorkerLost("the pool broke before the upload was handed over", retry_after_s=1.0) from None

    def run(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, recover: bool) -> Outcome:
        """Ingest in a worker, this thread waiting (durable jobs)."""
        fut, pool = self.submit(up, meta, profile, recover)
        try:
            out: Outcome = fut.result()
            return out
        except BrokenProcessPool:
            self._broken(pool)
            raise WorkerLost(f"a worker died while ingesting {up.filename!r}", retry_after_s=1.0) from None

    async def call(self, up: AcceptedUpload, meta: RunMeta, profile: Profile | None, recover: bool) -> Outcome:
        """Ingest in a worker, awaited (uploads): no web-server thread waits for it."""
        fut, pool = self.submit(up, meta, profile, recover)
        try:
            return await asyncio.wrap_future(fut)
        except BrokenProcessPool:
            self._broken(pool)
            raise WorkerLost(f"a worker died while ingesting {up.filename!r}", retry_after_s=1.0) from None

    def shutdown(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=False)
