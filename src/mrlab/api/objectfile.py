"""File answers read and sent 1 MB at a time (`LocalFileResponse`; Starlette's default
64 KB costs a worker-thread hop per 64 KB: 1700 for a 109 MB run file), and one streamed
from an S3 object that is not in the local cache: Starlette's
FileResponse (ranges, multipart ranges, If-Range, 416) over a reader that opens one
ranged GET per requested range and passes its bytes on as they arrive, so a download
neither waits for nor copies the whole object, and HEAD or a matching If-None-Match
fetches nothing."""

from __future__ import annotations

import os
from contextlib import asynccontextmanager
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.responses import FileResponse, Response

from mrlab.api.caching import etag_matches

CHUNK_BYTES = 1024**2  # bytes per read (and per message sent)


class _ObjectReader:
    """The async file FileResponse reads: `seek` then sequential `read`s; a seek elsewhere
    (the next range of a multipart answer) opens a new GET from there."""

    def __init__(self, store, key: str, etag: str) -> None:
        self.store, self.key, self.etag = store, key, etag
        self._pos, self._body_pos = 0, -1
        self._body: Any = None  # the open streaming body (S3Store.open_stream), if any

    async def seek(self, pos: int) -> None:
        self._pos = pos

    async def read(self, n: int) -> bytes:
        body = self._body
        if body is None or self._body_pos != self._pos:
            await self.aclose()
            body = self._body = await run_in_threadpool(self.store.open_stream, self.key, self._pos, self.etag)
            self._body_pos = self._pos
        data = await run_in_threadpool(body.read, n)
        self._pos += len(data)
        self._body_pos = self._pos
        return data

    async def aclose(self) -> None:
        if self._body is not None:
            body, self._body = self._body, None
            await run_in_threadpool(body.close)


class LocalFileResponse(FileResponse):
    """Starlette's FileResponse (ranges, If-Range, 416) with 1 MB reads: the run file and
    `.rrd` downloads."""

    chunk_size = CHUNK_BYTES


class ObjectResponse(FileResponse):
    """`key` of an S3 store streamed as a file download (see the module docstring)."""

    chunk_size = CHUNK_BYTES

    def __init__(self, store, key: str, *, media_type: str, filename: str) -> None:
        size, mtime, etag = store.object_stat(key)  # NotFound / StoreUnavailable before any byte goes out
        self.store, self.key, self.object_etag = store, key, etag
        st = os.stat_result((0o100644, 0, 0, 1, 0, 0, size, mtime, mtime, mtime))
        super().__init__(key, media_type=media_type, filename=filename, stat_result=st,
                         headers={"etag": etag} if etag else None)

    @asynccontextmanager
    async def _open_file(self):
        reader = _ObjectReader(self.store, self.key, self.object_etag)
        try:
            yield reader
        finally:
            await reader.aclose()

    async def __call__(self, scope, receive, send) -> None:
        if scope.get("type") == "http":
            inm = Headers(scope=scope).get("if-none-match")
            if inm is not None and self.object_etag and etag_matches(inm, self.object_etag):
                await Response(status_code=304, headers={"etag": self.object_etag})(scope, receive, send)
                return
            ext = {k: v for k, v in scope.get("extensions", {}).items() if k != "http.response.pathsend"}
            method = "HEAD" if scope.get("mrlab.head") else scope["method"]  # HEAD: headers only, nothing fetched
            scope = {**scope, "method": method, "extensions": ext}
        await super().__call__(scope, receive, send)
