"""Fan-out of validations behind one small port: in this process, a local process pool,
or a Dask distributed cluster (`mrlab.report.dask_executor`). A backend takes run ids and
yields one Outcome per run; verdicts land in the catalog (the Validator's cache), not in
the outcome. Pool and cluster workers share one entry point, `_validate_chunk`, which
opens the catalog and store from a picklable `WorkerConfig`."""

from __future__ import annotations

import logging
import multiprocessing
import os
import re
import socket
import threading
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from itertools import islice
from pathlib import Path
from typing import Protocol

from mrlab.errors import InvalidRequest, MrlabError
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.db import url_without_password
from mrlab.store.files import open_store
from mrlab.validate import load_spec

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Outcome:
    """What became of one run: its overall status, or the error that stopped it."""

    run_id: str
    status: str | None
    cached: bool = False
    error: str | None = None


class ValidationExecutor(Protocol):
    """Validate many runs under one spec version; yields outcomes in any order."""

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]: ...

    def close(self) -> None: ...


def _one(validator, run_id: str, spec_version: str | None) -> Outcome:
    try:
        out = validator.validate(run_id, spec_version=spec_version)
        return Outcome(run_id, out.status, out.cached)
    except (MrlabError, OSError, ValueError) as exc:
        return Outcome(run_id, None, error=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # one broken run must not stop the night: it is reported as an error
        log.exception("validation of %s crashed", run_id)
        return Outcome(run_id, None, error=f"{type(exc).__name__}: {exc}")


class InProcessExecutor:
    """Validate one run after another with the caller's Validator (pool size 1)."""

    label = "inprocess"  # what the report's options record as the executor

    def __init__(self, validator) -> None:
        self.validator = validator

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]:
        for rid in run_ids:
            yield _one(self.validator, rid, spec_version)

    def close(self) -> None:
        pass


def without_password(url: str) -> str:
    """`url` with no password in it (`store.catalog.db.url_without_password`)."""

    return url_without_password(url)


_SECRET_URLS: dict[str, str] = {}  # per process: password-free catalog URL -> the full one (a local pool's workers)


def worker_catalog_url(public: str) -> str:
    """The catalog URL a worker opens for the caller's password-free `public` one: the full
    URL handed to this process's pool initializer, else this worker's own
    `MRLAB_DATABASE_URL` (environment or config file) when it names the same database, else
    `public` itself (libpq then reads PGPASSWORD or ~/.pgpass)."""
    if public in _SECRET_URLS:
        return _SECRET_URLS[public]
    own = os.environ.get("MRLAB_DATABASE_URL")
    if not own:
        try:
            from mrlab.settings import (
                get_settings,  # deferred: start-up time (issue 19), loads pydantic only when used
            )

            own = get_settings().database_url
        except ValueError:  # this worker's own settings do not parse: use what the caller sent
            own = None
    if own and own != public and without_password(own) == public:
        return own
    return public


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker needs to open the catalog and run store itself; small and picklable.
    The spec comes from the worker's own MRLAB_SPECS_DIR, checked by digest per task.
    `catalog_url` carries no password: it travels in every task's arguments (over the Dask
    connection); a worker gets the password from its own environment (`worker_catalog_url`),
    as it gets the store's credentials."""

    catalog_url: str
    data_dir: str
    store_url: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "catalog_url", without_password(self.catalog_url))

    @classmethod
    def of(cls, services) -> WorkerConfig:
        return cls(services.catalog.url, str(services.store.data_dir), services.settings.store_url)

    def open_validator(self):
        """A Validator over this catalog and store; MrlabError if a local path is absent here
        (a remote worker without the shared disk would otherwise create an empty catalog)."""
        from mrlab.services.validator import Validator  # deferred: start-up time (issue 19), loads mcap only when used

        host = socket.gethostname()
        sqlite_file = self.catalog_url[len("sqlite:///"):].split("?", 1)[0] if self.catalog_url.startswith("sqlite:///") else None
        if sqlite_file is not None and not Path(sqlite_file).is_file():
            raise MrlabError(f"catalog {self.catalog_url} not found on worker host {host}: workers need the "
                             f"caller's database (MRLAB_DATABASE_URL) and run store")
        if not self.store_url and not Path(self.data_dir).is_dir():
            raise MrlabError(f"data folder {self.data_dir} not found on worker host {host}: workers need the "
                             f"caller's run store (shared folder or MRLAB_STORE_URL)")
        return Validator(Catalog(worker_catalog_url(self.catalog_url), run_migrations=False),
                         open_store(Path(self.data_dir), self.store_url))


