"""Forward kinematics against the Table III chain product, closure, G9 ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.kinematics import (
    angle_limits,
    axis_from_angles,
    azimuth_elevation,
    euler_xyz,
    forward,
    link_points,
    load_geometry,
    mount_to_world,
    rot_xyz,
    sagittal_axial,
    table3_frames,
    world_to_mount,
)
from mrlab.kinematics.dh import dh_transform
from mrlab.kinematics.workspace import reachable_angle_ranges

G = load_geometry()
stroke = st.floats(G.stroke_min_m, G.stroke_max_m)
arch = st.floats(-G.arch_rotation_max_rad, G.arch_rotation_max_rad)
depth = st.floats(0.0, G.needle_length_m)
batch = st.lists(st.tuples(stroke, stroke, st.floats(-0.3, 0.3), arch, depth), min_size=1, max_size=16)

# Both sides are exact closed forms of the same rigid chain: agreement to rounding, 1e-12.
TOL = 1e-12


@settings(max_examples=150, deadline=None)
@given(batch)
def test_fk_equals_the_direct_dh_chain_product(rows):
    q1, q2, za, pa, ins = (np.array(c) for c in zip(*rows))
    fk = forward(q1, q2, z_a_m=za, phi_a_rad=pa, insertion_m=ins)
    fr = table3_frames(fk)
    np.testing.assert_allclose(fr["tip"][..., :3, 3], fk.tip_m, atol=TOL)
    np.testing.assert_allclose(fr["8"][..., :3, 3], fk.pivot_m, atol=TOL)
    mount_r = np.swapaxes(fr["o_0"][..., :3, :3], -1, -2) @ fr["8"][..., :3, :3]
    np.testing.assert_allclose(mount_r, fk.rotation(), atol=TOL)
    # the needle points along -z of frame 8 in the world
    np.testing.assert_allclose(-fr["8"][..., :3, 2], fk.needle_dir, atol=TOL)


@settings(max_examples=150, deadline=None)
@given(batch)
def test_four_bar_closure_both_chains_meet_at_frame_5_and_the_loop_returns_to_o0(rows):
    q1, q2, za, pa, ins = (np.array(c) for c in zip(*rows))
    fk = forward(q1, q2, z_a_m=za, phi_a_rad=pa, insertion_m=ins)
    fr = table3_frames(fk)
    np.testing.assert_allclose(fr["arm1_7"], fr["arm2_7"], atol=TOL)  # frame 5, position and axes
    np.testing.assert_allclose(fr["14"], fr["o_0"], atol=TOL)  # 5 -> pivot -> pivot arm -> o_0
    # link lengths hold: |B2 P2| = l2, |P1 P2| = d1, B1 and B2 on their rails
    b2, p1, p2 = fr["arm2_4"][..., :3, 3], fr["arm1_5"][..., :3, 3], fr["arm2_5"][..., :3, 3]
    np.testing.assert_allclose(np.linalg.norm(p2 - b2, axis=-1), G.link2_m, atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(p2 - p1, axis=-1), G.coupler_m, atol=TOL)
    np.testing.assert_allclose(fk.theta1_rad + G.coupler_angle_rad + fk.theta2_rad + fk.theta3_rad,
                               math.pi, atol=1e-9)


def test_dh_transform_is_rx_dx_rz_dz():
    a, d, al, th = 0.3, -0.2, 0.7, -1.1
    rx = np.eye(4)
    rx[1:3, 1:3] = [[math.cos(al), -math.sin(al)], [math.sin(al), math.cos(al)]]
    rz = np.eye(4)
    rz[0:2, 0:2] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
    dx, dz = np.eye(4), np.eye(4)
    dx[0, 3], dz[2, 3] = a, d
    np.testing.assert_allclose(dh_transform(al, a, th, d), rx @ dx @ rz @ dz, atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(st.floats(-math.pi + 1e-3, math.pi - 1e-3), st.floats(1e-3, math.pi / 2))
def test_specs_formulas_recover_azimuth_and_elevation_of_the_spin_free_frame(theta, phi):
    # SPECS: theta = atan2(-R12, R22), phi = atan2(sqrt(R13^2 + R23^2), R33) on R_z(theta) R_x(phi)
    c, s = math.cos(theta), math.sin(theta)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    cp, sp = math.cos(phi), math.sin(phi)
    r = rz @ np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    assert math.atan2(-r[0, 1], r[1, 1]) == pytest.approx(theta, abs=1e-12)
    assert math.atan2(math.hypot(r[0, 2], r[1, 2]), r[2, 2]) == pytest.approx(phi, abs=1e-12)
    t2, p2 = azimuth_elevation(r[:, 2])
    assert (float(t2), float(p2)) == pytest.approx((theta, phi), abs=1e-12)
    np.testing.assert_allclose(axis_from_angles(theta, phi), r[:, 2], atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_xyz_round_trip(a, b, c):
    out = euler_xyz(rot_xyz(np.array(a), np.array(b), np.array(c)))
    assert tuple(map(float, out)) == pytest.approx((a, b, c), abs=1e-12)


def _ranges(g, n=201):
    r = reachable_angle_ranges(g, n)
    return np.degrees(r["sagittal"]), np.degrees(r["axial"])


def test_g9_needle_angle_ranges_are_reproduced():
    # Tolerance 0.1 deg: rounding the fitted lengths to 0.1 mm moves the extremes by
    # < 0.02 deg and a 201 x 201 stroke grid misses an interior extreme by < 0.05 deg.
    sag, ax = _ranges(G)
    lim = angle_limits(G)
    np.testing.assert_allclose(sag, np.degrees(lim["sagittal"]), atol=0.1)
    np.testing.assert_allclose(ax, np.degrees(lim["axial"]), atol=0.1)
    # the axial shortcut (arch rotation adds exactly) agrees with rotating the arch
    q = np.linspace(G.stroke_min_m, G.stroke_max_m, 201)
    q1, q2 = np.meshgrid(q, q, indexing="ij")
    _, x_lo = sagittal_axial(forward(q1, q2, phi_a_rad=-G.arch_rotation_max_rad).needle_dir)
    _, x_hi = sagittal_axial(forward(q1, q2, phi_a_rad=G.arch_rotation_max_rad).needle_dir)
    assert np.degrees([x_lo.min(), x_hi.max()]) == pytest.approx(ax, abs=1e-9)


def test_g9_check_fails_for_a_geometry_that_does_not_fit():
    import dataclasses

    bad = dataclasses.replace(G, plane_offset_m=G.plane_offset_m + 0.02)  # pivot 2 cm closer
    sag, ax = _ranges(bad, n=61)
    assert np.abs(sag - np.degrees(angle_limits(G)["sagittal"])).max() > 1.0


def test_broadcasting_shapes_and_world_frame():
    fk = forward(np.full((4, 3), 0.05), 0.06, phi_a_rad=np.array([0.0, 0.1, -0.1]), insertion_m=0.02)
    assert fk.theta_rad.shape == (4, 3) and fk.tip_m.shape == (4, 3, 3) and fk.pivot_m.shape == (4, 3, 3)
    assert forward(np.full(5, 0.05), 0.06).pivot_m.shape == (3,)
    np.testing.assert_allclose(np.linalg.norm(fk.needle_dir, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(fk.tip_m, fk.pivot_m + 0.02 * fk.needle_dir, atol=1e-15)
    # arch rotation about the bed axis adds to the axial angle exactly and keeps the elevation
    s0, x0 = sagittal_axial(fk.needle_dir[:, 0])
    s1, x1 = sagittal_axial(fk.needle_dir[:, 1])
    np.testing.assert_allclose(x1 - x0, 0.1, atol=1e-12)
    np.testing.assert_allclose(fk.phi_rad[:, 0], fk.phi_rad[:, 1], atol=1e-15)
    scalar = forward(0.05, 0.06)
    assert scalar.theta_rad.shape == () and scalar.tip_m.shape == (3,)


def test_threaded_forward_equals_single_thread():
    rng = np.random.default_rng(0)
    q1, q2 = rng.uniform(G.stroke_min_m, G.stroke_max_m, (2, 300_000))
    pa = rng.uniform(-0.3, 0.3, q1.size)
    a = forward(q1, q2, phi_a_rad=pa, insertion_m=0.05, workers=1)
    b = forward(q1, q2, phi_a_rad=pa, insertion_m=0.05, workers=2)
    for name in ("theta_rad", "phi_rad", "tip_m", "pivot_m", "needle_dir", "alpha_rad", "theta3_rad", "gamma0_rad"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_bad_input_raises_value_error_naming_the_parameter():
    with pytest.raises(ValueError, match="q2_m must be finite"):
        forward(0.05, np.nan)
    with pytest.raises(ValueError, match="phi_a_rad must be finite"):
        forward(0.05, 0.05, phi_a_rad=np.inf)
    with pytest.raises(ValueError, match="four-bar cannot close at sample 1"):
        forward([0.05, -0.5], [0.05, 0.5])


def test_link_points_draw_the_same_robot():
    fk = forward([0.03, 0.08], [0.07, 0.02], phi_a_rad=0.2, insertion_m=0.1)
    parts = link_points(fk)
    np.testing.assert_allclose(parts["needle"][:, -1], fk.tip_m, atol=1e-12)
    np.testing.assert_allclose(parts["needle"][:, 1], np.broadcast_to(fk.pivot_m, (2, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(parts["link1"], axis=1), axis=-1)[:, 0], G.link1_m, atol=1e-12)
    arch_r = np.linalg.norm(parts["arch"][..., 1:], axis=-1)
    np.testing.assert_allclose(arch_r, G.arch_radius_m, atol=1e-12)
    assert {"rail1", "rail2", "coupler", "coupler_arm", "handle", "pivot_arm", "link2"} <= parts.keys()


@settings(max_examples=60, deadline=None)
@given(stroke, stroke, arch)
def test_mount_and_world_angles_convert_both_ways(q1, q2, phi_a):
    # compared as axes: theta alone is ill-conditioned near the vertical needle
    fk = forward(q1, q2, phi_a_rad=phi_a)
    world = mount_to_world(fk.theta_rad, fk.phi_rad, phi_a)
    np.testing.assert_allclose(axis_from_angles(*world), -fk.needle_dir, atol=1e-12)
    back = world_to_mount(*world, phi_a)
    np.testing.assert_allclose(axis_from_angles(*back), axis_from_angles(fk.theta_rad, fk.phi_rad), atol=1e-12)
