"""The ingest pool: at most `workers` ingests run at once, uploads and durable jobs alike,
so the service keeps CPU for readers; after a large ingest the freed memory goes back to
the OS (pyarrow's pool, then glibc's `malloc_trim`), so idle RSS returns near its start.
Ingest threads run at a lower CPU priority (nice 10) than the threads serving requests.
Admission (`admitted`): at most `workers` running and `queue` waiting uploads; one more
is refused at once (IngestBusy: 503 with Retry-After) before its body is stored."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import functools
import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from mrlab.errors import IngestBusy

log = logging.getLogger(__name__)
T = TypeVar("T")
TRIM_AFTER_BYTES = 4 << 20  # uploads at least this large hand their memory back when done
INGEST_NICE = 10  # default: ingest threads (and the parse and compress threads they start) yield the CPU to requests
_lowered = threading.local()
DEFAULT_QUEUE = 16  # uploads waiting beyond the running ones (Settings.ingest_queue)
RETRY_MAX_S = 60.0  # the longest Retry-After a refused upload is told
WORKER_THREADS = ("mrlab-ingest", "mrlab-job")  # this pool's threads and the durable jobs' (services/container.py)


def lower_priority(nice: int = INGEST_NICE) -> None:
    """Nice this thread (Linux: per thread; threads it starts inherit it), once, when it is
    one of the service's worker threads (never a caller's own thread: the CLI, a test)."""
    if getattr(_lowered, "done", False):
        return
    _lowered.done = True
    if nice <= 0 or not threading.current_thread().name.startswith(WORKER_THREADS):
        return
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, max(nice, os.getpriority(os.PRIO_PROCESS, tid)))
    except (OSError, AttributeError):  # not Linux, or not allowed: run at normal priority
        pass


@functools.lru_cache(maxsize=1)
def _malloc_trim() -> Callable[[int], int] | None:
    try:  # the C library the process has loaded (no `find_library`: it runs `ldconfig -p`)
        fn = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError, TypeError):  # not glibc (musl, macOS), or no dlopen(NULL): nothing to trim
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn


def release_memory() -> None:
    """Return freed heap pages to the OS: pyarrow's allocator first, then glibc's arenas."""
    try:
        import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used

        pa.default_memory_pool().release_unused()
    except (ImportError, AttributeError):
        pass
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


class IngestPool:
    """A bounded set of ingest slots and the threads that uploads wait in (not the web
    server's), shared by request-time ingests and background jobs."""

    def __init__(self, workers: int, *, nice: int = INGEST_NICE, queue: int = DEFAULT_QUEUE) -> None:
        if workers < 1 or not 0 <= nice <= 19 or queue < 0:
            raise ValueError(f"workers must be >= 1, nice 0..19 and queue >= 0, got {workers}, {nice}, {queue}")
        self.workers, self.nice, self.queue = workers, nice, queue
        self._admit_lock = threading.Lock()
        self._admitted = 0
        self.mean_ingest_s = 2.0  # moving mean of one ingest's seconds: the Retry-After estimate
        self._slots = threading.BoundedSemaphore(workers)
        self._threads = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="mrlab-ingest")
        self._trim_lock = threading.Lock()

    @property
    def admitted_now(self) -> int:
        """Uploads admitted and not finished (receiving, waiting or ingesting)."""
        return self._admitted

    @contextlib.contextmanager
    def admitted(self) -> Iterator[None]:
        """One upload let in while fewer than `workers + queue` are; else IngestBusy with
        a Retry-After from the queue ahead and the recent ingest time."""
        with self._admit_lock:
            if self._admitted >= self.workers + self.queue:
                ahead = self._admitted - self.workers + 1
                wait = min(RETRY_MAX_S, max(1.0, self.mean_ingest_s * ahead / self.workers))
                raise IngestBusy(f"{self._admitted} uploads are being received or ingested, the most admitted "
                                 f"({self.workers} at once, MRLAB_INGEST_WORKERS, and {self.queue} waiting, "
                                 "MRLAB_INGEST_QUEUE); nothing was stored, send it again later", retry_after_s=wait)
            self._admitted += 1
        try:
            yield
        finally:
            with self._admit_lock:
                self._admitted -= 1

    def timed(self, seconds: float) -> None:
        """Record one ingest's seconds in the moving mean behind Retry-After."""
        with self._admit_lock:
            self.mean_ingest_s = 0.8 * self.mean_ingest_s + 0.2 * seconds

    def run(self, fn: Callable[[], T], *, size_bytes: int = 0) -> T:
        """Run `fn` in this thread once a slot is free; trim memory after a large one."""
        with self._slots:
            lower_priority(self.nice)
            t0 = time.monotonic()
            try:
                return fn()
            finally:
                self.timed(time.monotonic() - t0)
                if size_bytes >= TRIM_AFTER_BYTES and self._trim_lock.acquire(blocking=False):
                    try:
                        release_memory()
                    finally:
                        self._trim_lock.release()

    async def call(self, fn: Callable[..., T], *args, **kwargs) -> T:
        """Await `fn(*args, **kwargs)` run in the pool's own threads, so a queue of uploads
        waits there, never in the web server's threads that readers need (`fn` takes its
        slot with `run`)."""
        return await asyncio.wrap_future(self._threads.submit(fn, *args, **kwargs))

    def shutdown(self) -> None:
        self._threads.shutdown(wait=True, cancel_futures=False)
