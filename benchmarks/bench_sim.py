"""Simulator speed: real-time factor of one robot (three axes, 0.1 ms internal step) at
1 kHz output, with and without the MCAP written; the pure-Python step loop on a short
run as the baseline measured in the same run; the per-cycle `Robot.step` path that the
device layer uses. Prints RTF, peak RSS and the ratios.

    .venv/bin/python benchmarks/bench_sim.py [--protocol chirp] [--tubing-ft 40]
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import harness as h
import numpy as np

from mrlab.store.mcap.frames import interleave as K_interleave


def _cpu_s() -> float:
    """CPU seconds of this process (all threads): the figure a loaded machine does not inflate."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _interleave_per_byte(groups):
    """The merge before issue 15 (baseline): every row scattered byte by byte through an
    (n x width) int64 index."""
    t_all = np.concatenate([g[0] for g in groups])
    if len(groups) == 1:
        return K_interleave(groups)
    width_all = np.concatenate([np.full(g[0].size, g[2].shape[1], dtype=np.int64) for g in groups])
    order = np.argsort(t_all, kind="stable")
    starts_sorted = np.concatenate(([0], np.cumsum(width_all[order])[:-1]))
    row_start = np.empty_like(starts_sorted)
    row_start[order] = starts_sorted
    buf = np.empty(int(width_all.sum()), dtype=np.uint8)
    offs_l, ch_l, t_l = [], [], []
    base = 0
    for t, cids, rows, rel in groups:
        n, width = rows.shape
        rs = row_start[base: base + n]
        base += n
        buf[rs[:, None] + np.arange(width, dtype=np.int64)[None, :]] = rows
        offs_l.append((rs[:, None] + np.asarray(rel, dtype=np.int64)[None, :]).ravel())
        ch_l.append(np.tile(np.asarray(cids, dtype=np.uint16), n))
        t_l.append(np.repeat(t.astype(np.uint64), len(cids)))
    offs = np.concatenate(offs_l)
    by_off = np.argsort(offs, kind="stable")
    return buf, offs[by_off], np.concatenate(ch_l)[by_off], np.concatenate(t_l)[by_off]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--protocol", default="chirp")
    ap.add_argument("--tubing-ft", type=float, default=40.0)
    ap.add_argument("--baseline-s", type=float, default=2.0, help="length of the pure-Python baseline run")
    args = ap.parse_args()

    from mrlab.protocols import get_protocol
    from mrlab.sim import Command, Robot, simulate
    from mrlab.sim import kernel as K
    from mrlab.store.runfile import write_run as write_run_mcap

    length_m = args.tubing_ft * 0.3048
    proto = get_protocol(args.protocol)
    t0 = time.perf_counter()
    simulate(proto.with_params(duration_s=1.0) if "duration_s" in proto.params else proto, tubing_length_m=length_m)
    warm = time.perf_counter() - t0
    print(f"numba: {K.HAVE_NUMBA}; warm-up (JIT cache load or compile) {warm:.2f} s")

    t0, c0 = time.perf_counter(), _cpu_s()
    run = simulate(proto, tubing_length_m=length_m, seed=1)
    sim_s, sim_cpu = time.perf_counter() - t0, _cpu_s() - c0
    dur = proto.duration_s
    print(f"{proto.name}: {dur:.0f} s simulated at 1 kHz, 3 axes, substep 0.1 ms")
    print(f"  simulate() only:        {sim_s:7.3f} s   RTF {dur / sim_s:8.1f}x; CPU {sim_cpu:.2f} s")

    with tempfile.TemporaryFile() as fh:
        t0, c0 = time.perf_counter(), _cpu_s()
        run = simulate(proto, tubing_length_m=length_m, seed=1)
        n_msgs = write_run_mcap(run, fh).summary().statistics.message_count
        both_s, both_cpu = time.perf_counter() - t0, _cpu_s() - c0
        size = fh.tell()
    print(f"  simulate() + MCAP:      {both_s:7.3f} s   RTF {dur / both_s:8.1f}x   ({n_msgs} messages, {size / 1e6:.1f} MB); "
          f"CPU {both_cpu:.2f} s = RTF {dur / both_cpu:.1f}x per CPU second; load average {os.getloadavg()[0]:.1f}")

    # the MCAP write alone, with the run-copy merge and with the per-byte scatter merge it replaced (paired)
    import mrlab.store.mcap.writer as W

    def write_s() -> float:
        with tempfile.TemporaryFile() as fh:
            t0 = time.perf_counter()
            write_run_mcap(run, fh)
            return time.perf_counter() - t0

    fast = min(write_s() for _ in range(2))
    W.interleave = _interleave_per_byte
    try:
        slow = min(write_s() for _ in range(2))
    finally:
        W.interleave = K_interleave
    print(f"  MCAP write only: {fast:7.3f} s (runs merge) vs {slow:7.3f} s (per-byte scatter merge, before): "
          f"ratio {slow / fast:.2f}x; sim share of simulate()+MCAP {sim_s / (sim_s + fast):.0%}")
    h.emit(f"MCAP write of the simulated {proto.name}: run-copy merge vs the per-byte merge before it", "faster",
           f"{fast:.2f} s vs {slow:.2f} s ({slow / fast:.2f}x)", h.verdict(slow / fast, ">", 1.0), level="kernel")

    # the chunk compression of simulated runs (store.runfile.RUN_COMPRESSION*), paired against
    # zstd level 3 (the writer's default, the choice before) and lz4: CPU seconds, wall and
    # size; each file read back by the mcap library (as Foxglove's readers) and by ours
    from mcap.reader import make_reader

    from mrlab.store.mcap.reader import read_run
    from mrlab.store.runfile import RUN_COMPRESSION, RUN_COMPRESSION_LEVEL

    figures = {}
    for comp, level in ((RUN_COMPRESSION, RUN_COMPRESSION_LEVEL), ("zstd", 3), ("lz4", 0)):
        best = (float("inf"), float("inf"), 0)
        for _ in range(3):
            with tempfile.NamedTemporaryFile(suffix=".mcap") as fh:
                t0, c0 = time.perf_counter(), _cpu_s()
                write_run_mcap(run, fh, compression=comp, compression_level=level or 3)
                fh.flush()
                best = min(best, (time.perf_counter() - t0, _cpu_s() - c0, fh.tell()))
                if _ == 0:
                    with open(fh.name, "rb") as f:
                        n_lib = sum(1 for _m in make_reader(f).iter_messages())
                    back = read_run(fh.name)
                    assert n_lib == n_msgs and back.topics.keys() == run.topics.keys(), (comp, level)
        figures[(comp, level)] = best
        print(f"  MCAP write {comp} level {level or '-'}: wall {best[0]:6.3f} s, CPU {best[1]:6.3f} s, "
              f"{best[2] / 1e6:6.1f} MB (read back by the mcap library: {n_lib} messages, and by store.mcap)")
    chosen, z3 = figures[(RUN_COMPRESSION, RUN_COMPRESSION_LEVEL)], figures[("zstd", 3)]
    h.emit(f"MCAP write of the simulated {proto.name}: {RUN_COMPRESSION} level {RUN_COMPRESSION_LEVEL} vs zstd level 3",
           "less CPU, size within 2 %",
           f"CPU {chosen[1]:.2f} s vs {z3[1]:.2f} s ({z3[1] / chosen[1]:.2f}x), {chosen[2] / 1e6:.1f} vs {z3[2] / 1e6:.1f} MB",
           h.verdict(z3[1] / chosen[1], ">", 1.0) if chosen[2] <= 1.02 * z3[2] else "FAIL", level="kernel")

    # baseline: the same kernel as a plain Python loop, on a short stretch of the protocol
    robot = Robot(tubing_length_m=length_m, seed=1, setup=proto.setup)
    ref = proto.reference(1000.0)
    nb = int(args.baseline_s * 1000)
    hmode = np.broadcast_to(np.asarray(ref.human_force, float), (nb, 3)).copy()
    out = np.zeros((nb, 3, K.NO))
    sub = robot.substeps(1e-3)
    t0 = time.perf_counter()
    K.run_block_py(robot.state, robot.lp, robot.lq, robot.p, 1e-3 / sub, sub, ref.human[:nb].copy(), hmode,
                   ref.motor_m[:nb].copy(), ref.pressure_pa[:nb].copy(), ref.pressure_loop[:nb].astype(float), out)
    py_s = time.perf_counter() - t0
    py_rtf = args.baseline_s / py_s
    print(f"  baseline pure-Python kernel, {args.baseline_s:.0f} s: {py_s:7.3f} s   RTF {py_rtf:8.2f}x")

    # real-time stepping path: one Robot.step per 1 ms cycle
    robot.reset()
    cmd = Command()
    n_step = 20000
    t0 = time.perf_counter()
    for k in range(n_step):
        robot.step(1e-3, Command(human=(float(ref.human[k, 0]), 0.0, 0.0)) if k % 1 == 0 else cmd)
    step_s = time.perf_counter() - t0
    print(f"  Robot.step per cycle, {n_step} cycles: {step_s / n_step * 1e6:6.1f} us/cycle   RTF {n_step * 1e-3 / step_s:8.1f}x")

    print(f"ratio simulate()+MCAP vs pure-Python baseline: {(dur / both_s) / py_rtf:.0f}x")
    print(f"ratio simulate() only vs pure-Python baseline: {(dur / sim_s) / py_rtf:.0f}x")
    print(f"target >= 50x real time with MCAP: {'met' if dur / both_s >= 50 else 'NOT met'}")
    h.emit(f"simulate() + MCAP, {proto.name} {dur:.0f} s at 1 kHz: real-time factor", ">= 50x",
           f"{dur / both_s:.1f}x ({both_s:.2f} s; simulate() alone {dur / sim_s:.1f}x; {(dur / both_s) / py_rtf:.0f}x the pure-Python kernel)",
           h.verdict(dur / both_s, ">=", 50), level="kernel")
    print(f"peak RSS: {peak_rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
