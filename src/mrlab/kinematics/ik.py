"""Inverse kinematics: needle axis (theta, phi) or (alpha, beta) to strokes (q1, q2).

The needle's spin is the one unknown: for a trial coupler heading psi (or needle spin
gamma0, Algorithm 1) the pivot-arm chain and the link-1 body are fixed in closed form,
and rail 1 must then lie at y = -l_{1-2}/2; the residual of that is `e`. The batched
solver runs a bracketed Newton on psi for all samples at once from a tabled start;
`inverse_paper` is the paper's Algorithm 1 (BFGS with a Wolfe line search on
f(gamma0) = e^2), one target at a time.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.errors import Unreachable
from mrlab.kinematics.fk import azimuth_elevation, forward
from mrlab.kinematics.geometry import Geometry, load_geometry

_STROKE_TOL_M = 1e-12
_BLOCK = 1 << 13  # samples per block: the temporaries stay in cache
_Array = NDArray[np.float64]  # the private kernels' arrays of samples
_Value = float | _Array  # a scalar (Algorithm 1's one target) or arrays of samples (the batched solver)
_Bools = NDArray[np.bool_]


@overload
def _closure(nx: _Value, ny: _Value, nz: _Value, x6x: _Value, x6y: _Value, x6z: _Value, cpsi: _Value, spsi: _Value,
             g: Geometry, branch: Literal[False] = False) -> tuple[_Value, _Value, _Value]: ...
@overload
def _closure(nx: _Value, ny: _Value, nz: _Value, x6x: _Value, x6y: _Value, x6z: _Value, cpsi: _Value, spsi: _Value,
             g: Geometry, branch: Literal[True]) -> tuple[_Value, _Value, _Value, bool | _Bools]: ...
def _closure(nx: _Value, ny: _Value, nz: _Value, x6x: _Value, x6y: _Value, x6z: _Value, cpsi: _Value, spsi: _Value,
             g: Geometry, branch: bool = False) -> tuple[_Value, _Value, _Value] | tuple[_Value, _Value, _Value, bool | _Bools]:
    """Rail-1 residual e (m) and the strokes for a needle axis n, offset direction x6
    (unit, normal to n, in the vertical plane of the coupler heading) and heading psi.
    With branch=True also whether P2 lies right of B1 -> B2, the FK's assembly branch."""
    cv, sv = math.cos(g.coupler_angle_rad), math.sin(g.coupler_angle_rad)
    rho1 = g.link1_m + 0.5 * g.coupler_m * cv + g.coupler_arm_m * sv
    rho2 = 0.5 * g.coupler_m * sv - g.coupler_arm_m * cv
    rho3, rho4 = g.link1_m + g.coupler_m * cv, g.coupler_m * sv
    lh = g.handle_offset_m
    s = (g.plane_offset_m - g.pivot_z_m + lh * x6z) / nz
    fx = g.pivot_x_m + s * nx - lh * x6x
    fy = s * ny - lh * x6y
    u1x = sv * cpsi - cv * spsi
    u1y = cv * cpsi + sv * spsi
    b1x = fx - rho1 * u1x + rho2 * u1y
    b1y = fy - rho1 * u1y - rho2 * u1x
    e = b1y + 0.5 * g.rail_separation_m
    p2x = b1x + rho3 * u1x - rho4 * u1y
    p2y = b1y + rho3 * u1y + rho4 * u1x
    k = g.link2_m**2 - (p2y - 0.5 * g.rail_separation_m) ** 2
    with np.errstate(invalid="ignore"):
        b2x = p2x - np.sqrt(k)
    if not branch:
        return e, b1x + g.rail_offset_m, b2x + g.rail_offset_m
    right = (b2x - b1x) * (p2y - b1y) - g.rail_separation_m * (p2x - b1x) < 0
    return e, b1x + g.rail_offset_m, b2x + g.rail_offset_m, right


