"""`mrlab workspace`: the K1 needle-tip density map, K2 liver coverage, optional Rerun view.

Writes the sparse voxel map to an .npz (origin_m, voxel_m, dims, ijk, counts,
log_density, arch_angles_rad) and, with --rrd, a Rerun recording: the occupied voxels as
points coloured by log density, with the arch, the robot and the needle as line strips.
All rr.* code lives here; the kinematics core stays pure.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("workspace", help="needle-tip workspace map (K1) and liver coverage (K2)")
    p.add_argument("--out", type=Path, help="write the voxel map to this .npz")
    p.add_argument("--rrd", type=Path, help="also write a Rerun recording of the map")
    p.add_argument("--voxel-mm", type=float, default=1.0, help="voxel size (default 1 mm, K1)")
    p.add_argument("--q-step-mm", type=float, default=0.4, help="stroke grid step (default 0.4 mm)")
    p.add_argument("--arch-deg", type=float, nargs="+", default=None,
                   help="arch angles (default -20 0 20, the paper's Fig. 3)")
    p.add_argument("--arch-sweep-deg", type=float, default=None, metavar="STEP",
                   help="instead, sweep the arch over +-20 deg (G8) in steps of STEP deg")
    p.add_argument("--coverage-voxel-mm", type=float, default=1.0, help="liver grid for K2")
    p.add_argument("--geometry", type=Path, help="geometry TOML (default: the package's)")
    p.set_defaults(func=run)


def _colors(log_density: np.ndarray) -> np.ndarray:
    """RGBA uint8 from ln density (<= 0): dark blue (rare) to yellow (most configurations)."""
    lo = float(log_density.min()) if log_density.size else -1.0
    t = np.clip(1.0 - log_density / (lo if lo < 0 else -1.0), 0.0, 1.0)[:, None]
    stops = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float)
    pos = t[:, 0] * (len(stops) - 1)
    i = np.minimum(pos.astype(int), len(stops) - 2)
    f = (pos - i)[:, None]
    rgb = stops[i] * (1 - f) + stops[i + 1] * f
    return np.hstack([rgb, np.full((len(rgb), 1), 255.0)]).astype(np.uint8)


def write_rrd(path: Path, wmap, geometry) -> None:
    import rerun as rr

    from mrlab.kinematics import forward, link_points
    from mrlab.kinematics.workspace import Liver, liver_center

    rec = rr.RecordingStream("mrlab_workspace")
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/workspace/tips",
        rr.Points3D(wmap.centers(), colors=_colors(wmap.log_density), radii=0.5 * wmap.voxel_m),
        static=True,
    )
    liver = Liver()
    rec.log(
        "world/liver",
        rr.Ellipsoids3D(centers=[liver_center(liver, geometry)], half_sizes=[[liver.cc_m / 2, liver.ll_m / 2, liver.ap_m / 2]],
                        colors=[[150, 60, 40]], fill_mode=rr.components.FillMode.MajorWireframe),
        static=True,
    )
    q_mid = 0.5 * (geometry.stroke_min_m + geometry.stroke_max_m)
    for a in wmap.arch_angles_rad:
        fk = forward(q_mid, q_mid, phi_a_rad=float(a), insertion_m=geometry.needle_length_m, geometry=geometry)
        parts = link_points(fk, geometry)
        name = f"world/robot/arch_{math.degrees(a):.0f}deg"
        rec.log(f"{name}/arch", rr.LineStrips3D([parts["arch"]], colors=[[160, 160, 160]], radii=0.002), static=True)
        body = [parts[k] for k in ("rail1", "rail2", "link1", "link2", "coupler", "coupler_arm", "handle", "pivot_arm")]
        rec.log(f"{name}/mechanism", rr.LineStrips3D(body, colors=[[90, 140, 220]], radii=0.0015), static=True)
        rec.log(f"{name}/needle", rr.LineStrips3D([parts["needle"]], colors=[[230, 60, 60]], radii=0.001), static=True)
    rec.flush()
    rec.disconnect()


def run(args: argparse.Namespace) -> int:
    from mrlab.kinematics import load_geometry
    from mrlab.kinematics.workspace import default_arch_angles, liver_coverage, workspace_map

    g = load_geometry(args.geometry)
    if args.arch_sweep_deg is not None:
        if not args.arch_sweep_deg > 0:
            raise ValueError(f"--arch-sweep-deg must be > 0, got {args.arch_sweep_deg}")
        limit = math.degrees(g.arch_rotation_max_rad)
        arch = np.radians(np.linspace(-limit, limit, int(round(2 * limit / args.arch_sweep_deg)) + 1))
    elif args.arch_deg is None:
        arch = default_arch_angles(g)
    else:
        arch = np.radians(args.arch_deg)
    t0 = time.perf_counter()
    wmap = workspace_map(g, voxel_m=args.voxel_mm * 1e-3, q_step_m=args.q_step_mm * 1e-3, arch_angles_rad=arch)
    t_map = time.perf_counter() - t0
    print(
        f"workspace map: {wmap.samples:,} configurations, {wmap.ijk.shape[0]:,} voxels of "
        f"{args.voxel_mm:g} mm ({wmap.volume_m3 * 1e6:.0f} cm^3), arch "
        f"{', '.join(f'{math.degrees(a):+.0f}' for a in arch)} deg, {t_map:.1f} s"
    )
    t0 = time.perf_counter()
    cov = liver_coverage(g, arch_angles_rad=arch, voxel_m=args.coverage_voxel_mm * 1e-3)
    per = ", ".join(f"{math.degrees(a):+.0f} deg {100 * f:.1f} %" for a, f in zip(arch, cov.per_arch))
    print(
        f"liver coverage (K2, paper 33.3-50 %): {100 * cov.fraction:.1f} % of {cov.liver_voxels:,} "
        f"voxels over the arch angles ({per}), {time.perf_counter() - t0:.1f} s"
    )
    if args.out:
        np.savez_compressed(
            args.out, origin_m=wmap.origin_m, voxel_m=wmap.voxel_m, dims=np.array(wmap.dims),
            ijk=wmap.ijk, counts=wmap.counts, log_density=wmap.log_density,
            arch_angles_rad=wmap.arch_angles_rad,
        )
        print(f"wrote {args.out}")
    if args.rrd:
        write_rrd(args.rrd, wmap, g)
        print(f"wrote {args.rrd}")
    return 0
