"""Jacobian d(angles)/d(strokes), its inverse for the compensator, theta sensitivity."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.kinematics import forward, inverse, jacobian, jacobian_inverse, load_geometry, theta_sensitivity

G = load_geometry()
# keep 2 mm inside the box so the +-1 mm probe below stays within the strokes
inner = st.floats(G.stroke_min_m + 0.002, G.stroke_max_m - 0.002)


def _remainder(jac, q1, q2, dq):
    f0, f1 = forward(q1, q2), forward(q1 + dq[0], q2 + dq[1])
    moved = np.array([f1.alpha_rad - f0.alpha_rad, f1.beta_rad - f0.beta_rad])
    return np.linalg.norm(jac @ dq - moved)


@settings(max_examples=60, deadline=None)
@given(inner, inner, st.floats(0, 2 * np.pi))
def test_jacobian_is_the_first_order_term(q1, q2, heading):
    # A correct Jacobian leaves an O(|dq|^2) remainder: halving dq quarters it (ratio 4,
    # window 3-5 for the O(|dq|^3) term). A wrong one leaves O(|dq|): ratio 2.
    jac = jacobian(q1, q2, angles="alpha_beta")
    dq = 1e-3 * np.array([np.cos(heading), np.sin(heading)])
    ratio = _remainder(jac, q1, q2, dq) / _remainder(jac, q1, q2, dq / 2)
    assert 3.0 < ratio < 5.0
    wrong = jac * 1.1  # 10 % gain error
    assert _remainder(wrong, q1, q2, dq) / _remainder(wrong, q1, q2, dq / 2) < 2.5


@settings(max_examples=60, deadline=None)
@given(inner, inner)
def test_inverse_jacobian_matches_the_ik_derivative(q1, q2):
    fk = forward(q1, q2)
    jinv = jacobian_inverse(q1, q2)
    h = 1e-6
    r_t = np.array(inverse(fk.theta_rad + h, fk.phi_rad)) - np.array(inverse(fk.theta_rad - h, fk.phi_rad))
    r_p = np.array(inverse(fk.theta_rad, fk.phi_rad + h)) - np.array(inverse(fk.theta_rad, fk.phi_rad - h))
    ik_jac = np.stack([r_t, r_p], axis=1) / (2 * h)
    # both are central differences of exact maps: agreement to ~1e-6 relative
    np.testing.assert_allclose(jinv, ik_jac, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(jinv @ jacobian(q1, q2), np.eye(2), atol=1e-9)


def test_theta_sensitivity_is_the_differential_mode_gain():
    q = np.array([0.03, 0.05, 0.08])
    sens = theta_sensitivity(q, q[::-1])
    h = 1e-6  # move q1 - q2 by 2h at constant q1 + q2
    up = forward(q + h / 2, q[::-1] - h / 2).theta_rad
    down = forward(q - h / 2, q[::-1] + h / 2).theta_rad
    np.testing.assert_allclose(sens, (up - down) / (2 * h), rtol=1e-6)
    assert sens.shape == (3,)


def test_theta_phi_inverse_is_refused_at_the_vertical_needle():
    q1, q2 = inverse(0.0, 0.0)  # theta is undefined where the needle is vertical
    with pytest.raises(ValueError, match="singular"):
        jacobian_inverse(q1, q2)
    jinv = jacobian_inverse(q1, q2, angles="alpha_beta")  # regular there
    assert np.isfinite(jinv).all()
    with pytest.raises(ValueError, match="angles must be one of"):
        jacobian(q1, q2, angles="euler")


def test_strokes_to_needle_axis_is_one_to_one_over_the_box():
    # The estimated geometry was fitted with this constraint: det d(alpha, beta)/dq keeps
    # one sign (and stays away from 0) on the whole stroke box, so the IK is unique there.
    q = np.linspace(G.stroke_min_m, G.stroke_max_m, 41)
    q1, q2 = np.meshgrid(q, q, indexing="ij")
    jac = jacobian(q1, q2, angles="alpha_beta")
    det = np.linalg.det(jac)
    assert (det < -5.0).all()  # rad^2/m^2; the minimum over the box is about -16
