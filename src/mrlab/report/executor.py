"""Fan-out of validations behind one small port, so a cluster backend (Dask, Ray: issue
10) can replace the local process pool. A backend takes run ids and yields one Outcome
per run; verdicts land in the catalog (the Validator's cache), not in the outcome."""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from itertools import islice
from typing import Iterable, Iterator, Protocol

from mrlab.errors import MrlabError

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


_WORKER = None


def _init_worker(catalog_url: str, data_dir: str) -> None:
    """Each worker process opens its own catalog engine and store (SQLite WAL with a busy
    timeout serialises the writers)."""
    global _WORKER
    from mrlab.store.catalog import Catalog
    from mrlab.store.files import LocalStore
    from mrlab.validation import Validator

    _WORKER = Validator(Catalog(catalog_url, run_migrations=False), LocalStore(data_dir))


def _validate_chunk(run_ids: list[str], spec_version: str | None) -> list[Outcome]:
    return [_one(_WORKER, rid, spec_version) for rid in run_ids]


class ProcessPoolValidationExecutor:
    """Validate on a local pool of `workers` processes ('spawn': no inherited engines or
    threads), `chunk` runs per task, at most `in_flight` tasks queued so ids stream."""

    def __init__(self, catalog_url: str, data_dir, *, workers: int, chunk: int = 8, in_flight: int | None = None) -> None:
        if workers < 2:
            raise ValueError(f"workers must be >= 2 for a process pool (1 = in-process), got {workers}")
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        self.workers, self.chunk = workers, chunk
        self.in_flight = in_flight or 4 * workers
        self._args = (catalog_url, str(data_dir))
        self._pool: ProcessPoolExecutor | None = None  # started at the first run id: a warm night spawns nothing

    def _submit(self, part: list[str], spec_version: str | None) -> Future:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_worker, initargs=self._args)
        return self._pool.submit(_validate_chunk, part, spec_version)

    def validate_many(self, run_ids: Iterable[str], spec_version: str | None) -> Iterator[Outcome]:
        ids = iter(run_ids)
        pending: deque[Future] = deque()
        while True:
            while len(pending) < self.in_flight:
                part = list(islice(ids, self.chunk))
                if not part:
                    break
                pending.append(self._submit(part, spec_version))
            if not pending:
                return
            yield from pending.popleft().result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


AUTO_IN_PROCESS_BELOW = 32  # with workers=None, fewer stale runs than this are not worth spawning for


def make_executor(services, workers: int | None = None, *, expected_runs: int | None = None) -> ValidationExecutor:
    """The local executor for `workers` (1: in this process; None: one process per CPU,
    or in-process when fewer than AUTO_IN_PROCESS_BELOW runs are expected)."""
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    n = workers if workers is not None else (os.cpu_count() or 1)
    if workers is None and expected_runs is not None and expected_runs < AUTO_IN_PROCESS_BELOW:
        n = 1
    if n == 1:
        return InProcessExecutor(services.validator)
    return ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=n)
