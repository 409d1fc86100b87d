"""Background jobs: GET /api/v1/jobs (newest first) and /api/v1/jobs/{id}, with progress
while running and `Retry-After` while the job has not ended (poll no faster than that)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse

from mrlab.api.bodies import JobOut, JobPage
from mrlab.api.deps import ReadToken, ServicesDep
from mrlab.store.catalog import jobs as job_rows
from mrlab.store.catalog.tables import Job

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"])
RETRY_AFTER_S = 2  # a poll interval that sees a large ingest's progress move


def job_response(services, job: Job, *, status_code: int = 200, headers: dict | None = None) -> JSONResponse:
    """A job as JSON; `Retry-After` while it is queued or running."""
    body = JobOut.of(job, services.job_progress.get(job.id)).model_dump(mode="json")
    headers = dict(headers or {})
    if job.status in ("queued", "running"):
        headers["Retry-After"] = str(RETRY_AFTER_S)
    return JSONResponse(body, status_code=status_code, headers=headers)


@router.get("", response_model=JobPage)
def list_jobs(
    services: ServicesDep,
    _: ReadToken,
    status: Literal["queued", "running", "done", "failed"] | None = None,
    kind: Annotated[str | None, Query(max_length=32, description="ingest | validate")] = None,
    run_id: Annotated[str | None, Query(max_length=64)] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
) -> JobPage:
    rows, total = job_rows.page(services.catalog, status=status, kind=kind, run_id=run_id, limit=limit, offset=offset)
    items = [JobOut.of(j, services.job_progress.get(j.id)) for j in rows]
    return JobPage(items=items, total=total, limit=limit, offset=offset)


@router.get("/{job_id}", response_model=JobOut,
            responses={200: {"description": "The job; Retry-After (s) while it is queued or running"}})
def get_job(job_id: str, services: ServicesDep, _: ReadToken) -> JSONResponse:
    return job_response(services, services.job(job_id))
