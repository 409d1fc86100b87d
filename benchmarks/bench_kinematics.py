#!/usr/bin/env python3
"""Kinematics benchmark (issue 3): FK and batched IK over 1,000,000 samples, the 1 mm
workspace map, against baselines measured in the same run:

  FK:  mrlab.kinematics.fk on 1 M random strokes (1 and 2 threads) vs a per-sample
       loop of the same call (timed on a subsample, scaled linearly; stated below).
  IK:  mrlab.kinematics.ik on the 1 M (theta, phi) of those strokes vs a per-sample
       scipy.optimize loop (brentq on the same closure residual, written with `math`
       scalars, bracketed as LIBRARY-NOTES advises; a new subsample each pair, scaled
       linearly), in alternating pairs (--repeats, median and range of the ratio), and
       the paper's Algorithm 1 per sample for reference.
  Map: the K1 map at 1 mm (3 arch angles, 0.4 mm stroke grid) and K2 coverage at 1 mm.

Targets: FK >= 5 M samples/s; batched IK >= 100x the per-sample loop; 1 mm map < 30 s
on 2 cores. Exit status 1 if a target is missed. Prints peak RSS.

    .venv/bin/python benchmarks/bench_kinematics.py [--samples 1000000] [--subsample 2000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import statistics
import sys
import time

import harness as h
import numpy as np
from scipy import optimize

from mrlab.kinematics import forward, inverse, inverse_paper, load_geometry
from mrlab.kinematics.ik import _residual_psi, _start
from mrlab.kinematics.workspace import default_arch_angles, liver_coverage, workspace_map


def best_of(fn, repeat: int = 3) -> float:
    """Best wall time of `repeat` runs (s)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def cpu_of(fn) -> float:
    """CPU time of one run (s, all threads): the figure that other jobs on a shared
    machine disturb least."""
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def scalar_ik(theta: float, phi: float, g, lo: float, hi: float) -> tuple[float, float]:
    """One target: brentq on the rail-1 residual e(psi) (math scalars), then closed form."""
    nx, ny, nz = math.sin(theta) * math.sin(phi), -math.cos(theta) * math.sin(phi), math.cos(phi)
    cv, sv = math.cos(g.coupler_angle_rad), math.sin(g.coupler_angle_rad)
    rho1 = g.link1_m + 0.5 * g.coupler_m * cv + g.coupler_arm_m * sv
    rho2 = 0.5 * g.coupler_m * sv - g.coupler_arm_m * cv
    lh, dz = g.handle_offset_m, g.plane_offset_m - g.pivot_z_m
    half = 0.5 * g.rail_separation_m

    def e(psi: float) -> float:
        c, s = math.cos(psi), math.sin(psi)
        ne = nx * c + ny * s
        inv = lh / math.sqrt(nz * nz + ne * ne)
        sl = (dz - ne * inv) / nz
        return sl * ny - nz * s * inv - (rho1 * cv + rho2 * sv) * c - (rho1 * sv - rho2 * cv) * s + half

    psi = optimize.brentq(e, lo, hi, xtol=1e-14)
    _, q1, q2, _right = _residual_psi(nx, ny, nz, psi, g)
    return float(q1), float(q2)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--subsample", type=int, default=2000, help="per-sample loop size (scaled)")
    ap.add_argument("--repeats", type=int, default=5, help="alternating batch/loop pairs for the IK ratio")
    ap.add_argument("--skip-map", action="store_true")
    args = ap.parse_args()
    g = load_geometry()
    n, m = args.samples, args.subsample
    rng = np.random.default_rng(0)
    q1, q2 = rng.uniform(g.stroke_min_m, g.stroke_max_m, (2, n))
    ok = True

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (other jobs slow the wall-time figures)")
    forward(q1[:1000], q2[:1000])  # warm caches
    t_fk1 = best_of(lambda: forward(q1, q2, workers=1))
    t_fk2 = best_of(lambda: forward(q1, q2, workers=2))
    c_fk = cpu_of(lambda: forward(q1, q2, workers=1))
    t0 = time.perf_counter()
    for i in range(m):
        forward(q1[i], q2[i], workers=1)
    t_fk_loop = (time.perf_counter() - t0) / m * n
    fk_rate = n / min(t_fk1, t_fk2)
    print(f"FK   {n:,} samples: 1 thread {t_fk1 * 1e3:.0f} ms ({n / t_fk1 / 1e6:.2f} M/s), "
          f"2 threads {t_fk2 * 1e3:.0f} ms ({n / t_fk2 / 1e6:.2f} M/s); CPU time 1 thread {c_fk * 1e3:.0f} ms "
          f"({n / c_fk / 1e6:.2f} M/s per core)")
    print(f"     per-sample loop of forward(): {m:,} samples timed, scaled to {n:,}: {t_fk_loop:.1f} s "
          f"-> batched is {t_fk_loop / min(t_fk1, t_fk2):.0f}x")
    hit = fk_rate >= 5e6
    ok &= hit
    print(f"     target >= 5 M samples/s: {'met' if hit else 'MISSED'} ({fk_rate / 1e6:.2f} M/s)")
    h.emit(f"batched FK, {n:,} samples", ">= 5 M/s", f"{fk_rate / 1e6:.2f} M/s ({t_fk_loop / min(t_fk1, t_fk2):.0f}x a per-sample loop)",
           h.verdict(fk_rate, ">=", 5e6), level="kernel")

    fk = forward(q1, q2)
    theta, phi = fk.theta_rad, fk.phi_rad
    _start(g)  # the start table is built once per geometry; not part of the timing
    inverse(theta[:1000], phi[:1000])  # warm: the thread pool's first start is not the kernel
    r1, r2 = inverse(theta, phi)
    err = max(np.abs(r1 - q1).max(), np.abs(r2 - q2).max())
    st = _start(g)
    worst = 0.0
    batch_cpu: list[float] = []
    loop_cpu: list[float] = []

    def batch(_: int) -> float:
        t0, c0 = time.perf_counter(), time.process_time()
        inverse(theta, phi)  # as a user calls it (default 2 threads)
        batch_cpu.append(time.process_time() - c0)
        return time.perf_counter() - t0

    def loop(i: int) -> float:
        nonlocal worst
        sl = np.arange(i * m, (i + 1) * m) % n  # a different subsample each pair
        t0, c0 = time.perf_counter(), time.process_time()
        for j in sl:
            a, b = scalar_ik(float(theta[j]), float(phi[j]), g, st.psi_lo, st.psi_hi)
            worst = max(worst, abs(a - q1[j]), abs(b - q2[j]))
        loop_cpu.append((time.process_time() - c0) / m * n)
        return (time.perf_counter() - t0) / m * n  # scaled to n samples

    pairs = h.paired(loop, batch, repeats=args.repeats)  # ratio = loop / batch: the speed-up
    cpu_ratios = [lc / bc for lc, bc in zip(loop_cpu, batch_cpu)]
    k = max(50, m // 20)
    t0 = time.perf_counter()
    for i in range(k):
        inverse_paper(theta[i], phi[i])
    t_alg1 = (time.perf_counter() - t0) / k * n
    ratio = pairs.median
    t_ik = statistics.median(pairs.baseline_s)
    print(f"IK   {n:,} samples batched: median {t_ik:.3f} s ({n / t_ik / 1e6:.2f} M/s) over {args.repeats} pairs, "
          f"max |IK(FK(q)) - q| = {err:.1e} m; CPU time {statistics.median(batch_cpu):.3f} s (all threads)")
    print(f"     per-sample scipy.optimize.brentq loop: {m:,} samples a pair, scaled to {n:,}: "
          f"median {statistics.median(pairs.target_s):.1f} s (max error {worst:.1e} m)")
    print(f"     Algorithm 1 (BFGS + Wolfe) per sample: {k:,} timed, scaled to {n:,}: {t_alg1:.0f} s")
    hit = ratio >= 100
    ok &= hit
    cpu_span = f"{statistics.median(cpu_ratios):.0f}x ({min(cpu_ratios):.0f}-{max(cpu_ratios):.0f})"
    print(f"     target batched >= 100x the per-sample loop: {'met' if hit else 'MISSED'} (median of {args.repeats} "
          f"alternating pairs {ratio:.0f}x wall, {min(pairs.ratios):.0f}-{max(pairs.ratios):.0f}; CPU {cpu_span})")
    h.emit(f"batched IK vs per-sample brentq loop, {n:,} samples, {args.repeats} pairs", ">= 100x",
           f"{ratio:.0f}x wall ({min(pairs.ratios):.0f}-{max(pairs.ratios):.0f}), CPU {cpu_span}; max error {err:.1e} m",
           h.verdict(ratio, ">=", 100), level="kernel", ratios=pairs.ratios)

    if not args.skip_map:
        t0 = time.perf_counter()
        wmap = workspace_map(g, voxel_m=1e-3)
        t_map = time.perf_counter() - t0
        t0 = time.perf_counter()
        cov = liver_coverage(g, arch_angles_rad=default_arch_angles(g), voxel_m=1e-3)
        t_cov = time.perf_counter() - t0
        print(f"MAP  1 mm, {wmap.samples:,} configurations -> {wmap.ijk.shape[0]:,} voxels: {t_map:.1f} s")
        print(f"     K2 coverage at 1 mm ({cov.liver_voxels:,} liver voxels, exact IK): {100 * cov.fraction:.1f} % "
              f"in {t_cov:.1f} s")
        hit = t_map < 30
        ok &= hit
        print(f"     target 1 mm map < 30 s: {'met' if hit else 'MISSED'} ({t_map:.1f} s)")
        h.emit("1 mm workspace map (K1)", "< 30 s", f"{t_map:.1f} s ({wmap.ijk.shape[0]:,} voxels)", h.verdict(t_map, "<", 30), level="kernel")
    print(f"peak RSS {peak_rss_mb():.0f} MB")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
