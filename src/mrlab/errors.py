"""Every error mrlab raises on purpose: one root, one class per kind of failure, each
formatting its own message and naming what it is about (file, row, column, field...).

These are domain errors: they know no transport. The API maps each type to an HTTP status
and an RFC 9457 problem-details body in one table (`mrlab.api.problem_types`); the CLI
prints `str(err)` and exits with the status's exit code; a failed durable job stores the
type, message and fields (`services.jobs.JobError`).
"""

from __future__ import annotations

from typing import Any

# Errors quote their input (a column name, a cell, a parser's message with the row in it):
# bounded here, where every message is built, so a 100 MB header line never becomes a
# 100 MB response or catalog row.
MAX_DETAIL_CHARS = 2000
MAX_VALUE_CHARS = 300


def clip(text: str, limit: int = MAX_VALUE_CHARS) -> str:
    """`text` cut to about `limit` characters, saying how long it was."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... [{len(text) - limit} more characters]"


def bounded(value: Any, limit: int = MAX_VALUE_CHARS, depth: int = 0) -> Any:
    """A JSON-like value with every string clipped (for problem bodies before storage)."""
    if isinstance(value, str):
        return clip(value, limit)
    if depth > 4:
        return clip(repr(value), limit)
    if isinstance(value, dict):
        return {clip(str(k), limit): bounded(v, limit, depth + 1) for k, v in list(value.items())[:50]}
    if isinstance(value, (list, tuple)):
        return [bounded(v, limit, depth + 1) for v in list(value)[:50]]
    return value


def _restore(cls: type[Exception], args: tuple[Any, ...], state: dict[str, Any]) -> Exception:
    err = Exception.__new__(cls)
    Exception.__init__(err, *args)
    err.__dict__.update(state)
    return err


class MrlabError(Exception):
    """Root of every error mrlab raises on purpose."""

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled whole, message and context (an error raised in an ingest worker process
        reaches the request with its file, row and field)."""
        return (_restore, (type(self), self.args, dict(self.__dict__)))

    def __init__(self, detail: str, **context: Any) -> None:
        detail = clip(str(detail), MAX_DETAIL_CHARS)
        super().__init__(detail)
        self.detail = detail
        self.context = {k: bounded(v, MAX_DETAIL_CHARS if k == "reason" else MAX_VALUE_CHARS)
                        for k, v in context.items() if v is not None}

    @property
    def fields(self) -> dict[str, Any]:
        """What the error names besides its message (file, row, column, field, reason...)."""
        return dict(self.context)


class BadUpload(MrlabError):
    """An uploaded file that cannot become a run: names file, row, column and reason."""

    def __init__(
        self,
        reason: str,
        *,
        file: str | None = None,
        row: int | None = None,
        column: str | None = None,
        field: str | None = None,
    ) -> None:
        file, column = (clip(file) if file else file), (clip(column) if column else column)
        reason = clip(str(reason), MAX_DETAIL_CHARS)
        where = []
        if file:
            where.append(f"file {file!r}")
        if row is not None:
            where.append(f"row {row}")
        if column:
            where.append(f"column {column!r}")
        if field:
            where.append(f"field {field!r}")
        detail = f"{', '.join(where)}: {reason}" if where else reason
        super().__init__(detail, file=file, row=row, column=column, field=field, reason=reason)
        self.reason = reason


class UnsupportedMedia(BadUpload):
    """The upload's content type or format is not one mrlab ingests."""


class PayloadTooLarge(BadUpload):
    """The upload is larger than the configured limit."""


class NotFound(MrlabError):
    """A run, job, topic, token or report that does not exist."""


class NotAcceptable(MrlabError):
    """None of the representations a route offers is one the client accepts (Accept)."""


class Conflict(MrlabError):
    """The request conflicts with the current state (e.g. a session already stopped)."""


class Unauthorized(MrlabError):
    """Missing or unknown bearer token."""


class Forbidden(MrlabError):
    """A valid token without the scope the route needs."""


class CorruptMcap(BadUpload):
    """An MCAP file that cannot be read (bad magic, truncated records, bad CRC...)."""


class SpecError(MrlabError):
    """A spec file that is malformed or cites an unknown SPECS.md ID."""


class Unreachable(MrlabError):
    """A kinematic target outside the robot's workspace; names the nearest reachable pose."""


class DeviceFault(MrlabError):
    """A device adapter that failed to configure, activate, read or write."""


class CommandRefused(MrlabError):
    """A live command refused by a safety limit (stroke, velocity, pressure)."""


class InvalidRequest(MrlabError):
    """A request parameter that is out of range or malformed; names the field."""

    def __init__(self, reason: str, *, field: str | None = None) -> None:
        super().__init__(f"{field}: {reason}" if field else reason, field=field, reason=reason)


class TooManyRequests(MrlabError):
    """A token past its concurrency or rate bound; `retry_after_s` says when to try again."""

    def __init__(self, reason: str, *, retry_after_s: float, limit: str) -> None:
        super().__init__(reason, reason=reason, retry_after_s=round(retry_after_s, 3), limit=limit)
        self.retry_after_s = retry_after_s


class Unavailable(MrlabError):
    """A component the request needs (catalog, store) is down or unreachable: 503 with
    Retry-After; nothing was acknowledged, so the client can send the same request again."""

    component = "service"

    def __init__(self, reason: str, *, retry_after_s: float = 5.0) -> None:
        super().__init__(f"{self.component} unavailable: {reason}", component=self.component, reason=reason,
                         retry_after_s=retry_after_s)
        self.retry_after_s = retry_after_s


class IngestBusy(Unavailable):
    """The ingest pool's queue is full: the upload was refused before its body was stored."""

    component = "ingest"


class WorkerLost(Unavailable):
    """An ingest worker process died (killed, out of memory) before answering."""

    component = "ingest worker"


class CatalogUnavailable(Unavailable):
    """The catalog database cannot be reached (or is too busy to answer)."""

    component = "catalog"


class StoreUnavailable(Unavailable):
    """The run file store (the S3 bucket) cannot be reached or refused the request."""

    component = "store"


class CatalogMismatch(MrlabError):
    """The catalog and the data folder carry different ids (or only one carries one)."""


class ExecutorUnavailable(MrlabError):
    """The configured validation cluster cannot be reached or has no workers."""

    def __init__(self, where: str, reason: str) -> None:
        super().__init__(f"validation executor {where} unavailable: {reason}", executor=where, reason=reason)


class ViewerUnavailable(MrlabError):
    """The web viewer's files could not be extracted from the rerun binary."""


class MissingExtra(MrlabError):
    """An optional feature was asked for whose packages are not installed (`mrlab.extras`)."""
