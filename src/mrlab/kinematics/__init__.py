"""Kinematics and workspace of the needle robot: pure numpy functions on arrays.

Frames: world = arch frame (x along the bed, z up at arch angle 0); mount o_0 on the
arch. Needle angles theta (azimuth), phi (elevation), alpha, beta, gamma0 are in o_0;
sagittal/axial angles (G9) are w.r.t. gravity in the world frame.
"""

from mrlab.kinematics.algorithm1 import inverse_paper, solve_gamma0
from mrlab.kinematics.dh import dh_transform, table3_frames
from mrlab.kinematics.fk import (
    FKResult,
    axis_from_angles,
    azimuth_elevation,
    euler_xyz,
    forward,
    rot_xyz,
    sagittal_axial,
)
from mrlab.kinematics.geometry import Geometry, angle_limits, load_geometry, parse_geometry, stroke_limits
from mrlab.kinematics.ik import inverse, inverse_axis, inverse_euler, nearest_reachable
from mrlab.kinematics.sensitivity import jacobian, jacobian_inverse, theta_sensitivity
from mrlab.kinematics.links import link_points

__all__ = [
    "FKResult", "Geometry", "angle_limits", "axis_from_angles", "azimuth_elevation",
    "dh_transform", "euler_xyz", "forward", "inverse", "inverse_axis", "inverse_euler",
    "inverse_paper", "jacobian", "jacobian_inverse", "link_points", "load_geometry",
    "nearest_reachable", "parse_geometry", "rot_xyz", "sagittal_axial", "solve_gamma0",
    "stroke_limits", "table3_frames", "theta_sensitivity",
]
