"""A scan run is validated from the evidence its MCAP keeps (`scan.evidence`, inside
/scanner/summary), not from its DICOM upload: after a process-like fresh start (the
in-memory analyses cleared, a new `Services`), re-validating a baseline and a robot scan
parses no DICOM and gives the verdicts the parse path gives; the evidence round-trips
through the file exactly; a file written before the evidence was kept falls back to
parsing the upload, and says why."""

from __future__ import annotations

import json

import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.runs import get_run
from tests.api.test_scan_upload import SHARED, ge_pair, zip_of

pytestmark = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data/mr_snr is not present")


def _verdicts(validation) -> list[str]:
    """What a validation judged, verdict by verdict, every field (JSON, NaN as NaN)."""
    return [json.dumps(v, sort_keys=True) for v in validation.verdicts]


@pytest.fixture
def parses(monkeypatch):
    """Names of the DICOM uploads parsed from now on (the in-memory analyses cleared)."""
    import mrlab.ingest.scan as ingest_scan

    parsed: list[str] = []
    real = ingest_scan.load_dicom
    monkeypatch.setattr(ingest_scan, "load_dicom", lambda path, name: parsed.append(name) or real(path, name=name))
    monkeypatch.setattr(ingest_scan, "_ANALYSES", type(ingest_scan._ANALYSES)())

    def fresh_start() -> None:  # what a new process has: no analysis in memory
        ingest_scan._ANALYSES.clear()

    return parsed, fresh_start


def _ingest_pair(svc: Services, tmp_path) -> tuple[str, str]:
    base_zip, robot_zip = tmp_path / "baseline.zip", tmp_path / "in_bore.zip"
    base_zip.write_bytes(zip_of(ge_pair()))
    robot_zip.write_bytes(zip_of(ge_pair(snr_factor=0.9)))
    base = svc.ingest_now(svc.ingestor.accept_path(base_zip), RunMeta(rig="scanner-1", configuration="baseline"))
    robot = svc.ingest_now(svc.ingestor.accept_path(robot_zip),
                           RunMeta(rig="scanner-1", configuration="in_bore", baseline_run=base.run_id))
    return base.run_id, robot.run_id


def test_revalidation_after_a_fresh_start_parses_no_dicom(tmp_path, parses):
    parsed, fresh_start = parses
    data = tmp_path / "data"
    svc = Services(Settings(data_dir=data, auto_validate=False))
    try:
        base, robot = _ingest_pair(svc, tmp_path)
        assert parsed == ["baseline.zip", "in_bore.zip"]  # each upload parsed once, at its ingest (robot: baseline from its file)
    finally:
        svc.shutdown()
    # the parse path: the analysis of each upload, as validation took it before the evidence was kept
    fresh_start()
    parsed.clear()
    svc = Services(Settings(data_dir=data, auto_validate=False))
    try:
        with svc.catalog.session() as s:
            sources = {rid: svc.validator._source(s, get_run(s, rid)) for rid in (base, robot)}
        import mrlab.ingest.scan as ingest_scan

        def parse_upload(path, configuration, upload):  # validation as it was: the analysis from the upload
            up_path, name = upload()
            return ingest_scan.analyse_upload(up_path, name, configuration), ""

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(ingest_scan, "analysis_of_run", parse_upload)
            by_parse = {rid: _verdicts(svc.validator.validate(rid, force=True)) for rid in (base, robot)}
        assert sorted(parsed) == ["baseline.zip", "in_bore.zip"]  # each upload (the baseline's then kept in memory)
        assert sources[base][1] is not None and sources[robot][1] is not None
    finally:
        svc.shutdown()
    # a new process re-validates both from their files: no DICOM parsed, the same verdicts
    fresh_start()
    parsed.clear()
    svc = Services(Settings(data_dir=data, auto_validate=False))
    try:
        by_file = {rid: _verdicts(svc.validator.validate(rid, force=True)) for rid in (base, robot)}
    finally:
        svc.shutdown()
    assert parsed == []
    assert by_file == by_parse
    checks = {json.loads(v)["check_id"]: json.loads(v) for v in by_file[robot]}
    assert {"scan.snr_change.in_bore", "scan.distortion_sagittal.in_bore"} <= set(checks)  # M2, M3 vs the baseline
    assert checks["scan.snr_change.in_bore"]["details"]["snr_baseline"] > 0  # judged on numbers, not missing ones


def test_the_evidence_round_trips_through_the_run_file(tmp_path, parses):
    from mrlab.ingest.scan import analyse_upload, read_scan_evidence
    from mrlab.scan.evidence import evidence_of, same_evidence

    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    try:
        runs = dict(zip(("baseline", "in_bore"), _ingest_pair(svc, tmp_path)))
        for cfg, rid in runs.items():
            with svc.catalog.session() as s:
                ev, why = read_scan_evidence(svc.store.local(get_run(s, rid).mcap_path))
            # exactly the full analysis's, field for field (NaN equal to NaN)
            full = analyse_upload(tmp_path / f"{cfg}.zip", f"{cfg}.zip", cfg)
            assert ev is not None and why == "" and ev.configuration == cfg
            assert same_evidence(ev, evidence_of(full))
            assert ev.snr and ev.geometry is not None and ev.repeat_geometry is not None  # a pair: all measured
    finally:
        svc.shutdown()


def test_a_file_without_the_evidence_parses_its_upload_and_says_why(tmp_path, parses, monkeypatch):
    """A scan run written before the evidence was kept (the summary message without it):
    validation falls back to the upload, with the reason logged; the verdicts are those of
    the evidence path."""
    import mrlab.ingest.scan as ingest_scan
    import mrlab.scan.summary as scan_summary

    parsed, fresh_start = parses
    real = scan_summary.evidence_fields
    monkeypatch.setattr(scan_summary, "evidence_fields", lambda ev: {})  # the summary as older files carry it
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    try:
        base_zip = tmp_path / "baseline.zip"
        base_zip.write_bytes(zip_of(ge_pair()))
        base = svc.ingest_now(svc.ingestor.accept_path(base_zip), RunMeta(rig="scanner-1", configuration="baseline"))
        with svc.catalog.session() as s:
            path = svc.store.local(get_run(s, base.run_id).mcap_path)
        ev, why = ingest_scan.read_scan_evidence(path)
        assert ev is None and "without the scan evidence" in why and "version 0" in why
        fresh_start()
        parsed.clear()
        old = _verdicts(svc.validator.validate(base.run_id, force=True))
        assert parsed == ["baseline.zip"]  # the fallback parsed the upload
        got, reason = ingest_scan.analysis_of_run(path, "baseline", None)
        assert got is None and "no stored DICOM upload" in reason
    finally:
        svc.shutdown()
    monkeypatch.setattr(scan_summary, "evidence_fields", real)
    svc = Services(Settings(data_dir=tmp_path / "data2", auto_validate=False))
    try:
        again = svc.ingest_now(svc.ingestor.accept_path(base_zip), RunMeta(rig="scanner-1", configuration="baseline"))
        fresh_start()
        parsed.clear()
        assert _verdicts(svc.validator.validate(again.run_id, force=True)) == old and parsed == []
    finally:
        svc.shutdown()