def _e_psi(nx: _Array, ny: _Array, nz: _Array, inv_nz: _Array, psi: _Array, g: Geometry) -> _Array:
    """Rail-1 residual only (the Newton iterations' hot path; same algebra as _closure)."""
    cv, sv = math.cos(g.coupler_angle_rad), math.sin(g.coupler_angle_rad)
    rho1 = g.link1_m + 0.5 * g.coupler_m * cv + g.coupler_arm_m * sv
    rho2 = 0.5 * g.coupler_m * sv - g.coupler_arm_m * cv
    lh = g.handle_offset_m
    cpsi, spsi = np.cos(psi), np.sin(psi)
    ne = nx * cpsi + ny * spsi
    inv = lh / np.sqrt(nz * nz + ne * ne)  # lh * |x6| normaliser
    # s = (Lz - Sz + lh x6z) / nz; fy = s ny - lh x6y; e = fy - rho1 u1y - rho2 u1x + l12/2
    s = ((g.plane_offset_m - g.pivot_z_m) - ne * inv) * inv_nz
    e = s * ny - nz * spsi * inv
    e -= (rho1 * cv + rho2 * sv) * cpsi + (rho1 * sv - rho2 * cv) * spsi
    e += 0.5 * g.rail_separation_m
    return e


def _e_de_psi(nx: _Array, ny: _Array, nz: _Array, inv_nz: _Array, psi: _Array,
              g: Geometry) -> tuple[_Array, _Array]:
    """e(psi) and de/dpsi in closed form (the derivative of _e_psi's algebra)."""
    cv, sv = math.cos(g.coupler_angle_rad), math.sin(g.coupler_angle_rad)
    rho1 = g.link1_m + 0.5 * g.coupler_m * cv + g.coupler_arm_m * sv
    rho2 = 0.5 * g.coupler_m * sv - g.coupler_arm_m * cv
    a_c, a_s = rho1 * cv + rho2 * sv, rho1 * sv - rho2 * cv
    lh = g.handle_offset_m
    cpsi, spsi = np.cos(psi), np.sin(psi)
    ne = nx * cpsi + ny * spsi
    dne = ny * cpsi - nx * spsi
    r2 = nz * nz + ne * ne
    inv = lh / np.sqrt(r2)
    dinv = -inv * ne * dne / r2
    s = ((g.plane_offset_m - g.pivot_z_m) - ne * inv) * inv_nz
    ds = -(dne * inv + ne * dinv) * inv_nz
    e = s * ny - nz * spsi * inv - a_c * cpsi - a_s * spsi + 0.5 * g.rail_separation_m
    de = ds * ny - nz * (cpsi * inv + spsi * dinv) + a_c * spsi - a_s * cpsi
    return e, de


def _residual_psi(nx: _Array, ny: _Array, nz: _Array, psi: _Array, g: Geometry) -> tuple[_Array, _Array, _Array, _Bools]:
    """(e, q1, q2, on the FK's assembly branch) at heading psi."""
    cpsi, spsi = np.cos(psi), np.sin(psi)
    ne = nx * cpsi + ny * spsi
    inv = 1.0 / np.sqrt(nz * nz + ne * ne)
    e, q1, q2, right = _closure(nx, ny, nz, nz * cpsi * inv, nz * spsi * inv, -ne * inv, cpsi, spsi, g, branch=True)
    return np.asarray(e), np.asarray(q1), np.asarray(q2), np.asarray(right, dtype=bool)


def residual_gamma0(alpha: float, beta: float, gamma0: _Value,
                    geometry: Geometry | None = None) -> tuple[_Value, _Value, _Value]:
    """(e, q1, q2) for needle angles R_x(alpha) R_y(beta) R_z(gamma0): e = 0 on the robot."""
    g = geometry or load_geometry()
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    cg, sg = np.cos(gamma0), np.sin(gamma0)
    r11, r21, r31 = cb * cg, sa * sb * cg + ca * sg, -ca * sb * cg + sa * sg
    h = np.sqrt(r11 * r11 + r21 * r21)
    return _closure(sb, -sa * cb, ca * cb, r11, r21, r31, r11 / h, r21 / h, g)