_VALIDATORS: dict[WorkerConfig, object] = {}  # per worker process: one Validator per config, opened at first use
_VALIDATORS_LOCK = threading.Lock()


def _validator_for(config: WorkerConfig):
    """This process's Validator of `config` (each worker opens its own catalog engine and
    store; SQLite WAL with a busy timeout serialises the writers)."""
    with _VALIDATORS_LOCK:
        v = _VALIDATORS.get(config)
        if v is None:
            v = _VALIDATORS[config] = config.open_validator()
        return v


def _init_worker(config: WorkerConfig, catalog_url: str | None = None) -> None:
    """Process pool initializer: note the full catalog URL (handed to this local child over
    its spawn pipe, never in a task's arguments), then open the catalog and store before the
    first task. A failure is logged, not raised: a raising initializer breaks the whole
    pool, while the first task retries the opening and fails its runs with the reason (as
    on a Dask worker)."""
    if catalog_url is not None:
        _SECRET_URLS[config.catalog_url] = catalog_url
    try:
        _validator_for(config)
    except Exception:
        log.warning("validation worker %d: cannot open the catalog and store yet", os.getpid(), exc_info=True)


def _probe() -> int:
    """A no-op task: a fresh pool that runs it can start workers (spawn, import, initializer)."""
    return os.getpid()


def _validate_chunk(config: WorkerConfig, run_ids: list[str], spec_version: str | None,
                    digest: str | None = None) -> list[Outcome]:
    """The worker entry point of every pool and cluster backend: validate `run_ids` here.
    With `digest`, a worker whose spec file differs from the caller's validates nothing:
    its verdicts would be cached under another digest and missing from the report."""
    validator = _validator_for(config)
    if digest is not None:
        try:
            spec, have = validator.spec(spec_version)
        except MrlabError as exc:
            return [Outcome(rid, None, error=f"{type(exc).__name__} on worker {socket.gethostname()}: {exc}")
                    for rid in run_ids]
        if have != digest:
            reason = (f"SpecError: spec {spec.version} on worker {socket.gethostname()} differs from the caller's "
                      f"(digest {have[:12]} != {digest[:12]}); give the workers the same MRLAB_SPECS_DIR")
            return [Outcome(rid, None, error=reason) for rid in run_ids]
    return [_one(validator, rid, spec_version) for rid in run_ids]


def caller_digest(spec_version: str | None) -> str:
    """The digest of the spec the caller validates under (what every worker must match)."""
    from mrlab.services.validator import spec_digest  # deferred: start-up time (issue 19), loads mcap only when used

    return spec_digest(load_spec(spec_version))


def chunk_failed(run_ids: list[str], exc: BaseException) -> list[Outcome]:
    """A task that died as a whole (worker lost, cannot open the catalog...): each of its
    runs becomes a failed outcome with the reason."""
    return [Outcome(rid, None, error=f"{type(exc).__name__}: {exc}") for rid in run_ids]


MAX_POOL_BREAKS = 3  # pools broken in a row (no run validated in between) before the night stops


def _shut(pool: ProcessPoolExecutor | None) -> dict[int, int | None]:
    """Shut `pool` down; pid -> exit code of its worker processes (read from a private
    attribute of the pool, so empty when that is not there)."""
    if pool is None:
        return {}
    procs = dict(getattr(pool, "_processes", None) or {})
    pool.shutdown(wait=True, cancel_futures=True)
    codes = {}
    for pid, proc in procs.items():
        proc.join(timeout=5)
        codes[pid] = proc.exitcode
    return codes


