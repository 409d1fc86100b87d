"""Nightly reports: POST /api/v1/reports (upload scope, like validating a run), GET
/api/v1/reports (list) and GET /api/v1/reports/{date} (HTML, or ?format=json|junit)."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Literal

from fastapi import APIRouter, Query, status
from fastapi.responses import FileResponse
from starlette.concurrency import run_in_threadpool

from mrlab.api.deps import ReadToken, ServicesDep, UploadToken
from mrlab.errors import InvalidRequest
from mrlab.report import DriftRule, NightlyOptions, get_report, list_reports, report_file, report_summary, run_nightly
from mrlab.report.render import MEDIA_TYPES

router = APIRouter(prefix="/api/v1/reports", tags=["reports"])


def _since(text: str | None) -> datetime | None:
    if not text:
        return None
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise InvalidRequest(f"since must be YYYY-MM-DD or an ISO 8601 time, got {text!r}", field="since") from None
    return t if t.tzinfo else t.replace(tzinfo=timezone.utc)


@router.post("", status_code=status.HTTP_201_CREATED)
async def create(
    services: ServicesDep,
    _: UploadToken,
    date: str | None = Query(None, description="Report date YYYY-MM-DD (default today, UTC); re-running a date replaces it"),
    since: str | None = Query(None, description="Runs catalogued, started or validated since (default: the previous report)"),
    format: str = Query("html,json,junit", description="Comma list of html, json, junit"),
    spec: str | None = Query(None, description="Spec version (default: configured, else latest)"),
    workers: int | None = Query(None, ge=1, le=64, description="Validation processes (1 = in the server process)"),
    drift: float = Query(0.25, gt=0, description="Key-metric drift limit, fraction of the trailing median"),
) -> dict:
    """Validate new and stale runs, write the report and return its summary; `regression`
    is true when anything was flagged."""
    try:
        opts = NightlyOptions(date=date, since=_since(since), formats=format, spec_version=spec, workers=workers,
                              drift=DriftRule(fraction=drift))
    except ValueError as exc:
        raise InvalidRequest(str(exc)) from None
    result = await run_in_threadpool(run_nightly, services, opts)
    row = get_report(services.catalog, result.report.date)
    body = report_summary(row)
    body["regressions"] = [g.to_dict() for g in result.report.regressions]
    body["errors"] = [{"run_id": e.run_id, "error": e.error} for e in result.report.errors]
    body["newly_failing"] = [list(p) for p in result.report.newly_failing]
    return body


@router.get("")
def index(services: ServicesDep, _: ReadToken, limit: int = Query(100, ge=1, le=1000)) -> dict:
    """Reports, newest first."""
    return {"items": [report_summary(r) for r in list_reports(services.catalog, limit=limit)]}


@router.get("/{date}", response_class=FileResponse,
            responses={200: {"content": {"text/html": {}, "application/json": {}, "application/xml": {}}}})
def show(services: ServicesDep, _: ReadToken, date: str,
         format: Literal["html", "json", "junit"] = Query("html")) -> FileResponse:
    """The stored report of `date`: self-contained HTML, JSON, or JUnit XML."""
    path = report_file(services, date, format)
    return FileResponse(path, media_type=MEDIA_TYPES[format], filename=path.name if format != "html" else None,
                        content_disposition_type="inline")
