"""REST request and response bodies (pydantic). Times: `*_ns` Unix nanoseconds, `*_s`
seconds; lengths in m; `*_at` RFC 3339 date-times in UTC with their zone (`Z`)."""

from __future__ import annotations

import json
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, create_model

from mrlab.api.problem_types import job_problem
from mrlab.runmeta import EDITABLE
from mrlab.store.catalog.records import run_record, utc
from mrlab.store.catalog.tables import Job, Run, RunAudit


def _parse(value):
    return datetime.fromisoformat(value) if isinstance(value, str) else value


UtcDatetime = Annotated[datetime, BeforeValidator(_parse), AfterValidator(utc)]


class ChannelOut(BaseModel):
    topic: str
    schema_name: str
    message_encoding: str
    message_count: int
    start_ns: int | None
    end_ns: int | None


class RunOut(BaseModel):
    id: str
    source: str = Field(description="upload | simulation | session | scan")
    rig: str
    kind: str | None
    kind_detected: bool
    tubing_length_m: float | None
    fluid: str | None
    operator: str | None
    notes: str | None
    tags: list[str]
    simulated: bool
    recovered: bool
    start_ns: int | None
    end_ns: int | None
    duration_s: float | None
    message_count: int
    mcap_bytes: int
    verdict: str | None = Field(description="Latest overall verdict: pass | fail | inconclusive")
    spec_version: str | None
    created_at: UtcDatetime
    metadata: dict[str, str]
    scan: dict | None = Field(default=None, description=(
        "MR scan runs: the image-quality results (SNR by each method, raw and normalised, per-ROI "
        "means and SDs, phantom centre, normalisation factor, geometry, notes, warnings)"))
    channels: list[ChannelOut]
    links: dict[str, str]

    @classmethod
    def of(cls, run: Run) -> RunOut:
        return cls(**run_record(run))


class RunPage(BaseModel):
    items: list[RunOut]
    total: int
    limit: int
    offset: int
    next: str | None


def _patch_field(f) -> tuple[Any, Any]:
    """A PATCH body field from its run metadata definition: the value, or null to clear."""
    schema = f.json_schema()
    if not f.required:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        schema["type"] = [*types, "null"]
        if "enum" in schema:
            schema["enum"] = [*schema["enum"], None]
    return Any, Field(default=None, json_schema_extra=schema)


RunPatch = create_model(  # type: ignore[call-overload]
    "RunPatch",
    __config__=ConfigDict(extra="forbid"),
    __module__=__name__,
    **{f.key: _patch_field(f) for f in EDITABLE},
    add_tags=(list[str] | None, Field(default=None, description="Tags to add (kept if present).")),
    remove_tags=(list[str] | None, Field(default=None, description="Tags to remove.")),
)
RunPatch.__doc__ = ("Fields of the run's metadata to mend (`mrlab.runmeta`, editable ones); a field left out "
                    "stays, null clears it. Aliases (tubing_length_ft) are converted.")


class AuditOut(BaseModel):
    at: UtcDatetime
    who: str = Field(description="Name of the token that made the change")
    field: str
    old: str | None = Field(description="Stored text before (SI), null when absent")
    new: str | None = Field(description="Stored text after (SI), null when cleared")

    @classmethod
    def of(cls, row: RunAudit) -> AuditOut:
        return cls(at=row.at, who=row.who, field=row.field, old=row.old_value, new=row.new_value)


class AuditPage(BaseModel):
    run_id: str
    items: list[AuditOut] = Field(description="Every mended field, oldest first; a deleted run's trail ends with "
                                              "field `deleted` (old: what the run was, as JSON)")


class IngestOut(BaseModel):
    run: RunOut
    created: bool = Field(description="False when the same file was uploaded before: the existing run is returned")
    warnings: list[str]


class JobProgress(BaseModel):
    task: str = Field(description="The step under way, e.g. ingest")
    done: float
    total: float | None = Field(description="None while the total is not known")
    unit: str = Field(description="Unit of done and total, e.g. B (bytes read)")
    fraction: float | None = Field(description="done / total, 0..1")


