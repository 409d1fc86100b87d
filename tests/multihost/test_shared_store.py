"""Two hosts, one catalog, one bucket: publishing never overwrites, the same file sent to
both (or retried on the other) converges on one run, window reads fetch only the chunks
they need, reports are served from the bucket by any host."""

from __future__ import annotations

import hashlib
import shutil
import threading

import numpy as np
import pytest

from mrlab.store.files import PublishConflict
from mrlab.store.s3 import S3Store
from tests.helpers import bench_csv, bench_frame


def _upload(host, h, body: bytes, name: str = "run.csv", **fields):
    return host.client.post("/api/v1/runs", headers=h, data={"rig": "rig-a", **fields},
                            files={"file": (name, body, "text/csv")})


def _bucket_matches_catalog(store: S3Store, catalog) -> list[str]:
    """Mismatches between catalog rows and bucket objects (size, sha256 of runs)."""
    from sqlalchemy import select

    from mrlab.store.catalog.tables import Run, Upload

    bad = []
    with catalog.session() as s:
        runs = [(r.id, r.mcap_path, r.mcap_bytes) for r in s.scalars(select(Run))]
        ups = [(u.id, u.path, u.size_bytes, u.sha256) for u in s.scalars(select(Upload))]
    for rid, key, size in runs:
        got = store.stored_sha256(key)
        if got is None or got[1] != size:
            bad.append(f"run {rid}: catalog {size} bytes, bucket {got}")
    for uid, key, size, sha in ups:
        got = store.stored_sha256(key)
        if got is None or got != (sha, size):
            bad.append(f"upload {uid}: catalog {sha[:12]}/{size}, bucket {got}")
    return bad


def test_seaweedfs_honours_if_none_match(s3_endpoint, tmp_path):
    """The conditional put the store relies on: a second create of a key is refused (412)."""
    from botocore.exceptions import ClientError

    store = S3Store(tmp_path, f"s3://mrlab-test/inm?endpoint={s3_endpoint}")
    store.ensure_bucket()
    key = store._key(f"runs/x{tmp_path.name}.mcap")
    store.client.put_object(Bucket=store.bucket, Key=key, Body=b"first", IfNoneMatch="*")
    with pytest.raises(ClientError) as err:
        store.client.put_object(Bucket=store.bucket, Key=key, Body=b"second", IfNoneMatch="*")
    assert err.value.response["ResponseMetadata"]["HTTPStatusCode"] == 412
    assert store.client.get_object(Bucket=store.bucket, Key=key)["Body"].read() == b"first"


def test_publish_never_overwrites(hosts):
    (a, b), _ = hosts
    for i, (store, body) in enumerate(((a.services.store, b"A" * 5000), (b.services.store, b"B" * 5000))):
        tmp = store.temp_path(".part")
        tmp.write_bytes(body)
        if i == 0:
            store.publish(tmp, store.runs_dir / "r_conflict.mcap")
        else:
            with pytest.raises(PublishConflict):
                store.publish(tmp, store.runs_dir / "r_conflict.mcap")
    same = b.services.store.temp_path(".part")
    same.write_bytes(b"A" * 5000)
    b.services.store.publish(same, b.services.store.runs_dir / "r_conflict.mcap")  # same bytes: converges
    got = a.services.store.client.get_object(Bucket=a.services.store.bucket,
                                             Key=a.services.store._key("runs/r_conflict.mcap"))["Body"].read()
    assert got == b"A" * 5000
    big = a.services.store.temp_path(".part")  # multipart (> PART_BYTES) is conditional too
    from mrlab.store import s3 as s3mod

    big.write_bytes(b"C" * (s3mod.PART_BYTES + 10))
    with pytest.raises(PublishConflict):
        a.services.store.publish(big, a.services.store.runs_dir / "r_conflict.mcap")


