"""One upload's path as docs/architecture.md tells it: an upload to its first verdict in
two catalog reads and two write transactions (the run with its claimed validation job;
the validation with the job's end), the spec loaded and hashed once per file version,
and a validation that fails reported in the reply's warnings."""

from __future__ import annotations

import pytest
from sqlalchemy import event

import mrlab.validate
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services, validator
from mrlab.settings import Settings
from mrlab.store.catalog.tables import Job, Run
from tests.helpers import bench_csv

WRITES = ("INSERT", "UPDATE", "DELETE")


def _count_transactions(engine) -> list[str]:
    """'read' or 'write' per committed transaction on `engine`, in order."""
    seen: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def _stmt(conn, cursor, statement, *a):
        if statement.lstrip().upper().startswith(WRITES):
            conn.info["wrote"] = True

    @event.listens_for(engine, "commit")
    def _commit(conn):
        seen.append("write" if conn.info.pop("wrote", False) else "read")

    return seen


@pytest.fixture
def svc(tmp_path):
    s = Services(Settings(data_dir=tmp_path / "data", auto_validate=True))
    yield s
    s.shutdown()


def test_an_upload_to_its_first_verdict_takes_two_write_transactions(svc, tmp_path):
    csv = tmp_path / "r.csv"
    csv.write_bytes(bench_csv(1500))
    up = svc.ingestor.accept_path(csv)
    seen = _count_transactions(svc.catalog.engine)
    res = svc.ingest_now(up, RunMeta(rig="bench-a"))
    assert res.created and res.warnings == []
    assert seen == ["read", "write", "read", "write"]  # prior; run + job; validation inputs; verdicts + job end
    with svc.catalog.session() as s:
        assert s.get(Run, res.run_id).verdict is not None
        [job] = s.query(Job).all()
        assert (job.kind, job.status, job.attempts, job.owner is not None, job.lease_expires_at) == \
            ("validate", "done", 1, True, None)


def test_the_spec_is_loaded_and_hashed_once_per_version(svc, tmp_path, monkeypatch):
    loads, hashes = [], []
    real_load, real_digest = mrlab.validate.load_spec, validator.spec_digest
    monkeypatch.setattr(mrlab.validate, "load_spec", lambda v=None: loads.append(v) or real_load(v))
    monkeypatch.setattr(validator, "spec_digest", lambda spec: hashes.append(spec.version) or real_digest(spec))
    for i in range(3):
        csv = tmp_path / f"r{i}.csv"
        csv.write_bytes(bench_csv(800, seed=i))
        assert svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a")).created
    assert len(loads) == 1 and len(hashes) == 1


def test_a_failed_validation_is_a_warning_in_the_reply_and_the_run_is_kept(tmp_path):
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=True, spec_version="v999"))
    try:
        csv = tmp_path / "r.csv"
        csv.write_bytes(bench_csv(800))
        res = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a"))
        assert res.created and len(res.warnings) == 1 and "v999" in res.warnings[0]
        with svc.catalog.session() as s:
            assert s.get(Run, res.run_id) is not None
            [job] = s.query(Job).all()
            assert job.status == "failed" and "validation_failed" in job.problem_json
    finally:
        svc.shutdown()


def test_a_scan_upload_is_parsed_once_for_its_ingest_its_validation_and_its_robot_scan(svc, tmp_path, monkeypatch):
    """The DICOM of a baseline scan is analysed at its ingest; its validation and the
    robot scan that names it as baseline reuse that analysis (same file, same bounds)."""
    from tests.api.test_scan_upload import SHARED, ge_pair, zip_of

    if not SHARED.is_dir():
        pytest.skip("../shared/data/mr_snr is not present")
    import mrlab.ingest.scan as ingest_scan

    parsed = []
    real = ingest_scan.load_dicom
    monkeypatch.setattr(ingest_scan, "load_dicom", lambda path, name: parsed.append(name) or real(path, name=name))
    monkeypatch.setattr(ingest_scan, "_ANALYSES", type(ingest_scan._ANALYSES)())
    base_zip, robot_zip = tmp_path / "baseline.zip", tmp_path / "in_bore.zip"
    base_zip.write_bytes(zip_of(ge_pair()))
    robot_zip.write_bytes(zip_of(ge_pair(snr_factor=0.9)))
    base = svc.ingest_now(svc.ingestor.accept_path(base_zip), RunMeta(rig="scanner-1", configuration="baseline"))
    robot = svc.ingest_now(svc.ingestor.accept_path(robot_zip),
                           RunMeta(rig="scanner-1", configuration="in_bore", baseline_run=base.run_id))
    assert base.created and robot.created
    with svc.catalog.session() as s:
        assert s.get(Run, base.run_id).verdict is not None and s.get(Run, robot.run_id).verdict is not None
    assert parsed == ["baseline.zip", "in_bore.zip"]  # each upload parsed once, at its ingest
