#!/usr/bin/env python3
"""ROS 2 bag ingest: a rosbag2 MCAP of N samples at 1 kHz on 4 topics (JointState, Imu,
WrenchStamped, Float64MultiArray, as `tests/ros2_bags.write_bag` writes them) read and
mapped by the rig profile and written as a run file (`ingest.ros2.read_bag` then
`RunMcapWriter.write_frames`), paired and alternating in the same run against the floor of
any CDR path: the `mcap` reader decoding every message with `mcap_ros2` and doing nothing
with it. Target: ingest <= 2x the decode floor (the mapping and the run file cost less
than the decode). Prints messages/s of both.

    .venv/bin/python benchmarks/bench_ros2_ingest.py [--samples 20000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import harness as h

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.ros2_bags import PROFILE, write_bag


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5_000 if h.quick() else 20_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from mrlab.ingest.columns import Profile
    from mrlab.ingest.ros2 import read_bag
    from mrlab.store.mcap.writer import RunMcapWriter

    profile = Profile.parse(PROFILE.encode(), "ros.toml")
    with h.tempdir() as tmp:
        bag = tmp / "bag.mcap"
        bag.write_bytes(write_bag(args.samples, extra_topic=False))
        messages = 4 * args.samples
        print(f"bag: {args.samples} samples x 4 topics, {messages} messages, {bag.stat().st_size / 1e6:.1f} MB; "
              f"load {h.load()}", flush=True)

        def ingest(i: int) -> float:
            t = time.perf_counter()
            frames, _, _ = read_bag(bag, profile, file="bag.mcap")
            with open(tmp / f"run{i}.mcap", "wb") as fh:
                w = RunMcapWriter(fh, threads=2)
                w.write_frames(frames)
                w.finish()
            return time.perf_counter() - t

        def decode(i: int) -> float:
            t = time.perf_counter()
            with open(bag, "rb") as fh:
                for _ in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=False):
                    pass
            return time.perf_counter() - t

        p = h.paired(ingest, decode, repeats=args.repeats)
        print(f"ingest: {messages / min(p.target_s):,.0f} messages/s; mcap_ros2 decode alone: "
              f"{messages / min(p.baseline_s):,.0f} messages/s", flush=True)
        h.ratio_row("ROS 2 bag ingest vs the CDR decode floor", p, "<=", 2.0, level="kernel",
                    note="read_bag + RunMcapWriter against mcap reader + mcap_ros2 decode of the same bag")
    return 0


if __name__ == "__main__":
    sys.exit(main())
