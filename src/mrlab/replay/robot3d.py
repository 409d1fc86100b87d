"""Robot drawing for the 3D view: arch, four-bar links, pivot arm, needle and tip posed
by the forward kinematics (`mrlab.kinematics`) at each (decimated) sample. Pure numpy:
arrays of polylines and points in metres, world frame of the kinematics (x along the
bed, z up)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mrlab.kinematics import absolute_stroke, forward, load_geometry
from mrlab.kinematics.dh import table3_frames

# Table III frames drawn as polylines, each from the mount o_0 or frame 5 outwards.
CHAINS: dict[str, tuple[str, ...]] = {
    "four-bar arm 1": ("o_0",) + tuple(f"arm1_{k}" for k in range(1, 8)),
    "four-bar arm 2": ("o_0",) + tuple(f"arm2_{k}" for k in range(1, 8)),
    "pivot chain": ("5", "6", "7", "8"),
    "pivot arm": ("8", "9", "10", "11", "12", "13", "14"),
}
STRIP_POINTS = max(len(c) for c in CHAINS.values())


@dataclass
class RobotPoses:
    """Drawing of the robot at n instants: `links` (n, chains, STRIP_POINTS, 3) padded
    polylines, `needle` (n, 2, 3) handle-to-tip segment, `pivot` and `tip` (n, 3)."""

    t_s: np.ndarray
    links: np.ndarray
    needle: np.ndarray
    pivot: np.ndarray
    tip: np.ndarray
    theta_rad: np.ndarray | None = None  # needle azimuth / elevation of each pose (FK)
    phi_rad: np.ndarray | None = None
    clipped: int = 0  # samples whose strokes were clipped onto the rails
    notes: list[str] = field(default_factory=list)
    nonfinite: int = 0  # samples left out: a stroke was not finite


def pose_notes(clipped: int, posed: int, nonfinite: int, geometry=None) -> list[str]:
    """What a reader of the 3D view should know: poses clipped onto the rails, samples
    left out (counts over the poses drawn, for one block or a whole run)."""
    g = geometry or load_geometry()
    notes = []
    if clipped:
        notes.append(f"3D robot: {clipped} of {posed} poses had strokes beyond the rails "
                     f"[{g.stroke_min_m:.3f}, {g.stroke_max_m:.3f}] m and were clipped")
    if nonfinite:
        notes.append(f"3D robot: {nonfinite} samples with non-finite strokes left out")
    return notes


def robot_poses(t_s, q1_m, q2_m, z_m=None, *, geometry=None) -> RobotPoses:
    """Forward kinematics of the slave strokes, as drawable polylines. Strokes beyond the
    rail ends are clipped to them (counted in `clipped`), since the four-bar cannot be
    posed outside its assembly region; `z_m` (needle advance past the pivot) is clipped
    to [0, needle length]."""
    g = geometry or load_geometry()
    t = np.asarray(t_s, dtype=np.float64)
    q1 = absolute_stroke(np.asarray(q1_m, dtype=np.float64), g)  # topics log q from mid-stroke
    q2 = absolute_stroke(np.asarray(q2_m, dtype=np.float64), g)
    if not (t.shape == q1.shape == q2.shape and t.ndim == 1):
        raise ValueError(f"t_s, q1_m, q2_m must be 1-D of one length, got {t.shape}, {q1.shape}, {q2.shape}")
    ok = np.isfinite(q1) & np.isfinite(q2)
    if z_m is None:
        ins = np.zeros_like(q1)
    else:
        ins = np.asarray(z_m, dtype=np.float64)
        if ins.shape != t.shape:
            raise ValueError(f"z_m must have the shape of t_s {t.shape}, got {ins.shape}")
        ok &= np.isfinite(ins)
        ins = np.clip(np.where(np.isfinite(ins), ins, 0.0), 0.0, g.needle_length_m)
    t, q1, q2, ins = t[ok], q1[ok], q2[ok], ins[ok]
    lo, hi = g.stroke_min_m, g.stroke_max_m
    clipped = int(np.count_nonzero((q1 < lo) | (q1 > hi) | (q2 < lo) | (q2 > hi)))
    q1, q2 = np.clip(q1, lo, hi), np.clip(q2, lo, hi)
    nonfinite = int((~ok).sum())
    notes = pose_notes(clipped, t.size, nonfinite, g)
    fk = forward(q1, q2, insertion_m=ins, geometry=g)
    frames = table3_frames(fk, g)
    n = t.size
    links = np.empty((n, len(CHAINS), STRIP_POINTS, 3))
    for i, names in enumerate(CHAINS.values()):
        pts = np.stack([frames[k][..., :3, 3] for k in names], axis=1)
        links[:, i, : len(names)] = pts
        links[:, i, len(names) :] = pts[:, -1:, :]  # pad with the last point
    def per_sample(a, width: int) -> np.ndarray:
        return np.broadcast_to(np.asarray(a, dtype=np.float64), (n, width) if width else (n,))

    pivot = per_sample(fk.pivot_m, 3)
    tip = per_sample(fk.tip_m, 3)
    direction = per_sample(fk.needle_dir, 3)
    handle = pivot - per_sample(fk.slide_m, 0)[:, None] * direction
    needle = np.stack([handle, tip], axis=1)
    return RobotPoses(t, links, needle, pivot, tip, per_sample(fk.theta_rad, 0).copy(), per_sample(fk.phi_rad, 0).copy(),
                      clipped, notes, nonfinite)


def arch_points(geometry=None, n: int = 65) -> np.ndarray:
    """The arch (radius R_a, G1) as a half circle over the bed in the plane x = 0, (n, 3)."""
    g = geometry or load_geometry()
    a = np.linspace(-np.pi / 2, np.pi / 2, n)
    return np.stack([np.zeros(n), -np.sin(a) * g.arch_radius_m, np.cos(a) * g.arch_radius_m], axis=1)
