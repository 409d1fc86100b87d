"""Nightly reports: POST /api/v1/reports (upload scope, like validating a run), GET
/api/v1/reports (list) and GET /api/v1/reports/{date} (HTML, or ?format=json|junit)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from fastapi import APIRouter, Query, Request, status
from fastapi.responses import FileResponse, RedirectResponse, Response
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from mrlab.api.deps import PageToken, ReadToken, ServicesDep, UploadToken
from mrlab.api.negotiation import negotiate
from mrlab.errors import InvalidRequest
from mrlab.report import DriftRule, NightlyOptions, get_report, list_reports, report_file, report_summary, run_nightly
from mrlab.report.render import MEDIA_TYPES, parse_formats

router = APIRouter(prefix="/api/v1/reports", tags=["reports"])


class ReportOut(BaseModel):
    """A catalogued report: counts of runs by overall status, and links to each format."""

    date: str
    created_at: str
    spec_version: str
    n_runs: int
    n_validated: int = Field(description="Runs validated by this report (the others came from the cache)")
    runs: dict[str, int] = Field(description="Runs by overall status: pass, fail, inconclusive, error")
    n_regressions: int
    regression: bool
    formats: list[str]
    links: dict[str, str]


class RegressionOut(BaseModel):
    run_id: str
    rig: str
    start_ns: int | None
    check_id: str
    kind: str = Field(description="out_of_spec | drift")
    value: float | None = Field(description="SI, in `unit`")
    reference: float | None = Field(description="The threshold (out_of_spec) or the trailing median (drift)")
    unit: str
    reason: str
    new: bool = Field(description="Not failing on this rig in the previous report")


class RunErrorOut(BaseModel):
    run_id: str
    error: str | None


class CreatedReportOut(ReportOut):
    regressions: list[RegressionOut]
    errors: list[RunErrorOut]
    newly_failing: list[list[str]] = Field(description="[rig, check_id] failing now, not in the previous report")


class ReportList(BaseModel):
    items: list[ReportOut]


def _since(text: str | None) -> datetime | None:
    if not text:
        return None
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise InvalidRequest(f"since must be YYYY-MM-DD or an ISO 8601 time, got {text!r}", field="since") from None
    return t if t.tzinfo else t.replace(tzinfo=UTC)


@router.post("", status_code=status.HTTP_201_CREATED, response_model=CreatedReportOut)
async def create(
    services: ServicesDep,
    _: UploadToken,
    date: str | None = Query(None, description="Report date YYYY-MM-DD (default today, UTC); re-running a date replaces it"),
    since: str | None = Query(None, description="Runs catalogued, started or validated since (default: the previous report)"),
    format: str = Query("html,json,junit", description="Comma list of html, json, junit"),
    spec: str | None = Query(None, description="Spec version (default: configured, else latest)"),
    workers: int | None = Query(None, ge=1, le=64, description="Validation processes (1 = in the server process)"),
    drift: float = Query(0.25, gt=0, description="Key-metric drift limit, fraction of the trailing median"),
) -> CreatedReportOut:
    """Validate new and stale runs, write the report and return its summary; `regression`
    is true when anything was flagged."""
    try:
        opts = NightlyOptions(date=date, since=_since(since), formats=parse_formats(format), spec_version=spec, workers=workers,
                              drift=DriftRule(fraction=drift))
    except ValueError as exc:
        raise InvalidRequest(str(exc)) from None
    result = await run_in_threadpool(run_nightly, services, opts)
    row = get_report(services.catalog, result.report.date)
    body = report_summary(row)
    body["regressions"] = [g.to_dict() for g in result.report.regressions]
    body["errors"] = [{"run_id": e.run_id, "error": e.error} for e in result.report.errors]
    body["newly_failing"] = [list(p) for p in result.report.newly_failing]
    return CreatedReportOut(**body)


@router.get("", response_model=ReportList)
def index(services: ServicesDep, _: ReadToken, limit: int = Query(100, ge=1, le=1000)) -> ReportList:
    """Reports, newest date first."""
    return ReportList(items=[ReportOut(**report_summary(r)) for r in list_reports(services.catalog, limit=limit)])


@router.get("/{date}", response_class=FileResponse,
            responses={200: {"content": {"text/html": {}, "application/json": {}, "application/xml": {}}}})
def show(request: Request, services: ServicesDep, auth: PageToken, date: str,
         format: Literal["html", "json", "junit"] | None = Query(None, description=(
             "html, json or junit; without it, the Accept header chooses (default html)"))) -> Response:
    """The stored report of `date`: self-contained HTML, JSON, or JUnit XML (`format`, or
    the Accept header). In a browser, open it once with `?token=...`: the token is kept in
    an HttpOnly cookie."""
    if isinstance(auth, RedirectResponse):
        return auth
    fmt = negotiate(request.headers.get("accept"), MEDIA_TYPES, chosen=format)
    path = report_file(services, date, fmt)
    return FileResponse(path, media_type=MEDIA_TYPES[fmt], filename=path.name if fmt != "html" else None,
                        content_disposition_type="inline", headers={"Vary": "Accept"})
