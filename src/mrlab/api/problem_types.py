"""The one table from domain errors to HTTP: each `mrlab.errors` type's status, title and
RFC 9457 problem type, and the problem-details body of an error or of a failed job's
stored error. No framework here, so the CLI picks its exit status from the same table."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mrlab.errors import (
    BadUpload,
    CatalogMismatch,
    CatalogUnavailable,
    CommandRefused,
    Conflict,
    CorruptMcap,
    DeviceFault,
    ExecutorUnavailable,
    Forbidden,
    IngestBusy,
    InvalidRequest,
    MissingExtra,
    MrlabError,
    NotAcceptable,
    NotFound,
    PayloadTooLarge,
    SpecError,
    StoreUnavailable,
    TooManyRequests,
    Unauthorized,
    Unavailable,
    Unreachable,
    UnsupportedMedia,
    ViewerUnavailable,
    WorkerLost,
)
from mrlab.services.jobs import CRASHED, GIVEN_UP, UNKNOWN_KIND, VALIDATION_FAILED, JobError

TYPE_BASE = "https://mrlab.invalid/problems/"


@dataclass(frozen=True)
class ProblemType:
    """How one domain error type answers over HTTP."""

    status: int
    title: str
    slug: str  # the problem type is TYPE_BASE + slug


# error type -> its answer; a type not listed answers as its nearest listed base class
PROBLEM_TYPES: dict[type[MrlabError], ProblemType] = {
    MrlabError: ProblemType(400, "mrlab error", "error"),
    BadUpload: ProblemType(422, "Bad upload", "bad-upload"),
    UnsupportedMedia: ProblemType(415, "Unsupported media type", "unsupported-media"),
    PayloadTooLarge: ProblemType(413, "Payload too large", "payload-too-large"),
    CorruptMcap: ProblemType(422, "Corrupt MCAP", "corrupt-mcap"),
    NotFound: ProblemType(404, "Not found", "not-found"),
    NotAcceptable: ProblemType(406, "Not acceptable", "not-acceptable"),
    Conflict: ProblemType(409, "Conflict", "conflict"),
    Unauthorized: ProblemType(401, "Unauthorized", "unauthorized"),
    Forbidden: ProblemType(403, "Forbidden", "forbidden"),
    SpecError: ProblemType(422, "Bad spec", "bad-spec"),
    Unreachable: ProblemType(422, "Unreachable pose", "unreachable"),
    DeviceFault: ProblemType(503, "Device fault", "device-fault"),
    CommandRefused: ProblemType(422, "Command refused", "command-refused"),
    InvalidRequest: ProblemType(422, "Invalid request", "invalid-request"),
    TooManyRequests: ProblemType(429, "Too many requests", "too-many-requests"),
    Unavailable: ProblemType(503, "Service unavailable", "unavailable"),
    CatalogUnavailable: ProblemType(503, "Catalog unavailable", "catalog-unavailable"),
    IngestBusy: ProblemType(503, "Ingest queue full", "ingest-busy"),
    WorkerLost: ProblemType(503, "Ingest worker lost", "ingest-worker-lost"),
    StoreUnavailable: ProblemType(503, "Store unavailable", "store-unavailable"),
    CatalogMismatch: ProblemType(503, "Catalog does not match the data folder", "catalog-mismatch"),
    ExecutorUnavailable: ProblemType(503, "Validation executor unavailable", "executor-unavailable"),
    ViewerUnavailable: ProblemType(503, "Web viewer unavailable", "viewer-unavailable"),
    MissingExtra: ProblemType(500, "Optional feature not installed", "missing-extra"),
}
BY_NAME = {cls.__name__: cls for cls in PROBLEM_TYPES}
# the job runner's own failures (no domain error of the work says why): title, status
RUNNER_FAILURES = {
    CRASHED: ("Internal error", 500),
    GIVEN_UP: ("Job given up", 500),
    UNKNOWN_KIND: ("Unknown job kind", 500),
    VALIDATION_FAILED: ("Validation failed", 422),
}


def problem_type(cls: type[MrlabError]) -> ProblemType:
    """The answer of an error type: its own entry, else its nearest listed base's."""
    for base in cls.__mro__:
        hit = PROBLEM_TYPES.get(base)
        if hit is not None:
            return hit
    return PROBLEM_TYPES[MrlabError]


def status_of(err: MrlabError) -> int:
    """The HTTP status an error answers with."""
    return problem_type(type(err)).status


def problem_body(err: MrlabError) -> dict[str, Any]:
    """Problem-details fields (RFC 9457) plus what the error names (file, row, column...)."""
    return _body(problem_type(type(err)), err.detail, err.fields)


def _body(pt: ProblemType, detail: str, fields: dict[str, Any]) -> dict[str, Any]:
    return {"type": TYPE_BASE + pt.slug, "title": pt.title, "status": pt.status, "detail": detail, **fields}


def job_problem(stored: dict[str, Any] | None) -> dict[str, Any] | None:
    """The problem details of a failed job's stored error: a domain error answers as it
    would have when raised; one of the runner's own failures by its title and status."""
    if not stored:
        return None
    if "status" in stored:  # stored as a body before jobs kept the domain error
        return stored
    err = JobError.from_json(stored)
    cls = BY_NAME.get(err.error)
    if cls is not None:
        return _body(problem_type(cls), err.message, err.fields)
    title, status = RUNNER_FAILURES.get(err.error, ("Job failed", 500))
    return {"title": title, "status": status, "detail": err.message}
