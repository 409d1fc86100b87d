"""kill -9 at each fault point of an upload's life (accepted, queued, file published,
inside the catalog commit, committed, mid-validation), then restart: no byte that was in
the data folder is lost (unnamed files are quarantined, not deleted), the catalog agrees
with its files, interrupted jobs resume (in recovery.log), and a retry of the upload ends
with one validated run."""

from __future__ import annotations

import json
import signal

import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tables import Run
from tests.helpers import bench_csv
from tests.reliability.durability import catalog_matches_files, contents, die_at, lost

# point -> (ingest path, run catalogued before the restart, recovery.log events expected)
POINTS = {
    "upload.accepted": ("now", False, {"quarantined_files"}),
    "ingest.queued": ("later", False, {"resumed_jobs"}),
    "ingest.published": ("now", False, {"quarantined_files"}),
    "ingest.commit": ("now", False, {"quarantined_files"}),
    "ingest.committed": ("now", True, {"resumed_jobs"}),
    "validate.running": ("now", True, {"resumed_jobs"}),
}


DEFAULT = ("ingest.published", "ingest.committed", "validate.running")  # one before, at and after the commit


@pytest.mark.parametrize("point", [p if p in DEFAULT else pytest.param(p, marks=pytest.mark.slow) for p in POINTS])
def test_kill_9_at_a_fault_point_then_restart(point, tmp_path):
    how, catalogued, events = POINTS[point]
    data = tmp_path / "data"
    src = tmp_path / "bench.csv"
    src.write_bytes(bench_csv(2000))
    child = die_at(point, data, src, how)
    assert child.returncode == -signal.SIGKILL, child.stdout + child.stderr
    before = contents(data)

    svc = Services(Settings(data_dir=data, auto_validate=True))
    try:
        with svc.catalog.session() as s:
            had_run = s.query(Run).count() == 1
        assert had_run == catalogued
        report = svc.startup()
        svc._jobs.shutdown(wait=True)  # resumed jobs finish
        from concurrent.futures import ThreadPoolExecutor

        svc._jobs = ThreadPoolExecutor(max_workers=1)
        assert lost(before, contents(data)) == 0, report
        assert catalog_matches_files(svc) == []
        log = [json.loads(x) for x in (data / "recovery.log").read_text().splitlines()]
        assert events <= {e["event"] for e in log}, log
        if "resumed_jobs" in events:
            assert report.resumed_jobs
        retry = svc.ingest_now(svc.ingestor.accept_path(src), RunMeta(rig="bench-a"))
        assert retry.created != (catalogued or how == "later")
        with svc.catalog.session() as s:
            runs = s.query(Run).all()
            assert [r.id for r in runs] == [retry.run_id]
            assert runs[0].verdict in ("pass", "fail", "inconclusive"), "the run was left unvalidated"
        assert catalog_matches_files(svc) == []
        assert lost(before, contents(data)) == 0
    finally:
        svc.shutdown()
