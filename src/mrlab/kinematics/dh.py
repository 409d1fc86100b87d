"""Modified-DH chain product and the paper's Table III chains built from it.

`dh_transform(alpha, a, theta, d)` = R_x(alpha) D_x(a) R_z(theta) D_z(d), vectorised.
`table3_frames(fk, geometry)` multiplies the rows of Table III link by link; the forward
kinematics are checked against it (both four-bar chains must meet at frame 5 and the
loop through the pivot must return to o_0). Two rows are corrected, see `_closure_rows`.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.kinematics.fk import FKResult
from mrlab.kinematics.geometry import Geometry, load_geometry

_Q = np.pi / 2
_Row = tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]  # (alpha, a, theta, d) of one Table III row


def dh_transform(alpha: ArrayLike, a: ArrayLike, theta: ArrayLike, d: ArrayLike) -> NDArray[np.float64]:
    """Homogeneous ^{i-1}_i T = R_x(alpha) D_x(a) R_z(theta) D_z(d), shape (..., 4, 4)."""
    alpha, a, theta, d = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (alpha, a, theta, d)))
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    t = np.zeros(alpha.shape + (4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 0, 3] = ct, -st, a
    t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = ca * st, ca * ct, -sa, -sa * d
    t[..., 2, 0], t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = sa * st, sa * ct, ca, ca * d
    t[..., 3, 3] = 1.0
    return t


def chain(base: NDArray[np.float64], rows: Iterable[_Row]) -> list[NDArray[np.float64]]:
    """Frames base @ T_1, base @ T_1 @ T_2, ... for rows of (alpha, a, theta, d)."""
    frames = []
    t = base
    for row in rows:
        t = t @ dh_transform(*row)
        frames.append(t)
    return frames


def _world_rows(fk: FKResult, g: Geometry) -> list[_Row]:
    return [(0.0, fk.z_a_m, 0.0, 0.0), (fk.phi_a_rad, 0.0, 0.0, g.arch_radius_m)]


def _arm_rows(fk: FKResult, g: Geometry, arm: int) -> list[_Row]:
    half = 0.5 * g.rail_separation_m
    if arm == 1:
        return [
            (_Q, -g.rail_offset_m, 0.0, half),
            (-_Q, 0.0, _Q, g.plane_offset_m),
            (_Q, 0.0, 0.0, fk.q1_m),
            (-_Q, 0.0, -_Q + fk.theta1_rad, 0.0),
            (0.0, g.link1_m, g.coupler_angle_rad, 0.0),
            (0.0, 0.5 * g.coupler_m, -_Q, 0.0),
            (0.0, g.coupler_arm_m, 0.0, 0.0),
        ]
    return [
        (_Q, -g.rail_offset_m, 0.0, -half),
        (-_Q, 0.0, _Q, g.plane_offset_m),
        (_Q, 0.0, 0.0, fk.q2_m),
        (-_Q, 0.0, -_Q - fk.theta2_rad, 0.0),
        (0.0, g.link2_m, -fk.theta3_rad, 0.0),
        (0.0, 0.5 * g.coupler_m, _Q, 0.0),
        (0.0, g.coupler_arm_m, 0.0, 0.0),
    ]


def _pivot_rows(fk: FKResult, g: Geometry) -> list[_Row]:
    return [
        (-_Q, 0.0, fk.phi2_rad, 0.0),
        (_Q + fk.phi3_rad, g.handle_offset_m, 0.0, 0.0),
        (0.0, 0.0, 0.0, -fk.slide_m),
    ]


def _closure_rows(fk: FKResult, g: Geometry) -> list[_Row]:
    """Frames 9-14 back to o_0. Corrected: the paper's rows 9-11 (180/gamma0, -90/beta,
    -90-alpha) turn beta and gamma0 about one axis; these give R_x(alpha) R_y(beta)
    R_z(gamma0) for frame 8, the XYZ needle angles of the FK appendix."""
    return [
        (0.0, 0.0, -fk.gamma0_rad, 0.0),
        (-_Q, 0.0, -fk.beta_rad, 0.0),
        (_Q - fk.alpha_rad, 0.0, 0.0, 0.0),
        (-_Q, 0.0, g.pivot_arm_angle_rad, 0.0),
        (0.0, -g.pivot_arm_m, -g.pivot_arm_angle_rad, 0.0),
        (_Q, 0.0, 0.0, 0.0),
    ]


def table3_frames(fk: FKResult, geometry: Geometry | None = None) -> dict[str, NDArray[np.float64]]:
    """World transforms (..., 4, 4) of the named Table III frames for the FK's variables.

    Keys: 'o_0' mount, 'arm1_k' / 'arm2_k' (k = 1..7 rows of each four-bar chain, 7 is
    frame 5), '5' (= arm 1's), '6', '7', '8' (needle frame at the pivot), 'tip', and
    '9'..'14' (14 closes the loop and must equal 'o_0').
    """
    g = geometry or load_geometry()
    eye = np.broadcast_to(np.eye(4), fk.shape + (4, 4))
    o_o, o_0 = chain(eye, _world_rows(fk, g))
    frames = {"o_o": o_o, "o_0": o_0}
    for arm in (1, 2):
        for k, t in enumerate(chain(o_0, _arm_rows(fk, g, arm)), start=1):
            frames[f"arm{arm}_{k}"] = t
    frames["5"] = frames["arm1_7"]
    for name, t in zip(("6", "7", "8"), chain(frames["5"], _pivot_rows(fk, g))):
        frames[name] = t
    frames["tip"] = frames["8"] @ dh_transform(0.0, 0.0, 0.0, -fk.insertion_m)
    for name, t in zip(("9", "10", "11", "12", "13", "14"), chain(frames["8"], _closure_rows(fk, g))):
        frames[name] = t
    return frames
