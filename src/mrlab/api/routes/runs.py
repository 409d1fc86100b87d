"""Runs: upload (multipart, streamed to disk), list, show, download, windowed topic reads."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from fastapi import APIRouter, Query, Request, status
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.concurrency import run_in_threadpool

from mrlab.api.bodies import (
    AuditOut,
    AuditPage,
    IngestOut,
    JobOut,
    RunEditOut,
    RunOut,
    RunPage,
    RunPatch,
    TopicData,
    ValidationOut,
)
from mrlab.api.deps import AdminToken, ReadToken, ServicesDep, UploadToken
from mrlab.api.negotiation import negotiate
from mrlab.api.objectfile import LocalFileResponse, ObjectResponse
from mrlab.api.ratelimit import TOO_MANY, UploadSlot
from mrlab.api.routes.foxglove import McapToken
from mrlab.api.routes.jobs import job_response
from mrlab.api.upload import FormLimits, ReceivedFile, receive_multipart
from mrlab.errors import BadUpload, InvalidRequest, NotFound
from mrlab.ingest.bundle import bundle_parts
from mrlab.ingest.columns import Profile
from mrlab.ingest.meta import RunMeta
from mrlab.runmeta import INPUTS, MetaFieldError, parse_meta
from mrlab.services import Services
from mrlab.services.deletion import delete_run as delete
from mrlab.services.mending import mend_run, reupload_warnings
from mrlab.store.catalog.runs import SORT_KEYS, RunFilter, get_run, list_runs, run_audit
from mrlab.store.mcap.foxview import cached_view
from mrlab.store.runfile import verdicts_sidecar
from mrlab.store.topics import TopicWindow, iter_csv, read_window

router = APIRouter(prefix="/api/v1/runs", tags=["runs"])
if TYPE_CHECKING:
    RunSort = str
else:  # a Literal of the sort keys at run time: the OpenAPI schema's enum
    RunSort = Literal[tuple(k for key in SORT_KEYS for k in (key, f"-{key}"))]
INT64_MAX = 2**63 - 1
VARY_ACCEPT = {"Vary": "Accept"}  # the representation depends on Accept: caches key on it
WINDOW_MEDIA = {"json": "application/json", "csv": "text/csv", "arrow": "application/vnd.apache.arrow.stream"}

FILE_PARTS = {
    "file": {"type": "string", "format": "binary",
             "description": "CSV, Parquet, JSON Lines, .mat, MCAP or DICOM (a file, a zip, "
                            "or one series as several 'file' parts)"},
    "profile": {"type": "string", "format": "binary",
                "description": "Rig profile (TOML/JSON) mapping other column names"},
}
RECOVER = {"type": "boolean", "description": "Ingest the readable part of a truncated MCAP"}


def _form_field(f) -> dict:
    """A form part's schema: the field's JSON schema (tags as comma-separated text)."""
    schema = f.json_schema()
    if f.type is list:
        schema = {"type": "string", "description": schema["description"]}
    return schema


UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"] + [f.key for f in INPUTS if f.required],
                    "properties": {**FILE_PARTS, **{f.key: _form_field(f) for f in INPUTS}, "recover": RECOVER},
                }
            }
        },
    }
}


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=IngestOut,
    responses={200: {"model": IngestOut, "description": "Same file uploaded before"},
               202: {"model": JobOut, "description": "Large upload (or its ingest worker lost): ingest runs as a "
                                                     "background job"},
               503: {"description": "The ingest queue is full (MRLAB_INGEST_WORKERS running, MRLAB_INGEST_QUEUE "
                                    "waiting): nothing was stored; retry after the Retry-After header's seconds",
                     "headers": {"Retry-After": {"schema": {"type": "integer"}, "description": "Seconds to wait"}},
                     "content": {"application/problem+json": {}}}, **TOO_MANY},
    openapi_extra=UPLOAD_BODY,
)
async def upload_run(request: Request, services: ServicesDep, _: UploadSlot) -> Response:
    with services.ingest_pool.admitted():  # past the pool and its queue: 503 + Retry-After, nothing stored
        return await _upload(request, services)


async def _upload(request: Request, services: Services) -> Response:
    settings = services.settings
    form = await receive_multipart(request.headers.get("content-type"), request.stream(),
                                   tmp_factory=lambda: services.store.temp_path(".part"),
                                   max_bytes=settings.max_upload_bytes, limits=FormLimits.of(settings))
    try:
        if "file" not in form.files:
            raise BadUpload("multipart body has no 'file' part", field="file")
        meta = _meta(form.fields)
        profile = None
        if "profile" in form.files:
            pf = form.files["profile"]
            profile = Profile.parse(pf.path.read_bytes(), pf.filename)
        recover = form.fields.get("recover", "false").lower() in ("1", "true", "yes")
        f = form.files["file"]
        if len(form.parts["file"]) > 1:  # one DICOM series as several parts: one zip (file I/O, off the loop)
            f = await run_in_threadpool(_bundle, services, form.parts["file"])
        existing = services.ingestor.existing_run(f.sha256)
        if existing:  # a retry also finishes post-ingest work a crash left queued
            warnings = await run_in_threadpool(services.resume_post_ingest, existing)
            return _run_response(services, existing, created=False, warnings=warnings, code=200, sent=meta)
        if f.size_bytes == 0:
            raise BadUpload("empty file", file=f.filename)
        up = await run_in_threadpool(services.ingestor.accept, f.path, filename=f.filename,  # fsync: off the loop
                                     content_type=f.content_type, sha256=f.sha256)
    finally:
        form.cleanup()
    if up.size_bytes > settings.background_ingest_bytes:
        job_id = services.ingest_later(up, meta, profile, recover=recover)
        return job_response(services, services.job(job_id), status_code=202,
                            headers={"Location": f"/api/v1/jobs/{job_id}"})
    result = await services.ingest_upload(up, meta, profile, recover=recover)
    if isinstance(result, str):  # a worker died: the upload is kept, ingested by a durable job
        return job_response(services, services.job(result), status_code=202, headers={"Location": f"/api/v1/jobs/{result}"})
    return _run_response(services, result.run_id, created=result.created, warnings=result.warnings,
                         code=201 if result.created else 200, sent=None if result.created else meta)


def _bundle(services, parts: list[ReceivedFile]) -> ReceivedFile:
    """Several `file` parts (one DICOM series) as one stored zip; it joins `parts`, so
    the form's cleanup removes it unless it was accepted."""

    for p in parts:
        if p.size_bytes == 0:
            raise BadUpload("empty file", file=p.filename, field="file")
    b = bundle_parts([(p.filename, p.path) for p in parts], services.store.temp_path(".zip.part"))
    out = ReceivedFile(b.path, b.filename, "application/zip", b.sha256, b.size_bytes)
    parts.append(out)
    return out


