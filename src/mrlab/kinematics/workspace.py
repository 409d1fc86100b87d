"""Needle-tip workspace: the K1 density map, K2 liver coverage and the K3 hull check.

K1: tips of a regular grid of configurations (q1, q2 over the strokes, insertion depth,
arch angles) are binned into voxels; density = ln(configurations at a voxel / max).
K2: a liver ellipsoid (AP, LL, CC diameters) centred `depth_m` below the skin entry
point (the pivot); a voxel is reachable when its distance to the pivot is within the
needle and the IK of its direction lands inside the strokes (exact, no sampling holes).
K3: measured needle angles projected on a 10 cm needle must lie in the convex hull of
the reachable tips.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.kinematics.fk import axis_from_angles, forward, sagittal_axial
from mrlab.kinematics.geometry import Geometry, load_geometry
from mrlab.kinematics.ik import inverse_axis


def default_arch_angles(geometry: Geometry | None = None) -> NDArray[np.float64]:
    """The paper's three arch positions (Fig. 3): -20, 0, +20 deg."""
    g = geometry or load_geometry()
    return np.array([-g.arch_rotation_max_rad, 0.0, g.arch_rotation_max_rad])


def _arch_checked(arch_angles_rad: ArrayLike, g: Geometry) -> NDArray[np.float64]:
    arch = np.atleast_1d(np.asarray(arch_angles_rad, dtype=float))
    if arch.ndim != 1 or arch.size == 0 or not np.isfinite(arch).all():
        raise ValueError("arch_angles_rad must be a non-empty 1-D array of finite angles")
    if (np.abs(arch) > g.arch_rotation_max_rad + 1e-12).any():
        raise ValueError(
            f"arch_angles_rad must lie within +-{math.degrees(g.arch_rotation_max_rad):.1f} deg (G8)"
        )
    return arch


