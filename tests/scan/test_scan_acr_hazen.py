"""hazen 2.0.0 agreement on every shared ACR series (../shared/data/mr_acr): lengths within
0.5 mm, SNR, uniformity and ghosting within 2 %; the localisers are refused with a reason.

hazen's centres (OpenCV Hough circle) and masks are reproduced, so the lengths are the same
whole pixels and the rest agree to hazen's printed digits on these series.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrlab.errors import BadUpload
from mrlab.scan.acr.analysis import acr_refusal, analyse_acr
from mrlab.scan.dicom import load_dicom
from mrlab.scan.series import analyse_scan, group_series
from mrlab.scan.summary import scan_report

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mr_acr"
REF = DATA / "hazen_acr_results.json"
pytestmark = pytest.mark.skipif(not REF.is_file(), reason="../shared/data/mr_acr absent")
AXIAL = ["Siemens", "Siemens2", "GE", "PhilipsAchieva", "Siemens_Aera_1.5T_T1", "GE_Signa_3T_T1", "SiemensSolaFit",
         "Siemens_Sola_1.5T_T2"]
LOCALISERS = ["SiemensSolaFitLocalizer", "GE_Signa_1.5T_Sagittal_Localizer"]


@pytest.fixture(scope="module")
def ref() -> dict:
    return json.loads(REF.read_text())["folders"]


def hazen_values(r: dict) -> dict:
    out = dict(r.get("hazen_2_0_0_cli") or r["hazen_2_0_0_outputs"])
    # the multi-frame folder's record names two keys differently
    out.setdefault("uniformity_piu_percent", out.get("acr_uniformity_percent"))
    out.setdefault("ghosting_psg_percent", out.get("acr_ghosting_percent"))
    return out


@pytest.fixture(scope="module")
def siemens2_images():
    return group_series(load_dicom(DATA / "Siemens2"))[0].images


@pytest.fixture(scope="module", params=AXIAL)
def folder(request, ref, siemens2_images):
    name = request.param
    [s] = group_series(load_dicom(DATA / name))
    return name, ref[name], s, analyse_acr(s.images, siemens2_images if name == "Siemens" else None)


def test_slices_in_hazens_order(folder):
    name, r, s, a = folder
    used = r.get("hazen_images_used", {}).get("acr_geometric_accuracy")
    if used:  # <description>_<series>_<instance>: slices 1 and 5
        by_source = {im.source: im for im in s.images}
        assert [by_source[a.sources[k]].instance_number for k in (0, 4)] == [int(u.rsplit("_", 1)[1]) for u in used]
    assert len(a.sources) == 11 and not a.reversed_order


def test_lengths_within_half_a_millimetre(folder):
    _, r, _, a = folder
    h = hazen_values(r)
    ours = [v * 1e3 for v in a.geometry.slice1.values_m() + a.geometry.slice5.values_m()]
    theirs = h["geometric_accuracy_slice1_mm"] + h["geometric_accuracy_slice5_mm"]
    assert ours == pytest.approx(theirs, abs=0.5)
    assert ours == pytest.approx(theirs, abs=0.006)  # the same whole pixels (hazen prints 2 dp)


def test_distortion_metrics(folder):
    _, r, _, a = folder
    h = hazen_values(r)
    d = a.geometry.distortion
    assert d.mean_error_m * 1e3 == pytest.approx(h["distortion_mean_error_mm"], abs=0.006)
    assert d.max_abs_error_m * 1e3 == pytest.approx(h["distortion_max_abs_error_mm"], abs=0.006)
    assert d.cov_pct == pytest.approx(h["distortion_cov_percent"], abs=0.006)


def test_acr_snr_within_2pct(folder):
    name, r, _, a = folder
    h = hazen_values(r)
    assert a.snr.smoothed.snr == pytest.approx(h["acr_snr_smoothing_measured"], rel=0.02)
    assert a.snr.smoothed.snr == pytest.approx(h["acr_snr_smoothing_measured"], abs=0.006)
    assert a.snr.smoothed.snr_normalised == pytest.approx(h["acr_snr_smoothing_normalised"], abs=0.006)
    api = r.get("hazen_2_0_0_api", {}).get("acr_snr_normalisation_factor")
    if api is not None:
        assert a.snr.normalisation_factor == pytest.approx(api, rel=1e-12)
    if name == "Siemens":
        sub = a.snr.pair.subtraction
        assert sub.snr == pytest.approx(h["acr_snr_subtraction_measured_vs_Siemens2"], abs=0.006)
        assert sub.snr_normalised == pytest.approx(h["acr_snr_subtraction_normalised_vs_Siemens2"], abs=0.006)


def test_uniformity_and_ghosting_within_2pct(folder):
    name, r, _, a = folder
    h = hazen_values(r)
    assert a.uniformity.piu_pct == pytest.approx(h["uniformity_piu_percent"], rel=0.02)
    assert a.uniformity.piu_pct == pytest.approx(h["uniformity_piu_percent"], abs=0.006)
    if h["ghosting_psg_percent"] is None:  # hazen: NaN, a ghost ROI left the field of view
        assert a.ghosting is None and any("ghosting not measured" in n for n in a.notes)
    else:
        assert a.ghosting.psg_pct == pytest.approx(h["ghosting_psg_percent"], rel=0.02, abs=0.0006)


def test_expected_values_of_hazens_own_tests(folder):
    """The values hazen's test suite asserts (rounded as the tests round)."""
    _, r, _, a = folder
    e = r.get("expected_from_hazen_tests") or {}
    if "uniformity_piu_percent" in e:
        assert round(a.uniformity.piu_pct, 2) == e["uniformity_piu_percent"]
    if "ghosting_psg_percent" in e:
        assert round(a.ghosting.psg_pct, 3) == e["ghosting_psg_percent"]
    if "acr_snr_smoothing_measured" in e:
        assert round(a.snr.smoothed.snr, 2) == e["acr_snr_smoothing_measured"]
    if "geometric_accuracy_slice1_mm" in e:
        assert [round(v * 1e3, 2) for v in a.geometry.slice1.values_m()] == pytest.approx(
            e["geometric_accuracy_slice1_mm"], abs=0.011)  # GE: 190.425 prints as 190.42 or .43


