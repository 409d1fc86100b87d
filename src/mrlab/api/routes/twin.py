"""Reproductions of the paper's figures and digital-twin fits, as background jobs:
POST /api/v1/reproductions, GET /api/v1/reproductions/{id}; POST /api/v1/runs/{id}/fit,
GET /api/v1/runs/{id}/fit/{job_id}."""

from __future__ import annotations

import json
from typing import Any, Literal

from fastapi import APIRouter, Query
from fastapi.responses import FileResponse, JSONResponse
from pydantic import BaseModel, Field

from mrlab.api.bodies import JobOut
from mrlab.api.deps import ReadToken, ServicesDep
from mrlab.api.ratelimit import TOO_MANY, UploadSlot
from mrlab.errors import NotFound
from mrlab.services import reproductions as rjobs
from mrlab.store.catalog.runs import get_run

router = APIRouter(prefix="/api/v1", tags=["twin"])
_TOO_MANY: dict[int | str, dict[str, Any]] = {k: dict(v) for k, v in TOO_MANY.items()}


class ReproductionIn(BaseModel):
    n_draws: int = Field(default=3, ge=1, le=rjobs.MAX_DRAWS, description="Monte Carlo draws of the parameters")
    lengths_ft: list[float] = Field(default_factory=lambda: [15.0, 30.0, 40.0, 45.0], max_length=4,
                                    description="Line lengths, ft, among the paper's 15, 30, 40, 45")
    protocols: list[str] = Field(default_factory=list, max_length=32, description="Protocols (default: every one)")
    seed: int = Field(default=0, ge=0, le=2**32 - 1)


class JobResult(BaseModel):
    job: JobOut
    result: dict | None = Field(description="The result once the job is done (null while it runs)")


def _accepted(job_id: str, services, location: str) -> JSONResponse:
    body = JobOut.of(services.job(job_id)).model_dump(mode="json")
    body["links"]["result"] = location
    return JSONResponse(body, status_code=202, headers={"Location": location})


@router.post("/reproductions", status_code=202, response_model=JobOut, responses=_TOO_MANY)
def start_reproduction(body: ReproductionIn, services: ServicesDep, _: UploadSlot) -> JSONResponse:
    """Run every protocol at the paper's line lengths on Monte Carlo draws; the report
    (JSON, or HTML with ?format=html) at the Location once the job is done."""
    params = rjobs.check_request(body.n_draws, body.lengths_ft, body.protocols) | {"seed": body.seed}
    job_id = rjobs.queue(services, "reproduce", params)
    return _accepted(job_id, services, f"/api/v1/reproductions/{job_id}")


@router.get("/reproductions/{job_id}", response_model=JobResult,
            responses={200: {"content": {"text/html": {}}}})
def get_reproduction(job_id: str, services: ServicesDep, _: ReadToken,
                     format: Literal["json", "html"] = Query("json")):
    job, path = rjobs.result(services, job_id, "reproduce", format)
    if format == "html" and path is not None:
        return FileResponse(path, media_type="text/html")
    res = json.loads(path.read_text()) if path is not None and format == "json" else None
    return JobResult(job=JobOut.of(job), result=res)


@router.post("/runs/{run_id}/fit", status_code=202, response_model=JobOut, responses=_TOO_MANY)
def start_fit(run_id: str, services: ServicesDep, _: UploadSlot) -> JSONResponse:
    """Fit the simulator's physical parameters to the run (the rig's digital twin) and
    store the twin run linked to it; fit and twin run id at the Location when done."""
    with services.catalog.session() as s:
        get_run(s, run_id)  # 404 before any work
    job_id = rjobs.queue(services, "fit", {}, run_id=run_id)
    return _accepted(job_id, services, f"/api/v1/runs/{run_id}/fit/{job_id}")


@router.get("/runs/{run_id}/fit/{job_id}", response_model=JobResult)
def get_fit(run_id: str, job_id: str, services: ServicesDep, _: ReadToken) -> JobResult:
    job, path = rjobs.result(services, job_id, "fit")
    if job.run_id != run_id:

        raise NotFound(f"job {job_id!r} is not a fit of run {run_id!r}")
    return JobResult(job=JobOut.of(job), result=json.loads(path.read_text()) if path is not None else None)
