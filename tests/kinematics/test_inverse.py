"""Inverse kinematics: round trips, unreachable targets, Algorithm 1 against scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import optimize

from mrlab.errors import Unreachable
from mrlab.kinematics import (
    forward,
    inverse,
    inverse_axis,
    inverse_euler,
    inverse_paper,
    load_geometry,
    nearest_reachable,
    solve_gamma0,
)
from mrlab.kinematics.algorithm1 import wolfe_step
from mrlab.kinematics.ik import residual_gamma0

G = load_geometry()
stroke = st.floats(G.stroke_min_m, G.stroke_max_m)
strokes = st.lists(st.tuples(stroke, stroke), min_size=1, max_size=64)
Q_TOL_M = 1e-9  # the round-trip tolerance


@settings(max_examples=200, deadline=None)
@given(strokes)
def test_ik_of_fk_returns_the_strokes_over_the_whole_box(rows):
    q1, q2 = (np.array(c) for c in zip(*rows))
    fk = forward(q1, q2)
    r1, r2 = inverse(fk.theta_rad, fk.phi_rad)
    np.testing.assert_allclose(r1, q1, atol=Q_TOL_M, rtol=0)
    np.testing.assert_allclose(r2, q2, atol=Q_TOL_M, rtol=0)
    e1, e2 = inverse_euler(fk.alpha_rad, fk.beta_rad)
    np.testing.assert_allclose(e1, q1, atol=Q_TOL_M, rtol=0)
    np.testing.assert_allclose(e2, q2, atol=Q_TOL_M, rtol=0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-math.pi, math.pi), st.floats(0.0, math.radians(60))), min_size=1, max_size=32))
def test_fk_of_ik_returns_any_reachable_target_and_unreachable_ones_are_outside(rows):
    theta, phi = (np.array(c) for c in zip(*rows))
    q1, q2 = inverse(theta, phi, on_unreachable="nan")
    target = np.stack([np.sin(theta) * np.sin(phi), -np.cos(theta) * np.sin(phi), np.cos(phi)], axis=-1)
    ok = np.isfinite(q1)
    if ok.any():
        got = -forward(q1[ok], q2[ok]).needle_dir
        np.testing.assert_allclose(got, target[ok], atol=1e-12)
    if (~ok).any():  # refused targets really are outside: their nearest pose is not them
        n1, n2 = nearest_reachable(target[~ok])
        # chord-based angle (arccos cannot resolve < 1e-8 rad); a refused target's strokes
        # fall > 1e-12 m outside the box, i.e. > ~1e-13 rad away from the nearest pose
        chord = np.linalg.norm(-forward(n1, n2).needle_dir - target[~ok], axis=1)
        assert (2 * np.arcsin(chord / 2) > 1e-13).all()


def test_round_trip_at_the_corners_and_edges_of_the_stroke_box():
    q = np.linspace(G.stroke_min_m, G.stroke_max_m, 53)
    q1, q2 = np.meshgrid(q, q, indexing="ij")
    fk = forward(q1, q2)
    r1, r2 = inverse(fk.theta_rad, fk.phi_rad)
    assert r1.shape == q1.shape
    assert np.abs(r1 - q1).max() < Q_TOL_M and np.abs(r2 - q2).max() < Q_TOL_M


def test_vertical_needle_is_inside_the_workspace():
    q1, q2 = inverse(0.0, 0.0)
    fk = forward(q1, q2)
    assert float(fk.phi_rad) < 1e-9


def test_unreachable_target_raises_naming_the_nearest_reachable_pose():
    with pytest.raises(Unreachable) as info:
        inverse([0.1, 0.2], [math.radians(10), math.radians(75)])
    err = info.value
    assert "1 of 2 targets" in str(err) and "sample 1" in str(err)
    assert "nearest reachable pose theta=" in str(err)
    near_q = (err.context["nearest_q1_m"], err.context["nearest_q2_m"])
    # the nearest pose lies on the stroke box boundary and is the closest of a dense grid
    assert any(abs(v - b) < 1e-12 for v in near_q for b in (G.stroke_min_m, G.stroke_max_m))
    n = np.array([math.sin(0.2) * math.sin(math.radians(75)), -math.cos(0.2) * math.sin(math.radians(75)),
                  math.cos(math.radians(75))])
    q = np.linspace(G.stroke_min_m, G.stroke_max_m, 301)
    g1, g2 = np.meshgrid(q, q, indexing="ij")
    grid_best = np.max(-forward(g1, g2).needle_dir @ n)
    near = -forward(*near_q).needle_dir @ n
    assert near >= grid_best - 1e-9


def test_unreachable_policies_nan_and_clip():
    theta = np.array([0.0, 0.0])
    phi = np.array([math.radians(5), math.radians(80)])
    q1, q2 = inverse(theta, phi, on_unreachable="nan")
    assert np.isfinite(q1[0]) and np.isnan(q1[1]) and np.isnan(q2[1])
    c1, c2 = inverse(theta, phi, on_unreachable="clip")
    assert c1[0] == q1[0] and G.stroke_min_m <= c1[1] <= G.stroke_max_m
    with pytest.raises(ValueError, match="on_unreachable"):
        inverse(0.0, 0.1, on_unreachable="ignore")


def test_horizontal_or_upward_needles_are_unreachable_and_bad_input_is_named():
    with pytest.raises(Unreachable):
        inverse_axis(np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="theta_rad and phi_rad must be finite"):
        inverse(np.nan, 0.1)
    with pytest.raises(ValueError, match="unit vectors"):
        inverse_axis(np.array([0.0, 0.0, 2.0]))
    with pytest.raises(ValueError, match="shape"):
        inverse_axis(np.zeros((3, 2)))


def test_nearest_reachable_of_a_reachable_axis_is_itself():
    fk = forward(np.array([0.03, 0.09]), np.array([0.05, 0.01]))
    q1, q2 = nearest_reachable(-fk.needle_dir)
    np.testing.assert_allclose(q1, [0.03, 0.09], atol=1e-7)
    np.testing.assert_allclose(q2, [0.05, 0.01], atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(stroke, stroke)
def test_algorithm1_round_trip_and_agreement_with_scipy(q1, q2):
    fk = forward(q1, q2)
    a, b = float(fk.alpha_rad), float(fk.beta_rad)
    sol = solve_gamma0(a, b)
    assert sol.converged and sol.iterations <= 40
    assert sol.gamma0_rad == pytest.approx(float(fk.gamma0_rad), abs=1e-9)
    r1, r2 = inverse_paper(fk.theta_rad, fk.phi_rad)
    assert abs(r1 - q1) < Q_TOL_M and abs(r2 - q2) < Q_TOL_M

    def f(x):
        return float(residual_gamma0(a, b, x[0])[0]) ** 2

    # scipy's BFGS on the same objective from the same start: its gtol stops at
    # |grad f| ~ 1e-14, i.e. |e| ~ 1e-13 m, so gamma0 agrees to ~1e-7 rad.
    ref = optimize.minimize(f, [0.0], method="BFGS", options={"gtol": 1e-14})
    assert ref.x[0] == pytest.approx(sol.gamma0_rad, abs=1e-6)
    # the bracketed root of e itself agrees to rounding (bracket +-0.15 rad: at the
    # workspace edge a second, mirror root of e lies ~0.6 rad away)
    g0 = sol.gamma0_rad
    root = optimize.brentq(lambda x: float(residual_gamma0(a, b, x)[0]), g0 - 0.15, g0 + 0.15, xtol=1e-15)
    assert root == pytest.approx(sol.gamma0_rad, abs=1e-10)


def test_algorithm1_refuses_an_unreachable_pose():
    with pytest.raises(Unreachable, match="nearest reachable pose"):
        inverse_paper(0.0, math.radians(70))
    with pytest.raises(ValueError, match="finite"):
        inverse_paper(float("nan"), 0.1)


def test_wolfe_step_satisfies_both_conditions_on_a_known_function():
    # f(x) = (x - 3)^2 from x = 0 along p = 1: any returned step must satisfy strong Wolfe
    def fg(x):
        return (x - 3.0) ** 2, 2.0 * (x - 3.0)

    f0, g0 = fg(0.0)
    a = wolfe_step(fg, 0.0, 1.0, f0, g0)
    fa, ga = fg(a)
    assert fa <= f0 + 1e-4 * a * g0
    assert abs(ga) <= 0.9 * abs(g0)
    # and a step that violates sufficient decrease is not what it returns
    assert not (fg(6.5)[0] <= f0 + 1e-4 * 6.5 * g0)
