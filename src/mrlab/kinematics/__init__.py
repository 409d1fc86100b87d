"""Kinematics and workspace of the needle robot: pure numpy functions on arrays.

Frames. World = the arch frame o_o (x along the bed, z up at arch angle 0); the mount
o_0 = D_x(z_a) R_x(phi_a) D_z(R_a) on the arch (Table III's first two rows). The four-bar
rails run along x of o_0; the pivot (skin entry) hangs below it on the pivot arm.

Angles. `theta_rad`, `phi_rad` (azimuth, elevation) describe the needle axis n (pivot ->
handle) in o_0, n = R_z(theta) R_x(phi) e_z: SPECS's formulas applied to the spin-free
needle frame, since the spin gamma0 is unobservable. theta is undefined at the vertical
needle (phi = 0) and wraps at +-pi; alpha, beta (XYZ Euler, regular at the vertical) are
the better control coordinates there. Sagittal/axial angles (G9) are w.r.t. gravity in
the world frame (`sagittal_axial`). Strokes q1, q2 are absolute carriage positions on
the rails, within `stroke_limits()`; logged and commanded q are displacements from
mid-stroke (`mid_stroke_m`): convert with `absolute_stroke` / `displacement_from_mid`, or
use `forward_from_mid`.

API: forward -> FKResult; inverse / inverse_euler / inverse_axis (batched) and
inverse_paper (Algorithm 1); jacobian, jacobian_inverse, theta_sensitivity;
link_points and table3_frames for drawing; workspace maps in `mrlab.kinematics.workspace`.
"""

from mrlab.kinematics.algorithm1 import inverse_paper, solve_gamma0
from mrlab.kinematics.dh import dh_transform, table3_frames
from mrlab.kinematics.fk import (
    FKResult,
    axis_from_angles,
    azimuth_elevation,
    euler_xyz,
    forward,
    forward_from_mid,
    mount_to_world,
    rot_xyz,
    sagittal_axial,
    world_to_mount,
)
from mrlab.kinematics.geometry import (
    Geometry,
    absolute_stroke,
    angle_limits,
    displacement_from_mid,
    load_geometry,
    mid_stroke_m,
    parse_geometry,
    stroke_limits,
)
from mrlab.kinematics.ik import inverse, inverse_axis, inverse_euler, nearest_reachable
from mrlab.kinematics.links import link_points
from mrlab.kinematics.sensitivity import jacobian, jacobian_inverse, theta_sensitivity

__all__ = [
    "FKResult", "Geometry", "absolute_stroke", "angle_limits", "axis_from_angles", "azimuth_elevation",
    "dh_transform", "displacement_from_mid", "euler_xyz", "forward", "forward_from_mid", "inverse",
    "inverse_axis", "inverse_euler", "inverse_paper", "jacobian", "jacobian_inverse", "link_points",
    "load_geometry", "mid_stroke_m",
    "nearest_reachable", "parse_geometry", "rot_xyz", "sagittal_axial", "solve_gamma0",
    "stroke_limits", "table3_frames", "theta_sensitivity", "mount_to_world", "world_to_mount",
]
