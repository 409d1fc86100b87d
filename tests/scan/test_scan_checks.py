"""M2/M3 robot-effect checks and M1 protocol checks on synthetic scans with known answers."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mrlab.errors import BadUpload
from mrlab.scan.acquisition import AcquisitionSpec, acquisition_conformance
from mrlab.scan.checks import ImageQualityThresholds, acquisition_checks, scan_checks, snr_change_pct
from mrlab.scan.series import analyse_scan
from tests.scan.scan_synth import TRANSVERSE_IOP, ellipse_coverage, magnitude_image, series, synth_acquisition

VERDICT_FIELDS = {"check_id", "spec_ids", "status", "value", "threshold", "unit", "margin", "window_start_s",
                  "window_end_s", "reason", "spec_version", "details"}
# SPECS.md M2/M3 figures used as limits
THRESHOLDS = ImageQualityThresholds(
    snr_change_pct_max={"bedside": 0.11, "in_bore": 0.59},
    distortion_pct_max={"bedside": {"sagittal": 0.2, "axial": 0.2}, "in_bore": {"sagittal": 0.52, "axial": 0.2}},
    spec_version="test-1",
)
M1 = AcquisitionSpec("M1", True, 0.5, 0.02, math.pi / 2, (0.25, 0.25), (0.98e-3, 0.98e-3), spec_version="test-1")
R = 95.0


def pair(rng, radii=(R, R), signal=1000.0, sigma=10.0, iop=None, acquisition=None, tag="x"):
    cov = ellipse_coverage(256, (128.4, 127.6), radii)
    a, b = magnitude_image(cov, signal, sigma, rng), magnitude_image(cov, signal, sigma, rng)
    kw = {} if iop is None else {"iop": iop}
    return [series(a, f"{tag}1", acquisition, number=1, **kw), series(b, f"{tag}2", acquisition, number=2, **kw)]


@pytest.fixture(scope="module")
def baseline():
    return analyse_scan(pair(np.random.default_rng(15), tag="b"), "baseline")  # SNR 100.4 (true 100)


def by_id(verdicts):
    return {v["check_id"]: v for v in verdicts}


def test_verdict_shape(baseline):
    robot = analyse_scan(pair(np.random.default_rng(11), tag="r"), "in_bore")
    vs = scan_checks(baseline, robot, THRESHOLDS)
    assert len(vs) == 3
    for v in vs:
        assert set(v) == VERDICT_FIELDS
        assert v["status"] in ("pass", "fail", "inconclusive") and v["spec_version"] == "test-1"
    ids = by_id(vs)
    assert ids["scan.snr_change.in_bore"]["spec_ids"] == ["M2"]
    assert ids["scan.distortion_sagittal.in_bore"]["spec_ids"] == ["M3"]


def test_identical_robot_scan(baseline):
    """Same images: change 0 exactly, but two scans are independent acquisitions whose SNR
    estimates each carry ~1.5 % sampling error, so a 0.11 % limit cannot be resolved."""
    same = analyse_scan(list(baseline.series), "bedside")
    ids = by_id(scan_checks(baseline, same, THRESHOLDS))
    snr = ids["scan.snr_change.bedside"]
    assert snr["value"] == pytest.approx(0.0, abs=1e-9)
    assert snr["status"] == "inconclusive" and "uncertainty" in snr["reason"]
    assert ids["scan.distortion_sagittal.bedside"]["status"] == "pass"
    assert ids["scan.distortion_axial.bedside"]["margin"] == pytest.approx(0.2)


def test_change_value_is_exact_with_shared_noise():
    """Signal +0.1 % on the same noise realisation: the measured change is 0.1 %."""
    base = analyse_scan(pair(np.random.default_rng(21), tag="b"), "baseline")
    robot = analyse_scan(pair(np.random.default_rng(21), signal=1001.0, tag="r"), "in_bore")
    v = by_id(scan_checks(base, robot, THRESHOLDS))["scan.snr_change.in_bore"]
    assert v["value"] == pytest.approx(0.1, abs=0.01)  # Rician bias at SNR 100 is < 0.01 %


LOOSE = replace(THRESHOLDS, snr_change_pct_max={"bedside": 10.0, "in_bore": 10.0})


def test_resolvable_limit_passes_and_snr_drop_fails(baseline):
    """k=2 x 2.2 % uncertainty: a 10 % limit is decidable; 23 % lower SNR fails it."""
    same_level = analyse_scan(pair(np.random.default_rng(12), tag="r"), "in_bore")
    v = by_id(scan_checks(baseline, same_level, LOOSE))["scan.snr_change.in_bore"]
    assert v["status"] == "pass" and v["margin"] > 0
    noisier = analyse_scan(pair(np.random.default_rng(12), sigma=13.0, tag="r"), "in_bore")
    v = by_id(scan_checks(baseline, noisier, LOOSE))["scan.snr_change.in_bore"]
    assert v["status"] == "fail" and v["margin"] < 0
    assert v["value"] == pytest.approx(100 * (10 / 13 - 1), abs=5)  # 5 %: 2 x the k=1 uncertainty


def test_unresolvable_change_is_inconclusive(baseline):
    """Fresh noise of the same level: SNR estimates scatter by ~2 %, far above 0.11 %."""
    robot = analyse_scan(pair(np.random.default_rng(13), tag="r"), "bedside")
    v = by_id(scan_checks(baseline, robot, THRESHOLDS))["scan.snr_change.bedside"]
    assert v["status"] == "inconclusive"
    assert "uncertainty" in v["reason"] and v["details"]["standard_error_pct"] > 1.0
    strict = replace(THRESHOLDS, require_resolvable=False)
    v2 = by_id(scan_checks(baseline, robot, strict))["scan.snr_change.bedside"]
    assert v2["status"] in ("pass", "fail")


def test_one_percent_stretch_fails_m3(baseline):
    robot = analyse_scan(pair(np.random.default_rng(14), radii=(R, R * 1.01), tag="r"), "in_bore")
    ids = by_id(scan_checks(baseline, robot, THRESHOLDS))
    sag = ids["scan.distortion_sagittal.in_bore"]  # columns of a sagittal image run A-P
    assert sag["status"] == "fail" and sag["value"] == pytest.approx(1.0, abs=0.1)
    assert ids["scan.distortion_axial.in_bore"]["status"] == "pass"


def test_axis_out_of_plane_is_inconclusive():
    base = analyse_scan(pair(np.random.default_rng(1), iop=TRANSVERSE_IOP, acquisition=synth_acquisition("transverse"), tag="b"),
                        "baseline")
    robot = analyse_scan(pair(np.random.default_rng(2), iop=TRANSVERSE_IOP, acquisition=synth_acquisition("transverse"), tag="r"),
                         "bedside")
    ids = by_id(scan_checks(base, robot, THRESHOLDS))
    ax = ids["scan.distortion_axial.bedside"]
    assert ax["status"] == "inconclusive" and "SI" in ax["reason"] and "not in the image plane" in ax["reason"]
    assert ids["scan.distortion_sagittal.bedside"]["status"] in ("pass", "fail")


def test_missing_limit_is_inconclusive(baseline):
    robot = analyse_scan(list(baseline.series), "actuating")
    for v in scan_checks(baseline, robot, THRESHOLDS):
        assert v["status"] == "inconclusive" and "limit" in v["reason"]


def test_protocol_mismatch_between_baseline_and_robot_refused(baseline):
    robot = analyse_scan(pair(np.random.default_rng(3), acquisition=synth_acquisition(tr_s=1.0), tag="r"), "in_bore")
    with pytest.raises(BadUpload, match="tr_s"):
        scan_checks(baseline, robot, THRESHOLDS)


def test_wrong_roles_refused(baseline):
    with pytest.raises(ValueError, match="baseline"):
        scan_checks(baseline, baseline, THRESHOLDS)
    with pytest.raises(ValueError, match="configuration"):
        analyse_scan(list(baseline.series), "in_the_car_park")


def test_threshold_validation():
    with pytest.raises(ValueError, match="snr_change_pct_max"):
        ImageQualityThresholds({"bedside": -1.0}, {})
    with pytest.raises(ValueError, match="m3_axes"):
        ImageQualityThresholds({}, {"bedside": {"coronal": 0.2}})


def test_snr_change_unpaired_rois():
    from mrlab.scan.snr import SnrResult
    b = SnrResult("subtraction", 100.0, (98.0, 102.0), (), (), ())
    r = SnrResult("subtraction", 101.0, (101.0,), (), (), ())
    change, se = snr_change_pct(b, r)
    assert change == pytest.approx(1.0) and math.isnan(se)


def test_m1_conformance_pass_and_fail():
    ok = acquisition_conformance(synth_acquisition(pixel_spacing_m=(0.9766e-3, 0.9766e-3), rows=256, cols=256), M1)
    assert {r["field"]: r["status"] for r in ok} == {
        "sequence": "pass", "tr_s": "pass", "te_s": "pass", "flip_rad": "pass", "fov_rows_m": "pass",
        "fov_cols_m": "pass", "pixel_spacing_rows_m": "pass", "pixel_spacing_cols_m": "pass"}
    bad = {r["field"]: r for r in acquisition_conformance(
        synth_acquisition(scanning_sequence=("GR",), flip_rad=math.radians(30), tr_s=math.nan), M1)}
    assert bad["sequence"]["status"] == "fail" and "spin echo" in bad["sequence"]["reason"]
    assert bad["flip_rad"]["status"] == "fail"
    assert bad["tr_s"]["status"] == "inconclusive" and "missing" in bad["tr_s"]["reason"]


def test_protocol_checks_verdict_shape(baseline):
    vs = acquisition_checks(baseline, M1)
    assert all(set(v) == VERDICT_FIELDS and v["spec_ids"] == ["M1"] for v in vs)
    assert all(v["status"] == "pass" for v in vs)  # the synthetic protocol is M1's


def test_results_construct_the_validation_engines_verdict(baseline):
    """Every dict is accepted by mrlab.validate's Verdict as is (NaN, not None, for unknowns)."""
    verdict = pytest.importorskip("mrlab.validate.verdict")
    robot = analyse_scan(pair(np.random.default_rng(11), tag="r"), "in_bore")
    dicts = scan_checks(baseline, robot, THRESHOLDS) + acquisition_checks(robot, M1)
    missing = analyse_scan(list(baseline.series), "actuating")  # no limits: NaN thresholds
    dicts += scan_checks(baseline, missing, THRESHOLDS)
    for d in dicts:
        v = verdict.Verdict(**d)
        assert v.check_id == d["check_id"] and math.isnan(v.window_start_s)
    seq = by_id(acquisition_checks(robot, M1))["scan.protocol.sequence.in_bore"]
    assert math.isnan(seq["value"]) and seq["details"]["measured"] == "SE"


