"""Orphans of a failed request: the request removes its own upload (and run) objects when
it can ask the catalog; when the catalog or the store failed mid-request it drops its local
copies and leaves the objects to the orphan sweep, which removes upload objects and
quarantines run objects past the grace period, and leaves alone every key it does not
recognise, every young object, every object a catalog row names."""

from __future__ import annotations

import json

import pytest

import mrlab.services.ingest as ingest_service
import mrlab.services.publish as publish_service
from mrlab.ingest.meta import RunMeta
from tests.helpers import bench_csv
from tests.multihost.test_shared_store import _bucket_matches_catalog, _upload


def _objects(store) -> set[str]:
    return set(store.bucket_keys("uploads")) | set(store.bucket_keys("runs"))


def _cut_at(monkeypatch, point: str, cut) -> None:
    """Run `cut` when the request reaches fault point `point` (mrlab.faults)."""
    for module in (ingest_service, publish_service):
        real = module.fault

        def fault(p: str, real=real) -> None:
            if p == point:
                cut()
            real(p)

        monkeypatch.setattr(module, "fault", fault)


def _local_leftovers(svc) -> list[str]:
    st = svc.store
    return sorted(p.name for d in (st.uploads_dir, st.tmp_dir) if d.is_dir() for p in d.iterdir() if p.is_file())


def test_a_failed_commit_cleans_its_own_objects(hosts, monkeypatch, tmp_path):
    """Both components up, the catalog transaction fails: the run and upload objects the
    request put are removed by the request itself, nothing is left locally."""
    (a, _), _ = hosts
    before = _objects(a.services.store)

    def boom():
        raise OSError("the catalog refused the row")

    _cut_at(monkeypatch, "ingest.commit", boom)
    src = tmp_path / "x.csv"
    src.write_bytes(bench_csv(1500, seed=41))
    up = a.services.ingestor.accept_path(src)
    assert a.services.store.stored_sha256(a.services.store.key_of(up.path)) is not None  # it was put
    with pytest.raises(OSError, match="refused the row"):
        a.services.ingest_now(up, RunMeta(rig="rig-a"))
    assert _objects(a.services.store) == before
    assert _local_leftovers(a.services) == []


@pytest.mark.parametrize("component", ["catalog", "store"])
def test_cut_mid_request_leaves_objects_to_the_sweep(hosts, component):
    """The catalog (after the run object is published) or the store (after the upload is
    accepted) stops mid-request: 503, the local copies are dropped, the objects stay (the
    request cannot know whether a row names them); once the component is back the sweep
    removes the upload object and quarantines the run object; a resend then works."""
    (a, b), h = hosts
    svc, store = a.services, a.services.store
    body = bench_csv(1500, seed=42 if component == "catalog" else 43)
    proxy = a.pg_proxy if component == "catalog" else a.s3_proxy
    point = "ingest.published" if component == "catalog" else "upload.accepted"
    with pytest.MonkeyPatch.context() as mp:
        _cut_at(mp, point, proxy.down)
        r = _upload(a, h, body)
    proxy.up()
    assert r.status_code == 503 and r.json()["component"] == component, r.text
    assert _local_leftovers(svc) == []
    left = {k for k in _objects(store) if k not in _named(svc)}
    assert any(k.startswith("uploads/") for k in left), left
    svc.bucket_orphan_age_s = 3600.0
    assert svc.sweep_bucket().removed == []  # young: never swept
    svc.bucket_orphan_age_s = 0.0
    done = svc.sweep_bucket()
    assert sorted(done.removed + [k for k, _ in done.quarantined]) == sorted(left)
    assert {k for k in _objects(store) if k not in _named(svc)} == set()
    assert all(q.startswith("quarantine/") and store.stored_sha256(q) is not None for _, q in done.quarantined)
    log = [json.loads(x) for x in (svc.settings.data_dir / "recovery.log").read_text().splitlines()]
    assert {"left_upload_file", "removed_upload_objects"} <= {e["event"] for e in log}
    again = _upload(b, h, body)
    assert again.status_code == 201, again.text
    assert _bucket_matches_catalog(store, svc.catalog) == []


def test_sweep_touches_only_what_it_understands(hosts):
    """Past the grace period, with no catalog row: a recognised upload object is removed, a
    recognised run object quarantined, an abandoned multipart upload aborted; catalogued
    objects, a held upload and every unrecognised key stay."""
    (a, _), h = hosts
    svc, store = a.services, a.services.store
    kept = _upload(a, h, bench_csv(1500, seed=44))
    assert kept.status_code == 201
    orphan_up = "uploads/" + "ab" * 32 + ".csv"
    held_sha = "cd" * 32
    strangers = ["uploads/notes.txt", "uploads/" + "ef" * 32 + ".exe", "uploads/sub/" + "ab" * 32 + ".csv",
                 "runs/backup.mcap.bak", "runs/notarun.mcap", "other/thing.bin", "runs/run_x/live.mcap"]
    for key in [orphan_up, "uploads/" + held_sha + ".csv", "runs/run_deadwriter0001.mcap", *strangers]:
        store.client.put_object(Bucket=store.bucket, Key=store._key(key), Body=b"bytes of " + key.encode())
    mpu = store.client.create_multipart_upload(Bucket=store.bucket, Key=store._key("runs/run_halfput0001.mcap"))
    svc.bucket_orphan_age_s = 0.0
    with svc.ingestor._holds_lock:
        svc.ingestor._holds[held_sha] += 1  # a request of this host is on it
    try:
        done = svc.sweep_bucket()
    finally:
        svc.ingestor.release_sha(held_sha)
    assert done.removed == [orphan_up]
    assert [k for k, _ in done.quarantined] == ["runs/run_deadwriter0001.mcap"]
    assert done.aborted == ["runs/run_halfput0001.mcap"]
    assert done.unrecognised >= len([k for k in strangers if k.startswith(("uploads/", "runs/"))])
    now = set(store.bucket_keys("uploads")) | set(store.bucket_keys("runs")) | set(store.bucket_keys("other"))
    assert set(strangers) <= now and "uploads/" + held_sha + ".csv" in now
    assert _named(svc) <= now  # the catalogued upload and run are there
    ups = store.client.list_multipart_uploads(Bucket=store.bucket, Prefix=store._key("runs/")).get("Uploads", [])
    assert mpu["UploadId"] not in {u["UploadId"] for u in ups}


def test_stale_temp_files_are_swept(hosts):
    import os
    import time

    (a, _), _ = hosts
    svc = a.services
    old, live = svc.store.temp_path(".part"), svc.store.temp_path(".part")
    old.write_bytes(b"x")
    live.write_bytes(b"y")
    t = time.time() - 2 * svc.bucket_orphan_age_s
    os.utime(old, (t, t))
    assert svc.sweep_temp() == [old.name]
    assert not old.exists() and live.exists()


def _named(svc) -> set[str]:
    from mrlab.store.sweep import named_keys

    return {k for k in named_keys(svc.catalog) if ".verdicts." not in k}
