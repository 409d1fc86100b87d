"""Forward kinematics: actuator strokes (q1, q2) and arch pose to needle angles and tip.

Closed form, vectorised, no trigonometric round trips inside: the four-bar is solved as
a circle intersection (the link-1 + coupler body is rigid at the fixed angle varphi_1),
the pivot arm by the frame-5-to-pivot closure of Table III (frames 5-8). Frames: `o_0`
is the arch mount (x along the bed, z radially out of the arch); the world is the arch
frame `o_o` (x along the bed, z up at phi_a = 0), o_0 = D_x(z_a) R_x(phi_a) D_z(R_a).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.kinematics.geometry import Geometry, absolute_stroke, load_geometry

_Array = NDArray[np.float64]  # the private kernels' arrays of samples (the public signatures spell it out)


@dataclass(frozen=True)
class _Parts:
    """Sines, cosines and joint vectors of the mechanism (`FKResult`'s lazily computed
    joint and Euler angles read them): needle-frame column r13..r33, link-1 unit vector
    u1, P2 - B1 (vx, vy), B2x - B1x, coupler heading (cpsi, spsi), needle-frame angles."""

    r13: NDArray[np.float64]
    r23: NDArray[np.float64]
    r33: NDArray[np.float64]
    u1x: NDArray[np.float64]
    u1y: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    dx: NDArray[np.float64]
    cpsi: NDArray[np.float64]
    spsi: NDArray[np.float64]
    c2: NDArray[np.float64]
    s2: NDArray[np.float64]
    c3: NDArray[np.float64]
    s3: NDArray[np.float64]


@dataclass(frozen=True)
class FKResult:
    """Every configuration variable of the mechanism for a batch of samples (SI, rad).

    Angle arrays have the broadcast shape of the inputs; points have an extra last axis
    of 3. `theta_rad`, `phi_rad` are azimuth/elevation of the needle axis (SPECS), the
    needle Euler angles (alpha, beta, gamma0) are XYZ, R = R_x(alpha) R_y(beta) R_z(gamma0),
    both in the mount frame o_0. `tip_m`, `pivot_m`, `needle_dir` are in the world frame.
    The joint and Euler angles are computed on first access.
    """

    q1_m: NDArray[np.float64]
    q2_m: NDArray[np.float64]
    z_a_m: NDArray[np.float64]
    phi_a_rad: NDArray[np.float64]
    insertion_m: NDArray[np.float64]
    theta_rad: NDArray[np.float64]
    phi_rad: NDArray[np.float64]
    slide_m: NDArray[np.float64]  # s = p_1 + L_3, handle point to pivot along the needle
    tip_m: NDArray[np.float64]
    pivot_m: NDArray[np.float64]
    needle_dir: NDArray[np.float64]  # unit vector from the pivot towards the tip (world)
    geometry: Geometry = field(repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.theta_rad.shape

    @cached_property
    def _parts(self) -> _Parts:
        """Sines, cosines and joint vectors of the mechanism, recomputed on first use so
        that `forward` itself only pays for the angles and points it returns."""
        g = self.geometry
        u1x, u1y, b1x, b2x, vx, vy, _ = _fourbar(self.q1_m, self.q2_m, g)
        cpsi, spsi, c2, s2, c3, s3, _, _, _ = _pivot(u1x, u1y, b1x, g)
        return _Parts(r13=cpsi * s2 * c3 + spsi * s3, r23=spsi * s2 * c3 - cpsi * s3, r33=c2 * c3,
                      u1x=u1x, u1y=u1y, vx=vx, vy=vy, dx=b2x - b1x,
                      cpsi=cpsi, spsi=spsi, c2=c2, s2=s2, c3=c3, s3=s3)

    @cached_property
    def _r11_r12(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        p = self._parts
        return p.cpsi * p.c2, p.cpsi * p.s2 * p.s3 - p.spsi * p.c3

    @cached_property
    def alpha_rad(self) -> NDArray[np.float64]:
        p = self._parts
        return np.arctan2(-p.r23, p.r33)

    @cached_property
    def beta_rad(self) -> NDArray[np.float64]:
        p = self._parts
        r11, r12 = self._r11_r12
        return np.arctan2(p.r13, np.sqrt(r11 * r11 + r12 * r12))

    @cached_property
    def gamma0_rad(self) -> NDArray[np.float64]:
        r11, r12 = self._r11_r12
        return np.arctan2(-r12, r11)

    @cached_property
    def theta1_rad(self) -> NDArray[np.float64]:
        """Four-bar: link 1 angle at the rail-1 joint (from +x towards +y)."""
        return np.arctan2(self._parts.u1y, self._parts.u1x)

    @cached_property
    def theta2_rad(self) -> NDArray[np.float64]:
        """Four-bar: link 2 angle at the rail-2 joint (from +x towards -y)."""
        p = self._parts
        return np.arctan2(self.geometry.rail_separation_m - p.vy, p.vx - p.dx)

    @cached_property
    def theta3_rad(self) -> NDArray[np.float64]:
        """Four-bar: coupler angle at the link-2 joint, pi - varphi_1 - theta1 - theta2."""
        t3 = np.pi - self.geometry.coupler_angle_rad - self.theta1_rad - self.theta2_rad
        return np.mod(t3 + np.pi, 2 * np.pi) - np.pi

    @cached_property
    def psi_rad(self) -> NDArray[np.float64]:
        """Heading of the coupler arm (frame 5) = phi_1 of the pivot chain."""
        return np.arctan2(self._parts.spsi, self._parts.cpsi)

    @cached_property
    def phi2_rad(self) -> NDArray[np.float64]:
        return np.arctan2(self._parts.s2, self._parts.c2)

    @cached_property
    def phi3_rad(self) -> NDArray[np.float64]:
        return np.arctan2(self._parts.s3, self._parts.c3)

    def rotation(self) -> NDArray[np.float64]:
        """Needle frame in o_0, R_x(alpha) R_y(beta) R_z(gamma0), shape (..., 3, 3)."""
        return rot_xyz(self.alpha_rad, self.beta_rad, self.gamma0_rad)


def rot_xyz(alpha: NDArray[np.float64], beta: NDArray[np.float64], gamma0: NDArray[np.float64]) -> NDArray[np.float64]:
    """R_x(alpha) R_y(beta) R_z(gamma0) for arrays of angles, shape (..., 3, 3)."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    cg, sg = np.cos(gamma0), np.sin(gamma0)
    rows = [
        [cb * cg, -cb * sg, sb],
        [sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb],
        [-ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_xyz(r: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(alpha, beta, gamma0) of R = R_x(alpha) R_y(beta) R_z(gamma0); r shape (..., 3, 3)."""
    alpha = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
    beta = np.arctan2(r[..., 0, 2], np.hypot(r[..., 0, 0], r[..., 0, 1]))
    gamma0 = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
    return alpha, beta, gamma0


def azimuth_elevation(axis: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(theta, phi) of a needle axis n (..., 3), n = R_z(theta) R_x(phi) e_z.

    These are the SPECS formulas theta = atan2(-R12, R22), phi = atan2(hypot(R13, R23), R33)
    applied to the spin-free needle frame R_z(theta) R_x(phi): the needle's spin gamma0 is
    unobservable (paper, IK appendix), so only the axis defines the measured angles.
    """
    nx, ny, nz = axis[..., 0], axis[..., 1], axis[..., 2]
    return np.arctan2(nx, 0.0 - ny), np.arctan2(np.sqrt(nx * nx + ny * ny), nz)


def axis_from_angles(theta: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Needle axis (pivot -> handle, o_0) of azimuth theta and elevation phi, shape (..., 3)."""
    st, ct, sp = np.sin(theta), np.cos(theta), np.sin(phi)
    return np.stack([st * sp, -ct * sp, np.cos(phi)], axis=-1)


def mount_to_world(theta_rad: ArrayLike, phi_rad: ArrayLike,
                   phi_a_rad: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(theta, phi) of the needle axis w.r.t. gravity (world) from mount-frame angles with
    the arch at phi_a: the arch turns the mount about the bed axis x."""
    n = axis_from_angles(np.asarray(theta_rad, float), np.asarray(phi_rad, float))
    phi_a = np.asarray(phi_a_rad, float)
    c, s = np.cos(phi_a), np.sin(phi_a)
    world = np.stack([n[..., 0], c * n[..., 1] - s * n[..., 2], s * n[..., 1] + c * n[..., 2]], axis=-1)
    return azimuth_elevation(world)


def world_to_mount(theta_rad: ArrayLike, phi_rad: ArrayLike,
                   phi_a_rad: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of mount_to_world: measured angles w.r.t. gravity to the mount frame o_0,
    the frame `inverse` takes its targets in."""
    return mount_to_world(theta_rad, phi_rad, -np.asarray(phi_a_rad, float))


def sagittal_axial(direction: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Needle angles w.r.t. gravity (G9) of a tip direction (..., 3) in the world frame.

    Sagittal: projection on the x-z plane (along the bed), positive towards +x; axial:
    projection on the y-z plane, positive towards +y; zero for a needle pointing down.
    """
    dx, dy, dz = direction[..., 0], direction[..., 1], direction[..., 2]
    return np.arctan2(dx, -dz), np.arctan2(dy, -dz)


def _fourbar(q1: _Array, q2: _Array, g: Geometry) -> tuple[_Array, _Array, _Array, _Array, _Array, _Array, _Array]:
    """Planar four-bar in o_0: link-1 unit vector u1, rail joints' x (B1, B2), P2 - B1, and
    the closure margin h2 (< 0 where the triangle B1-P2-B2 cannot close)."""
    cv, sv = np.cos(g.coupler_angle_rad), np.sin(g.coupler_angle_rad)
    rho3, rho4 = g.link1_m + g.coupler_m * cv, g.coupler_m * sv
    r13 = np.hypot(rho3, rho4)
    b1x = q1 - g.rail_offset_m
    b2x = q2 - g.rail_offset_m
    dx = q2 - q1
    dy = g.rail_separation_m
    d2 = dx * dx + dy * dy
    # P2 = B1 + a e + h e_perp with e = (dx, dy)/|d| and P2 on the +x side of B1B2.
    a_over_d = (r13 * r13 - g.link2_m**2 + d2) / (2.0 * d2)
    h2_over_d2 = (r13 * r13) / d2 - a_over_d * a_over_d
    with np.errstate(invalid="ignore"):
        h_over_d = np.sqrt(h2_over_d2)
    vx = a_over_d * dx + h_over_d * dy  # P2 - B1
    vy = a_over_d * dy - h_over_d * dx
    # link 1 = (P2 - B1) rotated back by the fixed angle of B1P2 in the link-1 frame
    cd, sd = rho3 / r13, rho4 / r13
    u1x = (cd * vx + sd * vy) / r13
    u1y = (-sd * vx + cd * vy) / r13
    return u1x, u1y, b1x, b2x, vx, vy, h2_over_d2


def _pivot(u1x: _Array, u1y: _Array, b1x: _Array,
           g: Geometry) -> tuple[_Array, _Array, _Array, _Array, _Array, _Array, _Array, _Array, _Array]:
    """Coupler heading, needle-frame sines/cosines and slide s from the link-1 direction."""
    cv, sv = np.cos(g.coupler_angle_rad), np.sin(g.coupler_angle_rad)
    rho1 = g.link1_m + 0.5 * g.coupler_m * cv + g.coupler_arm_m * sv
    rho2 = 0.5 * g.coupler_m * sv - g.coupler_arm_m * cv
    fx = b1x + rho1 * u1x - rho2 * u1y
    fy = -0.5 * g.rail_separation_m + rho1 * u1y + rho2 * u1x
    # heading of the coupler arm: u1 rotated by varphi_1 - 90 deg
    cpsi = sv * u1x + cv * u1y
    spsi = -cv * u1x + sv * u1y
    vx = g.pivot_x_m - fx
    vy = -fy
    vz = g.pivot_z_m - g.plane_offset_m
    px = cpsi * vx + spsi * vy
    py = -spsi * vx + cpsi * vy
    lh = g.handle_offset_m
    s = np.sqrt(px * px + py * py + vz * vz - lh * lh)
    s3 = py / s
    c3 = np.sqrt(1.0 - s3 * s3)
    w = -s * c3
    den = lh * lh + w * w
    c2 = (lh * px + w * vz) / den
    s2 = (w * px - lh * vz) / den
    return cpsi, spsi, c2, s2, c3, s3, s, fx, fy


_CHUNK = 1 << 13  # samples per block: the temporaries of a block stay in cache


def forward(
    q1_m: ArrayLike,
    q2_m: ArrayLike,
    *,
    z_a_m: ArrayLike = 0.0,
    phi_a_rad: ArrayLike = 0.0,
    insertion_m: ArrayLike = 0.0,
    geometry: Geometry | None = None,
    workers: int = 2,
) -> FKResult:
    """Needle angles, tip and every joint variable from strokes and arch pose (broadcast).

    Large batches run in cache-sized blocks, shared by `workers` threads (numpy releases
    the GIL). Raises ValueError naming the parameter for non-finite input or for strokes
    at which the four-bar cannot close (outside the assembly region, far beyond the
    rails). `pivot_m` is (3,) for scalar z_a and phi_a, else the broadcast shape plus 3.
    """
    g = geometry or load_geometry()
    args = [np.asarray(v, dtype=float) for v in (q1_m, q2_m, z_a_m, phi_a_rad, insertion_m)]
    for name, arr in zip(("q1_m", "q2_m", "z_a_m", "phi_a_rad", "insertion_m"), args):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} must be finite")
    shape = np.broadcast_shapes(*(a.shape for a in args))
    size = math.prod(shape)
    pivot_shape = np.broadcast_shapes(args[2].shape, args[3].shape)
    per_sample_pivot = len(pivot_shape) > 0
    flat = [a if a.ndim == 0 else np.broadcast_to(a, shape).reshape(-1) for a in args]
    if per_sample_pivot:
        flat[2], flat[3] = (np.broadcast_to(a, shape).reshape(-1) for a in args[2:4])
    out = {
        "theta": np.empty(size), "phi": np.empty(size), "slide": np.empty(size),
        "tip": np.empty((size, 3)), "dir": np.empty((size, 3)),
        "pivot": np.empty((size, 3)) if per_sample_pivot else np.empty(3),
    }
    if not per_sample_pivot:
        _pivot_point(flat[2], flat[3], g, out["pivot"])
    starts = list(range(0, max(size, 1), _CHUNK))

    def run(block: list[int]) -> None:
        for start in block:
            sl = slice(start, min(start + _CHUNK, size))
            _forward_block([a if a.ndim == 0 else a[sl] for a in flat], g, out, sl, start)

    n_workers = max(1, min(workers, len(starts)))
    if n_workers == 1:
        run(starts)
    else:
        with ThreadPoolExecutor(max_workers=n_workers) as pool:
            list(pool.map(run, [starts[k::n_workers] for k in range(n_workers)]))
    return FKResult(
        q1_m=np.broadcast_to(args[0], shape), q2_m=np.broadcast_to(args[1], shape),
        z_a_m=args[2], phi_a_rad=args[3], insertion_m=args[4],
        theta_rad=out["theta"].reshape(shape), phi_rad=out["phi"].reshape(shape),
        slide_m=out["slide"].reshape(shape), tip_m=out["tip"].reshape(shape + (3,)),
        pivot_m=out["pivot"].reshape(shape + (3,)) if per_sample_pivot else out["pivot"].reshape(pivot_shape + (3,)),
        needle_dir=out["dir"].reshape(shape + (3,)), geometry=g,
    )


def forward_from_mid(q1_from_mid_m: ArrayLike, q2_from_mid_m: ArrayLike, *, z_a_m: ArrayLike = 0.0,
                     phi_a_rad: ArrayLike = 0.0, insertion_m: ArrayLike = 0.0, geometry: Geometry | None = None,
                     workers: int = 2) -> FKResult:
    """`forward` of displacements from mid-stroke (the convention of the actuator topics,
    the simulator and the protocols): `forward(absolute_stroke(q1), absolute_stroke(q2))`.
    The result's q1_m/q2_m are the absolute carriage positions."""
    return forward(absolute_stroke(q1_from_mid_m, geometry), absolute_stroke(q2_from_mid_m, geometry), z_a_m=z_a_m,
                   phi_a_rad=phi_a_rad, insertion_m=insertion_m, geometry=geometry, workers=workers)


def _pivot_point(za: _Array, pa: _Array, g: Geometry, out: _Array) -> None:
    """World pivot: o_0 = D_x(z_a) R_x(phi_a) D_z(R_a) applied to the pivot in o_0."""
    sz = g.pivot_z_m + g.arch_radius_m
    out[..., 0] = za + g.pivot_x_m
    out[..., 1] = -np.sin(pa) * sz
    out[..., 2] = np.cos(pa) * sz


@dataclass(frozen=True)
class _K:
    """Per-geometry constants of the fused FK core."""

    rail_sep: float
    lever_sq: float  # |B1P2|^2 - l2^2
    r13_sq: float
    cg: float  # rotation from (P2 - B1) to the coupler heading, divided by |B1P2|
    sg: float
    x0: float  # pivot x + L_x: X = x0 - q1 is the pivot's x relative to B1
    ky_x: float  # R_psi^T (pivot - F) = R_psi^T (pivot - B1) - k
    ky_y: float
    vz: float
    lh: float
    const_s2: float  # vz^2 - lh^2


@lru_cache(maxsize=8)
def _constants(g: Geometry) -> _K:
    cv, sv = math.cos(g.coupler_angle_rad), math.sin(g.coupler_angle_rad)
    rho1 = g.link1_m + 0.5 * g.coupler_m * cv + g.coupler_arm_m * sv
    rho2 = 0.5 * g.coupler_m * sv - g.coupler_arm_m * cv
    rho3, rho4 = g.link1_m + g.coupler_m * cv, g.coupler_m * sv
    r13 = math.hypot(rho3, rho4)
    gam = g.coupler_angle_rad - math.pi / 2 - math.atan2(rho4, rho3)
    # k = R(90 deg - varphi_1) rho: frame 5 from B1 in the coupler-heading frame
    kx = sv * rho1 - cv * rho2
    ky = cv * rho1 + sv * rho2
    vz = g.pivot_z_m - g.plane_offset_m
    lh = g.handle_offset_m
    return _K(g.rail_separation_m, r13 * r13 - g.link2_m**2, r13 * r13, math.cos(gam) / r13,
              math.sin(gam) / r13, g.pivot_x_m + g.rail_offset_m, kx, ky, vz, lh,
              vz * vz - lh * lh)


def _core(q1: _Array, q2: _Array, k: _K) -> tuple[_Array, _Array, _Array, _Array, _Array, _Array, _Array, _Array]:
    """Fused FK hot path: needle-frame sines/cosines, slide s and the closure margin h2.

    Same algebra as _fourbar + _pivot with the constant rotations folded: the coupler
    heading is (P2 - B1) turned by a fixed angle, and the pivot in the heading frame is
    R_psi^T (pivot - B1) minus a constant vector."""
    dx = q2 - q1
    d2 = dx * dx
    d2 += k.rail_sep * k.rail_sep
    a = (k.lever_sq + d2) / (2.0 * d2)
    h2 = k.r13_sq / d2 - a * a
    with np.errstate(invalid="ignore"):
        h = np.sqrt(h2)
    vx = a * dx + h * k.rail_sep  # P2 - B1
    vy = a * k.rail_sep - h * dx
    cpsi = k.cg * vx - k.sg * vy
    spsi = k.sg * vx + k.cg * vy
    x = k.x0 - q1
    half = 0.5 * k.rail_sep
    px = cpsi * x + spsi * half - k.ky_x
    py = cpsi * half - spsi * x - k.ky_y
    s = np.sqrt(px * px + py * py + k.const_s2)
    s3 = py / s
    c3 = np.sqrt(1.0 - s3 * s3)
    w = s * c3  # minus the w of _pivot
    inv = 1.0 / (k.lh * k.lh + w * w)
    c2 = (k.lh * px - w * k.vz) * inv
    s2 = (-w * px - k.lh * k.vz) * inv
    return cpsi, spsi, c2, s2, c3, s3, s, h2


def _forward_block(args: list[_Array], g: Geometry, out: dict[str, _Array], sl: slice, offset: int) -> None:
    """FK of one block of flat samples, written into the output arrays at `sl`."""
    q1, q2, za, pa, ins = args
    n = sl.stop - sl.start
    q1, q2 = np.broadcast_to(q1, (n,)), np.broadcast_to(q2, (n,))
    cpsi, spsi, c2, s2, c3, s3, s, h2 = _core(q1, q2, _constants(g))
    if not (h2 >= 0).all():
        i = int(np.flatnonzero(~(h2 >= 0))[0])
        raise ValueError(
            f"q1_m/q2_m: the four-bar cannot close at sample {offset + i} "
            f"(q1={q1[i]:.4f} m, q2={q2[i]:.4f} m)"
        )
    # needle frame R = R_z(psi) R_y(phi2) R_x(phi3); its third column is the needle axis
    r13 = cpsi * s2
    r13 *= c3
    r13 += spsi * s3
    r23 = spsi * s2
    r23 *= c3
    r23 -= cpsi * s3
    r33 = c2 * c3
    np.arctan2(r13, 0.0 - r23, out=out["theta"][sl])
    np.arctan2(np.sqrt(r13 * r13 + r23 * r23), r33, out=out["phi"][sl])
    out["slide"][sl] = s
    direction = out["dir"][sl]
    np.negative(r13, out=direction[:, 0])
    if pa.ndim == 0 and float(pa) == 0.0:
        np.negative(r23, out=direction[:, 1])
        np.negative(r33, out=direction[:, 2])
    else:
        ca, sa = np.cos(pa), np.sin(pa)
        direction[:, 1] = sa * r33 - ca * r23
        direction[:, 2] = -sa * r23 - ca * r33
    if out["pivot"].ndim == 2:
        _pivot_point(za, pa, g, out["pivot"][sl])
        pivot = out["pivot"][sl]
    else:
        pivot = out["pivot"]
    tip = out["tip"][sl]
    np.multiply(direction, np.asarray(ins)[..., None], out=tip)
    tip += pivot
