"""The nightly run over a seeded catalog: exactly the injected regression is flagged, cached
verdicts are reused, the next report takes only what is new, a spec change re-validates
older runs, runs that cannot be validated are reported, and the files are published."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, select

from mrlab.report import NightlyOptions, run_nightly
from mrlab.report.nightly import get_report, list_reports
from mrlab.store.catalog.tables import Run, Validation
from tests.report.seed import DAY_NS, T0_NS, add_run

DZ = "motion_transmission.dead_zone"


def _validation_ids(services) -> list[int]:
    with services.catalog.session() as s:
        return list(s.scalars(select(Validation.id).order_by(Validation.id)))


def test_report_flags_exactly_the_injected_regression(services, seeded):
    res = run_nightly(services, NightlyOptions(date="2026-12-07", workers=1))
    r = res.report
    assert len(r.runs) == 12 and r.n_validated == 12 and r.previous_date is None and r.since is None
    assert [(g.run_id, g.check_id, g.kind) for g in r.regressions] == [(seeded["bench-a"][5], DZ, "drift")]
    g = r.regressions[0]
    # the backlash model makes A2 measure the dead zone itself; 1 um covers the float steps
    assert g.value == pytest.approx(1.50e-3, abs=1e-6) and g.reference == pytest.approx(0.80e-3, abs=1e-6)
    assert g.new and r.regression and res.exit_code == 1
    assert all(e.cells.get(DZ) == "pass" for e in r.runs)  # a drift inside the spec band, not a fail
    assert r.newly_failing == [] and r.verdict_counts["fail"] == 0
    trends = {(t.rig, t.check_id): t for t in r.trends}
    assert set(trends) == {("bench-a", DZ), ("bench-b", DZ)}
    assert [p.flagged for p in trends["bench-a", DZ].points] == [False] * 5 + [True]
    assert not any(p.flagged for p in trends["bench-b", DZ].points)
    band = trends["bench-a", DZ].band
    assert band.accept_hi == pytest.approx(3.0e-3)  # A2: 2.5 mm + 0.5 mm tolerance, from specs/v1.toml

    assert set(res.paths) == {"html", "json", "junit"}
    for p in res.paths.values():
        assert p.parent == services.settings.data_dir / "reports" and p.stem == "2026-12-07"
    body = json.loads(res.paths["json"].read_text())
    assert body["regression"] is True and body["summary"]["n_regressions"] == 1
    assert body["regressions"][0]["viewer"] == f"/api/v1/runs/{seeded['bench-a'][5]}/viewer"
    suites = {s.get("name"): s for s in ET.parse(res.paths["junit"]).getroot()}
    assert suites["regressions"].get("failures") == "1"
    assert set(suites) == {"regressions", "bench-a", "bench-b"}
    html = res.paths["html"].read_text()
    assert "REGRESSION" in html and f"/api/v1/runs/{seeded['bench-a'][5]}/viewer" in html
    assert html.count("<svg") == 2 and "<script" not in html and "<link" not in html
    assert "https://" not in html and "http://" not in html.replace('xmlns="http://www.w3.org/2000/svg"', "")
    row = get_report(services.catalog, "2026-12-07")
    assert row.regression and row.n_regressions == 1 and row.n_runs == 12 and row.formats == "html,json,junit"


def test_cached_verdicts_are_reused_and_the_next_report_takes_only_new_runs(services, seeded, tmp_path):
    first = run_nightly(services, NightlyOptions(date="2026-12-07", workers=1))
    before = _validation_ids(services)
    again = run_nightly(services, NightlyOptions(date="2026-12-08", workers=1))
    assert _validation_ids(services) == before  # nothing recomputed
    assert again.report.n_validated == 0 and again.report.runs == [] and not again.regression
    assert again.report.previous_date == "2026-12-07" and again.exit_code == 0
    new = add_run(services, tmp_path, "bench-a", 0.81e-3, T0_NS + 6 * DAY_NS)
    third = run_nightly(services, NightlyOptions(date="2026-12-09", workers=1))
    assert [e.run_id for e in third.report.runs] == [new] and third.report.n_validated == 1
    assert not third.regression  # 0.81 mm against a median of 0.82 mm (the 1.5 mm is one of five)
    assert len(_validation_ids(services)) == len(before) + 1
    # re-running a date replaces its row and files
    rerun = run_nightly(services, NightlyOptions(date="2026-12-09", workers=1, formats=("json",)))
    assert set(rerun.paths) == {"json"} and not (services.settings.data_dir / "reports" / "2026-12-09.html").exists()
    assert [r.date for r in list_reports(services.catalog)] == ["2026-12-09", "2026-12-08", "2026-12-07"]
    assert first.report.regressions and get_report(services.catalog, "2026-12-09").formats == "json"


def test_out_of_spec_is_new_once_then_known(services, tmp_path):
    for day in range(3):
        add_run(services, tmp_path, "bench-b", 1.0e-3, T0_NS + day * DAY_NS)
    bad = add_run(services, tmp_path, "bench-b", 3.5e-3, T0_NS + 3 * DAY_NS)  # A2 limit 3 mm with tolerance
    r = run_nightly(services, NightlyOptions(date="2026-12-05", workers=1)).report
    assert {g.run_id for g in r.regressions} == {bad}
    dz = [g for g in r.regressions if g.check_id == DZ]
    assert len(dz) == 1 and dz[0].kind == "out_of_spec" and dz[0].new and dz[0].value == pytest.approx(3.5e-3, abs=1e-6)
    assert ("bench-b", DZ) in r.newly_failing
    bad2 = add_run(services, tmp_path, "bench-b", 3.6e-3, T0_NS + 4 * DAY_NS)
    r2 = run_nightly(services, NightlyOptions(date="2026-12-06", workers=1)).report
    dz2 = [g for g in r2.regressions if g.check_id == DZ]
    assert [g.run_id for g in dz2] == [bad2] and not dz2[0].new  # already failing in the previous report
    assert ("bench-b", DZ) in r2.still_failing and ("bench-b", DZ) not in r2.newly_failing
    good = add_run(services, tmp_path, "bench-b", 1.0e-3, T0_NS + 5 * DAY_NS)
    r3 = run_nightly(services, NightlyOptions(date="2026-12-07", workers=1)).report
    assert [e.run_id for e in r3.runs] == [good]
    assert ("bench-b", DZ) in r3.no_longer_failing and not [g for g in r3.regressions if g.check_id == DZ]


def test_spec_change_revalidates_older_runs(services, tmp_path, monkeypatch):
    from mrlab.validate import spec_versions, specs_dir

    specs = tmp_path / "specs"
    shutil.copytree(specs_dir(), specs)
    monkeypatch.setenv("MRLAB_SPECS_DIR", str(specs))
    old = spec_versions(specs)[-1]
    new = f"v{int(old[1:]) + 1}"
    ids = [add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS + d * DAY_NS) for d in range(3)]
    r1 = run_nightly(services, NightlyOptions(date="2026-12-04", workers=1)).report
    assert r1.spec_version == old and not r1.regressions
    text = (specs / f"{old}.toml").read_text().replace(f'version = "{old}"', f'version = "{new}"')
    marker = "[groups.motion_transmission.verdicts.dead_zone]"
    head, tail = text.split(marker)
    tail = tail.replace("threshold = 2.5e-3\ntolerance = 0.5e-3", "threshold = 0.5e-3\ntolerance = 0.0", 1)
    (specs / f"{new}.toml").write_text(head + marker + tail)  # a stricter A2: the 0.8 mm runs now fail
    r2 = run_nightly(services, NightlyOptions(date="2026-12-05", workers=1)).report
    assert r2.spec_version == new and r2.n_validated == 3 and sorted(e.run_id for e in r2.runs) == sorted(ids)
    # they never passed under the new spec: out of spec, listed apart, not regressions (nothing regressed)
    assert not [g for g in r2.regressions if g.check_id == DZ]
    assert sorted(g.run_id for g in r2.failing_without_history if g.check_id == DZ) == sorted(ids)
    assert all(g.kind == "no_history" for g in r2.failing_without_history)
    with services.catalog.session() as s:  # the older version's history kept beside the new one
        per_spec = dict(s.execute(select(Validation.spec_version, func.count()).group_by(Validation.spec_version)).all())
    assert per_spec == {old: 3, new: 3}
    (specs / f"{new}.toml").write_text(head + marker + tail + "\n# an edit: new digest\n")
    r3 = run_nightly(services, NightlyOptions(date="2026-12-06", workers=1)).report
    assert r3.n_validated == 3  # same version, different text: re-validated as well


def test_since_takes_runs_started_after_it(services, seeded, tmp_path):
    run_nightly(services, NightlyOptions(date="2026-12-07", workers=1))
    cut = datetime.now(UTC) + timedelta(seconds=1)
    empty = run_nightly(services, NightlyOptions(date="2026-12-08", since=cut, workers=1)).report
    assert empty.runs == []
    future = int((cut + timedelta(days=2)).timestamp() * 1e9)
    late = add_run(services, tmp_path, "bench-b", 1.0e-3, future)
    later = run_nightly(services, NightlyOptions(date="2026-12-09", since=cut, workers=1)).report
    assert [e.run_id for e in later.runs] == [late]


def test_a_run_that_cannot_be_validated_is_reported_not_skipped(services, tmp_path):
    ok = add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    broken = add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS + DAY_NS)
    with services.catalog.session() as s:
        (services.settings.data_dir / s.get(Run, broken).mcap_path).unlink()
    res = run_nightly(services, NightlyOptions(date="2026-12-03", workers=1))
    status = {e.run_id: e for e in res.report.runs}
    assert status[ok].status == "pass" and status[broken].status == "error"
    assert "FileNotFoundError" in status[broken].error or "No such file" in status[broken].error
    assert res.exit_code == 1 and get_report(services.catalog, "2026-12-03").n_errors == 1
    junit = ET.fromstring(res.paths["junit"].read_text())
    assert [e.get("message") for e in junit.iter("error")] == [status[broken].error]


def test_bad_options_name_the_parameter():
    with pytest.raises(ValueError, match="format"):
        NightlyOptions(formats=("html", "pdf"))
    with pytest.raises(Exception, match="date"):
        NightlyOptions(date="2026-13-01")
    with pytest.raises(ValueError, match="lookback_days"):
        NightlyOptions(lookback_days=0)


def test_report_on_each_catalog_backend(catalog_url, tmp_path):
    """The same queries on SQLite and PostgreSQL: the drift found, the next night cached."""
    from mrlab.services import Services
    from mrlab.settings import Settings

    svc = Services(Settings(data_dir=tmp_path / "data", database_url=catalog_url, auto_validate=False))
    try:
        ids = [add_run(svc, tmp_path, "bench-a", dz, T0_NS + d * DAY_NS)
               for d, dz in enumerate([0.80e-3, 0.84e-3, 0.78e-3, 0.82e-3, 1.50e-3])]
        first = run_nightly(svc, NightlyOptions(date="2026-12-06", workers=1)).report
        assert [(g.run_id, g.kind) for g in first.regressions] == [(ids[4], "drift")]
        second = run_nightly(svc, NightlyOptions(date="2026-12-07", workers=1)).report
        assert second.runs == [] and second.n_validated == 0 and second.previous_date == "2026-12-06"
        assert [r.date for r in list_reports(svc.catalog)] == ["2026-12-07", "2026-12-06"]
    finally:
        svc.shutdown()


def test_paging_does_not_change_the_report(services, seeded):
    """Keyset pages of one run (validation ids and report rows) give the same report as one page."""
    small = run_nightly(services, NightlyOptions(date="2026-12-07", workers=1, page_size=1)).report
    big = run_nightly(services, NightlyOptions(date="2026-12-07", workers=1, page_size=500)).report
    assert small.n_validated == 12 and big.n_validated == 0
    assert [e.to_dict() | {"validated_now": None} for e in small.runs] == \
        [e.to_dict() | {"validated_now": None} for e in big.runs]
    assert small.regressions == big.regressions and len(small.runs) == 12