def _meta(fields: dict[str, str]) -> RunMeta:
    """The run metadata of the form's text fields (every field of `runmeta.INPUTS`)."""
    try:
        return RunMeta(**parse_meta({k: v for k, v in fields.items() if k != "recover"}))
    except MetaFieldError as exc:
        raise BadUpload(exc.reason, field=exc.field) from None


def _run_response(services, run_id: str, *, created: bool, warnings: list[str], code: int,
                  sent: RunMeta | None = None) -> JSONResponse:
    """The run (and, for a re-upload, a warning per metadata field it ignored)."""
    with services.catalog.session() as s:
        run = RunOut.of(get_run(s, run_id))
    if sent is not None:
        warnings = warnings + reupload_warnings(run_id, sent.sent(), run.metadata)
    body = IngestOut(run=run, created=created, warnings=warnings).model_dump(mode="json")
    return JSONResponse(body, status_code=code, headers={"Location": f"/api/v1/runs/{run_id}"})


@router.get("", response_model=RunPage)
def runs(
    services: ServicesDep,
    _: ReadToken,
    rig: str | None = None,
    kind: str | None = None,
    tag: str | None = None,
    verdict: Literal["pass", "fail", "inconclusive"] | None = None,
    source: str | None = None,
    start_after_ns: int | None = Query(None, ge=0, le=INT64_MAX, description="Runs starting at or after this Unix ns"),
    start_before_ns: int | None = Query(None, ge=0, le=INT64_MAX, description="Runs starting before this Unix ns"),
    sort: Annotated[RunSort, Query(description=(
        "Order: start (first sample), duration, rig, kind, catalogued, id; '-' first for descending"))] = "-start",
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
) -> RunPage:
    f = RunFilter(rig=rig, kind=kind, tag=tag, verdict=verdict, source=source,
                  start_after_ns=start_after_ns, start_before_ns=start_before_ns)
    with services.catalog.session() as s:
        rows, total = list_runs(s, f, limit=limit, offset=offset, sort=sort)
        items = [RunOut.of(r) for r in rows]
    nxt = None
    if offset + limit < total:
        params = {k: v for k, v in dict(rig=rig, kind=kind, tag=tag, verdict=verdict, source=source,
                                        start_after_ns=start_after_ns, start_before_ns=start_before_ns,
                                        sort=None if sort == "-start" else sort).items() if v is not None}
        params.update(limit=limit, offset=offset + limit)
        nxt = "/api/v1/runs?" + "&".join(f"{k}={v}" for k, v in params.items())
    return RunPage(items=items, total=total, limit=limit, offset=offset, next=nxt)


