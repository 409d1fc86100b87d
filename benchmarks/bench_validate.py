"""Validation benchmark: every applicable check on 10-minute, 1 kHz runs.

For each experiment kind benchmarked (staircase, trapezoid, chirp, angle_compensation),
a synthetic run is built in this script (1 kHz actuators, line pressures, controller
state; 100 Hz IMU), written to a temporary MCAP with RunMcapWriter, and then measured:
  (r) read_run(path): the time to merely read the run's columns (the baseline)
  (v) validate_run(run, load_spec()): all check groups that apply to the kind
  (d) detect_kind(run): recognising the kind from the signals (runs without a kind)
Target (issue 4): (v) under 2 s for the 10-minute run; the ratio (v)/(r) is reported.

Usage: python benchmarks/bench_validate.py [--minutes M] [--repeat R] [--kinds a,b]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import harness as h
import numpy as np
from scipy import signal as sps

from mrlab.signals import RunSignals
from mrlab.store.mcap.reader import read_run
from mrlab.store.mcap.writer import RunMcapWriter
from mrlab.units import PSI_PA
from mrlab.validate import detect_kind, load_spec, validate_run

RATE = 1000.0
T0_NS = 1_700_000_000_000_000_000


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def lowpass_delay(x: np.ndarray, pole_hz: float, delay_s: float) -> np.ndarray:
    a = np.exp(-2 * np.pi * pole_hz / RATE)
    d = int(round(delay_s * RATE))
    xd = np.r_[np.full(d, x[0]), x[: x.size - d]]
    y, _ = sps.lfilter([1 - a], [1, -a], xd, zi=[a * xd[0]])
    return y


def staircase_master(n: int) -> np.ndarray:
    """1 mm steps (0.1 s ramp, 1 s hold), 40 up then 40 down, repeated to n samples."""
    per, ramp = int(1.1 * RATE), int(0.1 * RATE)
    levels = np.r_[np.arange(0, 41), np.arange(39, 0, -1)] * 1e-3
    cyc = np.repeat(levels, per)
    step = np.tile(np.r_[np.linspace(0, 1, ramp, endpoint=False), np.ones(per - ramp)], levels.size)
    prev = np.repeat(np.roll(levels, 1), per)
    one = prev + (cyc - prev) * step
    return np.resize(one, n)


def dead_zone(x: np.ndarray, width: float) -> np.ndarray:
    """Backlash of total `width` (play): vectorised over the monotonic runs of x."""
    out = np.empty_like(x)
    y = x[0] - width / 2
    h = width / 2
    dx = np.diff(x, prepend=x[0])
    sign = np.sign(dx)
    # runs of constant direction (ignoring stillness); inside a run the output is a
    # clipped running extreme, so the loop is over reversals, not samples
    nz = np.flatnonzero(sign != 0)
    if nz.size == 0:
        return np.full_like(x, y)
    d = sign[nz]
    cuts = nz[np.flatnonzero(np.diff(d) != 0) + 1]
    bounds = np.r_[0, cuts, x.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        seg = x[a:b]
        up = np.maximum.accumulate(np.maximum(seg - h, y))
        down = np.minimum.accumulate(np.minimum(seg + h, y))
        out[a:b] = up if dx[a:b].sum() >= 0 else down
        y = out[b - 1]
    return out


def build_run(kind: str, minutes: float) -> RunSignals:
    n = int(minutes * 60 * RATE)
    t = np.arange(n) / RATE
    rng = np.random.default_rng(0)
    if kind == "staircase":
        m1 = staircase_master(n) - 0.02  # -20..+20 mm about mid-stroke
    elif kind == "trapezoid":
        ph = (t / 5.0) % 1.0
        m1 = 0.03 * (np.clip(ph / 0.25, 0, 1) - np.clip((ph - 0.5) / 0.25, 0, 1)) - 0.015
    elif kind == "chirp":
        m1 = 0.01 * sps.chirp(t, f0=0.05, t1=t[-1], f1=1.5)
    elif kind == "angle_compensation":
        m1 = 0.004 * np.sin(2 * np.pi * 0.1 * t)
    else:
        raise ValueError(f"kind: no benchmark run for {kind!r}")
    m2 = 0.003 * np.sin(2 * np.pi * 0.07 * t + 1.0) if kind == "angle_compensation" else np.zeros(n)
    s1 = lowpass_delay(dead_zone(m1, 2.5e-3), 5.0, 0.1) + rng.normal(0, 1e-5, n)
    s2 = lowpass_delay(m2, 5.0, 0.1)
    p1 = 2e6 * (m1 - s1) + rng.normal(0, 0.05 * PSI_PA, n)
    cols = {
        "master_q1": m1, "master_q2": m2, "master_z": np.zeros(n),
        "slave_q1": s1, "slave_q2": s2, "slave_z": np.zeros(n),
        "motor_q1": np.zeros(n), "motor_q2": np.zeros(n), "motor_z": np.zeros(n),
        "line1": p1, "line2": rng.normal(0, 0.05 * PSI_PA, n), "line3": rng.normal(0, 0.05 * PSI_PA, n),
        "ctrl_mode": np.zeros(n), "ctrl_fault": np.zeros(n), "ctrl_pressure_loop": np.zeros(n),
        "ctrl_angle_feedback": (t >= 57.0).astype(float) if kind == "angle_compensation" else np.zeros(n),
    }
    run = RunSignals.from_flat(t, cols, t0_ns=T0_NS, metadata={"kind": kind, "clock_epoch_ns": str(T0_NS)})
    # IMU at 100 Hz: the needle angle, from the slave through kinematics where available
    ti = t[::10]
    try:
        from mrlab.kinematics import forward_from_mid

        fk = forward_from_mid(s1[::10], s2[::10])  # logged q is a displacement from mid-stroke
        th, phi = np.asarray(fk.theta_rad), np.asarray(fk.phi_rad)
    except ImportError:
        th, phi = 5.0 * (s1[::10] - s2[::10]), 0.3 + 2.5 * (s1[::10] + s2[::10])
    imu = RunSignals.from_flat(ti, {"imu_theta": th + rng.normal(0, 0.003, ti.size),
                                    "imu_phi": phi + rng.normal(0, 0.003, ti.size)}, t0_ns=T0_NS)
    run.topics.update(imu.topics)
    return run


def write_mcap(run: RunSignals, path: Path) -> None:
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        w.add_metadata("run", run.metadata)
        w.write_frames(run.topics)
        w.finish()


def median_time(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kinds", default="staircase,trapezoid,chirp,angle_compensation")
    args = ap.parse_args(argv)
    spec = load_spec()
    worst = 0.0
    print(f"bench_validate: {args.minutes:g} min at {RATE:g} Hz per run, spec {spec.version}, median of {args.repeat}")
    with tempfile.TemporaryDirectory() as d:
        for kind in args.kinds.split(","):
            tb0 = time.perf_counter()
            built = build_run(kind, args.minutes)
            tb = time.perf_counter() - tb0
            n = sum(len(f) * len(f.columns) for f in built.topics.values())
            path = Path(d) / f"{kind}.mcap"
            write_mcap(built, path)
            del built
            tr, run = median_time(lambda path=path: read_run(path), args.repeat)
            validate_run(run, spec)  # warm-up: imports, caches
            tv, res = median_time(lambda run=run: validate_run(run, spec), args.repeat)
            worst = max(worst, tv)
            td, (found, _) = median_time(lambda run=run: detect_kind(run), args.repeat)
            c = res.counts()
            print(f"{kind:>19}: (r) read_run {tr:6.3f} s  (v) validate_run {tv:6.3f} s  ratio (v)/(r) {tv / tr:5.2f}  "
                  f"(d) detect_kind {td:5.3f} s -> {found}  "
                  f"[{n / 1e6:.1f} M values, {path.stat().st_size / 1e6:.0f} MB MCAP, build {tb:.2f} s; "
                  f"{len(res.verdicts)} verdicts: {c['pass']} pass {c['fail']} fail {c['inconclusive']} inconclusive; "
                  f"kind {res.kind}]")
            del run, res
    print(f"worst validate_run {worst:.3f} s (target < 2 s: {'met' if worst < 2 else 'NOT met'}); peak RSS {peak_rss_mb():.0f} MB")
    h.emit(f"validate_run on arrays in memory, {args.minutes:g}-min run (worst kind)", "< 2 s",
           f"{worst:.3f} s (the end-to-end figure is `mrlab validate --force` in bench_validate_cli)", h.verdict(worst, "<", 2), level="kernel")
    return 0


if __name__ == "__main__":
    sys.exit(main())