class ProcessPoolValidationExecutor:
    """Validate on a local pool of `workers` processes ('spawn': no inherited engines or
    threads), `chunk` runs per task, at most `in_flight` tasks queued so ids stream.

    A worker process that dies (segfault, OOM kill, os._exit) breaks the whole pool, and
    every task in flight comes back as BrokenProcessPool, whichever run killed it. Those
    tasks are then re-run one at a time on a fresh pool of one worker (after a no-op probe
    shows that the pool can start), a task that kills it again is split into single runs,
    and a single run that kills it becomes a failed outcome ("validation worker died (exit
    code -9) while validating this run"); the others are validated as usual and the night
    goes on on a rebuilt pool. A pool that breaks `max_breaks` times in a row with no run
    validated in between stops the night with an MrlabError (breaks counted: the night's
    pool, a fresh pool that cannot run the probe, a single run that kills its worker; not
    the break that splits a task into runs).

    `task` is the worker entry point (picklable, signature of `_validate_chunk`)."""

    def __init__(self, catalog_url: str, data_dir, *, workers: int, chunk: int = 8, in_flight: int | None = None,
                 store_url: str | None = None, task=None, max_breaks: int = MAX_POOL_BREAKS) -> None:
        if workers < 2:
            raise ValueError(f"workers must be >= 2 for a process pool (1 = in-process), got {workers}")
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        if max_breaks < 1:
            raise ValueError(f"max_breaks must be >= 1, got {max_breaks}")
        self.workers, self.chunk, self.max_breaks = workers, chunk, max_breaks
        self.in_flight = in_flight or 4 * workers
        self.config = WorkerConfig(catalog_url, str(data_dir), store_url)
        self._catalog_url = catalog_url  # with its password: to the pool's initializer only
        self.task = task or _validate_chunk
        self._pool: ProcessPoolExecutor | None = None  # started at the first run id: a warm night spawns nothing
        self._breaks = 0  # pool breaks since the last task that completed
        self.pool_breaks = 0  # every break of this executor's pools (for logs and tests)

    def _new_pool(self, workers: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker, initargs=(self.config, self._catalog_url))

    @staticmethod
    def _submit_to(pool: ProcessPoolExecutor, fn, *args) -> Future:
        """pool.submit, with a pool already broken as a failed future rather than a raise."""
        try:
            return pool.submit(fn, *args)
        except BrokenProcessPool as exc:
            f: Future = Future()
            f.set_exception(exc)
            return f

    def _submit(self, part: list[str], spec_version: str | None, digest: str | None) -> Future:
        if self._pool is None:
            self._pool = self._new_pool(self.workers)
        return self._submit_to(self._pool, self.task, self.config, part, spec_version, digest)

    def _broke(self, what: str, codes: dict[int, int | None]) -> None:
        """Count a pool break; MrlabError once `max_breaks` happened in a row."""
        self._breaks += 1
        self.pool_breaks += 1
        dead = ", ".join(f"pid {pid} exit code {c}" for pid, c in codes.items() if c not in (None, 0, -15)) or "unknown"
        log.warning("nightly: the validation process pool broke (%s; %s), %d time(s) in a row",
                    what, dead, self._breaks)
        if self._breaks >= self.max_breaks:
            raise MrlabError(f"the validation process pool broke {self._breaks} times in a row ({what}; dead workers: "
                             f"{dead}); stopping the night: check the worker logs, memory limits and that "
                             f"'python -c \"import mrlab\"' works for this interpreter")

    def _result(self, f: Future, part: list[str]) -> list[Outcome]:
        """The outcomes of a finished task that did not break the pool (an exception raised by
        the task itself, e.g. a catalog that cannot be opened, fails its runs)."""
        try:
            outs = f.result()
        except BrokenProcessPool:
            raise
        except Exception as exc:  # the task died as a whole, its worker lives on
            log.warning("nightly: a task of %d runs failed in the process pool: %s", len(part), exc)
            return chunk_failed(part, exc)
        self._breaks = 0
        return outs

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]:
        ids = iter(run_ids)
        pending: deque[tuple[Future, list[str]]] = deque()
        digest: str | None = None
        while True:
            while len(pending) < self.in_flight:
                part = list(islice(ids, self.chunk))
                if not part:
                    break
                digest = digest or caller_digest(spec_version)
                pending.append((self._submit(part, spec_version, digest), part))
            if not pending:
                return
            f, part = pending.popleft()
            try:
                outs = self._result(f, part)
            except BrokenProcessPool:
                # every task in flight is lost with the pool, whichever one killed it: keep what
                # finished before, and find the culprit among the others one task at a time
                suspects, done = [part], []
                for g, p in pending:
                    try:
                        done.extend(self._result(g, p))
                    except BrokenProcessPool:
                        suspects.append(p)
                pending.clear()
                codes = _shut(self._pool)
                self._pool = None
                self._broke(f"{len(suspects)} task(s) lost", codes)
                yield from done
                yield from self._isolate(suspects, spec_version, digest)
                continue
            yield from outs

    def _isolate(self, suspects: list[list[str]], spec_version: str | None, digest: str | None) -> Iterator[Outcome]:
        """Re-run the tasks lost with a broken pool one at a time on a pool of one worker, so
        that a death names its task; a task of several runs that dies is split into runs."""
        queue = deque(suspects)
        pool: ProcessPoolExecutor | None = None
        try:
            while queue:
                if pool is None:
                    pool = self._new_pool(1)
                    try:
                        self._submit_to(pool, _probe).result()
                    except BrokenProcessPool:
                        codes = _shut(pool)
                        pool = None
                        self._broke("a fresh worker died before any run", codes)
                        continue
                part = queue.popleft()
                try:
                    outs = self._result(self._submit_to(pool, self.task, self.config, part, spec_version, digest), part)
                except BrokenProcessPool:
                    codes = _shut(pool)
                    pool = None
                    if len(part) > 1:  # narrowing one culprit down: not counted as a break in a row
                        self.pool_breaks += 1
                        queue.extendleft([rid] for rid in reversed(part))
                        continue
                    self._broke(f"the worker died while validating {part[0]}", codes)
                    exit_code = next(iter(codes.values()), None)
                    shown = "unknown" if exit_code is None else exit_code
                    log.warning("nightly: the validation worker died (exit code %s) while validating %s", shown, part[0])
                    outs = [Outcome(part[0], None, error=f"validation worker died (exit code {shown}) while "
                                                         f"validating this run")]
                # the runs were stale when submitted: a verdict cached now was written tonight
                # by the worker that died after validating them, not by an earlier night
                yield from (replace(o, cached=False) for o in outs)
        finally:
            _shut(pool)

    label = "local"

    @property
    def where(self) -> str:
        return f"local process pool of {self.workers}"

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


