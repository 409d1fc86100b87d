"""Polylines of the robot for drawing (arch, rails, four-bar, handle, needle, pivot arm).

Built from the Table III frame chain, so a drawing is as trustworthy as the DH check.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mrlab.kinematics.dh import table3_frames
from mrlab.kinematics.fk import FKResult
from mrlab.kinematics.geometry import Geometry, load_geometry


def _origin(t: NDArray[np.float64]) -> NDArray[np.float64]:
    return t[..., :3, 3]


def _apply(t: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """World points of mount-frame points pts (k, 3) under transforms t (..., 4, 4)."""
    out: NDArray[np.float64] = np.einsum("...ij,kj->...ki", t[..., :3, :3], pts) + t[..., None, :3, 3]
    return out


def link_points(fk: FKResult, geometry: Geometry | None = None, arch_points: int = 61) -> dict[str, NDArray[np.float64]]:
    """World polylines, each of shape fk.shape + (k, 3), keyed by part name."""
    g = geometry or load_geometry()
    f = table3_frames(fk, g)
    half = 0.5 * g.rail_separation_m
    rail = np.array([[-g.rail_offset_m, 0.0, g.plane_offset_m], [g.rail_length_m - g.rail_offset_m, 0.0, g.plane_offset_m]])
    b1, p1, c, fr = (_origin(f[f"arm1_{k}"]) for k in (4, 5, 6, 7))
    b2, p2 = _origin(f["arm2_4"]), _origin(f["arm2_5"])
    t = np.linspace(-np.pi / 2, np.pi / 2, arch_points)
    arc = np.stack([np.zeros_like(t), -g.arch_radius_m * np.sin(t), g.arch_radius_m * np.cos(t)], axis=-1)
    arch = _apply(f["o_o"], arc)

    def stack(*pts: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.stack(pts, axis=-2)

    return {
        "arch": arch,
        "rail1": _apply(f["o_0"], rail + [0.0, -half, 0.0]),
        "rail2": _apply(f["o_0"], rail + [0.0, half, 0.0]),
        "link1": stack(b1, p1),
        "link2": stack(b2, p2),
        "coupler": stack(p1, c, p2),
        "coupler_arm": stack(c, fr),
        "handle": stack(fr, _origin(f["7"])),
        "needle": stack(_origin(f["7"]), _origin(f["8"]), _origin(f["tip"])),
        "pivot_arm": stack(_origin(f["o_0"]), _origin(f["8"])),
    }
