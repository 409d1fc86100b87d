"""A new run's `.rrd` exported ahead, once its ingest and automatic validation are done
(`mrlab serve`; `Settings.rrd_ahead`), so the first viewer finds it in the cache instead of
waiting ~2 s of CPU for the export. Bounded: one export at a time, in one worker (a
spawned process under `mrlab serve`, so its Python never holds the lock the request
threads need), and an offer made while that worker is exporting or while other uploads
are in flight is dropped, not queued. Offered after the run is committed, `offer` returns
at once: it never delays the upload's answer. The file is the one `GET /rrd` would export
(`services.replays.rrd_path`, same cache key): a GET meanwhile waits on the cache's per-run
lock and gets it; a run that changes later (re-validated, re-written) has another key, so
its next GET exports afresh, as a miss always does."""

from __future__ import annotations

import logging
import multiprocessing
import threading
import time
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mrlab.services.replays import rrd_path
from mrlab.store.catalog.runs import find_run

if TYPE_CHECKING:
    from mrlab.services.container import Services
    from mrlab.settings import Settings

log = logging.getLogger(__name__)
_worker: Services | None = None  # the Services of the export worker process


@dataclass(frozen=True)
class Exported:
    """One export ahead: the run, its cache file (None: the run was deleted meanwhile),
    the worker's wall and CPU seconds, and when it was ready (time.time_ns())."""

    run_id: str
    path: str | None
    wall_s: float
    cpu_s: float
    ready_ns: int


def _init(settings: Settings, nice: int) -> None:
    """Worker start: SIGINT ignored (the service stops it), exit with the service, niced,
    its Services built once."""
    global _worker
    from mrlab.services.ingest_workers import worker_process_start  # deferred: one start rule for both pools

    worker_process_start("mrlab-rrd-watch", nice)
    from mrlab.services.container import Services  # deferred: built in the worker, not at import

    _worker = Services(settings)


def export_ahead(services: Services, run_id: str) -> Exported:
    """Export the run's `.rrd` into the cache (nothing if it is there); a run deleted while
    it was exported leaves no file behind."""

    t0, c0 = time.perf_counter(), time.process_time()
    out: Path | None = rrd_path(services, run_id)
    with services.catalog.session() as s:
        gone = find_run(s, run_id) is None
    if gone and out is not None:
        out.unlink(missing_ok=True)
        out = None
    return Exported(run_id, None if out is None else str(out), time.perf_counter() - t0, time.process_time() - c0,
                    time.time_ns())


def _warm() -> None:
    """Load the export's stack in the worker (rerun, the exporter: ~3 s of CPU on a busy
    2-core machine), so the first export ahead does not pay for it."""
    import mrlab.replay.cache  # noqa: F401  # deferred: loads rerun in the worker process only (imported for its side effect)


def _export(run_id: str) -> Exported:
    assert _worker is not None, "not an export worker process"
    return export_ahead(_worker, run_id)


class RrdAhead:
    """One export worker; `offer(run_id)` starts an export unless one is running or other
    work is waiting. `processes`: a spawned process (the service), else a thread of this
    process (`services` then does the export)."""

    def __init__(self, services: Services, *, processes: bool, nice: int) -> None:
        self.services, self.processes, self.nice = services, processes, nice
        self._stopped = False
        self._pool: Executor | None = None
        self._running: Future[Exported] | None = None
        # set once the running export's outcome is recorded (`_finished`): a future's waiters
        # wake before its done-callbacks run, so waiting on the future alone could return
        # before `done` holds the run
        self._idle = threading.Event()
        self._idle.set()
        self._lock = threading.Lock()
        self.offered = self.started = self.skipped = self.failed = 0
        self.done: dict[str, Exported] = {}  # run id -> its last export ahead (this process's service)

    def _executor(self) -> Executor:
        if self._pool is None:
            if self.processes:
                settings = self.services.settings.model_copy(update={"ingest_processes": False, "rrd_ahead": False})
                self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_init, initargs=(settings, self.nice))
            else:
                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mrlab-rrd-ahead")
        return self._pool

    def warm(self) -> None:
        """Start the worker and load its export stack now (at the service's start), in the
        background; an offer meanwhile waits behind it in the worker's queue."""
        with self._lock:
            if self._stopped:
                return
            pool = self._executor()
            pool.submit(_warm)

    def offer(self, run_id: str, *, others_waiting: bool = False) -> bool:
        """Start the run's export ahead now, or drop the offer (the worker exporting, other
        uploads in flight, or stopped); True if started. Never waits for the export."""
        with self._lock:
            self.offered += 1
            if self._stopped or others_waiting or (self._running is not None and not self._running.done()):
                self.skipped += 1
                return False
            try:
                pool = self._executor()
                fut = (pool.submit(_export, run_id) if self.processes
                       else pool.submit(export_ahead, self.services, run_id))
            except RuntimeError:  # shut down (the service is stopping), or the pool broke
                self._pool = None
                self.skipped += 1
                return False
            self._running = fut
            self._idle.clear()
            self.started += 1
        fut.add_done_callback(lambda f: self._finished(run_id, f))
        return True

    def _finished(self, run_id: str, fut: Future[Exported]) -> None:
        try:
            self._record(run_id, fut)
        finally:
            self._idle.set()

    def _record(self, run_id: str, fut: Future[Exported]) -> None:
        try:
            got = fut.result()
        except BaseException as exc:  # the run's GET exports on demand instead; the pool is renewed if broken
            self.failed += 1
            log.warning(".rrd export ahead of %s failed: %s: %s", run_id, type(exc).__name__, exc)
            if isinstance(exc, BrokenProcessPool):
                with self._lock:
                    broken, self._pool = self._pool, None
                if broken is not None:
                    broken.shutdown(wait=False, cancel_futures=True)
            return
        self.done[run_id] = got
        log.info(".rrd of %s exported ahead in %.2f s (%.2f s CPU)", run_id, got.wall_s, got.cpu_s)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the running export (if any) has ended and its outcome is recorded
        (`done`, `failed`); True if none is left."""
        return self._idle.wait(timeout_s)

    def shutdown(self) -> None:
        """Stop taking offers; a running export finishes in its worker (its file appears
        atomically or not at all)."""
        with self._lock:
            pool, self._pool = self._pool, None
            self._stopped = True
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
