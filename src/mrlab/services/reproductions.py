"""Reproductions and twin fits as durable background jobs: queued in the catalog (kind
"reproduce" / "fit"), run by the service's job threads, results written as files under
`<data_dir>/reproductions/` and `<data_dir>/fits/` (atomic), retrievable by job id."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, NotRequired, TypedDict

from mrlab.errors import InvalidRequest, MrlabError, NotFound
from mrlab.protocols import PROTOCOLS
from mrlab.reproduce import render_html, reproduce
from mrlab.reproduce.montecarlo import PAPER_LENGTHS_FT
from mrlab.services import jobs
from mrlab.services.twins import fit_and_store
from mrlab.store.catalog.tables import Job

if TYPE_CHECKING:  # container.py runs these jobs (and imports this module when it does)
    from mrlab.services.container import Services

log = logging.getLogger(__name__)
MAX_DRAWS = 20


class ReproduceParams(TypedDict):
    """A reproduce job's stored parameters (`check_request`; seed and workers optional)."""

    n_draws: int
    lengths_ft: list[float]
    protocols: list[str]
    seed: NotRequired[int]
    workers: NotRequired[int]


def check_request(n_draws: int, lengths_ft: Iterable[float] | None, protocols: Iterable[str] | None) -> ReproduceParams:
    """The job's parameters, checked (InvalidRequest naming the field)."""

    if not 1 <= int(n_draws) <= MAX_DRAWS:
        raise InvalidRequest(f"n_draws must be in 1-{MAX_DRAWS}, got {n_draws}", field="n_draws")
    lengths = [float(x) for x in (lengths_ft or PAPER_LENGTHS_FT)]
    bad = [x for x in lengths if x not in PAPER_LENGTHS_FT]
    if bad or not lengths:
        raise InvalidRequest(f"lengths_ft must be among {list(PAPER_LENGTHS_FT)}, got {bad or lengths}", field="lengths_ft")
    names = [p.name for p in PROTOCOLS]
    protos = list(protocols or names)
    unknown = [p for p in protos if p not in names]
    if unknown or not protos:
        raise InvalidRequest(f"unknown protocols {unknown}; known: {', '.join(names)}", field="protocols")
    return {"n_draws": int(n_draws), "lengths_ft": sorted(set(lengths)), "protocols": protos}


def folder(services: Services, kind: str) -> Path:
    p = Path(services.store.data_dir) / ("reproductions" if kind == "reproduce" else "fits")
    p.mkdir(parents=True, exist_ok=True)
    return p


def queue(services: Services, kind: str, params: Mapping[str, object], run_id: str | None = None) -> str:
    """Queue a durable job and start it in the background; its id."""
    with services.catalog.session() as s:
        job_id = jobs.queue_job(s, kind, run_id=run_id, params=dict(params)).id
    services.start_job(job_id)
    return job_id


def _write(services: Services, path: Path, text: str) -> None:
    with services.store.writing(path, replace=True) as fh:
        fh.write(text.encode())


def run(services: Services, job: Job) -> None:
    """Body of a claimed reproduce/fit job: do the work, write the result, finish the job."""
    params = json.loads(job.params_json or "{}")
    status, error = "done", None
    try:
        if job.kind == "reproduce":

            rep = reproduce(n_draws=params["n_draws"], lengths_ft=tuple(params["lengths_ft"]),
                            protocols=tuple(params["protocols"]), seed=int(params.get("seed", 0)),
                            workers=int(params.get("workers", 2)))
            d = folder(services, "reproduce")
            _write(services, d / f"{job.id}.json", json.dumps(rep, indent=1, allow_nan=False))
            _write(services, d / f"{job.id}.html", render_html(rep))
        else:

            if job.run_id is None:
                raise NotFound(f"fit job {job.id!r} names no run")
            out = fit_and_store(services.catalog, services.store, job.run_id, workers=int(params.get("workers", 2)),
                                post_ingest=services.post_ingest)
            _write(services, folder(services, "fit") / f"{job.id}.json", json.dumps(out.to_dict(), indent=1, allow_nan=False))
    except MrlabError as exc:
        status, error = "failed", jobs.JobError.of(exc)
    except ValueError as exc:  # Unfittable and parameter refusals: the input's fault, said why
        status, error = "failed", jobs.JobError(type(exc).__name__, str(exc))
    except Exception as exc:  # a job must end with a status, whatever happened
        log.exception("%s job %s crashed", job.kind, job.id)
        status, error = "failed", jobs.JobError(jobs.CRASHED, f"{type(exc).__name__}: {exc}")
    jobs.finish(services.catalog, job.id, status, error=error)


def result(services: Services, job_id: str, kind: str, fmt: str = "json") -> tuple[Job, Path | None]:
    """(job, result file or None while it runs) of a reproduce/fit job."""
    job = services.job(job_id)
    if job.kind != kind:
        raise NotFound(f"no {kind} job {job_id!r}")
    ext = {"json": ".json", "html": ".html"}.get(fmt)
    if ext is None or (kind == "fit" and fmt != "json"):
        raise InvalidRequest(f"format must be json{' or html' if kind == 'reproduce' else ''}, got {fmt!r}", field="format")
    path = folder(services, kind) / f"{job_id}{ext}"
    return job, (path if job.status == "done" and path.is_file() else None)