@dataclass(frozen=True)
class _Start:
    table: _Array  # psi on a regular grid of (u, v) = (n_x, n_y) / n_z, bilinear start
    u0: float
    v0: float
    step: float
    psi_lo: float
    psi_hi: float
    grid_q1: _Array
    grid_q2: _Array
    grid_axis: _Array


def _bisect_psi(nx: _Array, ny: _Array, nz: _Array, lo: ArrayLike, hi: ArrayLike, g: Geometry,
                iterations: int = 60) -> _Array:
    """psi with e(psi) = 0 by plain bisection on [lo, hi]; NaN where e keeps its sign."""
    inv_nz = 1.0 / nz
    a = np.broadcast_to(np.asarray(lo, dtype=float), nx.shape).copy()
    b = np.broadcast_to(np.asarray(hi, dtype=float), nx.shape).copy()
    ea = _e_psi(nx, ny, nz, inv_nz, a, g)
    eb = _e_psi(nx, ny, nz, inv_nz, b, g)
    root = np.sign(ea) * np.sign(eb) < 0
    for _ in range(iterations):
        m = 0.5 * (a + b)
        em = _e_psi(nx, ny, nz, inv_nz, m, g)
        left = np.sign(em) == np.sign(ea)
        a, ea = np.where(left, m, a), np.where(left, em, ea)
        b = np.where(left, b, m)
    return np.where(root, 0.5 * (a + b), np.nan)


@lru_cache(maxsize=8)
def _start(g: Geometry) -> _Start:
    """Bracket and start table for psi, and a coarse FK grid for the nearest-pose search.

    The table holds the closure root psi on a grid of the needle axis' gnomonic
    coordinates (u, v) = (n_x, n_y) / n_z (no trigonometry to index it), ~1 deg apart,
    covering the workspace with a margin (solved once by bisection); nodes without a
    root take the nearest node's value, which is only ever a start for Newton."""
    q = np.linspace(g.stroke_min_m, g.stroke_max_m, 81)
    q1, q2 = (m.ravel() for m in np.meshgrid(q, q, indexing="ij"))
    fk = forward(q1, q2, geometry=g)
    margin = 0.35
    psi_lo, psi_hi = float(fk.psi_rad.min() - margin), float(fk.psi_rad.max() + margin)
    axis = -fk.needle_dir
    u, v = axis[:, 0] / axis[:, 2], axis[:, 1] / axis[:, 2]
    step, pad = 0.02, 0.25
    u0, v0 = float(u.min()) - pad, float(v.min()) - pad
    nu = int((u.max() + pad - u0) / step) + 2
    nv = int((v.max() + pad - v0) / step) + 2
    gu, gv = np.meshgrid(u0 + step * np.arange(nu), v0 + step * np.arange(nv), indexing="ij")
    norm = np.sqrt(1.0 + gu * gu + gv * gv)
    table = _bisect_psi(gu / norm, gv / norm, 1.0 / norm, psi_lo, psi_hi, g, iterations=40)
    return _Start(_fill_outward(table), u0, v0, step, psi_lo, psi_hi, q1, q2, axis)


def _fill_outward(table: _Array) -> _Array:
    """Grow the finite region of a 2-D table into its NaN nodes, ring by ring, each new
    node taking the mean of its finite 4-neighbours (a start value, not a solution)."""
    t = table.copy()
    if not np.isfinite(t).any():
        raise ValueError("the start table has no closure root at all: check the geometry")
    while not np.isfinite(t).all():
        pad = np.pad(t, 1, constant_values=np.nan)
        nb = np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
        count = np.isfinite(nb).sum(axis=0)
        total = np.where(np.isfinite(nb), nb, 0.0).sum(axis=0)
        grow = ~np.isfinite(t) & (count > 0)
        t[grow] = total[grow] / count[grow]
    return t