def test_given_rois_are_validated(baseline):
    from mrlab.scan.phantom import Roi
    a = analyse_scan(list(baseline.series), "bedside", rois=[Roi(118, 118, 20, 20)])
    assert len(a.snr["subtraction"].snr_per_roi) == 1
    with pytest.raises(ValueError, match=r"rois\[0\]"):
        analyse_scan(list(baseline.series), "bedside", rois=[Roi(250, 250, 20, 20)])
    with pytest.raises(ValueError, match="at least one ROI"):
        analyse_scan(list(baseline.series), "bedside", rois=[])


def test_repeatability_is_reported_and_small(baseline):
    """Two repeats of one phantom at SNR 100: extents agree to a few hundredths of a %."""
    rep = baseline.repeatability_pct()
    assert set(rep) == {"AP", "SI"} and all(0 <= v < 0.05 for v in rep.values())
    robot = analyse_scan(pair(np.random.default_rng(11), tag="r"), "in_bore")
    v = by_id(scan_checks(baseline, robot, THRESHOLDS))["scan.distortion_axial.in_bore"]
    assert v["details"]["repeatability_pct"]["baseline"] == pytest.approx(rep["SI"])


def test_another_protocol_than_m1_is_not_applicable_not_a_failure():
    """hazen's phantom protocol (TR 1000 ms, TE 30 ms): the differing M1 fields and the
    M2/M3 comparisons that need the paper's protocol are not_applicable with the reason;
    the values stay, and what they would be against the paper's limits is kept."""
    from mrlab.scan.checks import not_applicable, protocol_mismatch

    hazen = synth_acquisition(tr_s=1.0, te_s=0.03)
    base = analyse_scan(pair(np.random.default_rng(21), acquisition=hazen, tag="b"), "baseline")
    m1 = by_id(acquisition_checks(base, M1))
    assert m1["scan.protocol.tr_s.baseline"]["status"] == "not_applicable"
    assert "another protocol than M1" in m1["scan.protocol.tr_s.baseline"]["reason"]
    assert m1["scan.protocol.tr_s.baseline"]["value"] == pytest.approx(1.0)
    assert m1["scan.protocol.sequence.baseline"]["status"] == "pass"  # what matches still passes
    assert not [v for v in m1.values() if v["status"] == "fail"]
    why = protocol_mismatch(list(m1.values()))
    assert why == "protocol differs from M1 in tr_s, te_s"

    robot = analyse_scan(pair(np.random.default_rng(22), sigma=12.0, acquisition=hazen, tag="r"), "in_bore")
    compared = scan_checks(base, robot, THRESHOLDS)
    assert by_id(compared)["scan.snr_change.in_bore"]["status"] == "fail"  # -17 % against 0.59 %
    out = by_id(not_applicable(compared, why))
    snr = out["scan.snr_change.in_bore"]
    assert snr["status"] == "not_applicable" and snr["details"]["against_paper_limit"] == "fail"
    assert snr["value"] == pytest.approx(by_id(compared)["scan.snr_change.in_bore"]["value"])
    assert snr["reason"].startswith("protocol differs from M1 in tr_s, te_s: the paper's limit does not apply")
    # a scan taken with M1's protocol is judged as before
    assert protocol_mismatch(acquisition_checks(robot, AcquisitionSpec("M1", True, 1.0, 0.03, math.pi / 2,
                                                                  (0.25, 0.25), (0.98e-3, 0.98e-3)))) == ""