def test_same_file_to_two_hosts_converges(hosts):
    (a, b), h = hosts
    body = bench_csv(3000)
    r1 = _upload(a, h, body)
    assert r1.status_code == 201, r1.text
    shutil.rmtree(b.services.store.uploads_dir)  # host b has never seen the file
    b.services.store.uploads_dir.mkdir()
    r2 = _upload(b, h, body)
    assert r2.status_code == 200, r2.text
    assert r2.json()["run"]["id"] == r1.json()["run"]["id"]
    # at once, to both hosts: one run, one writer, the other converges
    body2 = bench_csv(3000, seed=7)
    codes, ids = [], []

    def send(host):
        r = _upload(host, h, body2, name="again.csv")
        codes.append(r.status_code)
        ids.append(r.json().get("run", {}).get("id"))

    threads = [threading.Thread(target=send, args=(x,)) for x in (a, b, a, b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(codes) == [200, 200, 200, 201], codes
    assert len(set(ids)) == 1
    assert _bucket_matches_catalog(a.services.store, a.services.catalog) == []


def test_window_reads_fetch_only_needed_chunks(hosts):
    (a, b), h = hosts
    n = 120_000  # 2 minutes at 1 kHz
    df = bench_frame(n, seed=3)
    r = _upload(a, h, df.to_csv(index=False).encode(), name="long.csv")
    assert r.status_code == 201, r.text
    run = r.json()["run"]
    size = run["mcap_bytes"]
    store = b.services.store
    before = store.bytes_fetched
    w = b.client.get(f"/api/v1/runs/{run['id']}/topics/slave/actuators", headers=h, params={"start": 60.0, "end": 62.0})
    assert w.status_code == 200, w.text
    moved = store.bytes_fetched - before
    np.testing.assert_allclose(w.json()["columns"]["q1_m"], df["slave_q1_mm"].to_numpy()[60000:62000] * 1e-3, atol=1e-15)
    assert not (store.runs_dir / f"{run['id']}.mcap").exists()  # nothing cached whole
    assert moved < size / 4, (moved, size)
    print(f"2 s window of a {size} B run moved {moved} B ({moved / size:.1%})")
    on_a = a.client.get(f"/api/v1/runs/{run['id']}/topics/slave/actuators", headers=h,  # a reads its cached copy
                        params={"start": 60.0, "end": 62.0})
    assert on_a.status_code == 200 and on_a.json()["columns"] == w.json()["columns"]


def test_reports_are_served_from_the_bucket_by_any_host(hosts):
    (a, b), h = hosts
    r = a.client.post("/api/v1/reports", headers=h, params={"date": "2026-01-02", "workers": 1})
    assert r.status_code == 201, r.text
    got_a = a.client.get("/api/v1/reports/2026-01-02", headers=h, params={"format": "json"})
    got_b = b.client.get("/api/v1/reports/2026-01-02", headers=h, params={"format": "json"})
    assert got_a.status_code == got_b.status_code == 200, got_b.text
    assert hashlib.sha256(got_a.content).digest() == hashlib.sha256(got_b.content).digest()
    # re-run of the date on host a: host b serves the new one, not its cached copy
    r = a.client.post("/api/v1/reports", headers=h, params={"date": "2026-01-02", "workers": 1, "format": "json"})
    assert r.status_code == 201, r.text
    again = b.client.get("/api/v1/reports/2026-01-02", headers=h, params={"format": "json"})
    assert again.status_code == 200
    assert again.content == a.client.get("/api/v1/reports/2026-01-02", headers=h, params={"format": "json"}).content


def test_start_up_quarantines_bucket_orphans_not_being_written(hosts):
    """A run object with no catalog row (its writer died before the commit) is moved to
    quarantine/ in the bucket at start-up; a catalogued run, and an object whose run lock
    another host holds (an ingest in flight), are left alone."""
    (a, b), h = hosts
    ok = _upload(a, h, bench_csv(2000, seed=31))
    assert ok.status_code == 201
    store = a.services.store
    for rid in ("run_orphan000000000001", "run_inflight0000000001"):
        store.client.put_object(Bucket=store.bucket, Key=store._key(f"runs/{rid}.mcap"), Body=b"partial")
    b.services.bucket_orphan_age_s = 0.0
    held, release = threading.Event(), threading.Event()

    def hold():
        with a.services.catalog.locked("run_inflight0000000001"):
            held.set()
            release.wait(30)

    t = threading.Thread(target=hold)
    t.start()
    held.wait(10)
    try:
        moved = [q for _, q in b.services.sweep_bucket().quarantined]
    finally:
        release.set()
        t.join()
    assert [m.rsplit("/", 1)[-1] for m in moved] == ["run_orphan000000000001.mcap"]
    keys = set(store.bucket_keys("runs"))
    assert "runs/run_orphan000000000001.mcap" not in keys
    assert "runs/run_inflight0000000001.mcap" in keys and f"runs/{ok.json()['run']['id']}.mcap" in keys
    assert store.stored_sha256(moved[0]) is not None  # kept, in quarantine/


def test_download_streams_from_the_bucket(hosts, monkeypatch):
    """A host without a local copy streams the MCAP from the bucket: the same bytes, read
    in chunks of at most 1 MiB, no local copy made; a range moves about its own bytes;
    HEAD and a matching If-None-Match fetch nothing."""
    from mrlab.api.objectfile import CHUNK_BYTES

    (a, b), h = hosts
    rid = _upload(a, h, bench_csv(30_000, seed=51)).json()["run"]["id"]
    whole = a.client.get(f"/api/v1/runs/{rid}/mcap", headers=h).content
    store = b.services.store
    reads: list[int] = []
    real = store.open_stream

    def spy(key, start, etag):
        body = real(key, start, etag)
        read = body.read
        body.read = lambda n: reads.append(n) or read(n)
        return body

    monkeypatch.setattr(store, "open_stream", spy)
    before = store.bytes_fetched
    r = b.client.get(f"/api/v1/runs/{rid}/mcap", headers=h)
    assert r.status_code == 200 and r.content == whole and len(whole) > 2 * 1024**2
    assert store.bytes_fetched - before == len(whole)
    assert reads and max(reads) <= CHUNK_BYTES
    assert not (store.data_dir / "runs" / f"{rid}.mcap").exists()  # streamed through, not cached
    etag = r.headers["etag"]
    before = store.bytes_fetched
    part = b.client.get(f"/api/v1/runs/{rid}/mcap", headers={**h, "Range": "bytes=100-199"})
    assert part.status_code == 206 and part.content == whole[100:200]
    assert part.headers["content-range"] == f"bytes 100-199/{len(whole)}"
    multi = b.client.get(f"/api/v1/runs/{rid}/mcap", headers={**h, "Range": "bytes=0-7,-16"})
    assert multi.status_code == 206 and whole[:8] in multi.content and whole[-16:] in multi.content
    assert store.bytes_fetched - before < 64 * 1024
    before = store.bytes_fetched
    head = b.client.head(f"/api/v1/runs/{rid}/mcap", headers=h)
    assert head.status_code == 200 and int(head.headers["content-length"]) == len(whole) and head.content == b""
    assert b.client.get(f"/api/v1/runs/{rid}/mcap", headers={**h, "If-None-Match": etag}).status_code == 304
    assert store.bytes_fetched == before
    bad = b.client.get(f"/api/v1/runs/{rid}/mcap", headers={**h, "Range": f"bytes={len(whole) + 10}-"})
    assert bad.status_code == 416