AUTO_IN_PROCESS_BELOW = 32  # with workers=None, fewer stale runs than this are not worth spawning for

EXECUTORS = "local, inprocess, dask-local or dask://host:port"
_DASK_ADDRESS = re.compile(r"^dask://(?P<host>\[[0-9a-fA-F:]+\]|[^\s/:\[\]]+):(?P<port>\d{1,5})$")


def executor_label(executor) -> str:
    """The name of `executor` as `MRLAB_NIGHTLY_EXECUTOR` spells it (local, inprocess,
    dask-local, dask://host:port); the class name for a backend without a `label`."""
    return str(getattr(executor, "label", None) or type(executor).__name__)


def parse_executor(text: str) -> tuple[str, str | None]:
    """`MRLAB_NIGHTLY_EXECUTOR` / `--executor` as (kind, scheduler address): 'local' (process
    pool, the default), 'inprocess', 'dask-local' (a LocalCluster for the run) or
    'dask://host:port' (an existing Dask scheduler, reached as tcp://host:port)."""
    value = str(text).strip()
    if value in ("local", "inprocess", "dask-local"):
        return value, None
    m = _DASK_ADDRESS.match(value)
    if m and 0 < int(m["port"]) < 65536:
        return "dask", f"tcp://{m['host']}:{m['port']}"
    raise InvalidRequest(f"must be {EXECUTORS}, got {text!r}", field="executor")


def make_executor(services, workers: int | None = None, *, expected_runs: int | None = None,
                  executor: str | None = None) -> ValidationExecutor:
    """The executor named by `executor` (default `services.settings.nightly_executor`).
    local: `workers` processes (1: in this process; None: one per CPU, or in-process when
    fewer than AUTO_IN_PROCESS_BELOW runs are expected); inprocess: always here;
    dask-local: a LocalCluster of `workers` (None: one per CPU); dask://: the cluster's
    own workers (`workers` is not used)."""
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    kind, address = parse_executor(executor or services.settings.nightly_executor)
    if kind == "inprocess":
        return InProcessExecutor(services.validator)
    if kind in ("dask", "dask-local"):
        from mrlab.report.dask_executor import (
            DaskValidationExecutor,  # deferred: import cycle report.executor -> report.dask_executor -> report.executor
        )

        if address is not None and workers is not None:
            log.info("nightly: workers=%d not used, the Dask cluster at %s sizes itself", workers, address)
        return DaskValidationExecutor(WorkerConfig.of(services), address=address,
                                      workers=workers if address is None else None,
                                      local_catalog_url=services.catalog.url if address is None else None)
    n = workers if workers is not None else (os.cpu_count() or 1)
    if workers is None and expected_runs is not None and expected_runs < AUTO_IN_PROCESS_BELOW:
        n = 1
    if n == 1:
        return InProcessExecutor(services.validator)
    return ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=n,
                                         store_url=services.settings.store_url)