def _initial_psi(u: _Array, v: _Array, st: _Start) -> _Array:
    """Bilinear interpolation in the start table (clamped at its edges)."""
    nu, nv = st.table.shape
    fu = np.clip((u - st.u0) / st.step, 0.0, nu - 1.000001)
    fv = np.clip((v - st.v0) / st.step, 0.0, nv - 1.000001)
    iu, iv = fu.astype(np.intp), fv.astype(np.intp)
    tu, tv = fu - iu, fv - iv
    flat = st.table.ravel()
    k = iu * nv + iv
    p00, p01, p10, p11 = flat[k], flat[k + 1], flat[k + nv], flat[k + nv + 1]
    psi: _Array = (p00 * (1 - tv) + p01 * tv) * (1 - tu) + (p10 * (1 - tv) + p11 * tv) * tu
    return psi


def _solve_axis(nx: _Array, ny: _Array, nz: _Array, g: Geometry, iterations: int = 2) -> tuple[_Array, _Array, _Bools]:
    """Batched bracketed Newton on psi; returns (q1, q2, reachable)."""
    st = _start(g)
    inv_nz = 1.0 / nz
    u, v = nx * inv_nz, ny * inv_nz
    psi = _initial_psi(u, v, st)
    for _ in range(iterations):
        e0, de = _e_de_psi(nx, ny, nz, inv_nz, psi, g)
        with np.errstate(divide="ignore", invalid="ignore"):
            psi = np.clip(psi - e0 / de, st.psi_lo, st.psi_hi)
    e, q1, q2, right = _residual_psi(nx, ny, nz, psi, g)
    bad = ~(np.abs(e) < 1e-12)
    if bad.any():  # bisection on the bracket for the samples Newton did not settle
        idx = np.flatnonzero(bad)
        bx, by, bz = nx[idx], ny[idx], nz[idx]
        # a local bracket around the start first: far from the workspace a second
        # (mirror) closure root can share the global bracket and cancel its sign change
        p0 = _initial_psi(u[idx], v[idx], st)
        root = _bisect_psi(bx, by, bz, p0 - 0.25, p0 + 0.25, g)
        miss = np.isnan(root)
        if miss.any():
            root[miss] = _bisect_psi(bx[miss], by[miss], bz[miss], st.psi_lo, st.psi_hi, g)
        em, bq1, bq2, bright = _residual_psi(bx, by, bz, root, g)
        ok = np.abs(em) < 1e-10
        q1[idx] = np.where(ok, bq1, np.nan)
        q2[idx] = np.where(ok, bq2, np.nan)
        right[idx] = bright
    smin, smax = g.stroke_min_m - _STROKE_TOL_M, g.stroke_max_m + _STROKE_TOL_M
    with np.errstate(invalid="ignore"):
        reachable = (q1 >= smin) & (q1 <= smax) & (q2 >= smin) & (q2 <= smax) & right
    return q1, q2, reachable