class JobOut(BaseModel):
    id: str
    kind: str
    status: str = Field(description="queued | running | done | failed")
    run_id: str | None
    problem: dict | None
    progress: JobProgress | None = Field(default=None, description=(
        "How far a running job got, as the process running it last reported (None when queued, ended, "
        "or run by another host)"))
    created_at: UtcDatetime
    updated_at: UtcDatetime
    links: dict[str, str]

    @classmethod
    def of(cls, job: Job, progress=None) -> JobOut:
        links = {"self": f"/api/v1/jobs/{job.id}"}
        if job.run_id:
            links["run"] = f"/api/v1/runs/{job.run_id}"
        prog = None
        if progress is not None and job.status == "running":
            prog = JobProgress(task=progress.task, done=progress.done, total=progress.total, unit=progress.unit,
                               fraction=progress.fraction)
        return cls(id=job.id, kind=job.kind, status=job.status, run_id=job.run_id,
                   problem=job_problem(json.loads(job.problem_json) if job.problem_json else None),
                   progress=prog,
                   created_at=job.created_at, updated_at=job.updated_at, links=links)


class JobPage(BaseModel):
    items: list[JobOut]
    total: int
    limit: int
    offset: int


class TokenIn(BaseModel):
    name: str = Field(min_length=1, max_length=128, description="Rig or person the token is for.")
    scopes: list[str] = Field(min_length=1, description="Any of read, upload, drive, admin.")


class TokenOut(BaseModel):
    id: str
    name: str
    scopes: list[str]
    created_at: UtcDatetime
    revoked_at: UtcDatetime | None
    token: str | None = Field(default=None, description="The bearer secret: shown once, at creation.")


class TopicData(BaseModel):
    run_id: str
    topic: str
    start_s: float | None
    end_s: float | None
    count: int = Field(description="Samples returned")
    total: int = Field(description="Samples in the window before decimation")
    decimation: str | None = Field(description="minmax | lttb when decimated to max_points")
    t_s: list[float] = Field(description="Seconds since the run's first sample")
    columns: dict[str, list] = Field(description="Field name (unit suffix) -> values, SI")


class ComponentHealth(BaseModel):
    """One component's state: ok, or unavailable with the reason."""

    status: Literal["ok", "unavailable"]
    detail: str | None = None


class Health(BaseModel):
    status: str = Field(description="ok, or unavailable when a component is down (then 503)")
    version: str
    catalog: str = Field(description="The catalog's database (sqlite, postgresql)")
    adapter: str
    components: dict[str, ComponentHealth] = Field(default_factory=dict,
                                                   description="catalog and store, each checked on its own")


class VerdictOut(BaseModel):
    check_id: str
    spec_ids: list[str] = Field(description="SPECS.md IDs the check comes from")
    status: str = Field(description="pass | fail | inconclusive (data present, cannot decide: reason says why) | "
                                    "not_applicable (the run lacks the signals the check reads: reason names them)")
    value: float | None = Field(description="Measured value, in `unit`")
    threshold: float | None
    unit: str | None = Field(description="SI unit token of value and threshold")
    margin: float | None = Field(description="Signed distance to the threshold; positive = inside spec")
    window_start_s: float | None = Field(description="Evidence window start, s of run time")
    window_end_s: float | None
    reason: str | None = Field(description="Why; always given for fail, inconclusive and not_applicable")
    details: dict = Field(default_factory=dict)


class ValidationOut(BaseModel):
    id: int
    run_id: str
    spec_version: str
    spec_digest: str
    kind: str | None
    kind_detected: bool = Field(description="True when the kind was recognised from the signals")
    detection_reason: str | None
    status: str = Field(description="Overall: fail if any check failed; inconclusive if any applicable check was, "
                                    "or none of the kind's own checks applied; else pass. not_applicable never counts")
    status_reason: str | None = Field(default=None, description="Why the overall status is what it is")
    counts: dict[str, int] = Field(description="Verdicts by status: pass, fail, inconclusive, not_applicable")
    created_at: UtcDatetime
    cached: bool = False
    baseline_run: str | None = None
    verdicts: list[VerdictOut]


class VerdictsOut(BaseModel):
    run_id: str
    verdict: str | None
    spec_version: str | None
    latest: ValidationOut | None
    history: list[ValidationOut] = Field(description="Every validation, newest first")


class RunEditOut(BaseModel):
    run: RunOut
    changes: list[AuditOut] = Field(description="The fields this edit changed (empty when nothing differed)")
    validation: ValidationOut | None = Field(
        description="The run's new latest validation, when a changed field bears on verdicts")
    warnings: list[str]