def test_scan_analysis_reports_the_acr_figures(ref):
    """An ACR upload through analyse_scan: M2's SNR is the ACR slice-7 SNR, the report
    carries every ACR figure, plain JSON."""
    images = load_dicom(DATA / "Siemens") + load_dicom(DATA / "Siemens2")
    a = analyse_scan(group_series(images), "baseline")
    h = hazen_values(ref["Siemens"])
    assert a.snr["subtraction"].snr == pytest.approx(h["acr_snr_subtraction_measured_vs_Siemens2"], abs=0.006)
    assert a.snr["smoothed_subtraction"].snr == pytest.approx(h["acr_snr_smoothing_measured"], abs=0.006)
    j = scan_report(a).as_json()
    json.dumps(j, allow_nan=False)
    acr = j["acr"]
    assert acr["geometric_accuracy"]["slice5"]["diagonal_se_mm"] == pytest.approx(191.41, abs=0.006)
    assert acr["uniformity"]["piu_pct"] == pytest.approx(67.49, abs=0.006)
    assert acr["ghosting"]["psg_pct"] == pytest.approx(0.035, abs=0.0006)
    assert acr["snr"]["smoothed"]["kernel_px"] == 25 and acr["snr"]["second_source"].startswith("Siemens2/")
    assert j["images"][0]["smoothed"]["snr"] == pytest.approx(339.1, abs=0.006)
    assert j["geometry"]["hazen_lengths_mm"] == pytest.approx({"LR": 191.40625, "AP": 187.5})


@pytest.mark.parametrize("name", LOCALISERS)
def test_sagittal_localisers_refused_by_the_axial_tasks_and_measured_by_the_sagittal_one(name, ref):
    """hazen's axial tasks do not apply to a localiser (refused, with the reason); its
    sagittal task measures the superior-inferior length: so does mrlab, and no SNR."""
    [s] = group_series(load_dicom(DATA / name))
    why = acr_refusal(s.images)
    assert "sagittal localiser" in why and "axial" in why
    with pytest.raises(ValueError, match="sagittal localiser"):
        analyse_acr(s.images)
    a = analyse_scan([s], "baseline", acr=True)
    r = ref[name]
    assert a.acr.sagittal.length_m * 1e3 == pytest.approx(r["hazen_2_0_0_cli"]["sagittal_length_mm"], abs=0.006)
    assert a.acr.sagittal.length_m * 1e3 == pytest.approx(r["expected_from_hazen_tests"]["sagittal_length_mm"],
                                                          abs=0.5)  # hazen's test: places=0
    assert a.snr == {} and any("not an SNR acquisition" in n for n in a.notes)
    j = scan_report(a).as_json()
    assert j["acr"]["sagittal"]["nominal_length_mm"] == 148.0 and j["acr"]["geometric_accuracy"] is None
    assert j["summary"]["snr"] is None and j["checks_snr_method"] == ""
    assert j["geometry"]["hazen_lengths_mm"]["SI"] == pytest.approx(a.acr.sagittal.length_m * 1e3, abs=1.0)


def test_a_sagittal_image_that_is_no_acr_localiser_is_refused_when_asked():
    import numpy as np

    from tests.scan.scan_synth import ellipse_coverage, magnitude_image, series

    img = magnitude_image(ellipse_coverage(256, (128, 128), (60, 60)), 1000, 10, np.random.default_rng(0))
    with pytest.raises(BadUpload, match="localiser not measured"):
        analyse_scan([series(img, "s1")], "baseline", acr=True)
