"""SNR methods on synthetic phantoms of known SNR, and the cases that must fail."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrlab.scan.phantom import Roi, hazen_rois
from mrlab.scan.snr import (
    auto_rois,
    normalisation_factor,
    smoothed_noise,
    snr_single_image,
    snr_smoothed,
    snr_subtraction,
)
from tests.scan.scan_synth import ellipse_coverage, magnitude_image

S, SIGMA = 1000.0, 10.0  # true SNR = 100
# Tolerance: the SD of 400 px has relative SE 1/sqrt(2*399) = 3.5 %; averaged over 5 ROIs
# 1.6 %. 5 % is 3 standard errors, with a fixed seed.
TOL = 0.05


@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(7)
    cov = ellipse_coverage(256, (129.3, 126.8), (90.0, 90.0))
    return cov, magnitude_image(cov, S, SIGMA, rng), magnitude_image(cov, S, SIGMA, rng)


def test_subtraction_recovers_known_snr(pair):
    cov, a, b = pair
    _, rois = auto_rois(a, "circle")
    r = snr_subtraction(a, b, rois)
    assert r.snr == pytest.approx(S / SIGMA, rel=TOL)
    assert r.method == "subtraction" and len(r.snr_per_roi) == 5
    assert snr_subtraction(a, b, rois, signal="mean").snr == pytest.approx(S / SIGMA, rel=TOL)


def test_smoothed_recovers_known_snr(pair):
    _, a, _ = pair
    _, rois = auto_rois(a, "circle")
    # img - box9(img) of white noise has SD sigma*sqrt(1 - 1/81)
    expected = S / (SIGMA * math.sqrt(80 / 81))
    assert snr_smoothed(a, rois).snr == pytest.approx(expected, rel=TOL)


def test_single_image_recovers_known_snr(pair):
    _, a, _ = pair
    ph, rois = auto_rois(a, "circle")
    r = snr_single_image(a, rois, phantom_mask=ph.mask)
    assert r.snr == pytest.approx(S / SIGMA, rel=TOL)
    assert len(r.noise_rois) == 4


def test_snr_halves_when_noise_doubles():
    rng = np.random.default_rng(3)
    cov = ellipse_coverage(256, (128, 128), (90, 90))
    rois = hazen_rois((128, 128))
    lo = snr_subtraction(magnitude_image(cov, S, 2 * SIGMA, rng), magnitude_image(cov, S, 2 * SIGMA, rng), rois)
    assert lo.snr == pytest.approx(S / (2 * SIGMA), rel=TOL)


def test_given_rois_are_used(pair):
    _, a, b = pair
    rois = [Roi(100, 100, 30, 30)]
    r = snr_subtraction(a, b, rois)
    assert r.rois == tuple(rois) and len(r.snr_per_roi) == 1
    assert math.isnan(r.sem)


def test_identical_images_fail(pair):
    _, a, _ = pair
    with pytest.raises(ValueError, match="identical"):
        snr_subtraction(a, a.copy(), hazen_rois((128, 128)))


def test_roi_outside_image_fails(pair):
    _, a, b = pair
    with pytest.raises(ValueError, match=r"rois\[0\].*outside"):
        snr_subtraction(a, b, [Roi(250, 250, 20, 20)])
    with pytest.raises(ValueError, match="at least one ROI"):
        snr_smoothed(a, [])


def test_shape_mismatch_fails(pair):
    _, a, _ = pair
    with pytest.raises(ValueError, match="same shape"):
        snr_subtraction(a, a[:-1], hazen_rois((128, 128)))


def test_zero_background_fails_single_image(pair):
    cov, a, _ = pair
    clipped = np.where(cov > 0, a, 0.0)  # scanner zero-filled the air
    ph, rois = auto_rois(clipped, "circle")
    with pytest.raises(ValueError, match="background has no noise"):
        snr_single_image(clipped, rois, phantom_mask=ph.mask)


def test_no_air_fails_single_image():
    rng = np.random.default_rng(1)
    cov = ellipse_coverage(128, (64, 64), (70, 70))  # fills the field of view
    img = magnitude_image(cov, S, SIGMA, rng)
    with pytest.raises(ValueError, match="no air region"):
        snr_single_image(img, [Roi(54, 54, 20, 20)], phantom_mask=cov > 0)


def test_noise_free_image_fails():
    img = np.zeros((64, 64))
    img[10:54, 10:54] = 100.0
    with pytest.raises(ValueError, match="zero noise"):
        snr_smoothed(img, [Roi(25, 25, 10, 10)])


def test_smoothed_kernel_must_be_odd(pair):
    _, a, _ = pair
    with pytest.raises(ValueError, match="kernel_px"):
        smoothed_noise(a, 8)


def test_integer_images_filtered_in_integers():
    """hazen filters int arrays (the box mean loses its fraction); float arrays stay float."""
    img = np.arange(100, dtype=np.int16).reshape(10, 10) * 7
    n_int = smoothed_noise(img, 3)
    n_float = smoothed_noise(img.astype(float), 3)
    assert np.all(n_int == np.round(n_int))
    assert np.abs(n_int - n_float).max() <= 1.0 + 1e-9  # at most the dropped fraction (< 1)
    assert np.abs(n_int - n_float).max() > 0


def test_normalisation_factor_hand_computed():
    # sqrt(130*256/2/30000) / (0.9765625**2 * 5 mm^3 / 1000) / sqrt(1*256*1 s)
    f = normalisation_factor(bandwidth_hz_per_px=130, rows=256, cols=256,
                             pixel_spacing_m=(0.9765625e-3, 0.9765625e-3), slice_thickness_m=5e-3, nsa=1, tr_s=1.0)
    assert f == pytest.approx(math.sqrt(130 * 128 / 30000) / (0.9765625 ** 2 * 5 / 1000) / 16, rel=1e-12)
    with pytest.raises(ValueError, match="tr_s"):
        normalisation_factor(bandwidth_hz_per_px=130, rows=256, cols=256, pixel_spacing_m=(1e-3, 1e-3),
                             slice_thickness_m=5e-3, nsa=1, tr_s=math.nan)


def test_stack_matches_the_per_image_functions(pair):
    from mrlab.scan.snr import snr_stack
    _, a, b = pair
    rng = np.random.default_rng(9)
    s1 = np.stack([a, a + rng.normal(0, 1, a.shape)])
    s2 = np.stack([b, b])
    st = snr_stack(s1, s2, "circle")
    for k in range(2):
        _, rois = auto_rois(s1[k], "circle")
        assert st.subtraction[k] == pytest.approx(snr_subtraction(s1[k], s2[k], rois).snr, rel=1e-12)
        assert st.smoothed_subtraction[k] == pytest.approx(snr_smoothed(s1[k], rois).snr, rel=1e-12)
    with pytest.raises(ValueError, match="stack2 shape"):
        snr_stack(s1, s2[:1], "circle")
    blank = snr_stack(np.zeros((1, 64, 64)), None, "circle")  # no phantom: NaN and a note, not a pass
    assert np.isnan(blank.smoothed_subtraction[0]) and "slice 0" in blank.notes[0]


def test_stack_of_integer_images_matches_analysis_of_each():
    """Integer stacks take the same (integer) phantom-detection path as single images."""
    from mrlab.scan.snr import snr_stack
    rng = np.random.default_rng(4)
    cov = ellipse_coverage(256, (131.5, 125.2), (92, 92))
    s1 = np.stack([magnitude_image(cov, 900, 9, rng) for _ in range(3)]).round().astype(np.uint16)
    s2 = np.stack([magnitude_image(cov, 900, 9, rng) for _ in range(3)]).round().astype(np.uint16)
    st = snr_stack(s1, s2, "circle")
    for k in range(3):
        _, rois = auto_rois(s1[k], "circle")
        assert tuple(st.centres_px[k]) == (rois[0].row0 + 10, rois[0].col0 + 10)
        assert st.subtraction[k] == pytest.approx(snr_subtraction(s1[k], s2[k], rois).snr, rel=1e-12)
        assert st.smoothed_subtraction[k] == pytest.approx(snr_smoothed(s1[k], rois).snr, rel=1e-12)