@router.get("/{run_id}", response_model=RunOut)
def run(run_id: str, services: ServicesDep, _: ReadToken) -> RunOut:
    with services.catalog.session() as s:
        return RunOut.of(get_run(s, run_id))


@router.patch("/{run_id}", response_model=RunEditOut,
              responses={422: {"description": "A field that is unknown, fixed at upload or out of range"}})
async def edit_run(run_id: str, body: RunPatch, services: ServicesDep, token: UploadToken) -> RunEditOut:
    """Mend a run's metadata (kind, line length, feedback time, tags, baseline...): needs
    the upload scope (or admin); every change is audited with the token's name, and a
    change that bears on verdicts re-validates the run."""
    fields = body.model_dump(exclude_unset=True)
    if not fields:
        raise InvalidRequest(f"the body names no field to change; editable: {', '.join(RunPatch.model_fields)}")
    settings = services.settings
    try:
        result = await run_in_threadpool(mend_run, services.catalog, services.validator, run_id, fields,
                                         who=token.name, token_id=token.id, spec_version=settings.spec_version,
                                         auto_validate=settings.auto_validate)
    except MetaFieldError as exc:
        raise InvalidRequest(exc.reason, field=exc.field) from None
    with services.catalog.session() as s:
        run = RunOut.of(get_run(s, run_id))
    latest = ValidationOut(**result.validations[-1].to_json()) if result.validations else None
    return RunEditOut(run=run, changes=[AuditOut.of(a) for a in result.changes], validation=latest,
                      warnings=result.warnings)


@router.delete("/{run_id}", status_code=status.HTTP_204_NO_CONTENT, response_class=Response,
               responses={409: {"description": "A job on the run is running: delete it when the job has ended"}})
