"""HTTP caching and HEAD for every GET route (an ASGI middleware):

- `HEAD` runs the GET route and sends its headers without the body (Content-Length kept);
- a 200 carries an `ETag`: the route's own (files: size and mtime) or a hash of a body
  small enough to hold (`MAX_HASH_BYTES`); streamed bodies carry none;
- `If-None-Match` naming the current ETag (or `*`) answers `304 Not Modified`, no body;
- `Cache-Control: private, no-cache` unless the route set its own: a token-guarded answer
  is never stored by shared caches, and a private cache revalidates (cheap with the ETag)."""

from __future__ import annotations

import hashlib

MAX_HASH_BYTES = 32 << 20
DEFAULT_CACHE_CONTROL = b"private, no-cache"
_KEEP_ON_304 = (b"etag", b"cache-control", b"vary", b"content-location", b"date", b"expires")


def etag_matches(if_none_match: str, etag: str) -> bool:
    """RFC 9110 weak comparison of `etag` with an If-None-Match list (or `*`)."""
    if if_none_match.strip() == "*":
        return True
    bare = etag.removeprefix("W/")
    return any(t.strip().removeprefix("W/") == bare for t in if_none_match.split(","))


class Conditional:
    """The middleware described in the module docstring."""

    def __init__(self, app, max_hash_bytes: int = MAX_HASH_BYTES) -> None:
        self.app, self.max_hash_bytes = app, max_hash_bytes

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("GET", "HEAD"):
            await self.app(scope, receive, send)
            return
        head = scope["method"] == "HEAD"
        if head:  # routes see a GET; one that can skip its body's work reads "mrlab.head"
            scope = {**scope, "method": "GET", "mrlab.head": True}
        inm = next((v.decode("latin-1") for k, v in scope.get("headers", []) if k == b"if-none-match"), None)
        held: dict = {}
        body = bytearray()

        async def start(message, headers) -> None:
            await send({**message, "headers": headers})

        async def not_modified(headers) -> None:
            kept = [(k, v) for k, v in headers if k.lower() in _KEEP_ON_304]
            await send({"type": "http.response.start", "status": 304, "headers": kept})
            await send({"type": "http.response.body", "body": b""})

        async def wrapped(message) -> None:
            if held.get("done"):
                return
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                if b"cache-control" not in names:
                    headers.append((b"cache-control", DEFAULT_CACHE_CONTROL))
                etag = next((v.decode("latin-1") for k, v in headers if k.lower() == b"etag"), None)
                length = next((int(v) for k, v in headers if k.lower() == b"content-length"), None)
                if message["status"] != 200 or (etag is None and (length is None or length > self.max_hash_bytes)):
                    held["mode"] = "pass"
                    await start(message, headers)
                    return
                if etag is not None:
                    if inm is not None and etag_matches(inm, etag):
                        held["done"] = True
                        await not_modified(headers)
                        return
                    held["mode"] = "pass"
                    await start(message, headers)
                    return
                held.update(mode="hash", start=message, headers=headers)
                return
            if message["type"] != "http.response.body":
                await send(message)
                return
            if held.get("mode") == "hash":
                body.extend(message.get("body", b""))
                if message.get("more_body", False):
                    return
                etag = '"' + hashlib.sha256(body).hexdigest()[:32] + '"'
                headers = held["headers"] + [(b"etag", etag.encode())]
                if inm is not None and etag_matches(inm, etag):
                    held["done"] = True
                    await not_modified(headers)
                    return
                await start(held["start"], headers)
                await send({"type": "http.response.body", "body": b"" if head else bytes(body)})
                return
            if head:  # headers went out; the body is not a HEAD answer's
                if not message.get("more_body", False):
                    await send({"type": "http.response.body", "body": b""})
                return
            await send(message)

        await self.app(scope, receive, wrapped)
