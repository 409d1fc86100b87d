"""The forward kinematics as a lookup table, one for the whole project's fast paths: the
simulated IMU (block and per-cycle), the C3 angle compensation (intended angles and the
Jacobian T for T^-1 ~ IK) in the offline runner and in live sessions.

Why a table: one scalar FK costs 300-900 us, too much for a 1 kHz cycle. The needle
quaternion and the Jacobian d(theta, phi)/d(q1, q2) (`mrlab.kinematics.jacobian`, the one
Jacobian) are tabulated once on a 0.5 mm grid of displacements from mid-stroke and
interpolated bilinearly (the Jacobian on a 1 mm grid); theta and phi come from the interpolated quaternion's needle
axis as `mrlab.kinematics.forward` computes them (theta = atan2(R13, -R23),
phi = atan2(hypot(R13, R23), R33)). Accuracy against the exact FK: tests/sim/test_fktable.py.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np

from mrlab.kinematics import absolute_stroke, displacement_from_mid, forward_from_mid, jacobian, stroke_limits

GRID_M = 0.5e-3
JAC_GRID_M = 1e-3  # the Jacobian is smoother than the angles: a coarser grid, a quarter of the FK calls


def rotation_to_quaternion(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    w = np.sqrt(np.maximum(0.0, 1 + m00 + m11 + m22)) / 2
    x = np.copysign(np.sqrt(np.maximum(0.0, 1 + m00 - m11 - m22)) / 2, r[..., 2, 1] - r[..., 1, 2])
    y = np.copysign(np.sqrt(np.maximum(0.0, 1 - m00 + m11 - m22)) / 2, r[..., 0, 2] - r[..., 2, 0])
    z = np.copysign(np.sqrt(np.maximum(0.0, 1 - m00 - m11 + m22)) / 2, r[..., 1, 0] - r[..., 0, 1])
    q = np.stack([w, x, y, z], axis=-1)
    out: np.ndarray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def quaternion_angles(w: Any, x: Any, y: Any, z: Any) -> tuple[Any, Any]:
    """(theta, phi) of the needle axis (third column of R) of quaternion(s) (w, x, y, z)."""
    r13 = 2 * (x * z + w * y)
    r23 = 2 * (y * z - w * x)
    r33 = 1 - 2 * (x * x + y * y)
    return np.arctan2(r13, -r23), np.arctan2(np.hypot(r13, r23), r33)


class FKTable:
    """Quaternion (w, x, y, z) and Jacobian (J11, J12, J21, J22) of the needle on a regular
    (q1, q2) grid of displacements from mid-stroke over the whole stroke; scalar lookups
    (`pose`, `angles_and_jacobian`) for per-cycle code and vectorised ones (`poses`)."""

    def __init__(self, step_m: float = GRID_M, jac_step_m: float = JAC_GRID_M) -> None:
        lo, hi = (displacement_from_mid(v) for v in stroke_limits())
        self.lo, self.step = float(lo), float(step_m)
        self.n = int(math.ceil((hi - lo) / step_m)) + 1
        g = self.lo + step_m * np.arange(self.n)
        q1, q2 = np.meshgrid(g, g, indexing="ij")
        self.data = rotation_to_quaternion(forward_from_mid(q1, q2).rotation())  # (n, n, 4)
        self._rows = self.data.tolist()  # nested lists: scalar indexing several times faster than numpy's
        self.jstep = float(jac_step_m)
        self.nj = int(math.ceil((hi - lo) / jac_step_m)) + 1
        gj = self.lo + jac_step_m * np.arange(self.nj)
        j1, j2 = np.meshgrid(gj, gj, indexing="ij")
        self.jac = jacobian(absolute_stroke(j1), absolute_stroke(j2)).reshape(self.nj, self.nj, 4)
        self._jrows = self.jac.tolist()

    def _interp(self, rows: list[list[list[float]]], n: int, step: float, q1_m: float, q2_m: float) -> list[float]:
        fx = (q1_m - self.lo) / step
        fy = (q2_m - self.lo) / step
        i = min(max(int(fx), 0), n - 2)
        j = min(max(int(fy), 0), n - 2)
        ax, ay = min(max(fx - i, 0.0), 1.0), min(max(fy - j, 0.0), 1.0)
        r0, r1 = rows[i], rows[i + 1]
        a, b, c, d = r0[j], r1[j], r0[j + 1], r1[j + 1]
        w00, w10, w01, w11 = (1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay
        return [w00 * a[k] + w10 * b[k] + w01 * c[k] + w11 * d[k] for k in range(4)]

    def pose(self, q1_m: float, q2_m: float) -> tuple[float, float, float, float, float, float]:
        """(qw, qx, qy, qz, theta, phi) of the needle at displacements (q1, q2) from mid-stroke."""
        w, x, y, z = self._interp(self._rows, self.n, self.step, q1_m, q2_m)
        nrm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
        r13 = 2 * (x * z + w * y)
        r23 = 2 * (y * z - w * x)
        r33 = 1 - 2 * (x * x + y * y)
        return w, x, y, z, math.atan2(r13, -r23), math.atan2(math.hypot(r13, r23), r33)

    def angles(self, q1_m: float, q2_m: float) -> tuple[float, float]:
        p = self.pose(q1_m, q2_m)
        return p[4], p[5]

    def angles_and_jacobian(self, q1_m: float, q2_m: float) -> tuple[tuple[float, float], np.ndarray]:
        """((theta, phi), J) at displacements from mid-stroke; J = d(theta, phi)/d(q1, q2), 2x2, rad/m."""
        j11, j12, j21, j22 = self._interp(self._jrows, self.nj, self.jstep, q1_m, q2_m)
        return self.angles(q1_m, q2_m), np.array([[j11, j12], [j21, j22]])

    def forward(self, q1_m: float, q2_m: float) -> tuple[float, float]:
        return self.angles(q1_m, q2_m)

    def poses(self, q1_m: np.ndarray, q2_m: np.ndarray) -> np.ndarray:
        """Vectorised `pose`: (..., 6) of (qw, qx, qy, qz, theta, phi)."""
        fx = (np.asarray(q1_m, dtype=float) - self.lo) / self.step
        fy = (np.asarray(q2_m, dtype=float) - self.lo) / self.step
        i = np.clip(fx.astype(np.int64), 0, self.n - 2)
        j = np.clip(fy.astype(np.int64), 0, self.n - 2)
        ax = np.clip(fx - i, 0.0, 1.0)[..., None]
        ay = np.clip(fy - j, 0.0, 1.0)[..., None]
        d = self.data
        q = (1 - ax) * (1 - ay) * d[i, j] + ax * (1 - ay) * d[i + 1, j] + (1 - ax) * ay * d[i, j + 1] + ax * ay * d[i + 1, j + 1]
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        th, ph = quaternion_angles(q[..., 0], q[..., 1], q[..., 2], q[..., 3])
        return np.concatenate([q, th[..., None], ph[..., None]], axis=-1)


@lru_cache(maxsize=1)
def fk_table() -> FKTable:
    """The process's table (built once, ~0.5 s)."""
    return FKTable()
