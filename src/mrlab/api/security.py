"""What every response and every log line of the service guards: no secret in a log
(bearer tokens and `?token=`/`?ticket=` values are redacted before uvicorn or mrlab writes
a record), and browser pages sent with a Content-Security-Policy that allows only this
origin, the inline scripts the page itself carries (by hash) and WebAssembly compilation
(the Rerun web viewer), and no framing."""

from __future__ import annotations

import base64
import hashlib
import logging
import re

REDACTED = "[redacted]"
# `token=` / `ticket=` query values (a browser's first page load, the WebSocket's ?token=,
# the viewer's recording ticket) and bearer strings wherever they appear.
_QUERY_SECRET = re.compile(r"(?i)(?<![a-z0-9_])((?:token|ticket|access_token)=)[^&\s\"';]+")
_BEARER = re.compile(r"(mrlab_[0-9a-f]{6,32}_)[A-Za-z0-9_\-]{8,}")
LOGGERS = ("uvicorn", "uvicorn.access", "uvicorn.error", "mrlab", "fastapi")


def redact(text: str) -> str:
    """`text` with every query secret and bearer secret replaced by [redacted]."""
    return _BEARER.sub(r"\1" + REDACTED, _QUERY_SECRET.sub(r"\1" + REDACTED, text))


class RedactSecrets(logging.Filter):
    """Rewrites a record's message and string arguments (uvicorn's access formatter reads
    the path from `args`, so they keep their shape)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: redact(v) if isinstance(v, str) else v for k, v in record.args.items()}
        return True


_FILTER = RedactSecrets()


def install_log_redaction() -> None:
    """Put the filter on the loggers that write request lines (idempotent). A filter on a
    logger sees the records created on it; uvicorn creates its access and WebSocket lines
    on `uvicorn.access` and `uvicorn.error` directly, and keeps filters when it configures
    logging."""
    for name in LOGGERS:
        lg = logging.getLogger(name)
        if _FILTER not in lg.filters:
            lg.addFilter(_FILTER)


# ------------------------------------------------------------------------- headers
_INLINE = re.compile(rb"<script>(.*?)</script>", re.S)
BASE_HEADERS = [(b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"DENY"),
                (b"referrer-policy", b"no-referrer")]  # fmt: skip
MAX_PAGE_BYTES = 4 << 20  # an HTML page above this is sent without reading it (then no inline scripts run)


def page_csp(html: bytes) -> str:
    """The policy for an HTML page: its own inline scripts by SHA-256, scripts and styles
    from this origin, 'wasm-unsafe-eval' for the viewer's WebAssembly, data and blob URLs
    the viewer makes, nothing from elsewhere, never inside a frame."""
    hashes = " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(m.group(1)).digest()).decode() + "'" for m in _INLINE.finditer(html)
    )
    return "; ".join([
        "default-src 'none'",
        f"script-src 'self' 'wasm-unsafe-eval' {hashes}".rstrip(),
        "style-src 'self' 'unsafe-inline'",
        "img-src 'self' data: blob:",
        "font-src 'self' data:",
        "connect-src 'self' blob: data:",
        "worker-src 'self' blob:",
        "manifest-src 'self'",
        "base-uri 'none'",
        "form-action 'none'",
        "frame-ancestors 'none'",
    ])  # fmt: skip


class SecurityHeaders:
    """ASGI middleware: nosniff, no framing and no referrer on every response; on HTML
    pages (read whole: they are small) also the Content-Security-Policy of `page_csp`."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        held: dict = {}
        body = bytearray()

        async def wrapped(message) -> None:
            if message["type"] == "http.response.start":
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() not in dict(BASE_HEADERS)]
                headers += BASE_HEADERS
                ctype = next((v for k, v in headers if k.lower() == b"content-type"), b"")
                message = {**message, "headers": headers}
                if ctype.startswith(b"text/html"):
                    held["start"] = message  # sent with the body, once its scripts are hashed
                    return
                await send(message)
                return
            if message["type"] == "http.response.body" and "start" in held:
                body.extend(message.get("body", b""))
                if message.get("more_body", False) and len(body) <= MAX_PAGE_BYTES:
                    return
                start = held.pop("start")
                csp = page_csp(bytes(body)) if len(body) <= MAX_PAGE_BYTES else page_csp(b"")
                start["headers"] = start["headers"] + [(b"content-security-policy", csp.encode())]
                await send(start)
                await send({"type": "http.response.body", "body": bytes(body), "more_body": message.get("more_body", False)})
                body.clear()
                return
            await send(message)

        await self.app(scope, receive, wrapped)