def nearest_reachable(axis: NDArray[np.float64], geometry: Geometry | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Strokes (q1, q2) inside the box whose needle axis is nearest in angle to `axis` (N, 3).

    Coarse FK grid, then Gauss-Newton steps on |n(q) - axis|^2 with an active set for
    the stroke bounds (a stroke at its limit whose gradient points outward stays fixed
    and the other is solved alone), so the optimum along an edge or at a corner is found."""
    g = geometry or load_geometry()
    st = _start(g)
    axis = np.atleast_2d(axis)
    best = np.argmax(axis @ st.grid_axis.T, axis=1)
    q = np.stack([st.grid_q1[best], st.grid_q2[best]], axis=1)
    lo, hi = g.stroke_min_m, g.stroke_max_m
    h = 1e-7
    for _ in range(30):
        n0 = -forward(q[:, 0], q[:, 1], geometry=g).needle_dir
        j = np.stack([(-forward(q[:, 0] + h, q[:, 1], geometry=g).needle_dir - n0) / h,
                      (-forward(q[:, 0], q[:, 1] + h, geometry=g).needle_dir - n0) / h], axis=2)
        r = axis - n0
        jtj = np.einsum("nki,nkj->nij", j, j)
        grad = np.einsum("nki,nk->ni", j, r)  # descent direction in q
        active = ((q <= lo) & (grad < 0)) | ((q >= hi) & (grad > 0))
        step = np.linalg.solve(jtj, grad[..., None])[..., 0]
        diag = np.stack([jtj[:, 0, 0], jtj[:, 1, 1]], axis=1)
        one = active[:, ::-1] & ~active  # the other stroke is fixed: 1-D step for this one
        step = np.where(one, grad / diag, step)
        step = np.where(active, 0.0, step)
        q = np.clip(q + step, lo, hi)
    return q[:, 0], q[:, 1]


def _unreachable(axis: _Array, mask: _Bools, g: Geometry, label: str, shape: tuple[int, ...]) -> Unreachable:
    idx = np.flatnonzero(mask)
    i = int(idx[0])
    q1, q2 = nearest_reachable(axis[i : i + 1], g)
    fk = forward(q1, q2, geometry=g)
    t0, p0 = azimuth_elevation(axis[i])
    gap = math.degrees(math.acos(min(1.0, float(np.dot(axis[i], -fk.needle_dir[0])))))
    where = f"sample {np.unravel_index(i, shape) if len(shape) > 1 else i} " if len(shape) else ""
    return Unreachable(
        f"{label}: {idx.size} of {mask.size} targets are outside the workspace; {where}"
        f"(theta={math.degrees(t0):.2f} deg, phi={math.degrees(p0):.2f} deg): nearest reachable "
        f"pose theta={math.degrees(fk.theta_rad[0]):.2f} deg, phi={math.degrees(fk.phi_rad[0]):.2f} deg "
        f"at q1={q1[0]:.5f} m, q2={q2[0]:.5f} m, {gap:.2f} deg away",
        count=int(idx.size),
        index=i,
        nearest_theta_rad=float(fk.theta_rad[0]),
        nearest_phi_rad=float(fk.phi_rad[0]),
        nearest_q1_m=float(q1[0]),
        nearest_q2_m=float(q2[0]),
    )


def _solve_blocks(nx: _Array, ny: _Array, nz: _Array, g: Geometry, workers: int) -> tuple[_Array, _Array, _Bools]:
    """_solve_axis over cache-sized blocks, shared by `workers` threads."""
    n = nx.size
    if n <= _BLOCK:
        return _solve_axis(nx, ny, nz, g)
    q1, q2, reach = np.empty(n), np.empty(n), np.empty(n, dtype=bool)
    starts = list(range(0, n, _BLOCK))

    def run(block: list[int]) -> None:
        for k in block:
            sl = slice(k, min(k + _BLOCK, n))
            q1[sl], q2[sl], reach[sl] = _solve_axis(nx[sl], ny[sl], nz[sl], g)

    n_workers = max(1, min(workers, len(starts)))
    if n_workers == 1:
        run(starts)
    else:
        with ThreadPoolExecutor(max_workers=n_workers) as pool:
            list(pool.map(run, [starts[k::n_workers] for k in range(n_workers)]))
    return q1, q2, reach


def inverse_axis(axis: ArrayLike, *, geometry: Geometry | None = None, on_unreachable: str = "raise", label: str = "axis",
                 workers: int = 2) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(q1, q2) for needle axes (..., 3) in the mount frame (pivot -> handle, unit length).

    on_unreachable: 'raise' (Unreachable naming the nearest reachable pose), 'nan', or
    'clip' (the nearest reachable strokes)."""
    g = geometry or load_geometry()
    if on_unreachable not in ("raise", "nan", "clip"):
        raise ValueError(f"on_unreachable must be 'raise', 'nan' or 'clip', got {on_unreachable!r}")
    axis = np.asarray(axis, dtype=float)
    if axis.shape[-1:] != (3,):
        raise ValueError(f"axis must have shape (..., 3), got {axis.shape}")
    if not np.isfinite(axis).all():
        raise ValueError(f"{label} must be finite")
    shape = axis.shape[:-1]
    flat = axis.reshape(-1, 3)
    norm = np.linalg.norm(flat, axis=1)
    if not (np.abs(norm - 1.0) < 1e-6).all():
        raise ValueError("axis must be unit vectors")
    return _inverse_unit(flat[:, 0], flat[:, 1], flat[:, 2], g, on_unreachable, label, shape, workers)


def _inverse_unit(nx: _Array, ny: _Array, nz: _Array, g: Geometry, on_unreachable: str, label: str,
                  shape: tuple[int, ...], workers: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """`inverse_axis` on checked, finite unit axes given as components (1-D, any strides)."""
    up = nz > 1e-3  # a needle at or above horizontal cannot be reached
    if up.all():  # the usual batch: no masked copies in and out
        q1, q2, reachable = _solve_blocks(nx, ny, nz, g, workers)
    else:
        q1 = np.full(nx.shape, np.nan)
        q2 = np.full(nx.shape, np.nan)
        q1[up], q2[up], reach_up = _solve_blocks(nx[up], ny[up], nz[up], g, workers)
        reachable = np.zeros(nx.shape, dtype=bool)
        reachable[up] = reach_up
    if not reachable.all():
        if on_unreachable == "raise":
            raise _unreachable(np.stack([nx, ny, nz], axis=-1), ~reachable, g, label, shape)
        if on_unreachable == "clip":
            bad = ~reachable
            q1[bad], q2[bad] = nearest_reachable(np.stack([nx[bad], ny[bad], nz[bad]], axis=-1), g)
        else:
            q1[~reachable] = np.nan
            q2[~reachable] = np.nan
    return q1.reshape(shape), q2.reshape(shape)


def inverse(theta_rad: ArrayLike, phi_rad: ArrayLike, *, geometry: Geometry | None = None, on_unreachable: str = "raise",
            workers: int = 2) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Strokes (q1_m, q2_m) for needle azimuth/elevation in the mount frame (broadcast).

    Batched: a tabled start and 2 Newton steps on all samples at once (bisection on the
    bracket for any that do not settle); |IK(FK(q)) - q| < 1e-9 m over the stroke box."""
    theta, phi = np.broadcast_arrays(np.asarray(theta_rad, dtype=float), np.asarray(phi_rad, dtype=float))
    if not (np.isfinite(theta).all() and np.isfinite(phi).all()):
        raise ValueError("theta_rad and phi_rad must be finite")
    if on_unreachable not in ("raise", "nan", "clip"):
        raise ValueError(f"on_unreachable must be 'raise', 'nan' or 'clip', got {on_unreachable!r}")
    # the axis components of `axis_from_angles`, each its own contiguous array: unit by
    # construction, so no norm check, no (n, 3) stack and no strided reads in the solver
    shape = theta.shape
    theta, phi = theta.ravel(), phi.ravel()
    sp = np.sin(phi)
    nx, ny, nz = np.sin(theta) * sp, -np.cos(theta) * sp, np.cos(phi)
    return _inverse_unit(nx, ny, nz, geometry or load_geometry(), on_unreachable, "theta_rad/phi_rad", shape, workers)


def inverse_euler(alpha_rad: ArrayLike, beta_rad: ArrayLike, *, geometry: Geometry | None = None,
                  on_unreachable: str = "raise", workers: int = 2) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Strokes for needle Euler angles (alpha, beta); gamma0 is the mechanism's own."""
    a, b = np.broadcast_arrays(np.asarray(alpha_rad, dtype=float), np.asarray(beta_rad, dtype=float))
    axis = np.stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)], axis=-1)
    return inverse_axis(axis, geometry=geometry, on_unreachable=on_unreachable, label="alpha_rad/beta_rad",
                        workers=workers)
