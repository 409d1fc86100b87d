"""Nightly validations on a Dask distributed cluster (issue 10): an existing scheduler
(`MRLAB_NIGHTLY_EXECUTOR=dask://host:port`) or a LocalCluster started for the run
(`dask-local`). Workers run the same entry point as the local process pool
(`executor._validate_chunk`), opening the catalog and store from a `WorkerConfig`; so a
remote worker needs mrlab installed, the same spec files, and the caller's database
and run store (PostgreSQL and S3, or a shared folder).

Memory stays bounded: run ids are read lazily, `chunk` per task, and at most `window`
tasks (default 2 x the cluster's worker threads) are in flight; each result is released
as soon as it is yielded. Vendor errors are translated here: an unreachable scheduler is
an `ExecutorUnavailable`, a task that dies as a whole becomes failed outcomes."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Iterator
from itertools import islice
from typing import TYPE_CHECKING

from mrlab.errors import ExecutorUnavailable
from mrlab.extras import require
from mrlab.report.executor import (
    Outcome,
    WorkerConfig,
    _validate_chunk,
    caller_digest,
    chunk_failed,
)

if TYPE_CHECKING:  # the optional dask extra loads when a cluster is used (`_connect`)
    from distributed import Client, LocalCluster

log = logging.getLogger(__name__)

LOCAL_HOST = "127.0.0.1"  # where a dask-local cluster listens
CONNECT_TIMEOUT_S = 10.0  # to reach the scheduler, and for its first worker to be there


class DaskValidationExecutor:
    """Validate on the Dask scheduler at `address` (tcp://host:port), or, with no address,
    on a LocalCluster of `workers` single-threaded processes (default one per CPU). The
    client connects at the first run id, so a night with nothing stale needs no cluster."""

    def __init__(self, config: WorkerConfig, *, address: str | None = None, workers: int | None = None,
                 chunk: int = 8, window: int | None = None, connect_timeout_s: float | None = None,
                 local_catalog_url: str | None = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        if window is not None and window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        connect_timeout_s = CONNECT_TIMEOUT_S if connect_timeout_s is None else connect_timeout_s
        if connect_timeout_s <= 0:
            raise ValueError(f"connect_timeout_s must be > 0, got {connect_timeout_s}")
        self.config, self.address, self.workers = config, address, workers
        self.chunk, self.window, self.connect_timeout_s = chunk, window, connect_timeout_s
        # dask-local: the full catalog URL goes to the workers' environment (set by their nannies
        # in this process), never into a task's arguments; a remote cluster's workers have their own
        self._local_env = {"MRLAB_DATABASE_URL": local_catalog_url} if local_catalog_url and address is None else {}
        self._client: Client | None = None
        self._cluster: LocalCluster | None = None

    @property
    def where(self) -> str:
        return f"dask scheduler {self.address}" if self.address else "dask-local"

    @property
    def label(self) -> str:
        """dask-local, or the scheduler as configured: dask://host:port."""
        if self.address is None:
            return "dask-local"
        return "dask://" + self.address[len("tcp://"):] if self.address.startswith("tcp://") else self.address

    @property
    def client(self):
        """The `distributed.Client` once connected (None before the first run id)."""
        return self._client

    def _connect(self):
        if self._client is not None:
            return self._client

        require("dask", "distributed")
        from distributed import Client, LocalCluster  # deferred: optional extra dask (distributed)

        if self.address is None:
            try:
                # scheduler, workers and nannies on loopback only, no dashboards: nothing listens
                # on another interface (anyone reaching a Dask port can run code on it)
                self._cluster = LocalCluster(n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1,
                                             processes=True, host=LOCAL_HOST, dashboard_address=None,
                                             worker_dashboard_address=None, env=self._local_env)
                self._client = Client(self._cluster, set_as_default=False)
            except (OSError, TimeoutError, RuntimeError) as exc:
                self.close()
                raise ExecutorUnavailable(self.where, f"cannot start a LocalCluster: {exc}") from exc
        else:
            try:
                self._client = Client(self.address, timeout=self.connect_timeout_s, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorUnavailable(self.where, f"cannot connect within {self.connect_timeout_s:g} s "
                                                      f"({type(exc).__name__}: {exc})") from exc
            try:
                self._client.wait_for_workers(1, timeout=self.connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                self.close()
                raise ExecutorUnavailable(self.where, f"no worker joined within {self.connect_timeout_s:g} s") from exc
        return self._client

    def _window(self, client) -> int:
        if self.window is not None:
            return self.window
        return max(2, 2 * sum(client.nthreads().values()))

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]:
        from distributed import as_completed  # deferred: optional extra dask (distributed)

        ids = iter(run_ids)
        part = list(islice(ids, self.chunk))
        if not part:
            return
        digest = caller_digest(spec_version)
        client = self._connect()
        window = self._window(client)
        parts: dict = {}  # in-flight future -> its run ids
        done = as_completed(loop=client.loop)

        def submit(p: list[str]) -> None:
            f = client.submit(_validate_chunk, self.config, p, spec_version, digest, pure=False)
            parts[f] = p
            done.add(f)

        try:
            while part and len(parts) < window:
                submit(part)
                part = list(islice(ids, self.chunk))
            for f in done:
                p = parts.pop(f)
                try:
                    outs = f.result()
                except Exception as exc:  # the task died as a whole (worker lost, catalog unreachable...)
                    log.warning("nightly: a task of %d runs failed on %s: %s", len(p), self.where, exc)
                    outs = chunk_failed(p, exc)
                f.release()
                if part:  # refill before yielding, so the cluster stays busy while the caller reads
                    submit(part)
                    part = list(islice(ids, self.chunk))
                yield from outs
        finally:
            if parts:  # the caller stopped early or failed: drop what is still queued
                client.cancel(list(parts))
                parts.clear()

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None
