"""Run files on S3-compatible object storage (AWS S3, SeaweedFS, MinIO...).

`MRLAB_STORE_URL=s3://bucket/prefix`; the endpoint comes from `?endpoint=http://host:port`
in the URL or `MRLAB_S3_ENDPOINT`, credentials from the usual AWS variables. Objects are
the keys of the local layout (`<prefix>/runs/<id>.mcap`, `<prefix>/uploads/...`).

Publishing never overwrites: run and upload objects are created only if absent
(`If-None-Match: *` on the put or on the multipart completion), carry their SHA-256 in the
object's metadata and are checked after the put; an object already there with the same
checksum is the same file (a second host, a retry) and is kept. Only derived files
(reports, verdict sidecars: `replace=True`) are replaced, and readers revalidate their
cached copies of those. The data folder is the staging area and one bounded LRU cache
(runs, uploads, exports under `cache/`) of `cache_max_bytes`; window queries read only
the chunks they need with ranged GETs (`open_range`). A catalogued run is always in the
bucket: the object is published and verified before its catalog row is committed."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import parse_qs, urlparse

from mrlab.errors import NotFound, StoreUnavailable, clip
from mrlab.extras import require
from mrlab.store.cache import CACHE_MAX_BYTES, touch, trim
from mrlab.store.files import LocalStore, PublishConflict, atomic_publish, sha256_file
from mrlab.store.outage import store_outage
from mrlab.store.s3range import RangeFile

PART_BYTES = 16 * 1024**2  # multipart part size above which a put goes in parts
SHA_META = "sha256"
_MISSING = ("404", "NoSuchKey", "NotFound")
_EXISTS = ("PreconditionFailed", "412", "ConditionalRequestConflict", "409")


def _code(exc) -> str:
    return str(exc.response.get("Error", {}).get("Code", ""))


class S3Store(LocalStore):
    """A LocalStore whose published files live in an S3 bucket."""

    def __init__(self, data_dir: Path, url: str, *, cache_max_bytes: int = CACHE_MAX_BYTES) -> None:
        super().__init__(data_dir, cache_max_bytes=cache_max_bytes)

        boto3 = require("s3", "boto3")
        from botocore.config import Config  # deferred: optional extra s3 (botocore)

        u = urlparse(url)
        if not u.netloc:
            raise ValueError(f"S3 store URL needs a bucket: {url!r}")
        self.bucket = u.netloc
        self.prefix = u.path.strip("/")
        q = parse_qs(u.query)
        endpoint = q.get("endpoint", [os.environ.get("MRLAB_S3_ENDPOINT")])[0]
        self.url = url
        self.bytes_fetched = 0  # bytes read from the bucket by this process (whole files and ranges)
        self.client = boto3.client(
            "s3",
            endpoint_url=endpoint,
            region_name=os.environ.get("AWS_REGION", "us-east-1"),
            config=Config(retries={"max_attempts": 3, "mode": "standard"}, s3={"addressing_style": "path"},
                          connect_timeout=5, read_timeout=60),
        )

    def describe(self) -> str:
        return self.url

    def _key(self, key: str | Path) -> str:
        k = self.key_of(key) if isinstance(key, Path) and key.is_absolute() else Path(key).as_posix()
        return f"{self.prefix}/{k}" if self.prefix else k

    def _unavailable(self, what: str, exc: BaseException) -> StoreUnavailable:
        down = store_outage(exc)
        reason = down.context.get("reason") if down is not None else f"{type(exc).__name__}: {exc}"
        return StoreUnavailable(clip(f"{what} in s3://{self.bucket}/{self.prefix}: {reason}"))

    def ensure_bucket(self) -> None:
        from botocore.exceptions import ClientError  # deferred: optional extra s3 (botocore)

        try:
            self.client.head_bucket(Bucket=self.bucket)
        except ClientError:
            self.client.create_bucket(Bucket=self.bucket)

    def check(self) -> None:
        """Raise StoreUnavailable unless the bucket answers (for /health)."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            self.client.head_bucket(Bucket=self.bucket)
        except (BotoCoreError, ClientError) as exc:
            raise self._unavailable("cannot reach the bucket", exc) from exc

    # -- publishing ----------------------------------------------------------------

    def _put_if_absent(self, tmp: Path, key: str, sha: str) -> bool:
        """Create `key` from `tmp` unless it exists; True if this call created it."""
        from botocore.exceptions import ClientError  # deferred: optional extra s3 (botocore)

        size = tmp.stat().st_size
        meta = {SHA_META: sha}
        try:
            if size <= PART_BYTES:
                with open(tmp, "rb") as fh:
                    self.client.put_object(Bucket=self.bucket, Key=key, Body=fh, IfNoneMatch="*", Metadata=meta)
                return True
            upload_id = self.client.create_multipart_upload(Bucket=self.bucket, Key=key, Metadata=meta)["UploadId"]
            try:
                parts = self._put_parts(tmp, key, upload_id, size)
                self.client.complete_multipart_upload(Bucket=self.bucket, Key=key, UploadId=upload_id, IfNoneMatch="*",
                                                      MultipartUpload={"Parts": parts})
            except BaseException:
                try:
                    self.client.abort_multipart_upload(Bucket=self.bucket, Key=key, UploadId=upload_id)
                except Exception:  # the store is down: it expires abandoned parts by its own rules
                    pass
                raise
            return True
        except ClientError as exc:
            if _code(exc) in _EXISTS:
                return False
            raise

    def _put_parts(self, tmp: Path, key: str, upload_id: str, size: int) -> list[dict]:
        def part(i: int) -> dict:
            with open(tmp, "rb") as fh:
                fh.seek(i * PART_BYTES)
                body = fh.read(PART_BYTES)
            r = self.client.upload_part(Bucket=self.bucket, Key=key, UploadId=upload_id, PartNumber=i + 1, Body=body)
            return {"ETag": r["ETag"], "PartNumber": i + 1}

        n = -(-size // PART_BYTES)
        with ThreadPoolExecutor(max_workers=min(4, n), thread_name_prefix="mrlab-s3put") as pool:
            return list(pool.map(part, range(n)))

    def stored_sha256(self, key: str | Path) -> tuple[str | None, int] | None:
        """(SHA-256 recorded with the object or None, its size) of `key`, None if absent."""
        from botocore.exceptions import ClientError  # deferred: optional extra s3 (botocore)

        try:
            head = self.client.head_object(Bucket=self.bucket, Key=self._key(key))
        except ClientError as exc:
            if _code(exc) in _MISSING:
                return None
            raise
        return head.get("Metadata", {}).get(SHA_META), int(head["ContentLength"])

    def publish(self, tmp: Path, final: Path, *, replace: bool = False) -> Path:
        """Put `tmp` in the bucket under `final`'s key, then place it in the local cache.

        Create-if-absent unless `replace`: an object already there with the same SHA-256
        (and size) is kept (the same bytes, from another host or a retry); one with other
        bytes raises PublishConflict and `tmp` is left to the caller. StoreUnavailable
        when the bucket cannot be reached; nothing is acknowledged then."""
        from boto3.exceptions import S3UploadFailedError  # deferred: optional extra s3 (boto3)
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        tmp, final = Path(tmp), Path(final)
        key = self._key(final)
        sha, size = sha256_file(tmp), tmp.stat().st_size
        try:
            if replace:
                self.client.upload_file(str(tmp), self.bucket, key, ExtraArgs={"Metadata": {SHA_META: sha}})
                created = True
            else:
                created = self._put_if_absent(tmp, key, sha)
            stored = self.stored_sha256(final)
        except (BotoCoreError, ClientError, S3UploadFailedError) as exc:
            raise self._unavailable(f"cannot store {final.name}", exc) from exc
        if stored is None:
            raise StoreUnavailable(f"{final.name} was put in s3://{self.bucket} but is not there (read-after-write)")
        stored_sha, stored_size = stored
        if stored_size != size or (stored_sha is not None and stored_sha != sha):
            if replace:
                raise StoreUnavailable(f"{final.name} in s3://{self.bucket} does not hold the bytes just put")
            raise PublishConflict(f"{final.name} already exists in s3://{self.bucket} with other bytes")
        if stored_sha is None and not self._same_as_stored(final, tmp):  # an object put without its checksum
            raise PublishConflict(f"{final.name} already exists in s3://{self.bucket} with other bytes")
        if not created and self.key_of(final).startswith("uploads/"):  # in use again (see `_refresh`)
            self._refresh(key, stored_sha or sha)
        path = atomic_publish(tmp, final, replace=True)  # the bucket holds the truth; this is its cache
        self.trim_cache(keep=path)
        return path

    def _same_as_stored(self, final: Path, tmp: Path) -> bool:
        fetched = self.temp_path(".verify")
        try:
            self.client.download_file(self.bucket, self._key(final), str(fetched))
            self.bytes_fetched += fetched.stat().st_size
            return sha256_file(fetched) == sha256_file(tmp)
        finally:
            fetched.unlink(missing_ok=True)

    def _refresh(self, key: str, sha: str, older_than_s: float = 60.0) -> None:
        """Set an upload object's LastModified to now (a copy onto itself, same bytes and
        checksum) when it is older than `older_than_s`: the orphan sweep counts its age from
        its last use, so an old object accepted again is not swept before its row is written."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            head = self.client.head_object(Bucket=self.bucket, Key=key)
            if (datetime.now(UTC) - head["LastModified"]).total_seconds() < older_than_s:
                return
            self.client.copy_object(Bucket=self.bucket, Key=key, CopySource={"Bucket": self.bucket, "Key": key},
                                    Metadata={SHA_META: sha}, MetadataDirective="REPLACE")
        except (BotoCoreError, ClientError) as exc:
            raise self._unavailable(f"cannot refresh {Path(key).name}", exc) from exc

    # -- reading -------------------------------------------------------------------

    @staticmethod
    def mutable(key: str) -> bool:
        """Keys replaced in place (reports, verdict sidecars): cached copies are revalidated."""
        from mrlab.store.runfile import (
            verdicts_sidecar,  # deferred: start-up time (issue 19), loads mcap only when used
        )

        sidecar = str(verdicts_sidecar("x.mcap")).removeprefix("x")
        return key.startswith("reports/") or key.endswith(sidecar) or not key.startswith(("runs/", "uploads/"))

    def local(self, key: str | Path) -> Path:
        """The cached copy of `key`, fetched from the bucket on a miss (and, for a
        mutable key, when the bucket's object changed since it was cached)."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        key = self.key_of(key) if isinstance(key, Path) and key.is_absolute() else Path(key).as_posix()
        path = self.data_dir / key
        head = None
        try:
            if self.mutable(key):
                head = self.client.head_object(Bucket=self.bucket, Key=self._key(key))
            if path.exists() and (head is None or self._fresh(path, head)):
                touch(path)
                return path
            tmp = self.temp_path(".fetch")
            try:
                self.client.download_file(self.bucket, self._key(key), str(tmp))
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
        except ClientError as exc:
            if _code(exc) in _MISSING:
                raise NotFound(f"{key} is not in s3://{self.bucket}/{self.prefix}") from exc
            raise self._unavailable(f"cannot fetch {key}", exc) from exc
        except BotoCoreError as exc:
            raise self._unavailable(f"cannot fetch {key}", exc) from exc
        self.bytes_fetched += tmp.stat().st_size
        path.parent.mkdir(parents=True, exist_ok=True)
        if head is not None:  # remember which version this copy is
            t = head["LastModified"].replace(tzinfo=head["LastModified"].tzinfo or UTC).timestamp()
            os.utime(tmp, (t, t))
        os.replace(tmp, path)
        self.trim_cache(keep=path)
        return path

    @staticmethod
    def _fresh(path: Path, head: dict) -> bool:
        st = path.stat()
        return st.st_size == int(head["ContentLength"]) and abs(st.st_mtime - head["LastModified"].timestamp()) < 1e-3

    def reader(self, key: str | Path):
        return self.open_range(key)

    def evict(self, key: str | Path) -> None:
        """Drop the local copy of `key` (it is in the bucket)."""
        (self.data_dir / Path(key)).unlink(missing_ok=True)

    def open_range(self, key: str | Path):
        """A read-only, seekable file of `key` reading byte ranges from the bucket, or the
        path of its cached copy when there is one."""
        path = self.data_dir / Path(key)
        if path.exists():
            touch(path)
            return path
        return RangeFile(self, self._key(key), name=Path(key).name)

    def object_stat(self, key: str | Path) -> tuple[int, float, str]:
        """(size, LastModified as a POSIX time, ETag) of `key`'s object (NotFound, StoreUnavailable)."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            head = self.client.head_object(Bucket=self.bucket, Key=self._key(key))
        except ClientError as exc:
            if _code(exc) in _MISSING:
                raise NotFound(f"{key} is not in s3://{self.bucket}/{self.prefix}") from exc
            raise self._unavailable(f"cannot look up {key}", exc) from exc
        except BotoCoreError as exc:
            raise self._unavailable(f"cannot look up {key}", exc) from exc
        return int(head["ContentLength"]), head["LastModified"].timestamp(), str(head.get("ETag", ""))

    def open_stream(self, key: str | Path, start: int, etag: str):
        """A streaming body of `key`'s object from byte `start` on (`read(n)`, `close()`):
        one GET with a Range, read as the caller goes, never whole into memory; If-Match
        `etag`, so a replaced object fails rather than mixing versions."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            r = self.client.get_object(Bucket=self.bucket, Key=self._key(key), Range=f"bytes={start}-", IfMatch=etag)
        except (BotoCoreError, ClientError) as exc:
            raise self._unavailable(f"cannot read {Path(key).name}", exc) from exc
        return _CountingBody(self, r["Body"], Path(key).name)

    def exists(self, key: str | Path) -> bool:
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            self.client.head_object(Bucket=self.bucket, Key=self._key(key))
            return True
        except ClientError as exc:
            if _code(exc) in _MISSING:
                return False
            raise self._unavailable(f"cannot look up {key}", exc) from exc
        except BotoCoreError as exc:
            raise self._unavailable(f"cannot look up {key}", exc) from exc

    def remove(self, key: str | Path) -> None:
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        try:
            self.client.delete_object(Bucket=self.bucket, Key=self._key(key))
        except (BotoCoreError, ClientError) as exc:
            raise self._unavailable(f"cannot remove {key}", exc) from exc
        (self.data_dir / key).unlink(missing_ok=True)

    def quarantine(self, key: str, stamp: str) -> str:
        """Move the object of `key` to quarantine/<stamp>/<key> in the bucket (copy, then
        delete); the local copy, if any, is dropped. Its new key."""
        from botocore.exceptions import BotoCoreError, ClientError  # deferred: optional extra s3 (botocore)

        new = f"quarantine/{stamp}/{key}"
        try:
            self.client.copy_object(Bucket=self.bucket, Key=self._key(new),
                                    CopySource={"Bucket": self.bucket, "Key": self._key(key)})
            self.client.delete_object(Bucket=self.bucket, Key=self._key(key))
        except ClientError as exc:
            if _code(exc) not in _MISSING:
                raise self._unavailable(f"cannot quarantine {key}", exc) from exc
        except BotoCoreError as exc:
            raise self._unavailable(f"cannot quarantine {key}", exc) from exc
        local = self.data_dir / key
        if local.exists():
            super().quarantine(key, stamp)
        return new

    def bucket_keys(self, folder: str) -> list[str]:
        """Keys (relative to the prefix) of every object under `folder`/ in the bucket."""
        base = self._key(folder) + "/"
        strip = len(self.prefix) + 1 if self.prefix else 0
        keys = []
        for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=base):
            keys += [o["Key"][strip:] for o in page.get("Contents", [])]
        return sorted(keys)

    def bucket_listing(self, folder: str, *, limit: int) -> Iterator[tuple[str, datetime]]:
        """(key relative to the prefix, LastModified) of up to `limit` objects directly or
        deeper under `folder`/, in key order."""
        base = self._key(folder) + "/"
        strip = len(self.prefix) + 1 if self.prefix else 0
        n = 0
        for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=base):
            for o in page.get("Contents", []):
                if n >= limit:
                    return
                n += 1
                yield o["Key"][strip:], o["LastModified"]

    def head(self, key: str) -> dict | None:
        """The object's HEAD answer, None if it is absent."""
        from botocore.exceptions import ClientError  # deferred: optional extra s3 (botocore)

        try:
            return self.client.head_object(Bucket=self.bucket, Key=self._key(key))
        except ClientError as exc:
            if _code(exc) in _MISSING:
                return None
            raise

    def multipart_uploads(self, *, limit: int) -> list[tuple[str, str, datetime]]:
        """(key relative to the prefix, upload id, start time) of unfinished multipart
        uploads under the prefix (at most `limit`)."""
        base = f"{self.prefix}/" if self.prefix else ""
        strip = len(base)
        out: list[tuple[str, str, datetime]] = []
        for page in self.client.get_paginator("list_multipart_uploads").paginate(Bucket=self.bucket, Prefix=base):
            out += [(u["Key"][strip:], u["UploadId"], u["Initiated"]) for u in page.get("Uploads", [])]
            if len(out) >= limit:
                break
        return out[:limit]

    def abort_multipart(self, key: str, upload_id: str) -> None:
        self.client.abort_multipart_upload(Bucket=self.bucket, Key=self._key(key), UploadId=upload_id)

    def trim_cache(self, keep: Path | None = None) -> list[Path]:
        """Evict least recently used cached files (runs, uploads, exports) until the
        cache fits its budget; every one is in the bucket (or re-made from it)."""
        return trim([self.runs_dir, self.uploads_dir, self.data_dir / "cache"], self.cache_max_bytes, keep=keep)


class _CountingBody:
    """A streaming S3 body that counts what it read into the store's `bytes_fetched` and
    turns a failure mid-stream into StoreUnavailable."""

    def __init__(self, store: S3Store, body, name: str) -> None:
        self.store, self.body, self.name = store, body, name

    def read(self, n: int) -> bytes:
        from botocore.exceptions import BotoCoreError  # deferred: optional extra s3 (botocore)

        try:
            data = self.body.read(n)
        except (BotoCoreError, OSError) as exc:
            raise self.store._unavailable(f"cannot read {self.name}", exc) from exc
        self.store.bytes_fetched += len(data)
        return data

    def close(self) -> None:
        self.body.close()
