"""Uploads off the request path: admission (past the running ingests and the queue, 503
with Retry-After and nothing stored), errors that cross a process whole, and ingest in
worker processes (`ingest_processes`, what `mrlab serve` uses): created runs validated
there, refusals with the file named, a dead worker's upload kept as a durable job."""

from __future__ import annotations

import pickle
import time

import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.errors import BadUpload, IngestBusy, TooManyRequests, WorkerLost
from mrlab.ingest.pool import IngestPool
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_frame


def upload(client, headers, data: bytes, filename="run.csv"):
    return client.post("/api/v1/runs", headers=headers, files={"file": (filename, data, "text/csv")},
                       data={"rig": "bench-a"})


def test_domain_errors_pickle_whole():
    for err in (BadUpload("not a number", file="log.csv", row=12, column="slave_q1_mm"),
                IngestBusy("queue full", retry_after_s=7.5), WorkerLost("died", retry_after_s=1.0),
                TooManyRequests("slow down", retry_after_s=3.0, limit="rate")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err)
        assert str(back) == str(err) and back.detail == err.detail and back.fields == err.fields
        assert getattr(back, "retry_after_s", None) == getattr(err, "retry_after_s", None)


def test_pool_admits_running_plus_queue_then_refuses_with_a_retry_after():
    pool = IngestPool(2, queue=1)
    try:
        with pool.admitted(), pool.admitted(), pool.admitted():
            assert pool.admitted_now == 3
            with pytest.raises(IngestBusy) as exc:
                with pool.admitted():
                    pass
            assert 1.0 <= exc.value.retry_after_s <= 60.0
            assert "MRLAB_INGEST_QUEUE" in exc.value.detail
        assert pool.admitted_now == 0
        with pool.admitted():  # room again
            assert pool.admitted_now == 1
    finally:
        pool.shutdown()
    with pytest.raises(ValueError):
        IngestPool(1, queue=-1)


def test_retry_after_follows_the_recent_ingest_time():
    pool = IngestPool(1, queue=0)
    try:
        for _ in range(30):
            pool.timed(20.0)
        with pool.admitted(), pytest.raises(IngestBusy) as exc:
            with pool.admitted():
                pass
        assert 15.0 < exc.value.retry_after_s <= 20.0
    finally:
        pool.shutdown()


@pytest.fixture
def full_client(tmp_path):
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False, ingest_workers=1, ingest_queue=0))
    bearer, _ = create_token(svc.catalog, "rig", ["read", "upload"])
    with TestClient(create_app(svc.settings, svc)) as c:
        yield c, svc, {"Authorization": f"Bearer {bearer}"}
    svc.shutdown()


def test_an_upload_past_the_queue_answers_503_and_stores_nothing(full_client):
    client, svc, auth = full_client
    data = bench_frame(500).to_csv(index=False).encode()
    with svc.ingest_pool.admitted():  # the one slot taken (an upload being ingested)
        r = upload(client, auth, data)
    assert r.status_code == 503, r.text
    assert int(r.headers["Retry-After"]) >= 1
    body = r.json()
    assert body["type"].endswith("/ingest-busy") and "MRLAB_INGEST_WORKERS" in body["detail"]
    assert not any(svc.store.uploads_dir.iterdir()) and not any(svc.store.runs_dir.glob("*.mcap"))
    r = upload(client, auth, data)  # the slot free again: admitted
    assert r.status_code == 201, r.text


@pytest.fixture
def proc_client(tmp_path):
    """A service ingesting in one worker process, validating each run there (short job
    leases: a job whose worker died is taken again within seconds)."""
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=True, ingest_workers=1, ingest_processes=True,
                            job_lease_s=2, job_heartbeat_s=1, job_poll_s=0.5))
    bearer, _ = create_token(svc.catalog, "rig", ["read", "upload"])
    with TestClient(create_app(svc.settings, svc)) as c:
        yield c, svc, {"Authorization": f"Bearer {bearer}"}
    svc.shutdown()


@pytest.mark.slow
def test_worker_processes_ingest_validate_and_refuse_with_the_file_named(proc_client):
    client, svc, auth = proc_client
    data = bench_frame(2000).to_csv(index=False).encode()
    r = upload(client, auth, data)
    assert r.status_code == 201, r.text
    run = r.json()["run"]
    assert run["verdict"] is not None  # validated in the worker, before the reply
    assert svc.ingestor.held() == frozenset()  # the request let go of the upload
    again = upload(client, auth, data)
    assert again.status_code == 200 and again.json()["run"]["id"] == run["id"]
    bad = upload(client, auth, b"t_s,slave_q1_mm\n0.0,1.0\n0.001,abc\n", filename="broken.csv")
    assert 400 <= bad.status_code < 500, bad.text
    assert "broken.csv" in bad.json()["detail"]
    assert len(list(svc.store.uploads_dir.iterdir())) == 1  # the refused upload discarded by the service, the good one kept


@pytest.mark.slow
def test_a_worker_killed_mid_ingest_leaves_the_upload_as_a_job(proc_client, monkeypatch):
    client, svc, auth = proc_client
    monkeypatch.setenv("MRLAB_FAULT", "ingest.published")  # the worker kills itself with the run file written
    r = upload(client, auth, bench_frame(1500).to_csv(index=False).encode())
    monkeypatch.delenv("MRLAB_FAULT")
    assert r.status_code == 202, r.text  # accepted: a durable job ingests it
    job = r.json()
    # the job's first worker may inherit the fault and die too: the job is taken again when its lease runs out
    deadline = time.monotonic() + 120
    while job["status"] not in ("done", "failed") and time.monotonic() < deadline:
        time.sleep(0.5)
        job = client.get(f"/api/v1/jobs/{job['id']}", headers=auth).json()
    assert job["status"] == "done", job
    run = client.get(f"/api/v1/runs/{job['run_id']}", headers=auth).json()
    assert all(c["message_count"] == 1500 for c in run["channels"])


CHILD = """
import os, sys, time
from pathlib import Path
from mrlab.services.ingest_workers import IngestProcesses
from mrlab.settings import Settings
ip = IngestProcesses(Settings(data_dir=Path(sys.argv[1]), auto_validate=False), 1, 0)
print(ip._executor().submit(os.getpid).result(timeout=120), flush=True)
time.sleep(600)
"""


@pytest.mark.slow
def test_a_worker_exits_when_its_service_is_killed(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    parent = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path / "data")], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            try:
                os.kill(worker, 0)
            except ProcessLookupError:
                break
            time.sleep(0.2)
        else:
            os.kill(worker, signal.SIGKILL)
            pytest.fail("the ingest worker outlived its service by 15 s")
    finally:
        if parent.poll() is None:
            parent.kill()
