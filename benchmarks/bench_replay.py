"""Replay export benchmark: a 10-minute, 1 kHz run to .rrd with columnar send_columns
(target < 3 s), against a per-row `rr.log` export of the same entities measured in the
same process (on a 10 s slice, extrapolated: the per-row path runs ~20 k rows/s, so a full
run would take minutes), plus the service's MCAP -> .rrd path (the run file exported block
by block, in its own process). Prints peak RSS.

    .venv/bin/python benchmarks/bench_replay.py [--minutes 10] [--rate 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

import harness as h
import numpy as np
import rerun as rr
from rss import peak_rss_mb

from mrlab.replay import entities as E
from mrlab.replay import export_rrd
from mrlab.signals import RunSignals

T0_NS = 1_700_000_000_000_000_000


def bench_run(minutes: float, rate_hz: float) -> RunSignals:
    """A trapezoid-tracking run with every bench channel (19 signals on 8 topics)."""
    n = int(minutes * 60 * rate_hz)
    t = np.arange(n) / rate_hz
    rng = np.random.default_rng(0)
    tri = 2 * np.abs(((t / 5.0) % 1.0) - 0.5)  # 5 s period
    master = 0.015 * np.clip(3 * tri - 1, -1, 1)  # trapezoid 30 mm p-p (A5)
    slave = 0.95 * np.interp(t - 0.1, t, master)
    return RunSignals.from_flat(t, {
        "master_q1": master, "master_q2": -master, "master_z": 0.5 * master,
        "motor_q1": 0 * t, "motor_q2": 0 * t, "motor_z": 0 * t,
        "slave_q1": slave, "slave_q2": -slave, "slave_z": 0.04 + 0.5 * slave,
        "line1": 2e4 * np.gradient(master) * rate_hz + rng.normal(0, 300, n),
        "line2": -2e4 * np.gradient(master) * rate_hz + rng.normal(0, 300, n),
        "line3": rng.normal(0, 300, n),
        "imu_theta": 3 * slave, "imu_phi": 0.3 + 0 * t,
        "needle_force": rng.normal(0.5, 0.05, n), "needle_deflection": 0 * t, "master_force": rng.normal(0.6, 0.05, n),
        "ctrl_mode": np.where(t > t[-1] / 2, 1.0, 0.0), "ctrl_fault": 0 * t,
    }, t0_ns=T0_NS, metadata={"kind": "trapezoid", "clock_epoch_ns": str(T0_NS)})


def per_row_export(run: RunSignals, out: Path, seconds: float) -> int:
    """Baseline: the same time series entities, one rr.log per sample and entity."""
    rec = rr.RecordingStream(E.APPLICATION_ID, recording_id="per-row")
    rec.save(out)
    groups = []
    for axis in E.AXES:
        for src in E.SOURCES:
            if run.has(src.prefix + axis):
                groups.append((E.position("", axis, src.key), [src.prefix + axis], E.MM))
    groups += [("/" + E.PRESSURE, ["line1", "line2", "line3"], E.KPA), ("/" + E.NEEDLE_ANGLE, ["imu_theta", "imu_phi"], E.DEG),
               ("/" + E.NEEDLE_FORCE, ["needle_force"], 1.0), ("/" + E.MASTER_FORCE, ["master_force"], 1.0),
               ("/" + E.NEEDLE_DEFLECTION, ["needle_deflection"], E.MM)]
    t = run.signal("slave_q1")[0]
    k = int(np.searchsorted(t, seconds))
    cols = [(path, np.column_stack([run.signal(s)[1][:k] for s in names]) * scale) for path, names, scale in groups]
    rows = 0
    for i in range(k):
        rec.set_time(E.TIMELINE, duration=float(t[i]))
        for path, block in cols:
            rec.log(path, rr.Scalars(block[i]))
            rows += 1
    rec.flush()
    rec.disconnect()
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--baseline-seconds", type=float, default=10.0)
    ap.add_argument("--file-export", nargs=2, metavar=("MCAP", "CACHE_DIR"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.file_export:
        from mrlab.replay import cached_rrd

        t0 = time.perf_counter()
        cached_rrd("bench", args.file_export[0], "trapezoid", args.file_export[1])
        print(json.dumps({"seconds": time.perf_counter() - t0, "peak_rss_mb": peak_rss_mb()}))
        return 0

    run = bench_run(args.minutes, args.rate)
    n = len(run.signal("slave_q1")[0])
    n_signals = sum(len(f.columns) for f in run.topics.values())
    rss_data = peak_rss_mb()
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp:
        tmp = Path(tmp)
        export_rrd(bench_run(0.05, args.rate), tmp / "warm.rrd", kind="trapezoid", recording_id="warm")  # imports, JIT-free warm-up
        load_before = os.getloadavg()[0]
        c0, t0 = time.process_time(), time.perf_counter()
        out = export_rrd(run, tmp / "run.rrd", kind="trapezoid", recording_id="bench")
        columnar_s = time.perf_counter() - t0
        columnar_cpu_s = time.process_time() - c0
        size_mb = out.stat().st_size / 1e6
        rss_columnar = peak_rss_mb()

        t0 = time.perf_counter()
        rows = per_row_export(run, tmp / "per_row.rrd", args.baseline_seconds)
        per_row_slice_s = time.perf_counter() - t0
        per_row_full_s = per_row_slice_s * n / (args.baseline_seconds * args.rate)

        from mrlab.store.mcap.writer import RunMcapWriter

        mcap = tmp / "run.mcap"
        with open(mcap, "wb") as fh:
            w = RunMcapWriter(fh)
            w.add_metadata("mrlab.run", dict(run.metadata, **{f"fields:{tp}": ",".join(f.columns) for tp, f in run.topics.items()}))
            w.write_frames(run.topics)
            w.finish()
        del run, out
        # the service's path (cached_rrd: the run file read and exported block by block),
        # in a process of its own so its peak RSS is its own
        child = subprocess.run([sys.executable, __file__, "--file-export", str(mcap), str(tmp / "cache")],
                               capture_output=True, text=True, check=True)
        file_path = json.loads(child.stdout.strip().splitlines()[-1])

    rate = n / columnar_s
    print(f"run: {args.minutes:g} min at {args.rate:g} Hz = {n:,} samples x {n_signals} signals")
    print(f"columnar export (send_columns): {columnar_s:.2f} s  ({rate / 1e3:,.0f} k samples/s, {size_mb:.1f} MB .rrd)"
          f"  target < 3 s: {'PASS' if columnar_s < 3.0 else 'FAIL'}")
    print(f"  CPU time of the export, all threads: {columnar_cpu_s:.2f} s; load average {load_before:.1f} on"
          f" {os.cpu_count()} cores when it started (wall time grows with other processes' load)")
    print(f"per-row rr.log baseline: {rows:,} log calls on a {args.baseline_seconds:g} s slice in {per_row_slice_s:.2f} s,"
          f" extrapolated to the full run: {per_row_full_s:.0f} s (time series only, no 3D/XY)")
    print(f"ratio per-row / columnar: {per_row_full_s / columnar_s:.0f}x")
    h.emit(f".rrd export of a {args.minutes:g}-min run in memory (send_columns)", "< 3 s",
           f"{columnar_s:.2f} s ({per_row_full_s / columnar_s:.0f}x faster than per-row rr.log); from the run file (cached_rrd, "
           f"own process) {file_path['seconds']:.2f} s, peak RSS {file_path['peak_rss_mb']:.0f} MB", h.verdict(columnar_s, "<", 3.0), level="kernel")
    print(f"MCAP -> .rrd via cached_rrd (run file read and exported in 1-minute blocks): {file_path['seconds']:.2f} s,"
          f" peak RSS {file_path['peak_rss_mb']:.0f} MB in its own process (1 h at 1 kHz must stay under 1 GB)")
    print(f"peak RSS of the in-memory export: {rss_data:.0f} MB with the run in memory, {rss_columnar:.0f} MB after"
          f" the columnar export")
    return 0 if columnar_s < 3.0 else 1


if __name__ == "__main__":
    sys.exit(main())
