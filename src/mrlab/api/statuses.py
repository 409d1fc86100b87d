"""Every status a route can answer, documented in the OpenAPI document in one place: the
errors that come from the shared machinery (authentication, scopes, request validation,
path lookups) on every route that has it, and the route-specific ones (a session that is
running, a device that does not answer, an upload too large...) from `EXTRA`. Bodies are
RFC 9457 problem details (`Problem`)."""

from __future__ import annotations

import json
import re

PROBLEM = {
    "type": "object",
    "description": "RFC 9457 problem details; mrlab adds what it knows (field, reason, file, row, column...).",
    "properties": {
        "type": {"type": "string"},
        "title": {"type": "string"},
        "status": {"type": "integer"},
        "detail": {"type": "string"},
        "instance": {"type": "string"},
        "field": {"type": ["string", "null"], "description": "The request field at fault (dotted path)."},
        "reason": {"type": ["string", "null"]},
    },
    "required": ["type", "title", "status", "detail"],
    "additionalProperties": True,
}

DESCRIPTIONS = {
    304: "Not modified: the ETag sent in If-None-Match is still the resource's (no body)",
    303: "Browser session cookie set; the same page without ?token=",
    400: "A body that does not parse as its media type (JSON, form data)",
    401: "Missing, malformed, unknown or revoked token (or an expired browser session / ticket)",
    403: "The token lacks the scope this route needs",
    404: "No such run, job, session, token, report or topic",
    406: "None of the accepted formats can be produced",
    409: "Conflicts with the current state (a session already running or already ended; the last admin token; "
         "a run with a running job)",
    413: "Upload larger than the configured limit",
    415: "Unsupported upload type or format",
    416: "The requested byte range is outside the file",
    422: "Invalid request (a bad value, or a query parameter the route does not take): the problem details name the field and the reason",
    429: "Too many requests for this token: retry after the Retry-After header",
    503: "A component that is needed (catalog, store, a device, a worker) did not answer: the problem names "
         "it; nothing was acknowledged, send the request again after Retry-After",
}

# (method, path regex) -> statuses beyond the shared ones.
EXTRA: list[tuple[str, str, tuple[int, ...]]] = [
    ("POST", r"^/api/v1/sessions$", (409, 503)),
    ("POST", r"^/api/v1/sessions/[^/]+/(stop|estop|mode|command|heartbeat)$", (409,)),
    ("DELETE", r"^/api/v1/tokens/[^/]+$", (409,)),
    ("DELETE", r"^/api/v1/runs/[^/]+$", (409, 503)),
    ("POST", r"^/api/v1/runs$", (400, 409, 413, 415, 503)),
    ("POST", r"^/api/v1/runs/[^/]+/scans$", (400, 409, 413, 415, 503)),
    ("POST", r"^/api/v1/simulations$", (503,)),
    ("POST", r"^/api/v1/reports.*$", (409, 503)),
    ("GET", r"^/api/v1/runs/[^/]+/topics/.+$", (406,)),
    ("GET", r"^/api/v1/runs/[^/]+/mcap$", (416,)),
    ("GET", r"^/api/v1/reports/[^/]+$", (303, 406)),
    ("GET", r"^/health$", (503,)),
    ("POST", r"^/api/v1/(runs|simulations)$", (429,)),  # per-token admission (api/ratelimit.py)
]


def statuses(method: str, path: str, parameters: bool, body: bool = False) -> set[int]:
    """The statuses that `method path` can answer besides its success ones."""
    out: set[int] = {400} if body else set()  # a body that does not parse as its media type
    out.add(503)  # every route reads the catalog (or the store): an outage is a 503, never a 500
    if path != "/health":
        out |= {401, 403}
    out.add(422)  # every route refuses query parameters it does not take (api/strict.py)
    if method == "GET":
        out.add(304)  # ETag / If-None-Match (api/caching.py)
    if "{" in path:
        out.add(404)
    for m, rx, extra in EXTRA:
        if m in ("*", method) and re.match(rx, path):
            out |= set(extra)
    return out


def document(schema: dict) -> dict:
    """Add the error statuses every operation can answer (not already documented) to an
    OpenAPI document, with the `Problem` schema; returns it."""
    schema.setdefault("components", {}).setdefault("schemas", {})["Problem"] = PROBLEM
    ref = {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}}
    for path, ops in schema.get("paths", {}).items():
        for method, op in ops.items():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            params = bool(op.get("parameters") or op.get("requestBody"))
            for code in sorted(statuses(method.upper(), path, params, "requestBody" in op)):
                key = str(code)
                if key == "422" and key in op["responses"]:
                    op["responses"][key] = {"description": DESCRIPTIONS[422], "content": ref}
                op["responses"].setdefault(key, {"description": DESCRIPTIONS[code]} if code == 304 else
                                           {"description": DESCRIPTIONS[code], "content": ref})
    schemas = schema["components"]["schemas"]
    for unused in ("HTTPValidationError", "ValidationError"):  # FastAPI's 422 body, replaced by Problem
        if f'"#/components/schemas/{unused}"' not in json.dumps(schema):
            schemas.pop(unused, None)
    return schema
