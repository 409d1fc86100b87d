"""hazen's ACR measurements on generated series with known truth, over noise, size and
offset, and the inputs they must refuse (no phantom, wrong orientation, too few slices).

Tolerances (measured in docs/accuracy-mr.md): hazen counts whole mask pixels, so a length
is within 1 px of the true diameter while the background stays under the 7 % mask
threshold (SNR >= 50 here); at SNR 20 noise above the threshold joins the mask and the
lengths grow by 2-6 mm, which is hazen's behaviour and is checked as such.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mrlab.errors import BadUpload
from mrlab.scan.acr.analysis import analyse_acr
from mrlab.scan.acr.uniformity import roi_radius_px
from mrlab.scan.series import analyse_scan
from tests.scan.acr_synth import SPACING_MM, acr_series, rice_mean
from tests.scan.scan_synth import SAGITTAL_IOP

SIGNAL = 1000.0
GRADIENT = 0.04
GHOST = 0.03
GRID = list(itertools.product((5.0, 20.0), ((190.0, 190.0), (186.0, 194.0)), ((0.0, 0.0), (7.3, -4.6))))
SLOW_GRID = list(itertools.product((5.0, 10.0, 20.0, 50.0), ((190.0, 190.0), (186.0, 194.0), (193.8, 190.0)),
                                   ((0.0, 0.0), (7.3, -4.6), (-12.0, 9.5))))


def truths(sigma: float, diameter_mm: tuple[float, float]) -> dict[str, float]:
    radius_px = diameter_mm[0] / 2 / SPACING_MM
    inner_px = roi_radius_px(200, SPACING_MM) - roi_radius_px(1, SPACING_MM)
    return dict(snr=SIGNAL / sigma, piu=100 * (1 - GRADIENT * inner_px / radius_px),
                psg=100 * (rice_mean(GHOST * SIGNAL, sigma) - rice_mean(0.0, sigma)) / SIGNAL)


def check_case(sigma: float, diameter_mm: tuple[float, float], offset_px: tuple[float, float]) -> None:
    s = acr_series(sigma=sigma, diameter_mm=diameter_mm, offset_px=offset_px, gradient=GRADIENT,
                   ghost_level=GHOST, seed=int(10 * sigma + diameter_mm[0]))
    a = analyse_acr(s.images)
    t = truths(sigma, diameter_mm)
    g = a.geometry
    lengths = [g.slice1.horizontal_m * 1e3, g.slice1.vertical_m * 1e3]
    snr = SIGNAL / sigma
    if snr >= 50:
        assert lengths == pytest.approx(list(diameter_mm), abs=SPACING_MM)  # 1 px
        assert a.uniformity.piu_pct == pytest.approx(t["piu"], abs=0.5)
        assert a.ghosting.psg_pct == pytest.approx(t["psg"], rel=0.10)
    else:  # hazen's 7 % mask takes in noise: longer, never shorter
        assert all(0 < m - d < 6.5 for m, d in zip(lengths, diameter_mm))
        assert a.uniformity.piu_pct == pytest.approx(t["piu"], abs=1.5)
        assert a.ghosting.psg_pct == pytest.approx(t["psg"], rel=0.30)
    assert a.snr.smoothed.snr == pytest.approx(t["snr"], rel=0.05)
    assert g.distortion.n_lengths == 6


@pytest.mark.parametrize("sigma,diameter_mm,offset_px", GRID)
def test_known_truth_over_noise_size_and_offset(sigma, diameter_mm, offset_px):
    check_case(sigma, diameter_mm, offset_px)


@pytest.mark.slow
@pytest.mark.parametrize("sigma,diameter_mm,offset_px", SLOW_GRID)
def test_known_truth_full_grid(sigma, diameter_mm, offset_px):
    check_case(sigma, diameter_mm, offset_px)


def test_two_percent_stretch_is_two_percent_longer():
    base = analyse_acr(acr_series(seed=1).images).geometry.slice1
    wide = analyse_acr(acr_series(diameter_mm=(193.8, 190.0), seed=2).images).geometry.slice1
    assert wide.horizontal_m / base.horizontal_m - 1 == pytest.approx(0.02, abs=SPACING_MM / 190)
    assert wide.vertical_m == pytest.approx(base.vertical_m, abs=SPACING_MM * 1e-3)


def test_subtraction_snr_of_two_repeats():
    a = analyse_acr(acr_series(sigma=10.0, seed=3).images, acr_series(sigma=10.0, seed=4).images)
    assert a.snr.pair.subtraction.snr == pytest.approx(SIGNAL / 10.0, rel=0.05)
    assert a.snr.pair.signal_source.endswith("/6.dcm")


def test_reversed_series_is_put_back_in_order():
    """hazen puts first the end slice with slice 1's ring; so does analyse_acr."""
    s = acr_series(sigma=10.0, seed=5)
    a = analyse_acr(list(s.images)[::-1])
    assert a.reversed_order and a.sources[0].endswith("/0.dcm") and "reversed" in a.notes[0]


