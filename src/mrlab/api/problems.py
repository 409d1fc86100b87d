"""Every error leaves the API as RFC 9457 problem details (application/problem+json):
domain errors through the table in `problem_types`, request validation and HTTP errors
of the framework, component outages as 503, anything else as a logged 500."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DBAPIError
from starlette.exceptions import HTTPException as StarletteHTTPException

from mrlab.api.problem_types import problem_body
from mrlab.api.ratelimit import retry_after_header
from mrlab.errors import MrlabError, TooManyRequests, Unavailable
from mrlab.store.outage import outage

log = logging.getLogger(__name__)
MEDIA = "application/problem+json"


def problem_response(body: dict, headers: dict | None = None) -> JSONResponse:
    return JSONResponse(body, status_code=int(body.get("status", 500)), media_type=MEDIA, headers=headers)


def install(app: FastAPI) -> None:
    """Map mrlab errors, request validation errors and HTTP errors to problem details."""

    @app.exception_handler(MrlabError)
    async def _mrlab(request: Request, exc: MrlabError):
        body = problem_body(exc) | {"instance": str(request.url.path)}
        headers = {"WWW-Authenticate": "Bearer"} if body["status"] == 401 else None
        if isinstance(exc, TooManyRequests):

            headers = {"Retry-After": retry_after_header(exc.retry_after_s)}
        if isinstance(exc, Unavailable):
            headers = unavailable_headers(exc)
        return problem_response(body, headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        first = errors[0] if errors else {}
        loc = [str(p) for p in first.get("loc", ())]
        field = ".".join(p for p in loc if p not in ("body", "query", "path", "header")) or None
        body = {
            "type": "https://mrlab.invalid/problems/invalid-request",
            "title": "Invalid request",
            "status": 422,
            "detail": f"{field or 'request'}: {first.get('msg', 'invalid')}",
            "field": field,
            "reason": first.get("msg"),
            "errors": [{"loc": list(map(str, e.get("loc", ()))), "msg": e.get("msg")} for e in errors],
            "instance": str(request.url.path),
        }
        return problem_response(body)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        body = {
            "type": "about:blank",
            "title": str(exc.detail) if isinstance(exc.detail, str) else "HTTP error",
            "status": exc.status_code,
            "detail": str(exc.detail),
            "instance": str(request.url.path),
        }
        return problem_response(body, getattr(exc, "headers", None))

    async def _unexpected(request: Request, exc: Exception):
        down = outage(exc)
        if down is not None:  # a component is down: 503, the client sends the request again later
            body = problem_body(down) | {"instance": str(request.url.path)}
            log.warning("%s on %s: %s", body["title"], request.url.path, down.detail)
            return problem_response(body, unavailable_headers(down))
        log.exception("unhandled error on %s", request.url.path)
        body = {
            "type": "https://mrlab.invalid/problems/internal",
            "title": "Internal error",
            "status": 500,
            "detail": f"{type(exc).__name__}: the error was logged; nothing already stored was changed",
            "instance": str(request.url.path),
        }
        return problem_response(body)

    for cls in _outage_classes():  # handled inside the app (not re-raised by the server middleware)
        app.add_exception_handler(cls, _unexpected)
    app.add_exception_handler(Exception, _unexpected)


def unavailable_headers(exc: Unavailable) -> dict[str, str]:
    return {"Retry-After": retry_after_header(exc.retry_after_s)}


def _outage_classes() -> list[type[Exception]]:
    """Exception types that may stand for a component outage (see `store.outage`)."""

    classes: list[type[Exception]] = [DBAPIError]
    try:
        from boto3.exceptions import S3TransferFailedError, S3UploadFailedError  # deferred: optional extra s3 (boto3)
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        classes += [BotoCoreError, ClientError, S3UploadFailedError, S3TransferFailedError]
    except ImportError:  # pragma: no cover
        pass
    return classes
