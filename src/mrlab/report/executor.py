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
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Iterable, Iterator, Protocol

from mrlab.errors import InvalidRequest, MrlabError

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
        return Outcome(run_id, out["status"], bool(out.get("cached")))
    except (MrlabError, OSError, ValueError) as exc:
        return Outcome(run_id, None, error=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # one broken run must not stop the night: it is reported as an error
        log.exception("validation of %s crashed", run_id)
        return Outcome(run_id, None, error=f"{type(exc).__name__}: {exc}")


class InProcessExecutor:
    """Validate one run after another with the caller's Validator (pool size 1)."""

    def __init__(self, validator) -> None:
        self.validator = validator

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]:
        for rid in run_ids:
            yield _one(self.validator, rid, spec_version)

    def close(self) -> None:
        pass


class ExecutorUnavailable(MrlabError):
    """The configured validation cluster cannot be reached or has no workers."""

    status = 503
    title = "Validation executor unavailable"
    type_slug = "executor-unavailable"

    def __init__(self, where: str, reason: str) -> None:
        super().__init__(f"validation executor {where} unavailable: {reason}", executor=where, reason=reason)


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker needs to open the catalog and run store itself; small and picklable.
    The spec comes from the worker's own MRLAB_SPECS_DIR, checked by digest per task."""

    catalog_url: str
    data_dir: str
    store_url: str | None = None

    @classmethod
    def of(cls, services) -> "WorkerConfig":
        return cls(services.catalog.url, str(services.store.data_dir), services.settings.store_url)

    def open_validator(self):
        """A Validator over this catalog and store; MrlabError if a local path is absent here
        (a remote worker without the shared disk would otherwise create an empty catalog)."""
        from mrlab.store.catalog import Catalog
        from mrlab.store.files import open_store
        from mrlab.validation import Validator

        host = socket.gethostname()
        sqlite_file = self.catalog_url[len("sqlite:///"):].split("?", 1)[0] if self.catalog_url.startswith("sqlite:///") else None
        if sqlite_file is not None and not Path(sqlite_file).is_file():
            raise MrlabError(f"catalog {self.catalog_url} not found on worker host {host}: workers need the "
                             f"caller's database (MRLAB_DATABASE_URL) and run store")
        if not self.store_url and not Path(self.data_dir).is_dir():
            raise MrlabError(f"data folder {self.data_dir} not found on worker host {host}: workers need the "
                             f"caller's run store (shared folder or MRLAB_STORE_URL)")
        return Validator(Catalog(self.catalog_url, run_migrations=False), open_store(Path(self.data_dir), self.store_url))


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


def _init_worker(config: WorkerConfig) -> None:
    """Process pool initializer: open the catalog and store before the first task."""
    _validator_for(config)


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
    from mrlab.validate import load_spec
    from mrlab.validation import spec_digest

    return spec_digest(load_spec(spec_version))


def chunk_failed(run_ids: list[str], exc: BaseException) -> list[Outcome]:
    """A task that died as a whole (worker lost, cannot open the catalog...): each of its
    runs becomes a failed outcome with the reason."""
    return [Outcome(rid, None, error=f"{type(exc).__name__}: {exc}") for rid in run_ids]


class ProcessPoolValidationExecutor:
    """Validate on a local pool of `workers` processes ('spawn': no inherited engines or
    threads), `chunk` runs per task, at most `in_flight` tasks queued so ids stream."""

    def __init__(self, catalog_url: str, data_dir, *, workers: int, chunk: int = 8, in_flight: int | None = None,
                 store_url: str | None = None) -> None:
        if workers < 2:
            raise ValueError(f"workers must be >= 2 for a process pool (1 = in-process), got {workers}")
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        self.workers, self.chunk = workers, chunk
        self.in_flight = in_flight or 4 * workers
        self.config = WorkerConfig(catalog_url, str(data_dir), store_url)
        self._pool: ProcessPoolExecutor | None = None  # started at the first run id: a warm night spawns nothing

    def _submit(self, part: list[str], spec_version: str | None, digest: str | None) -> Future:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_worker, initargs=(self.config,))
        return self._pool.submit(_validate_chunk, self.config, part, spec_version, digest)

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]:
        ids = iter(run_ids)
        pending: deque[Future] = deque()
        digest: str | None = None
        while True:
            while len(pending) < self.in_flight:
                part = list(islice(ids, self.chunk))
                if not part:
                    break
                digest = digest or caller_digest(spec_version)
                pending.append(self._submit(part, spec_version, digest))
            if not pending:
                return
            yield from pending.popleft().result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


AUTO_IN_PROCESS_BELOW = 32  # with workers=None, fewer stale runs than this are not worth spawning for

EXECUTORS = "local, inprocess, dask-local or dask://host:port"
_DASK_ADDRESS = re.compile(r"^dask://(?P<host>\[[0-9a-fA-F:]+\]|[^\s/:\[\]]+):(?P<port>\d{1,5})$")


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
        from mrlab.report.dask_executor import DaskValidationExecutor

        if address is not None and workers is not None:
            log.info("nightly: workers=%d not used, the Dask cluster at %s sizes itself", workers, address)
        return DaskValidationExecutor(WorkerConfig.of(services), address=address,
                                      workers=workers if address is None else None)
    n = workers if workers is not None else (os.cpu_count() or 1)
    if workers is None and expected_runs is not None and expected_runs < AUTO_IN_PROCESS_BELOW:
        n = 1
    if n == 1:
        return InProcessExecutor(services.validator)
    return ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=n,
                                         store_url=services.settings.store_url)