def _rotate_x(v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.stack([v[..., 0], c * v[..., 1] - s * v[..., 2], s * v[..., 1] + c * v[..., 2]], axis=-1)


def _pivot_world(g: Geometry, arch: float, z_a_m: float) -> NDArray[np.float64]:
    r = g.pivot_z_m + g.arch_radius_m
    return np.array([z_a_m + g.pivot_x_m, -math.sin(arch) * r, math.cos(arch) * r])


@dataclass(frozen=True)
class WorkspaceMap:
    """Occupied voxels of the tip workspace (sparse): voxel (i, j, k) spans
    origin + voxel * [i, i+1) x [j, j+1) x [k, k+1) in the world frame."""

    voxel_m: float
    origin_m: NDArray[np.float64]  # (3,)
    ijk: NDArray[np.int32]  # (M, 3), sorted by flat index in the `dims` box
    counts: NDArray[np.int64]  # (M,) configurations per voxel
    dims: tuple[int, int, int]  # voxels along x, y, z of the bounding box
    arch_angles_rad: NDArray[np.float64]
    samples: int  # configurations binned

    @property
    def log_density(self) -> NDArray[np.float64]:
        """K1: ln(configurations at the voxel / max over voxels), <= 0."""
        density: NDArray[np.float64] = np.log(self.counts / self.counts.max())
        return density

    def centers(self) -> NDArray[np.float64]:
        return self.origin_m + (self.ijk + 0.5) * self.voxel_m

    @property
    def volume_m3(self) -> float:
        return float(self.ijk.shape[0] * self.voxel_m**3)

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each world point (N, 3) falls in an occupied voxel."""
        pts = np.asarray(points, dtype=float)
        idx = np.floor((pts - self.origin_m) / self.voxel_m).astype(np.int64)
        dims = np.array(self.dims, dtype=np.int64)
        keys = (self.ijk[:, 0].astype(np.int64) * dims[1] + self.ijk[:, 1]) * dims[2] + self.ijk[:, 2]
        inside = ((idx >= 0) & (idx < dims)).all(axis=1)
        probe = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
        pos = np.searchsorted(keys, probe)
        hit = np.zeros(len(pts), dtype=bool)
        ok = inside & (pos < keys.size)
        hit[ok] = keys[pos[ok]] == probe[ok]
        return hit


def reachable_angle_ranges(geometry: Geometry | None = None, n: int = 201) -> dict[str, tuple[float, float]]:
    """The model's needle angle ranges w.r.t. gravity (rad), to compare with G9: sagittal
    over the stroke box with the arch at 0, axial also over the arch's +-limit (G8)."""
    g = geometry or load_geometry()
    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    q1, q2 = _config_grid(g, (g.stroke_max_m - g.stroke_min_m) / (n - 1))
    sag0, ax0 = sagittal_axial(forward(q1, q2, geometry=g).needle_dir)
    lim = g.arch_rotation_max_rad  # the arch turns about the bed axis: axial angle + phi_a
    return {
        "sagittal": (float(sag0.min()), float(sag0.max())),
        "axial": (float(ax0.min()) - lim, float(ax0.max()) + lim),
    }


def _config_grid(g: Geometry, q_step_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n = int(math.floor((g.stroke_max_m - g.stroke_min_m) / q_step_m + 1e-9)) + 1
    q = np.linspace(g.stroke_min_m, g.stroke_min_m + (n - 1) * q_step_m, n)
    q1, q2 = (m.ravel() for m in np.meshgrid(q, q, indexing="ij"))
    return q1, q2


def workspace_map(
    geometry: Geometry | None = None,
    *,
    voxel_m: float = 1e-3,
    arch_angles_rad: ArrayLike | None = None,
    q_step_m: float = 4e-4,
    insertion_step_m: float | None = None,
    z_a_m: float = 0.0,
    workers: int = 2,
) -> WorkspaceMap:
    """K1 map: bin the tips of every (q1, q2, insertion, arch angle) grid configuration.

    q_step_m = 0.4 mm keeps neighbouring tips < 1 mm apart at full insertion; the
    insertion steps by one voxel from 0 to the needle length."""
    g = geometry or load_geometry()
    for name, v in (("voxel_m", voxel_m), ("q_step_m", q_step_m)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    arch = _arch_checked(default_arch_angles(g) if arch_angles_rad is None else arch_angles_rad, g)
    step = voxel_m if insertion_step_m is None else float(insertion_step_m)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"insertion_step_m must be > 0, got {insertion_step_m!r}")
    q1, q2 = _config_grid(g, q_step_m)
    d0 = forward(q1, q2, geometry=g).needle_dir  # world = mount at arch angle 0
    depths = np.arange(0.0, g.needle_length_m + 1e-12, step)
    pivots = [_pivot_world(g, a, z_a_m) for a in arch]
    dirs = [_rotate_x(d0, a) for a in arch]
    lo = np.min([p + np.minimum(0, g.needle_length_m * d.min(0)) for p, d in zip(pivots, dirs)], axis=0)
    hi = np.max([p + np.maximum(0, g.needle_length_m * d.max(0)) for p, d in zip(pivots, dirs)], axis=0)
    origin = np.floor(lo / voxel_m) * voxel_m - voxel_m
    dims = (np.ceil((hi - origin) / voxel_m) + 2).astype(np.int64)
    size = int(np.prod(dims))
    workers = max(1, int(workers))
    # one count array per worker thread, each over every arch angle and a share of depths
    jobs = [[(p, d, depths[k::workers]) for p, d in zip(pivots, dirs)] for k in range(workers)]

    def run(job: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]) -> NDArray[np.int64]:
        counts = np.zeros(size, dtype=np.int64)
        for p, d, ds in job:
            if ds.size == 0:
                continue
            rel = (p - origin) / voxel_m
            dv = d / voxel_m
            for block in np.array_split(ds, max(1, ds.size // 8)):
                b = block[:, None]
                ix = np.floor(rel[0] + b * dv[:, 0]).astype(np.int64)
                iy = np.floor(rel[1] + b * dv[:, 1]).astype(np.int64)
                iz = np.floor(rel[2] + b * dv[:, 2]).astype(np.int64)
                key = (ix * dims[1] + iy) * dims[2] + iz
                counts += np.bincount(key.ravel(), minlength=size)
        return counts

    with ThreadPoolExecutor(max_workers=workers) as pool:
        total = np.zeros(size, dtype=np.int64)
        for c in pool.map(run, jobs):
            total += c
    keys = np.flatnonzero(total)
    ijk = np.stack(np.unravel_index(keys, tuple(dims)), axis=1).astype(np.int32)
    nx, ny, nz = (int(d) for d in dims)
    return WorkspaceMap(voxel_m, origin, ijk, total[keys], (nx, ny, nz), arch,
                        int(q1.size * depths.size * arch.size))


@dataclass(frozen=True)
class Liver:
    """Liver as an ellipsoid (supine: AP vertical, LL lateral y, CC along the bed x),
    centred `depth_m` below the skin entry point; defaults from the paper (K2, K4)."""

    ap_m: float = 0.145
    ll_m: float = 0.185
    cc_m: float = 0.155
    depth_m: float = 0.10

    def __post_init__(self) -> None:
        for name in ("ap_m", "ll_m", "cc_m", "depth_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"liver {name!r} must be > 0, got {v!r}")

    def voxels(self, center_m: NDArray[np.float64], voxel_m: float) -> NDArray[np.float64]:
        """Centres (N, 3) of the voxels of a grid of pitch voxel_m that lie inside."""
        semi = np.array([self.cc_m, self.ll_m, self.ap_m]) / 2
        axes = [np.arange(-s + voxel_m / 2, s, voxel_m) for s in semi]
        gx, gy, gz = np.meshgrid(*axes, indexing="ij")
        inside = (gx / semi[0]) ** 2 + (gy / semi[1]) ** 2 + (gz / semi[2]) ** 2 <= 1.0
        return np.stack([gx[inside], gy[inside], gz[inside]], axis=1) + center_m


def liver_center(liver: Liver, geometry: Geometry | None = None) -> NDArray[np.float64]:
    """World centre of the liver: `depth_m` below the skin entry (pivot, arch at 0 deg)."""
    g = geometry or load_geometry()
    return _pivot_world(g, 0.0, 0.0) - np.array([0.0, 0.0, liver.depth_m], dtype=np.float64)


@dataclass(frozen=True)
class Coverage:
    fraction: float  # reachable share of the liver volume
    per_arch: NDArray[np.float64]  # fraction reachable at each arch angle alone
    arch_angles_rad: NDArray[np.float64]
    liver_voxels: int
    voxel_m: float


def reachable_points(points_m: ArrayLike, arch_angle_rad: float = 0.0, *, z_a_m: float = 0.0,
                     geometry: Geometry | None = None) -> NDArray[np.bool_]:
    """Whether the needle tip can reach each world point (N, 3) at one arch angle (exact IK)."""
    g = geometry or load_geometry()
    pts = np.asarray(points_m, dtype=float)
    v = _rotate_x(pts - _pivot_world(g, arch_angle_rad, z_a_m), -arch_angle_rad)  # mount frame
    dist = np.sqrt((v * v).sum(axis=1))
    near = (dist <= g.needle_length_m) & (dist > 1e-9) & (v[:, 2] < 0)
    out = np.zeros(len(pts), dtype=bool)
    if near.any():
        axis = -v[near] / dist[near, None]
        q1, _ = inverse_axis(axis, geometry=g, on_unreachable="nan")
        out[near] = np.isfinite(q1)
    out[dist <= 1e-9] = True  # the pivot itself
    return out


def liver_coverage(
    geometry: Geometry | None = None,
    *,
    liver: Liver | None = None,
    arch_angles_rad: ArrayLike = (0.0,),
    voxel_m: float = 1e-3,
) -> Coverage:
    """K2: share of the liver volume the needle tip reaches (union over arch angles)."""
    g = geometry or load_geometry()
    lv = liver or Liver()
    if not (math.isfinite(voxel_m) and voxel_m > 0):
        raise ValueError(f"voxel_m must be > 0, got {voxel_m!r}")
    arch = _arch_checked(arch_angles_rad, g)
    pts = lv.voxels(liver_center(lv, g), voxel_m)
    hit = np.zeros(len(pts), dtype=bool)
    per = []
    for a in arch:
        r = reachable_points(pts, float(a), geometry=g)
        per.append(r.mean())
        hit |= r
    return Coverage(float(hit.mean()), np.array(per), arch, len(pts), voxel_m)


def workspace_hull_points(geometry: Geometry | None = None, *, arch_angle_rad: float = 0.0,
                          depth_m: float | None = None, n: int = 41) -> NDArray[np.float64]:
    """Reachable tip points (world) at one arch angle: the pivot and the tips at full depth
    over the stroke box; their convex hull is the reachable set's hull (K3)."""
    g = geometry or load_geometry()
    depth = g.needle_length_m if depth_m is None else float(depth_m)
    q = np.linspace(g.stroke_min_m, g.stroke_max_m, n)
    q1, q2 = (m.ravel() for m in np.meshgrid(q, q, indexing="ij"))
    fk = forward(q1, q2, phi_a_rad=arch_angle_rad, insertion_m=depth, geometry=g)
    return np.vstack([fk.pivot_m.reshape(-1, 3)[:1], fk.tip_m])


@dataclass(frozen=True)
class HullCheck:
    inside: NDArray[np.bool_]  # (N,)
    margin_m: NDArray[np.float64]  # (N,) distance inside the hull (> 0) or outside (< 0)
    points_m: NDArray[np.float64]  # (N, 3) the projected needle points

    @property
    def all_inside(self) -> bool:
        return bool(self.inside.all())


def hull_check(theta_rad: ArrayLike, phi_rad: ArrayLike, *, arch_angle_rad: float = 0.0, needle_m: float = 0.10,
               geometry: Geometry | None = None, tol_m: float = 1e-9) -> HullCheck:
    """K3: project measured needle angles (mount frame) on a `needle_m` needle from the
    pivot and test each point against the convex hull of the reachable tips (full needle)."""
    g = geometry or load_geometry()
    theta, phi = np.broadcast_arrays(np.atleast_1d(np.asarray(theta_rad, float)), np.atleast_1d(np.asarray(phi_rad, float)))
    if not (np.isfinite(theta).all() and np.isfinite(phi).all()):
        raise ValueError("theta_rad and phi_rad must be finite")
    if not (0 < needle_m <= g.needle_length_m):
        raise ValueError(f"needle_m must be in (0, {g.needle_length_m}] m, got {needle_m!r}")
    from scipy.spatial import (
        ConvexHull,  # deferred: start-up time (issue 19), loads scipy only when used; imported here: scipy.spatial takes ~1 s to load
    )

    axis = axis_from_angles(theta.ravel(), phi.ravel())
    pts = _pivot_world(g, arch_angle_rad, 0.0) + needle_m * _rotate_x(-axis, arch_angle_rad)
    hull = ConvexHull(workspace_hull_points(g, arch_angle_rad=arch_angle_rad))
    # facet equations: normal . x + offset <= 0 inside
    dist = pts @ hull.equations[:, :3].T + hull.equations[:, 3]
    margin = -dist.max(axis=1)
    return HullCheck(margin >= -tol_m, margin, pts)
