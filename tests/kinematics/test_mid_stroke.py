"""The mid-stroke convention in one place: logged q (actuators.proto, simulator, protocols)
are displacements from mid-stroke; `forward`/`inverse` take absolute carriage positions."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.kinematics import (
    absolute_stroke,
    displacement_from_mid,
    forward,
    forward_from_mid,
    inverse,
    load_geometry,
    mid_stroke_m,
    stroke_limits,
)


def test_mid_stroke_is_the_centre_of_the_stroke_limits():
    lo, hi = stroke_limits()
    assert mid_stroke_m() == pytest.approx(0.5 * (lo + hi))
    assert mid_stroke_m() == pytest.approx(0.054)  # 2..106 mm on the 108 mm rail (G2)
    assert mid_stroke_m(load_geometry()) == mid_stroke_m()


def test_conversions_round_trip_scalars_and_arrays():
    assert absolute_stroke(0.0) == pytest.approx(mid_stroke_m())
    assert isinstance(absolute_stroke(0.01), float) and isinstance(displacement_from_mid(0.01), float)
    q = np.linspace(-0.05, 0.05, 11)
    assert np.allclose(displacement_from_mid(absolute_stroke(q)), q)
    lo, hi = stroke_limits()
    assert displacement_from_mid(lo) == pytest.approx(-(hi - lo) / 2)


def test_forward_from_mid_equals_forward_of_absolute_strokes():
    q1 = np.array([-0.02, 0.0, 0.013])
    q2 = np.array([0.01, 0.0, -0.007])
    a = forward_from_mid(q1, q2)
    b = forward(absolute_stroke(q1), absolute_stroke(q2))
    assert np.allclose(a.theta_rad, b.theta_rad) and np.allclose(a.phi_rad, b.phi_rad)
    assert np.allclose(a.q1_m, absolute_stroke(q1))


def test_inverse_answers_in_absolute_strokes():
    fk = forward_from_mid(0.012, -0.008)
    q1, q2 = inverse(fk.theta_rad, fk.phi_rad)
    assert displacement_from_mid(float(np.asarray(q1))) == pytest.approx(0.012, abs=1e-6)
    assert displacement_from_mid(float(np.asarray(q2))) == pytest.approx(-0.008, abs=1e-6)
