"""The orphan sweep of an S3 bucket (at start-up and every `MRLAB_SWEEP_INTERVAL_S`):
objects a failed request or a dead writer left. It acts only on keys it recognises, older
than a grace period, that no catalog row names and no host is writing (their run's
catalog lock is free):

- an upload object (`uploads/<sha256><format suffix>`) is removed: it was never
  acknowledged (a 201 or 202 commits its upload row first), and the same file sent
  again puts it back;
- a run object (`runs/run_<id>.mcap`) is moved to `quarantine/<stamp>/` (a run file is
  kept, never deleted: `mrlab fsck` reports it);
- an unfinished multipart upload to either kind of key is aborted (its parts are
  not an object).

Any other key is left alone, whatever its age: recovery never deletes what it does not
understand. One pass looks at no more than `max_keys` keys, so a huge bucket is swept
over several passes."""

from __future__ import annotations

import re
import time
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from mrlab.ingest.pipeline import SUFFIXES, run_id_for
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import has_run
from mrlab.store.catalog.uploads import upload_named
from mrlab.store.files import LocalStore
from mrlab.store.runfile import verdicts_sidecar
from mrlab.store.s3 import S3Store
from mrlab.store.sweep import in_use, named_keys

UPLOAD_KEY = re.compile(r"^uploads/(?P<sha>[0-9a-f]{64})(?P<suffix>\.[a-z]+)?$")
RUN_KEY = re.compile(r"^runs/(?P<rid>run_[0-9A-Za-z]+)\.mcap$")
VERDICTS_SUFFIX = str(verdicts_sidecar("x.mcap")).removeprefix("x")  # a run's sidecar: known, not swept
MAX_KEYS = 10_000  # keys looked at per pass (listing and HEAD requests stay bounded)


@dataclass
class BucketSweep:
    """What one pass did: keys removed, (key, quarantined key) moved, multipart uploads
    aborted, and how many keys it saw but did not recognise (left alone)."""

    removed: list[str] = field(default_factory=list)
    quarantined: list[tuple[str, str]] = field(default_factory=list)
    aborted: list[str] = field(default_factory=list)
    unrecognised: int = 0


def recognised(key: str) -> str | None:
    """The run id whose lock guards `key` if the sweep understands it, else None."""
    m = UPLOAD_KEY.match(key)
    if m and (m["suffix"] or "") in set(SUFFIXES.values()) | {""}:
        return run_id_for(m["sha"])
    m = RUN_KEY.match(key)
    return m["rid"] if m else None


def _age_s(stamp: datetime) -> float:
    return (datetime.now(UTC) - stamp.replace(tzinfo=stamp.tzinfo or UTC)).total_seconds()


def sweep_bucket(catalog: Catalog, store: S3Store, *, min_age_s: float, stamp: str, held_shas: AbstractSet[str] = frozenset(),
                 max_keys: int = MAX_KEYS) -> BucketSweep:
    """One pass over the bucket of `store` (an S3Store) as the module docstring says.
    `held_shas`: upload checksums a request of this process is working on (never swept)."""

    out = BucketSweep()
    known = named_keys(catalog)
    seen = 0
    for folder in ("uploads", "runs"):
        for key, modified in store.bucket_listing(folder, limit=max_keys - seen):
            seen += 1
            rid = recognised(key)
            if rid is None:
                out.unrecognised += int(not key.endswith(VERDICTS_SUFFIX))
                continue
            up = UPLOAD_KEY.match(key)
            if key in known or _age_s(modified) < min_age_s or (up and up["sha"] in held_shas) or in_use(store, key):
                continue
            with catalog.try_locked(rid) as got:
                if not got:
                    continue  # a host is ingesting it now
                head = store.head(key)  # again, under the lock: a request may have just put it back
                if head is None or _age_s(head["LastModified"]) < min_age_s:
                    continue
                with catalog.session() as s:
                    if up is not None and upload_named(s, key):
                        continue
                    if up is None and has_run(s, rid):
                        continue
                if up is not None:
                    store.remove(key)
                    out.removed.append(key)
                else:
                    out.quarantined.append((key, store.quarantine(key, stamp)))
        if seen >= max_keys:
            break
    for key, upload_id, started in store.multipart_uploads(limit=max_keys):
        if recognised(key) is not None and _age_s(started) >= min_age_s:
            store.abort_multipart(key, upload_id)
            out.aborted.append(key)
    return out


def stale_temp_files(store: LocalStore, *, min_age_s: float) -> list[Path]:
    """Files in the data folder's tmp/ not written for `min_age_s` (a request that died
    or failed left them; a live one writes to its file as it goes)."""

    if not store.tmp_dir.is_dir():
        return []
    now = time.time()
    return [p for p in store.tmp_dir.iterdir() if p.is_file() and now - p.stat().st_mtime >= min_age_s]
