"""hazen 2.0.0 agreement on the six Enhanced MR pairs of ../shared/data/mr_snr/batch_guess
and on vendor rescale tags: stored pixel values, per image and per pair, both methods.

The brief's tolerance is 1 %; hazen's centre (OpenCV shape detection or its threshold
fallback) is reproduced, so values also agree to hazen's 2-decimal rounding (0.006).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pydicom
import pytest

from mrlab.scan.dicom import load_dicom
from mrlab.scan.series import analyse_scan, group_series
from mrlab.scan.summary import scan_report

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mr_snr"
REF = DATA / "hazen_batch_guess_results.json"
pytestmark = pytest.mark.skipif(not REF.is_file(), reason="../shared/data/mr_snr absent")
PAIRS = ["SNR_BODY_AX", "SNR_BODY_COR", "SNR_BODY_SAG", "SNR_BREAST", "SNR_HEADNECK", "SNR_KNEE"]


@pytest.fixture(scope="module")
def ref() -> dict:
    return json.loads(REF.read_text())["pairs"]


@pytest.fixture(scope="module", params=PAIRS)
def pair(request, ref):
    r = ref[request.param]
    images = [im for f in r["files"] for im in load_dicom(DATA / f)]
    return r, analyse_scan(group_series(images), "baseline")


def test_enhanced_mr_protocol_read_from_the_functional_groups(pair):
    r, a = pair
    d = r["dicom"]["ACQ1"]
    p = a.acquisition
    assert p.pixel_spacing_m == pytest.approx(tuple(v * 1e-3 for v in d["pixel_spacing_mm"]))
    assert p.slice_thickness_m == pytest.approx(d["slice_thickness_mm"] * 1e-3)
    assert p.tr_s == pytest.approx(d["TR_ms"] * 1e-3) and p.bandwidth_hz_per_px == d["pixel_bandwidth_Hz_per_px"]
    assert p.orientation == d["hazen_orientation"].lower()
    assert a.pairs[0].normalisation_factor == pytest.approx(d["hazen_normalisation_factor"], rel=1e-12)


def test_centre_of_each_image_is_hazens(pair):
    r, a = pair
    for q, acq in zip(a.images, ("ACQ1", "ACQ2")):
        row, col = q.centre_px
        assert [col, row] == r["dicom"][acq]["hazen_object_centre_col_row"]


def test_subtraction_snr_of_the_pair_within_1pct(pair):
    r, a = pair
    h = r["hazen_2_0_0"]
    sub = a.pairs[0].subtraction
    assert sub.snr == pytest.approx(h["snr_subtraction_measured"], rel=0.01, abs=0.006)
    assert sub.snr == pytest.approx(h["snr_subtraction_measured"], abs=0.006)
    assert sub.snr_normalised == pytest.approx(h["snr_subtraction_normalised"], abs=0.006)
    assert a.snr["subtraction"] is sub


def test_smoothed_snr_of_each_image_within_1pct(pair):
    r, a = pair
    h = r["hazen_2_0_0"]
    for q, acq in zip(a.images, ("ACQ1", "ACQ2")):
        assert q.smoothed.snr == pytest.approx(h["snr_smoothing_measured"][acq], rel=0.01)
        assert q.smoothed.snr == pytest.approx(h["snr_smoothing_measured"][acq], abs=0.006)
        assert q.smoothed.snr_normalised == pytest.approx(h["snr_smoothing_normalised"][acq], abs=0.006)


def test_body_coil_kernel_matches_hazen(ref):
    r = ref["SNR_BODY_AX"]
    images = [im for f in r["files"] for im in load_dicom(DATA / f)]
    a = analyse_scan(group_series(images), "baseline", kernel_px=25)
    h = r["hazen_2_0_0_body_coil"]
    assert [q.smoothed.snr for q in a.images] == pytest.approx([h["snr_smoothing_measured"][k] for k in ("ACQ1", "ACQ2")],
                                                               abs=0.006)


def _rescaled_copy(src: Path, dst: Path, slope: float, intercept: float) -> None:
    ds = pydicom.dcmread(src)
    ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
    ds.save_as(dst)


def test_philips_rescale_tags_do_not_move_the_snr(tmp_path):
    """The issue's Philips case: slope 2.4679, intercept -5053 on the Siemens pair. hazen
    reads stored values, so SNR must not change; the rescaled SNR is reported beside it."""
    ref = json.loads((DATA / "hazen_results.json").read_text())["results"]["Siemens"]["summary"]
    folder = tmp_path / "philips"
    folder.mkdir()
    for f in sorted((DATA / "Siemens").iterdir()):
        _rescaled_copy(f, folder / f.name, 2.4679, -5053.0)
    a = analyse_scan(group_series(load_dicom(folder)), "baseline")
    assert a.pairs[0].subtraction.snr == pytest.approx(ref["subtraction_measured"], abs=0.006)
    assert [q.smoothed.snr for q in a.images] == pytest.approx(list(ref["smoothing_measured"].values()), abs=0.006)
    resc = a.pairs[0].subtraction_rescaled
    # rescaled signal = 2.4679 x stored - 5053, noise x 2.4679: SNR per ROI = (S - 5053/2.4679) / N
    sig, noise = np.array(a.pairs[0].subtraction.signal_per_roi), np.array(a.pairs[0].subtraction.noise_per_roi)
    assert resc.snr == pytest.approx(float(np.mean((sig - 5053.0 / 2.4679) / noise)), rel=1e-9)
    assert resc.snr < 0.5 * a.pairs[0].subtraction.snr  # the drop the issue saw
    j = scan_report(a).as_json()
    assert j["pixel_values"] == "stored" and "hazen" in j["pixel_values_reason"]
    assert j["pairs"][0]["subtraction"]["pixel_values"] == "stored"
    assert j["pairs"][0]["subtraction_rescaled"]["pixel_values"] == "rescaled"
    assert j["images"][0]["rescale_slope"] == 2.4679 and j["images"][0]["rescale_intercept"] == -5053.0
    assert j["images"][0]["smoothed_rescaled"]["snr"] == pytest.approx(a.images[0].smoothed_rescaled.snr)


def test_report_is_plain_json_with_every_figure(pair):
    r, a = pair
    j = scan_report(a).as_json()
    text = json.dumps(j, allow_nan=False)  # no NaN: JSON-able as is
    assert json.loads(text) == j
    assert j["summary_version"] == 2 and j["checks_snr_method"] == "subtraction"
    img = j["images"][0]
    assert img["centre_col_px"] == r["dicom"]["ACQ1"]["hazen_object_centre_col_row"][0]
    assert img["smoothed"]["kernel_px"] == 9 and len(img["smoothed"]["rois"]) == 5
    roi = img["smoothed"]["rois"][0]
    assert set(roi) == {"row0_px", "col0_px", "height_px", "width_px", "signal_mean", "noise_sd", "snr"}
    assert roi["snr"] == pytest.approx(roi["signal_mean"] / roi["noise_sd"])
    p = j["pairs"][0]
    assert p["subtraction"]["snr"] == pytest.approx(r["hazen_2_0_0"]["snr_subtraction_measured"], abs=0.006)
    assert p["subtraction_rescaled"] is None  # no rescale tags: identity
    assert math.isfinite(p["normalisation_factor"]) and j["acr"] is None
