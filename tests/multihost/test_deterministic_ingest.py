"""An ingest is a function of its upload and metadata: the clock epoch of a relative-time
upload is the accept time, fixed with the upload, so the same upload ingested twice (a
job resumed on another host, a re-run) writes byte-identical MCAP files."""

from __future__ import annotations

import time

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.files import sha256_file
from tests.helpers import bench_csv


def _ingest(tmp_path, name: str, body: bytes, accepted_ns: int) -> tuple[str, str, int]:
    svc = Services(Settings(data_dir=tmp_path / name, auto_validate=False))
    (tmp_path / f"src-{name}").mkdir()
    src = tmp_path / f"src-{name}" / "bench.csv"  # the file name is part of the run's metadata
    src.write_bytes(body)
    up = svc.ingestor.accept_path(src)
    up.accepted_ns = accepted_ns
    res = svc.ingest_now(up, RunMeta(rig="rig-a"))
    with svc.catalog.session() as s:
        from mrlab.store.catalog.tables import Run

        run = s.get(Run, res.run_id)
        start_ns = run.start_ns
    digest = sha256_file(svc.store.run_path(res.run_id))
    svc.shutdown()
    return res.run_id, digest, start_ns


def test_same_upload_ingested_twice_gives_identical_bytes(tmp_path):
    body = bench_csv(5000, seed=11)
    at = time.time_ns() - 3_600 * 10**9
    a = _ingest(tmp_path, "a", body, at)
    time.sleep(1.1)  # a later wall clock must not matter
    b = _ingest(tmp_path, "b", body, at)
    assert a == b
    assert a[2] == at // 10**9 * 10**9  # t = 0 is the accept second


def test_resumed_ingest_job_writes_the_same_file(tmp_path):
    """An ingest job re-run from its catalog row (as after a kill -9) gives the same run file."""
    from sqlalchemy import delete

    from mrlab.store.catalog.tables import Channel, Job, Run

    svc = Services(Settings(data_dir=tmp_path / "j", auto_validate=False))
    src = tmp_path / "j.csv"
    src.write_bytes(bench_csv(4000, seed=12))
    job_id = svc.ingest_later(svc.ingestor.accept_path(src), RunMeta(rig="rig-a"))
    deadline = time.monotonic() + 60
    while svc.job(job_id).status in ("queued", "running") and time.monotonic() < deadline:
        time.sleep(0.1)
    run_id = svc.job(job_id).run_id
    first = sha256_file(svc.store.run_path(run_id))
    with svc.catalog.session() as s:  # forget the run, keep the upload; queue the job again
        s.execute(delete(Channel).where(Channel.run_id == run_id))
        s.execute(delete(Run).where(Run.id == run_id))
        job = s.get(Job, job_id)
        job.status, job.run_id = "queued", None
    svc.store.run_path(run_id).unlink()
    time.sleep(1.1)
    svc.run_job(job_id)
    assert svc.job(job_id).status == "done", svc.job(job_id).problem_json
    assert sha256_file(svc.store.run_path(run_id)) == first
    svc.shutdown()