def test_no_phantom_is_refused():
    s = acr_series(signal=0.0, sigma=10.0)  # noise only
    a = analyse_acr(s.images)
    assert a.geometry is None and a.snr is None and any("phantom not found" in n for n in a.notes)
    with pytest.raises(BadUpload, match="ACR"):
        analyse_scan([s], "baseline", acr=True)


def test_wrong_orientation_and_too_few_slices_are_refused():
    sag = acr_series(iop=SAGITTAL_IOP, slices=11)
    with pytest.raises(ValueError, match="sagittal series.*axial"):
        analyse_acr(sag.images)
    few = acr_series(slices=5)
    with pytest.raises(ValueError, match="5 slice"):
        analyse_acr(few.images)


def test_not_an_acr_phantom_is_not_taken_for_one():
    """A 120 mm disc series goes through the MagNET path: no ACR figures, no error."""
    s = acr_series(diameter_mm=(120.0, 120.0), seed=6)
    a = analyse_scan([s], "baseline")
    assert a.acr is None and "smoothed_subtraction" in a.snr


def test_without_opencv_the_numpy_centre_is_used_and_said(monkeypatch):
    import mrlab.scan.hazen_centre as hc

    monkeypatch.setattr(hc, "HAVE_CV2", False)
    a = analyse_acr(acr_series(seed=7).images)
    assert any("OpenCV" in n for n in a.notes)
    assert [v * 1e3 for v in a.geometry.slice1.values_m()] == pytest.approx([190.0, 190.0], abs=SPACING_MM)
    assert np.isfinite(a.uniformity.piu_pct)


def test_agreement_document_rescale_section():
    """docs/accuracy-mr.md's generator: the stored-value SNR of a rescaled pair is unmoved."""
    from pathlib import Path

    from mrlab.scan.agreement import rescale_rows, table

    data = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    if not (data / "mr_snr" / "Siemens").is_dir():
        pytest.skip("../shared/data/mr_snr absent")
    rows = rescale_rows(data)
    assert [r[1] == r[2] for r in rows] == [True] * 3 and all(r[3] != r[2] for r in rows)
    assert table(["a"], [["1"]]) == ["| a |", "|---|", "| 1 |"]


def test_arbitrary_pixels_give_figures_or_reasons_never_a_crash():
    """Random 11-slice stacks (noise, blocks, saturation, constant slices): analyse_acr
    measures or says why (ValueError), and analyse_scan turns it into BadUpload or notes."""
    from dataclasses import replace

    from hypothesis import given, settings
    from hypothesis import strategies as st

    base = acr_series(seed=8)

    @settings(max_examples=15, deadline=None, derandomize=True)
    @given(st.integers(0, 2**32 - 1), st.sampled_from(["noise", "blocks", "saturated", "constant", "tiny"]))
    def run(seed, kind):
        rng = np.random.default_rng(seed)
        ims = []
        for im in base.images:
            if kind == "noise":
                px = rng.integers(0, 4096, im.pixels.shape).astype(np.uint16)
            elif kind == "blocks":
                px = np.kron(rng.integers(0, 2, (16, 16)), np.ones((16, 16))).astype(np.uint16) * 1000
            elif kind == "saturated":
                px = np.full(im.pixels.shape, 65535, np.uint16)
                px[rng.integers(0, 256, 50), rng.integers(0, 256, 50)] = 0
            elif kind == "constant":
                px = np.zeros(im.pixels.shape, np.uint16)
            else:
                px = im.pixels[:20, :20].copy()
            ims.append(replace(im, pixels=px))
        try:
            a = analyse_acr(ims)
        except ValueError:
            return
        assert a.notes or a.geometry is not None
        try:
            analyse_scan([replace(base, images=tuple(ims))], "baseline")
        except BadUpload:
            pass

    run()