async def delete_run(run_id: str, services: ServicesDep, token: AdminToken) -> Response:
    """Delete the run (admin scope): its catalog row, its MCAP and verdicts files, its
    upload (unless another run came from it) and its cached exports. Recorded in the run's
    audit trail, which stays readable at `.../audit`. A second DELETE answers 404."""

    await run_in_threadpool(delete, services.catalog, services.store, run_id, who=token.name, token_id=token.id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{run_id}/audit", response_model=AuditPage)
def audit(run_id: str, services: ServicesDep, _: ReadToken) -> AuditPage:
    """Who changed which metadata field of the run, when, from what to what; a deleted
    run's trail (ending with its deletion) stays readable."""
    with services.catalog.session() as s:
        return AuditPage(run_id=run_id, items=[AuditOut.of(a) for a in run_audit(s, run_id)])


@router.get("/{run_id}/mcap", response_class=FileResponse,
            responses={200: {"content": {"application/x-mcap": {}}}, 206: {"description": "Partial content (Range)"}})
def download(run_id: str, services: ServicesDep, _: McapToken,
             verdicts: bool = Query(False, description="Add the run's verdicts as a /validation/verdicts channel"),
             robot: bool = Query(False, description="Add the robot for Foxglove's 3D panel (/tf, /robot/scene)")) -> FileResponse:
    """The run file (from an S3 store, streamed from the bucket unless cached here); with
    `verdicts`/`robot`, its Foxglove view (the run file with those channels merged in, built
    once and cached). `?ticket=` from `.../foxglove` authorises."""
    with services.catalog.session() as s:
        run = get_run(s, run_id)
    store = services.store
    if not (verdicts or robot) and hasattr(store, "open_stream") and not (store.data_dir / run.mcap_path).exists():

        return ObjectResponse(store, run.mcap_path, media_type="application/x-mcap", filename=f"{run_id}.mcap")
    path = store.local(run.mcap_path)
    if verdicts or robot:

        key = verdicts_sidecar(run.mcap_path)
        sidecar = services.store.local(key) if services.store.exists(key) else None
        path = cached_view(run_id, path, services.settings.data_dir / "cache" / "mcap", verdicts_path=sidecar,
                           verdicts=verdicts, robot=robot)
    return LocalFileResponse(path, media_type="application/x-mcap", filename=f"{run_id}.mcap")


@router.get("/{run_id}/topics/{topic:path}", response_model=TopicData,
            responses={200: {"content": {"text/csv": {}, "application/vnd.apache.arrow.stream": {}}}})
def topic_window(
    run_id: str,
    topic: str,
    request: Request,
    services: ServicesDep,
    _: ReadToken,
    start: float | None = Query(None, ge=-1e9, le=1e9, description="Window start, s since the run's first sample"),
    end: float | None = Query(None, ge=-1e9, le=1e9, description="Window end (exclusive), s since the run's first sample"),
    max_points: Annotated[int | None, Query(ge=2, le=1_000_000)] = None,
    decimation: Literal["minmax", "lttb"] = "minmax",
    format: Annotated[Literal["json", "csv", "arrow"] | None, Query(description=(
        "json, csv or arrow; without it, the Accept header chooses (default json)"))] = None,
) -> Response:
    chosen = negotiate(request.headers.get("accept"), WINDOW_MEDIA, chosen=format)
    if start is not None and end is not None and end <= start:
        raise InvalidRequest("end must be after start", field="end")
    topic = "/" + topic.lstrip("/")
    with services.catalog.session() as s:
        run = get_run(s, run_id)
        if topic not in {c.topic for c in run.channels}:
            raise NotFound(f"run {run_id!r} has no topic {topic!r}; topics: {', '.join(c.topic for c in run.channels)}")
    path = services.store.reader(run.mcap_path)  # S3: ranged reads of the summary and the chunks needed
    if chosen == "csv" and max_points is None and run.end_ns is not None:  # every sample, a minute at a time
        return StreamingResponse(iter_csv(path, topic, run_start_ns=run.start_ns or 0, run_end_ns=run.end_ns,
                                          start_s=start, end_s=end), media_type="text/csv", headers=VARY_ACCEPT)
    w: TopicWindow = read_window(path, topic, run_start_ns=run.start_ns or 0,
                                 start_s=start, end_s=end, max_points=max_points, method=decimation)
    if chosen == "csv":
        return Response(w.to_csv(), media_type="text/csv", headers=VARY_ACCEPT)
    if chosen == "arrow":
        return Response(w.to_arrow(), media_type=WINDOW_MEDIA["arrow"], headers=VARY_ACCEPT)
    return JSONResponse(headers=VARY_ACCEPT, content=TopicData(run_id=run_id, topic=topic, start_s=start, end_s=end, count=w.count, total=w.total,
                                  decimation=w.method, t_s=w.t_s.tolist(),
                                  columns={k: v.tolist() for k, v in w.columns.items()}).model_dump(mode="json"))
