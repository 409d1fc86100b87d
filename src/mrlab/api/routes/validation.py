"""Validation of runs: POST /api/v1/runs/{id}/validate, GET /api/v1/runs/{id}/verdicts."""

from __future__ import annotations

from fastapi import APIRouter, Query
from starlette.concurrency import run_in_threadpool

from mrlab.api.bodies import ValidationOut, VerdictsOut
from mrlab.api.deps import ReadToken, ServicesDep, UploadToken
from mrlab.errors import NotFound
from mrlab.store.catalog.records import validation_dict
from mrlab.store.catalog.runs import get_run
from mrlab.store.catalog.validations import history

router = APIRouter(prefix="/api/v1/runs", tags=["validation"])


@router.post("/{run_id}/validate", response_model=ValidationOut)
async def validate(
    run_id: str,
    services: ServicesDep,
    _: UploadToken,
    spec: str | None = Query(None, description="Spec version, e.g. v1 (default: latest)"),
    force: bool = Query(False, description="Recompute even if this run and spec were validated before"),
) -> ValidationOut:
    out = await run_in_threadpool(services.validator.validate, run_id, spec_version=spec, force=force)
    return ValidationOut(**out.to_json())


@router.get("/{run_id}/verdicts", response_model=VerdictsOut)
def verdicts(
    run_id: str,
    services: ServicesDep,
    _: ReadToken,
    spec: str | None = Query(None, description="Only validations under this spec version"),
) -> VerdictsOut:
    with services.catalog.session() as s:
        run = get_run(s, run_id)
        items = [validation_dict(v) for v in history(s, run_id, spec)]
    if not items and spec:
        raise NotFound(f"run {run_id!r} has no validation under spec {spec!r}")
    return VerdictsOut(run_id=run_id, verdict=run.verdict, spec_version=run.spec_version,
                       latest=ValidationOut(**items[0]) if items else None,
                       history=[ValidationOut(**i) for i in items])
