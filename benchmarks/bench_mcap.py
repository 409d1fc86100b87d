"""MCAP write and windowed-read benchmark: 600,000 samples x 12 float64 channels at
1 kHz (10 minutes) in 4 topics of 3 fields, one message per sample per topic, zstd.

Measured in the same run:
  (b) the plain per-message loop of the `mcap` package (mcap_protobuf Writer, protobuf)
  (w) RunMcapWriter.write_frames
and, for a 1 % window (6 s) of one topic:
  read_topic through the chunk and message indexes, against
  (d) decoding just that window's messages, already in memory, with protobuf one by one
  (n) the same with numpy (`TopicSpec.decode_fixed`): the floor of any decode
  (m) the `mcap` reader's own windowed iter_messages + protobuf decode
  (s) a full-file scan (`mcap` iter_messages over the topic + protobuf decode).
Targets (issue 2): (w) >= 10x faster than (b); the windowed query within 10 % of (d).

Usage: python benchmarks/bench_mcap.py [--samples N] [--repeat R]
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
from mcap.reader import make_reader
from mcap_protobuf.writer import Writer as ProtobufWriter

from mrlab.schemas import registry
from mrlab.signals import TopicFrame
from mrlab.store.mcap.reader import read_topic
from mrlab.store.mcap.writer import RunMcapWriter

TOPICS = {
    "/slave/actuators": ("q1_m", "q2_m", "z_m"),
    "/master/human/actuators": ("q1_m", "q2_m", "z_m"),
    "/master/motor/actuators": ("q1_m", "q2_m", "z_m"),
    "/lines/pressure": ("line1_pa", "line2_pa", "line3_pa"),
}
T0_NS = 1_700_000_000_000_000_000


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_frames(n: int) -> dict[str, TopicFrame]:
    """Bench-like signals: slow sines with 16-bit-ADC-like quantised noise."""
    rng = np.random.default_rng(0)
    t_s = np.arange(n) / 1000.0
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * 1_000_000
    frames = {}
    for k, (topic, fields) in enumerate(TOPICS.items()):
        scale = 2e5 if topic == "/lines/pressure" else 0.02
        cols = {}
        for j, f in enumerate(fields):
            clean = scale * np.sin(2 * np.pi * (0.1 + 0.05 * j) * t_s + k)
            cols[f] = np.round((clean + rng.normal(0, scale * 1e-3, n)) / (scale * 3e-5)) * (scale * 3e-5)
        frames[topic] = TopicFrame(t_ns, cols)
    return frames


def bench_baseline(frames: dict[str, TopicFrame], path: Path) -> float:
    reg = registry()
    classes = {t: reg.message_class(reg.spec(t).message) for t in frames}
    names = {t: list(fr.columns) for t, fr in frames.items()}
    cols = {t: [fr.columns[f].tolist() for f in names[t]] for t, fr in frames.items()}
    times = next(iter(frames.values())).t_ns.tolist()
    t0 = time.perf_counter()
    with open(path, "wb") as f:
        w = ProtobufWriter(f)
        for i, t in enumerate(times):
            for topic, cls in classes.items():
                c = cols[topic]
                msg = cls(**{names[topic][0]: c[0][i], names[topic][1]: c[1][i], names[topic][2]: c[2][i]})
                w.write_message(topic, msg, log_time=t, publish_time=t, sequence=i)
        w.finish()
    return time.perf_counter() - t0


def bench_writer(frames: dict[str, TopicFrame], path: Path, *, block: int | None = None, threads: int = 1) -> float:
    """write_frames of the whole run at once, or in blocks of `block` samples (streaming)."""
    n = len(next(iter(frames.values())))
    t0 = time.perf_counter()
    with open(path, "wb") as f:
        w = RunMcapWriter(f, threads=threads)
        step = block or n
        for i in range(0, n, step):
            w.write_frames({k: TopicFrame(fr.t_ns[i : i + step], {c: v[i : i + step] for c, v in fr.columns.items()}) for k, fr in frames.items()})
        w.finish()
    return time.perf_counter() - t0


def median_time(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=600_000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    n = args.samples
    msgs = n * len(TOPICS)
    frames = make_frames(n)
    reg = registry()
    print(f"mrlab MCAP benchmark: {n:,} samples x 12 channels (4 topics x 3 fields) at 1 kHz, {msgs:,} messages, zstd")
    print(f"peak RSS after building the data: {peak_rss_mb():.0f} MB")
    with tempfile.TemporaryDirectory() as tmp:
        base_path, ours_path = Path(tmp) / "baseline.mcap", Path(tmp) / "mrlab.mcap"
        tb = bench_baseline(frames, base_path)
        print(f"(b) mcap_protobuf Writer, per message : {tb:7.2f} s  {n / tb:12,.0f} samples/s  {msgs / tb:12,.0f} msg/s  "
              f"{base_path.stat().st_size / 1e6:6.1f} MB  peak RSS {peak_rss_mb():.0f} MB")
        tw = bench_writer(frames, ours_path)
        print(f"(w) RunMcapWriter.write_frames        : {tw:7.2f} s  {n / tw:12,.0f} samples/s  {msgs / tw:12,.0f} msg/s  "
              f"{ours_path.stat().st_size / 1e6:6.1f} MB  peak RSS {peak_rss_mb():.0f} MB")
        print(f"    ratio (b)/(w) = {tb / tw:.1f}x   (target >= 10x)")
        h.emit("RunMcapWriter.write_frames vs mcap_protobuf Writer per message (in memory, one run)", ">= 10x",
               f"{tb / tw:.1f}x ({msgs / tw / 1e6:.2f} M msg/s vs {msgs / tb / 1e3:.0f} k msg/s)", h.verdict(tb / tw, ">=", 10),
               level="kernel")
        tblk = bench_writer(frames, Path(tmp) / "blocks.mcap", block=10_000)
        print(f"(w) in 10 s blocks (streaming ingest)  : {tblk:7.2f} s  {n / tblk:12,.0f} samples/s  ratio (b)/(w) = {tb / tblk:.1f}x  peak RSS {peak_rss_mb():.0f} MB")
        tthr = bench_writer(frames, Path(tmp) / "threads.mcap", threads=2)
        print(f"(w) threads=2 (zstd on 2 workers)      : {tthr:7.2f} s  {n / tthr:12,.0f} samples/s  ratio (b)/(w) = {tb / tthr:.1f}x")

        # ---- windowed query: 1 % of the run, one topic, in the middle
        topic = "/slave/actuators"
        spec = reg.spec(topic)
        cls = reg.message_class(spec.message)
        a = T0_NS + (n // 2) * 1_000_000
        b = a + (n // 100) * 1_000_000
        t0 = time.perf_counter()
        read_topic(ours_path, topic, a, b)  # first call: summary parsed (then cached per file)
        t_cold = time.perf_counter() - t0
        t_read, fr = median_time(lambda: read_topic(ours_path, topic, a, b), args.repeat)
        assert len(fr) == n // 100, len(fr)
        np.testing.assert_array_equal(fr.columns["q1_m"], frames[topic].columns["q1_m"][n // 2 : n // 2 + n // 100])
        with open(ours_path, "rb") as f:  # the window's payloads, in memory, for (d) and (n)
            window = [m.data for _, _, m in make_reader(f).iter_messages(topics=[topic], starting_at=a, ending_before=b)]
        fields = [f.name for f in spec.fields]

        def decode_loop():
            out = {k: np.empty(len(window)) for k in fields}
            for i, data in enumerate(window):
                m = cls.FromString(data)
                for k in fields:
                    out[k][i] = getattr(m, k)
            return out

        blob = np.frombuffer(b"".join(window), dtype=np.uint8).reshape(len(window), -1)
        t_loop, _ = median_time(decode_loop, args.repeat)
        t_np, _ = median_time(lambda: spec.decode_fixed(blob), args.repeat)

        def mcap_read(**window):
            out = {k: [] for k in fields}
            with open(ours_path, "rb") as f:
                for _, _, m in make_reader(f).iter_messages(topics=[topic], log_time_order=False, **window):
                    msg = cls.FromString(m.data)
                    for k in fields:
                        out[k].append(getattr(msg, k))
            return {k: np.asarray(v) for k, v in out.items()}

        def mcap_window():
            return mcap_read(starting_at=a, ending_before=b)["q1_m"]

        def mcap_scan():
            return mcap_read()["q1_m"]

        t_mw, got = median_time(mcap_window, args.repeat)
        assert len(got) == n // 100
        t_scan, got = median_time(mcap_scan, 1)
        assert len(got) == n
        t_full, _ = median_time(lambda: read_topic(ours_path, topic), 3)
        k = n // 100
        print(f"\nwindowed query: {k:,} samples of {topic} (1 % of the run), median of {args.repeat}")
        print(f"    read_topic (chunk + message index, numpy decode): {t_read * 1e3:8.2f} ms  {k / t_read:12,.0f} samples/s  (first call {t_cold * 1e3:.2f} ms)")
        print(f"(d) decode just the window, protobuf loop, in memory : {t_loop * 1e3:8.2f} ms  read_topic / (d) = {t_read / t_loop:.2f}, first call / (d) = {t_cold / t_loop:.2f}  (target <= 1.10)")
        h.emit("read_topic of a 1 % window vs decoding just the window (protobuf loop, in memory)", "<= 1.1x",
               f"{t_read / t_loop:.2f}x ({t_read * 1e3:.2f} ms; first call {t_cold / t_loop:.2f}x); read_topic / numpy decode of the window in memory: {t_read / t_np:.1f}x",
               h.verdict(t_read / t_loop, "<=", 1.1), level="kernel")
        print(f"(n) decode just the window, numpy, in memory         : {t_np * 1e3:8.2f} ms  read_topic / (n) = {t_read / t_np:.1f}")
        print(f"(m) mcap reader windowed iter_messages + protobuf    : {t_mw * 1e3:8.2f} ms  (m) / read_topic = {t_mw / t_read:.1f}x")
        print(f"(s) full-file scan, mcap iter_messages + protobuf    : {t_scan * 1e3:8.2f} ms  (s) / read_topic = {t_scan / t_read:.0f}x")
        print(f"    read_topic of the whole topic (no window)        : {t_full * 1e3:8.2f} ms  {n / t_full:12,.0f} samples/s")
        print(f"peak RSS at the end: {peak_rss_mb():.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
