"""A read-only, seekable file over one S3 object: each read past the buffer is one HTTP
Range GET of at least `block_bytes`, so an indexed reader (the MCAP summary at the end,
then the chunks a window needs) moves only those bytes. Counts what it fetched."""

from __future__ import annotations

import io

from mrlab.errors import NotFound

BLOCK_BYTES = 64 * 1024


class RangeFile(io.RawIOBase):
    """Object `key` of `store`'s bucket as a file; `identity` (bucket, key, ETag) names
    this version of the object for caches keyed by file identity."""

    def __init__(self, store, key: str, *, name: str, block_bytes: int = BLOCK_BYTES) -> None:
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)


        super().__init__()
        self.store, self.key, self.name, self.block_bytes = store, key, name, block_bytes
        try:
            head = store.client.head_object(Bucket=store.bucket, Key=key)
        except ClientError as exc:
            if str(exc.response.get("Error", {}).get("Code")) in ("404", "NoSuchKey", "NotFound"):
                raise NotFound(f"{key} is not in s3://{store.bucket}") from exc
            raise store._unavailable(f"cannot open {name}", exc) from exc
        except BotoCoreError as exc:
            raise store._unavailable(f"cannot open {name}", exc) from exc
        self.size = int(head["ContentLength"])
        self.etag = head.get("ETag", "")
        self.identity = ("s3", store.bucket, key, self.etag)
        self.bytes_fetched = 0
        self.requests = 0
        self._pos = 0
        self._buf_at, self._buf = 0, b""

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self.size}[whence]
        self._pos = max(0, base + offset)
        return self._pos

    def _fetch(self, start: int, end: int) -> bytes:
        """Bytes [start, end) of this version of the object (If-Match: a replaced object fails)."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            r = self.store.client.get_object(Bucket=self.store.bucket, Key=self.key, Range=f"bytes={start}-{end - 1}",
                                             IfMatch=self.etag)
            data = r["Body"].read()
        except (BotoCoreError, ClientError) as exc:
            raise self.store._unavailable(f"cannot read {self.name}", exc) from exc
        self.requests += 1
        self.bytes_fetched += len(data)
        self.store.bytes_fetched += len(data)
        return data

    def read(self, n: int = -1) -> bytes:
        if self._pos >= self.size:
            return b""
        if n is None or n < 0:
            n = self.size - self._pos
        n = min(n, self.size - self._pos)
        lo, hi = self._pos, self._pos + n
        if not (self._buf_at <= lo and hi <= self._buf_at + len(self._buf)):
            end = min(self.size, lo + max(n, self.block_bytes))
            self._buf_at, self._buf = lo, self._fetch(lo, end)
        out = self._buf[lo - self._buf_at:hi - self._buf_at]
        self._pos += len(out)
        return out

    def readinto(self, b) -> int:
        data = self.read(len(b))
        b[:len(data)] = data
        return len(data)
