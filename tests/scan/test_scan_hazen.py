"""hazen 2.0.0 agreement on the shared GE and Siemens MagNET pairs (../shared/data/mr_snr).

The brief's tolerance is 2 %; the implementation follows hazen's conventions exactly, so
the measured values also agree to hazen's 2-decimal rounding (checked at 0.006).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrlab.scan.dicom import load_dicom
from mrlab.scan.series import analyse_scan, group_series

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mr_snr"
pytestmark = pytest.mark.skipif(not (DATA / "hazen_results.json").is_file(), reason="../shared/data/mr_snr absent")


@pytest.fixture(scope="module")
def hazen() -> dict:
    return json.loads((DATA / "hazen_results.json").read_text())["results"]


@pytest.fixture(scope="module", params=["GE", "Siemens"])
def vendor(request, hazen):
    name = request.param
    series = group_series(load_dicom(DATA / name))
    return name, hazen[name], series, analyse_scan(series, "baseline")


def test_files_are_recognised_by_content(vendor):
    name, ref, series, _ = vendor
    assert len(series) == 2  # each repeat is its own DICOM series
    assert [s.sources[0].split("/", 1)[1] for s in series] == [f.split("/", 1)[1] for f in ref["files"]]


def test_object_centre_matches_hazen(vendor):
    _, ref, _, a = vendor
    row, col = a.phantom.centre_px
    assert [col, row] == ref["object_centre_col_row"]


def test_normalisation_factor_matches_hazen(vendor):
    _, ref, _, a = vendor
    assert a.snr["subtraction"].normalisation_factor == pytest.approx(ref["normalisation_factor"], rel=1e-12)


def test_subtraction_snr_within_2pct_of_hazen(vendor):
    _, ref, _, a = vendor
    s = a.snr["subtraction"]
    for ours, theirs in [(s.snr, ref["summary"]["subtraction_measured"]),
                         (s.snr_normalised, ref["summary"]["subtraction_normalised"])]:
        assert ours == pytest.approx(theirs, rel=0.02)
        assert ours == pytest.approx(theirs, abs=0.006)  # hazen rounds to 2 decimals


def test_smoothed_snr_of_each_image_within_2pct_of_hazen(vendor):
    from mrlab.scan.phantom import shape_for_orientation
    from mrlab.scan.snr import auto_rois, snr_smoothed
    _, ref, series, _ = vendor
    for s, desc in zip(series, ref["image_descriptions"]):
        img = s.images[0].pixels
        _, rois = auto_rois(img, shape_for_orientation(s.acquisition.orientation))
        r = snr_smoothed(img, rois).normalised(ref["normalisation_factor"])
        assert r.snr == pytest.approx(ref["summary"]["smoothing_measured"][desc], rel=0.02, abs=0)
        assert r.snr == pytest.approx(ref["summary"]["smoothing_measured"][desc], abs=0.006)
        assert r.snr_normalised == pytest.approx(ref["summary"]["smoothing_normalised"][desc], rel=0.02)


def test_within_hazen_upstream_windows(vendor):
    """hazen's own test windows (MATLAB reference +-2 % / +-10 %) hold for us too."""
    _, ref, _, a = vendor
    lo, hi = ref["upstream_test_expectation"]["subtraction_window"]
    assert lo <= a.snr["subtraction"].snr_normalised <= hi
    lo, hi = ref["upstream_test_expectation"]["smoothed_window"]
    assert lo <= a.snr["smoothed_subtraction"].snr_normalised <= hi


def test_hazen_data_is_not_the_m1_protocol(vendor):
    """The hazen scans use TR 1000 / TE 30 ms: M1 says so field by field (not applicable), without crashing."""
    import math

    from mrlab.scan.acquisition import AcquisitionSpec
    from mrlab.scan.checks import acquisition_checks
    _, _, _, a = vendor
    spec = AcquisitionSpec("M1", True, 0.5, 0.02, math.pi / 2, (0.25, 0.25), (0.98e-3, 0.98e-3), spec_version="t")
    by = {v["check_id"].split(".")[2]: v for v in acquisition_checks(a, spec)}
    # another protocol than the paper's: not applicable (a choice, not a fault), values named
    assert by["tr_s"]["status"] == "not_applicable" and "1 s" in by["tr_s"]["reason"] and "0.5" in by["tr_s"]["reason"]
    assert "another protocol" in by["tr_s"]["reason"]
    assert by["te_s"]["status"] == "not_applicable"
    assert by["sequence"]["status"] == "pass"
    assert by["flip_rad"]["status"] == "pass"
    assert by["fov_rows_m"]["status"] == "pass"  # 256 x 0.9766 mm = 250 mm
    assert all(v["spec_ids"] == ["M1"] for v in by.values())


def test_ge_baseline_against_siemens_robot_is_refused():
    """Different scanners/protocols cannot be compared: a clear BadUpload, not a verdict."""
    from mrlab.errors import BadUpload
    from mrlab.scan.checks import ImageQualityThresholds, scan_checks
    base = analyse_scan(group_series(load_dicom(DATA / "GE")), "baseline")
    robot = analyse_scan(group_series(load_dicom(DATA / "Siemens")), "in_bore")
    t = ImageQualityThresholds({"in_bore": 0.59}, {"in_bore": {"sagittal": 0.52, "axial": 0.2}})
    with pytest.raises(BadUpload, match="bandwidth_hz_per_px.*orientation") as ei:
        scan_checks(base, robot, t)
    assert "tra_250_2meas_1.IMA" in ei.value.context["file"]


def test_ge_repeat_as_robot_configuration():
    """The GE repeat pair taken as its own 'bedside' scan: geometry agrees to < 0.01 %,
    and the SNR change (~0.6 % from swapping which image carries the signal) is reported
    with its uncertainty; at M2's 0.11 % it cannot be decided."""
    from mrlab.scan.checks import ImageQualityThresholds, scan_checks
    series = group_series(load_dicom(DATA / "GE"))
    base = analyse_scan(series, "baseline")
    robot = analyse_scan(series[::-1], "bedside")
    t = ImageQualityThresholds({"bedside": 0.11}, {"bedside": {"sagittal": 0.2, "axial": 0.2}})
    by = {v["check_id"]: v for v in scan_checks(base, robot, t)}
    assert by["scan.distortion_sagittal.bedside"]["status"] == "pass"
    assert abs(by["scan.distortion_sagittal.bedside"]["value"]) < 0.01
    assert by["scan.distortion_axial.bedside"]["status"] == "pass"
    snr = by["scan.snr_change.bedside"]
    assert snr["value"] == pytest.approx(100 * (robot.snr["subtraction"].snr / base.snr["subtraction"].snr - 1))
    assert snr["status"] == "inconclusive"
