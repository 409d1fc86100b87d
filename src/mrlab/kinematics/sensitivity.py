"""Jacobian of the needle angles w.r.t. the strokes, its inverse (T^-1 ~ IK) and the
sensitivity of theta to the differential stroke q1 - q2.

Central differences on the closed-form FK (h = 1 um): the FK is smooth over the stroke
box, so the truncation error is ~1e-12 relative; the rounding error ~1e-10 relative.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.kinematics.fk import FKResult, forward
from mrlab.kinematics.geometry import Geometry, load_geometry

_H_M = 1e-6
_ANGLES = ("theta_phi", "alpha_beta")


def _angles(fk: FKResult, angles: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if angles == "theta_phi":
        return fk.theta_rad, fk.phi_rad
    return fk.alpha_rad, fk.beta_rad


def _wrap(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.mod(x + np.pi, 2 * np.pi) - np.pi


def jacobian(q1_m: ArrayLike, q2_m: ArrayLike, *, angles: str = "theta_phi",
             geometry: Geometry | None = None) -> NDArray[np.float64]:
    """d(theta, phi)/d(q1, q2) in rad/m, shape (..., 2, 2): [[dth/dq1, dth/dq2], [dph/dq1, dph/dq2]].

    angles='alpha_beta' gives d(alpha, beta)/d(q1, q2) instead: regular at the vertical
    needle, where azimuth theta is undefined and d(theta, phi)/dq is singular."""
    if angles not in _ANGLES:
        raise ValueError(f"angles must be one of {_ANGLES}, got {angles!r}")
    g = geometry or load_geometry()
    q1, q2 = np.broadcast_arrays(np.asarray(q1_m, dtype=float), np.asarray(q2_m, dtype=float))
    h = _H_M
    cols = []
    for d1, d2 in ((h, 0.0), (0.0, h)):
        a_p, b_p = _angles(forward(q1 + d1, q2 + d2, geometry=g), angles)
        a_m, b_m = _angles(forward(q1 - d1, q2 - d2, geometry=g), angles)
        cols.append((_wrap(a_p - a_m) / (2 * h), (b_p - b_m) / (2 * h)))
    jac = np.empty(q1.shape + (2, 2))
    jac[..., 0, 0], jac[..., 1, 0] = cols[0]
    jac[..., 0, 1], jac[..., 1, 1] = cols[1]
    return jac


def jacobian_inverse(q1_m: ArrayLike, q2_m: ArrayLike, *, angles: str = "theta_phi",
                     geometry: Geometry | None = None) -> NDArray[np.float64]:
    """d(q1, q2)/d(angles) in m/rad, (..., 2, 2): the linear T^-1 the angle compensator
    applies to its angle-domain correction. Raises ValueError where the map is singular."""
    jac = jacobian(q1_m, q2_m, angles=angles, geometry=geometry)
    det = jac[..., 0, 0] * jac[..., 1, 1] - jac[..., 0, 1] * jac[..., 1, 0]
    scale = np.abs(jac).max(axis=(-2, -1)) ** 2
    if not (np.abs(det) > 1e-9 * scale).all():
        raise ValueError(
            f"q1_m/q2_m: the {angles} Jacobian is singular at some samples "
            "(theta is undefined at the vertical needle; use angles='alpha_beta')"
        )
    inv = np.empty_like(jac)
    inv[..., 0, 0], inv[..., 1, 1] = jac[..., 1, 1] / det, jac[..., 0, 0] / det
    inv[..., 0, 1], inv[..., 1, 0] = -jac[..., 0, 1] / det, -jac[..., 1, 0] / det
    return inv


def theta_sensitivity(q1_m: ArrayLike, q2_m: ArrayLike, *, angles: str = "theta_phi",
                      geometry: Geometry | None = None) -> NDArray[np.float64]:
    """d(theta)/d(q1 - q2) at constant q1 + q2 (rad/m): the differential mode's gain."""
    jac = jacobian(q1_m, q2_m, angles=angles, geometry=geometry)
    return 0.5 * (jac[..., 0, 0] - jac[..., 0, 1])
