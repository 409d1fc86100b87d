"""Faults around the catalog commit (an OSError where fsync or the commit would fail):
the upload is refused with nothing half-done, no row names a missing file, and the
same upload then succeeds. SQLite runs with synchronous=FULL (a commit is on disk)."""

from __future__ import annotations

import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tables import Job, Run
from tests.helpers import bench_csv
from tests.reliability.durability import catalog_matches_files


def test_sqlite_commits_are_synchronous_full(tmp_path):
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    try:
        with svc.catalog.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
    finally:
        svc.shutdown()


@pytest.mark.parametrize("point", ["ingest.published", "ingest.commit"])
def test_a_failure_around_the_commit_leaves_nothing_half_done(point, tmp_path, monkeypatch):
    data = tmp_path / "data"
    svc = Services(Settings(data_dir=data, auto_validate=True))
    csv = tmp_path / "r.csv"
    csv.write_bytes(bench_csv(800))
    try:
        monkeypatch.setenv("MRLAB_FAULT", f"raise:{point}")
        with pytest.raises(OSError, match=f"injected fault at {point}"):
            svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a"))
        with svc.catalog.session() as s:
            assert s.query(Run).count() == 0 and s.query(Job).count() == 0  # rolled back with the run
        assert list((data / "runs").glob("*.mcap")) == [] and list((data / "tmp").iterdir()) == []
        monkeypatch.delenv("MRLAB_FAULT")
        res = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a"))
        assert res.created
        with svc.catalog.session() as s:
            assert s.get(Run, res.run_id).verdict is not None
            assert [j.status for j in s.query(Job)] == ["done"]
        assert catalog_matches_files(svc) == []
    finally:
        svc.shutdown()


def test_a_validation_error_comes_back_as_a_warning_and_a_failed_job(tmp_path, monkeypatch):
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=True, spec_version="v999"))
    csv = tmp_path / "r.csv"
    csv.write_bytes(bench_csv(800))
    try:
        res = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a"))
        assert res.created and any(w.startswith("automatic validation failed:") and "v999" in w for w in res.warnings)
        with svc.catalog.session() as s:
            [job] = s.query(Job).all()
            assert job.kind == "validate" and job.status == "failed" and "v999" in job.problem_json
    finally:
        svc.shutdown()
