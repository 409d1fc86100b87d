"""The nightly report's MR section: trends per scanner and coil of the scan results (SNR,
lengths, ACR geometric accuracy, uniformity, ghosting) against the ACR acceptance bands;
and a first baseline scan, taken with another protocol than the paper's, is no regression."""

from __future__ import annotations

import json
import shutil
from datetime import UTC, datetime
from pathlib import Path

import pytest

from mrlab.report.scan_section import ACR_PSG_MAX_PCT, piu_band, scan_trends, scan_values

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mr_snr"


def record(scanner="SIEMENS Aera 1.5 T", coil="HeadNeck_20", snr=200.0, s1=(190.5, 189.0), piu=91.0, psg=0.4):
    return {"scanner": scanner, "coil": coil, "configuration": "baseline", "checks_snr_method": "subtraction",
            "summary": {"snr": snr, "snr_normalised": snr * 9.8, "method": "subtraction"},
            "geometry": {"lengths_mm": {"LR": 190.2, "AP": 185.4}},
            "acr": {"geometric_accuracy": {"slice1": {"horizontal_mm": s1[0], "vertical_mm": s1[1]},
                                           "slice5": {"horizontal_mm": 190.0, "vertical_mm": 190.1,
                                                      "diagonal_sw_mm": 189.8, "diagonal_se_mm": None}},
                    "uniformity": {"piu_pct": piu}, "ghosting": {"psg_pct": psg}, "snr": {"smoothed": {"snr": 150.0}}}}


def row(run_id, day, rec, field_t=1.5):
    t = int(datetime(2026, 12, day, 9, tzinfo=UTC).timestamp() * 1e9)
    return run_id, t, json.dumps({"scan_summary": json.dumps(rec), "scan_protocol": json.dumps({"field_strength_t": field_t})})


def test_values_and_bands_of_one_record():
    vals = {v.key: v for v in scan_values(record(), 1.5)}
    assert vals["snr.subtraction.baseline"].value == 200.0 and vals["snr.subtraction.baseline"].band is None
    assert vals["length.AP.baseline"].value == pytest.approx(185.4) and vals["length.AP.baseline"].band is None
    length = vals["acr.slice1.horizontal"].band
    assert (length.accept_lo, length.accept_hi) == (188.0, 192.0)
    assert "acr.slice5.diagonal_se" not in vals  # not measured: left out, not zero
    assert vals["acr.uniformity"].band.accept_lo == 87.5 and piu_band(3.0).accept_lo == 82.0
    assert vals["acr.ghosting"].band.accept_hi == ACR_PSG_MAX_PCT


def test_trends_per_scanner_and_coil_flag_what_leaves_the_band():
    rows = [row("run_1", 1, record()), row("run_2", 2, record(s1=(192.6, 189.0), piu=86.0, psg=3.1)),
            row("run_3", 3, record(scanner="GE SIGNA 3 T", coil="HEAD", piu=84.0), field_t=3.0),
            ("run_x", None, "{}"), ("run_y", 10, json.dumps({"kind": "mr_scan"}))]  # no start, no record: skipped
    trends = {(t.rig, t.check_id): t for t in scan_trends(rows)}
    siemens = "SIEMENS Aera 1.5 T / coil HeadNeck_20"
    h = trends[(siemens, "acr.slice1.horizontal")]
    assert [(p.run_id, p.status, p.flagged) for p in h.points] == [("run_1", "pass", False), ("run_2", "fail", True)]
    assert [p.status for p in trends[(siemens, "acr.uniformity")].points] == ["pass", "fail"]  # 86 < 87.5
    assert [p.status for p in trends[(siemens, "acr.ghosting")].points] == ["pass", "fail"]  # 3.1 > 2.5
    assert [p.status for p in trends[(siemens, "snr.subtraction.baseline")].points] == ["measured", "measured"]
    ge = trends[("GE SIGNA 3 T / coil HEAD", "acr.uniformity")]
    assert [p.status for p in ge.points] == ["pass"]  # 84 % passes at 3 T (>= 82 %)
    assert {r for r, _ in trends} == {siemens, "GE SIGNA 3 T / coil HEAD"}


def test_section_renders_with_bands_and_links():
    from mrlab.report.render import to_html, to_json
    from tests.report.test_render import _report

    r = _report()
    r.scan_trends = scan_trends([row("run_1", 1, record()), row("run_2", 2, record(psg=3.1))])
    html = to_html(r)
    section = html.split("<h2 id='scans'>", 1)[1].split("<h2>", 1)[0]
    assert "SIEMENS Aera 1.5 T / coil HeadNeck_20" in section and "ACR ghosting (PSG)" in section
    assert section.count("<svg") == len(r.scan_trends) and "/api/v1/runs/run_2/viewer" in section
    body = json.loads(to_json(r))
    assert {t["check_id"] for t in body["scan_trends"]} >= {"acr.uniformity", "snr.subtraction.baseline"}
    ghost = next(t for t in body["scan_trends"] if t["check_id"] == "acr.ghosting")
    assert ghost["band"] == {"lo": None, "hi": 2.5, "tolerance": 0.0}  # infinite edge as null: valid JSON


@pytest.fixture
def ge_scan(services, tmp_path):
    if not (SHARED / "GE").is_dir():
        pytest.skip("../shared/data/mr_snr/GE is not present (hazen's phantom pair)")
    from mrlab.ingest.bundle import bundle_folder
    from mrlab.ingest.meta import RunMeta

    shutil.copytree(SHARED / "GE", tmp_path / "GE")
    b = bundle_folder(tmp_path / "GE", services.store.temp_path(".zip.part"))
    up = services.ingestor.accept(b.path, filename=b.filename, content_type="application/zip", sha256=b.sha256)
    return services.ingest_now(up, RunMeta(rig="scanner-1", configuration="baseline")).run_id


def test_nightly_has_the_scan_section_and_no_regression_for_a_first_baseline(services, ge_scan):
    from mrlab.report import NightlyOptions, run_nightly
    from mrlab.store.catalog.runs import get_run

    with services.catalog.session() as s:
        start_ns = get_run(s, ge_scan).start_ns
    day = datetime.fromtimestamp(start_ns / 1e9, tz=UTC).date().isoformat()
    r = run_nightly(services, NightlyOptions(date=day, workers=1, formats=("html",))).report
    assert [e.run_id for e in r.runs] == [ge_scan]
    assert r.regressions == [] and r.failing_without_history == []  # TR/TE not the paper's: not applicable
    assert r.runs[0].status != "fail" and r.verdict_counts["not_applicable"] >= 2
    trends = {t.check_id: t for t in r.scan_trends}
    assert {t.rig for t in r.scan_trends} == {"GE MEDICAL SYSTEMS SIGNA Explorer 1.5 T / coil HEAD"}
    snr = trends["snr.subtraction.baseline"]
    assert [p.run_id for p in snr.points] == [ge_scan] and snr.points[0].value > 0
    assert "length.AP.baseline" in trends
