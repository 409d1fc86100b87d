"""Phantom detection and the geometry primitives behind it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.scan.phantom import (
    Roi,
    find_phantom,
    hazen_rois,
    li_threshold,
    min_area_rectangle,
    min_enclosing_circle,
    shape_for_orientation,
)
from tests.scan.scan_synth import ellipse_coverage, magnitude_image


def test_disc_centre_found_to_half_a_pixel():
    rng = np.random.default_rng(0)
    img = magnitude_image(ellipse_coverage(256, (120.4, 133.7), (85, 85)), 1000, 10, rng)
    p = find_phantom(img, "circle")
    # the boundary pixels are whole-pixel: their enclosing circle is within 0.5 px
    assert p.centre_row == pytest.approx(120.4, abs=0.5)
    assert p.centre_col == pytest.approx(133.7, abs=0.5)


def test_rectangle_centre_found():
    rng = np.random.default_rng(0)
    cov = np.zeros((256, 256))
    cov[40:211, 30:201] = 1.0  # rows 40..210, cols 30..200: centre (125, 115)
    p = find_phantom(magnitude_image(cov, 1000, 10, rng), "rectangle")
    assert (p.centre_row, p.centre_col) == pytest.approx((125.0, 115.0), abs=0.5)


def test_blank_image_fails():
    with pytest.raises(ValueError, match="constant"):
        find_phantom(np.zeros((64, 64)), "circle")
    with pytest.raises(ValueError, match="2-D"):
        find_phantom(np.zeros((4, 64, 64)), "circle")
    with pytest.raises(ValueError, match="shape"):
        find_phantom(np.zeros((64, 64)), "triangle")


def test_orientation_to_shape():
    assert shape_for_orientation("transverse") == "circle"
    assert shape_for_orientation("Sagittal") == "rectangle"
    with pytest.raises(ValueError, match="orientation"):
        shape_for_orientation("oblique")


def test_li_threshold_separates_two_levels():
    v = np.r_[np.full(1000, 10.0), np.full(1000, 500.0)]
    t = li_threshold(v)
    assert 10 < t < 500


def test_hazen_roi_layout():
    rois = hazen_rois((129, 127))
    assert rois[0] == Roi(119, 117, 20, 20)
    assert rois[1] == Roi(79, 77, 20, 20)  # rows c-50..c-30, cols c-50..c-30
    assert {(r.row0 - 119, r.col0 - 117) for r in rois[1:]} == {(-40, -40), (40, -40), (-40, 40), (40, 40)}


points = st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=1, max_size=40)


@settings(max_examples=60, deadline=None)
@given(points)
def test_enclosing_circle_holds_every_point_and_is_tight(pts):
    p = np.array(pts)
    (cx, cy), r = min_enclosing_circle(p)
    d = np.hypot(p[:, 0] - cx, p[:, 1] - cy)
    assert (d <= r + 1e-6).all()
    # minimal: no smaller than half the largest pairwise distance, and at least it touches one point
    diam = max(np.hypot(*(a - b)) for a in p for b in p)
    assert r >= diam / 2 - 1e-6
    assert np.isclose(d.max(), r, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.floats(0, np.pi), st.floats(5, 50), st.floats(5, 50))
def test_min_area_rectangle_recovers_a_rotated_rectangle(angle, w, h):
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
    c, s = np.cos(angle), np.sin(angle)
    pts = corners @ np.array([[c, s], [-s, c]]) + [10.0, -3.0]
    (cx, cy), (a, b), _ = min_area_rectangle(pts)
    assert (cx, cy) == pytest.approx((10.0, -3.0), abs=1e-6)
    assert a * b == pytest.approx(w * h, rel=1e-6)
