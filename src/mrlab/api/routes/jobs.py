"""Background jobs: GET /api/v1/jobs/{id}."""

from __future__ import annotations

from fastapi import APIRouter

from mrlab.api.deps import ReadToken, ServicesDep
from mrlab.api.models import JobOut

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"])


@router.get("/{job_id}", response_model=JobOut)
def get_job(job_id: str, services: ServicesDep, _: ReadToken) -> JobOut:
    return JobOut.of(services.job(job_id))
