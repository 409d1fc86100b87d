"""An interrupted process leaves partial files and queued jobs: start-up cleans the one
(with a record of why) and finishes the other, so nothing accepted is lost."""

from __future__ import annotations

import json
import time

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tables import Run
from tests.helpers import bench_csv


class _NeverRuns:
    """An executor that accepts work and never runs it: the process 'dies' first."""

    def submit(self, *args, **kwargs) -> None:
        return None

    def shutdown(self, **kwargs) -> None:
        return None


def test_startup_cleans_partials_and_resumes_accepted_jobs(tmp_path):
    settings = Settings(data_dir=tmp_path / "data")
    svc = Services(settings)
    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(800))
    up = svc.ingestor.accept_path(csv)
    # as if the process died after the job was recorded (202 sent), before it ran
    svc._jobs.shutdown(wait=True)
    svc._jobs = _NeverRuns()
    svc.ingest_later(up, RunMeta(rig="r"))
    (settings.data_dir / "tmp" / "deadbeef.mcap.part").write_bytes(b"\x89MCAP0\r\n partial")
    svc.catalog.dispose()

    svc2 = Services(settings)
    report = svc2.startup()
    assert report.cleaned == ["deadbeef.mcap.part"]
    assert len(report.resumed_jobs) == 1
    for _ in range(200):
        job = svc2.job(report.resumed_jobs[0])
        if job.status in ("done", "failed"):
            break
        time.sleep(0.05)
    assert job.status == "done", job.problem_json
    with svc2.catalog.session() as s:
        assert s.get(Run, job.run_id) is not None
    log = [json.loads(line) for line in (settings.data_dir / "recovery.log").read_text().splitlines()]
    assert log[0]["event"] == "cleaned_partial_files" and log[0]["files"] == ["deadbeef.mcap.part"]
    svc2.shutdown()
