"""Run files on S3-compatible object storage (AWS S3, SeaweedFS, MinIO...).

`MRLAB_STORE_URL=s3://bucket/prefix`; the endpoint comes from `?endpoint=http://host:port`
in the URL or `MRLAB_S3_ENDPOINT`, credentials from the usual AWS variables. Objects are
the keys of the local layout (`<prefix>/runs/<id>.mcap`, `<prefix>/uploads/...`). The
data folder stays the staging area and a bounded read cache: readers get a local path,
fetched on a miss (ranged reads would save bytes; whole-file fetch keeps the MCAP reader
unchanged). A file is published to the bucket before it is visible in the cache, so a
catalogued run is always in the bucket."""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import parse_qs, urlparse

from mrlab.errors import MrlabError, NotFound
from mrlab.store.files import LocalStore, atomic_publish

CACHE_MAX_BYTES = 20 * 1024**3


class StoreUnavailable(MrlabError):
    status = 503
    title = "Store unavailable"
    type_slug = "store-unavailable"


class S3Store(LocalStore):
    """A LocalStore whose published files live in an S3 bucket."""

    def __init__(self, data_dir: Path, url: str, *, cache_max_bytes: int = CACHE_MAX_BYTES) -> None:
        super().__init__(data_dir)
        import boto3
        from botocore.config import Config

        u = urlparse(url)
        if not u.netloc:
            raise ValueError(f"S3 store URL needs a bucket: {url!r}")
        self.bucket = u.netloc
        self.prefix = u.path.strip("/")
        q = parse_qs(u.query)
        endpoint = q.get("endpoint", [os.environ.get("MRLAB_S3_ENDPOINT")])[0]
        self.url = url
        self.cache_max_bytes = cache_max_bytes
        self.client = boto3.client(
            "s3",
            endpoint_url=endpoint,
            region_name=os.environ.get("AWS_REGION", "us-east-1"),
            config=Config(retries={"max_attempts": 5, "mode": "standard"}, s3={"addressing_style": "path"}),
        )

    def describe(self) -> str:
        return self.url

    def _key(self, key: str | Path) -> str:
        k = self.key_of(key) if isinstance(key, Path) and key.is_absolute() else Path(key).as_posix()
        return f"{self.prefix}/{k}" if self.prefix else k

    def ensure_bucket(self) -> None:
        from botocore.exceptions import ClientError

        try:
            self.client.head_bucket(Bucket=self.bucket)
        except ClientError:
            self.client.create_bucket(Bucket=self.bucket)

    def publish(self, tmp: Path, final: Path, *, replace: bool = False) -> Path:
        """Upload `tmp` (multipart for large files), then place it in the local cache."""
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            self.client.upload_file(str(tmp), self.bucket, self._key(final))
        except (BotoCoreError, ClientError) as exc:
            raise StoreUnavailable(f"cannot store {final.name} in s3://{self.bucket}: {exc}") from exc
        path = atomic_publish(tmp, final, replace=True)  # the bucket holds the truth; this is its cache
        self.trim_cache(keep=path)
        return path

    def local(self, key: str | Path) -> Path:
        """The cached copy of `key`, fetched from the bucket on a miss."""
        from botocore.exceptions import BotoCoreError, ClientError

        path = self.data_dir / key
        if path.exists():
            os.utime(path)  # LRU by access time
            return path
        tmp = self.temp_path(".fetch")
        try:
            self.client.download_file(self.bucket, self._key(key), str(tmp))
        except ClientError as exc:
            tmp.unlink(missing_ok=True)
            if exc.response.get("Error", {}).get("Code") in ("404", "NoSuchKey", "NotFound"):
                raise NotFound(f"{key} is not in s3://{self.bucket}/{self.prefix}") from exc
            raise StoreUnavailable(f"cannot fetch {key}: {exc}") from exc
        except BotoCoreError as exc:
            tmp.unlink(missing_ok=True)
            raise StoreUnavailable(f"cannot fetch {key}: {exc}") from exc
        path.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, path)
        self.trim_cache(keep=path)
        return path

    def exists(self, key: str | Path) -> bool:
        from botocore.exceptions import ClientError

        try:
            self.client.head_object(Bucket=self.bucket, Key=self._key(key))
            return True
        except ClientError:
            return False

    def remove(self, key: str | Path) -> None:
        self.client.delete_object(Bucket=self.bucket, Key=self._key(key))
        (self.data_dir / key).unlink(missing_ok=True)

    def trim_cache(self, keep: Path | None = None) -> list[Path]:
        """Evict least recently used cached files until the cache fits its budget."""
        files = [p for d in (self.runs_dir, self.uploads_dir) for p in d.rglob("*") if p.is_file()]
        total = sum(p.stat().st_size for p in files)
        evicted = []
        for p in sorted(files, key=lambda p: p.stat().st_atime):
            if total <= self.cache_max_bytes:
                break
            if keep is not None and p == keep:
                continue
            total -= p.stat().st_size
            p.unlink(missing_ok=True)
            evicted.append(p)
        return evicted
