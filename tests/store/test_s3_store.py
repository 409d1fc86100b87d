"""Run files on S3-compatible storage (SeaweedFS on loopback): uploads and runs are in
the bucket, the local folder is only a cache, and a run reads back after the cache is
emptied (a second service instance, say)."""

from __future__ import annotations

import shutil
import uuid

import numpy as np
import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from mrlab.store.s3 import S3Store
from tests.helpers import bench_frame


@pytest.fixture
def s3_settings(tmp_path, s3_endpoint):
    prefix = f"lab-{uuid.uuid4().hex[:8]}"  # one bucket (SeaweedFS gives each its own volumes)
    url = f"s3://mrlab-test/{prefix}?endpoint={s3_endpoint}"
    store = S3Store(tmp_path / "data", url)
    store.ensure_bucket()
    return Settings(data_dir=tmp_path / "data", store_url=url, auto_validate=False)


def test_runs_live_in_the_bucket_and_read_back_through_the_cache(s3_settings):
    svc = Services(s3_settings)
    assert isinstance(svc.store, S3Store)
    bearer, _ = create_token(svc.catalog, "rig", ["read", "upload"])
    h = {"Authorization": f"Bearer {bearer}"}
    df = bench_frame(2000)
    with TestClient(create_app(s3_settings, svc)) as c:
        r = c.post("/api/v1/runs", headers=h, data={"rig": "rig-a"},
                   files={"file": ("run.csv", df.to_csv(index=False).encode(), "text/csv")})
        assert r.status_code == 201, r.text
        run = r.json()["run"]
        listing = svc.store.client.list_objects_v2(Bucket=svc.store.bucket, Prefix=svc.store.prefix)
        keys = {o["Key"] for o in listing["Contents"]}
        assert f"{svc.store.prefix}/runs/{run['id']}.mcap" in keys
        assert any(k.startswith(f"{svc.store.prefix}/uploads/") for k in keys)

        shutil.rmtree(s3_settings.data_dir / "runs")  # the cache is gone; the bucket is not
        (s3_settings.data_dir / "runs").mkdir()
        w = c.get(f"/api/v1/runs/{run['id']}/topics/slave/actuators", headers=h, params={"start": 0.5, "end": 0.6}).json()
        np.testing.assert_allclose(w["columns"]["q1_m"], df["slave_q1_mm"].to_numpy()[500:600] * 1e-3, atol=1e-15)
        blob = c.get(f"/api/v1/runs/{run['id']}/mcap", headers=h).content
        assert blob[:8] == b"\x89MCAP0\r\n"
    svc.shutdown()


def test_cache_is_bounded(s3_settings, tmp_path):
    store = S3Store(s3_settings.data_dir, s3_settings.store_url, cache_max_bytes=3000)
    for i in range(4):
        tmp = store.temp_path(".part")
        tmp.write_bytes(bytes([i]) * 1000)
        store.publish(tmp, store.runs_dir / f"r{i}.mcap")
    cached = sorted(p.name for p in store.runs_dir.iterdir())
    assert len(cached) == 3 and "r3.mcap" in cached
    assert store.local("runs/r0.mcap").read_bytes() == b"\x00" * 1000  # fetched back from the bucket
