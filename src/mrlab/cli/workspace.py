"""`mrlab workspace`: the K1 needle-tip density map, K2 liver coverage, optional Rerun view.

Writes the sparse voxel map to an .npz (origin_m, voxel_m, dims, ijk, counts,
log_density, arch_angles_rad) and, with --rrd, a Rerun recording: the occupied voxels as
points coloured by log density, with the arch, the robot and the needle as line strips.
All rr.* code lives here; the kinematics core stays pure.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import SimpleNamespace

import click

from mrlab.cli.common import emit, json_option


def _angles(ctx, param, value: str | None):
    """--arch-deg: comma- or space-separated angles in degrees."""
    if value is None:
        return None
    try:
        return [float(v) for v in value.replace(",", " ").split()]
    except ValueError:
        raise click.BadParameter(f"expected numbers in degrees, e.g. -20,0,20; got {value!r}") from None


@click.command("workspace")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), help="Write the voxel map to this .npz.")
@click.option("--rrd", type=click.Path(path_type=Path, dir_okay=False), help="Also write a Rerun recording of the map.")
@click.option("--voxel-mm", type=float, default=1.0, show_default=True, help="Voxel size (K1).")
@click.option("--q-step-mm", type=float, default=0.4, show_default=True, help="Stroke grid step.")
@click.option("--arch-deg", default=None, callback=_angles, metavar="DEG[,DEG...]",
              help="Arch angles (default -20,0,20, the paper's Fig. 3).")
@click.option("--arch-sweep-deg", type=float, default=None, metavar="STEP",
              help="Instead, sweep the arch over +-20 deg (G8) in steps of STEP deg.")
@click.option("--coverage-voxel-mm", type=float, default=1.0, show_default=True, help="Liver grid for K2.")
@click.option("--geometry", type=click.Path(path_type=Path, dir_okay=False), help="Geometry TOML (default: the package's).")
@json_option
def workspace(**params) -> int:
    """Needle-tip workspace map (K1), liver coverage (K2), optional Rerun view."""
    return run(SimpleNamespace(**params))


def _colors(log_density):
    """RGBA uint8 from ln density (<= 0): dark blue (rare) to yellow (most configurations)."""
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    lo = float(log_density.min()) if log_density.size else -1.0
    t = np.clip(1.0 - log_density / (lo if lo < 0 else -1.0), 0.0, 1.0)[:, None]
    stops = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float)
    pos = t[:, 0] * (len(stops) - 1)
    i = np.minimum(pos.astype(int), len(stops) - 2)
    f = (pos - i)[:, None]
    rgb = stops[i] * (1 - f) + stops[i + 1] * f
    return np.hstack([rgb, np.full((len(rgb), 1), 255.0)]).astype(np.uint8)


def write_rrd(path: Path, wmap, geometry) -> None:
    import rerun as rr  # deferred: start-up time (issue 19), loads rerun only when used

    from mrlab.kinematics import forward, link_points  # deferred: start-up of mrlab workspace (issue 19)
    from mrlab.kinematics.workspace import Liver, liver_center  # deferred: start-up of mrlab workspace (issue 19)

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


def run(args) -> int:
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    from mrlab.kinematics import load_geometry  # deferred: start-up of mrlab workspace (issue 19)
    from mrlab.kinematics.workspace import (  # deferred: start-up of mrlab workspace (issue 19)
        default_arch_angles,
        liver_coverage,
        workspace_map,
    )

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
    say = (lambda _line: None) if args.as_json else click.echo
    say(
        f"workspace map: {wmap.samples:,} configurations, {wmap.ijk.shape[0]:,} voxels of "
        f"{args.voxel_mm:g} mm ({wmap.volume_m3 * 1e6:.0f} cm^3), arch "
        f"{', '.join(f'{math.degrees(a):+.0f}' for a in arch)} deg, {t_map:.1f} s"
    )
    t0 = time.perf_counter()
    cov = liver_coverage(g, arch_angles_rad=arch, voxel_m=args.coverage_voxel_mm * 1e-3)
    per = ", ".join(f"{math.degrees(a):+.0f} deg {100 * f:.1f} %" for a, f in zip(arch, cov.per_arch))
    say(
        f"liver coverage (K2, paper 33.3-50 %): {100 * cov.fraction:.1f} % of {cov.liver_voxels:,} "
        f"voxels over the arch angles ({per}), {time.perf_counter() - t0:.1f} s"
    )
    if args.out:
        np.savez_compressed(
            args.out, origin_m=wmap.origin_m, voxel_m=wmap.voxel_m, dims=np.array(wmap.dims),
            ijk=wmap.ijk, counts=wmap.counts, log_density=wmap.log_density,
            arch_angles_rad=wmap.arch_angles_rad,
        )
        say(f"wrote {args.out}")
    if args.rrd:
        write_rrd(args.rrd, wmap, g)
        say(f"wrote {args.rrd}")
    if args.as_json:
        emit({"configurations": int(wmap.samples), "voxels": int(wmap.ijk.shape[0]), "voxel_m": float(wmap.voxel_m),
              "volume_m3": float(wmap.volume_m3), "arch_angles_rad": [float(a) for a in arch],
              "map_s": t_map, "liver_coverage": float(cov.fraction), "liver_voxels": int(cov.liver_voxels),
              "coverage_per_arch": [float(f) for f in cov.per_arch],
              "out": str(args.out) if args.out else None, "rrd": str(args.rrd) if args.rrd else None}, True)
    return 0
