"""Distortion on synthetic phantoms of known geometry (a 1 % stretched ellipse) and failures."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.scan.distortion import axis_names, distortion_pct, edge_positions, measure_geometry
from mrlab.scan.phantom import find_phantom
from tests.scan.scan_synth import SAGITTAL_IOP, TRANSVERSE_IOP, ellipse_coverage, magnitude_image

SPACING = (0.98e-3, 0.98e-3)
R = 95.0  # px radius: 186 mm diameter


def geometry(radii, seed, iop=SAGITTAL_IOP, sigma=10.0):
    img = magnitude_image(ellipse_coverage(256, (128.2, 127.7), radii), 1000, sigma, np.random.default_rng(seed))
    return measure_geometry(img, find_phantom(img, "circle"), SPACING, iop)


def test_extent_of_a_disc_matches_its_diameter():
    g = geometry((R, R), 1)
    # sub-pixel half-level edges: within 0.1 px of the true 190 px diameter at SNR 100
    for axis in ("AP", "SI"):
        assert g.extent_m[axis] == pytest.approx(2 * R * SPACING[0], abs=0.1 * SPACING[0])


def test_one_percent_stretch_is_measured_as_one_percent():
    base = geometry((R, R), 1)
    stretched = geometry((R, R * 1.01), 2)  # columns (A-P in a sagittal image) stretched 1 %
    d = distortion_pct(stretched, base)
    # tolerance 0.1 %: two noisy edge fits of +-0.1 px on a 190 px chord
    assert d["AP"] == pytest.approx(1.0, abs=0.1)
    assert d["SI"] == pytest.approx(0.0, abs=0.1)


def test_distortion_against_nominal_diameter():
    g = geometry((R * 0.995, R), 3)  # rows (S-I) squeezed 0.5 %
    d = distortion_pct(g, {"AP": 2 * R * SPACING[1], "SI": 2 * R * SPACING[0]})
    assert d["SI"] == pytest.approx(-0.5, abs=0.1)
    assert d["AP"] == pytest.approx(0.0, abs=0.1)


def test_axes_follow_image_orientation():
    assert axis_names(SAGITTAL_IOP) == ("AP", "SI")
    assert axis_names(TRANSVERSE_IOP) == ("LR", "AP")
    with pytest.raises(ValueError, match="same patient axis"):
        axis_names((1, 0, 0, 1, 0, 0))
    with pytest.raises(ValueError, match="6 finite"):
        axis_names((1, 0, 0))


def test_different_planes_share_no_axis():
    sag = geometry((R, R), 4)
    tra = geometry((R, R), 5, iop=TRANSVERSE_IOP)
    d = distortion_pct(tra, sag)
    assert set(d) == {"AP"}  # the only axis both planes hold
    with pytest.raises(ValueError, match="share none"):
        distortion_pct(tra, {"SI": 0.19})


def test_phantom_touching_the_edge_fails():
    cov = ellipse_coverage(128, (64, 64), (40, 70))  # wider than the field of view
    img = magnitude_image(cov, 1000, 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="edge of the image"):
        measure_geometry(img, find_phantom(img, "circle"), SPACING, SAGITTAL_IOP)


def test_edge_positions_interpolate():
    p = np.array([0, 0, 0, 50, 100, 100, 100, 25, 0])
    left, right = edge_positions(p, 50.0)
    assert left == pytest.approx(3.0)
    assert right == pytest.approx(6 + 50 / 75)
    with pytest.raises(ValueError, match="never reaches"):
        edge_positions(np.zeros(5), 1.0)


def test_bad_parameters_fail():
    img = magnitude_image(ellipse_coverage(128, (64, 64), (40, 40)), 1000, 10, np.random.default_rng(0))
    ph = find_phantom(img, "circle")
    with pytest.raises(ValueError, match="pixel_spacing_m"):
        measure_geometry(img, ph, (0.0, 1e-3), SAGITTAL_IOP)
    with pytest.raises(ValueError, match="level"):
        measure_geometry(img, ph, SPACING, SAGITTAL_IOP, level=1.5)
    with pytest.raises(ValueError, match="mask's shape"):
        measure_geometry(img[:-1], ph, SPACING, SAGITTAL_IOP)
