"""RunMcapWriter: files the `mcap` package reads back, indexed and in log-time order;
vectorised frames, single messages, metadata, streamed attachments, bounded memory."""

from __future__ import annotations

import io
import os
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from mrlab.schemas import registry
from mrlab.signals import TopicFrame
from mrlab.store.mcap.foxglove import log_bytes
from mrlab.store.mcap.reader import read_topic
from mrlab.store.mcap.writer import RunMcapWriter
from tests.store.mcap.mcap_samples import T0_NS, ramp_frames


def _mcap(path: Path):
    return make_reader(open(path, "rb"), validate_crcs=True)


def test_file_is_valid_indexed_and_decodes_with_protobuf(write_run) -> None:
    path = write_run(ramp_frames(5000), chunk_size=1 << 14)
    reader = _mcap(path)
    summary = reader.get_summary()
    assert summary.statistics.message_count == 10_000
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
    assert all(len(ci.message_index_offsets) == 2 for ci in summary.chunk_indexes)
    assert {c.topic for c in summary.channels.values()} == {"/slave/actuators", "/lines/pressure"}
    assert {s.name for s in summary.schemas.values()} == {"mrlab.ActuatorState", "mrlab.LinePressures"}
    # payloads are real protobuf: the registry's classes parse them to the written values
    cls = registry().message_class("mrlab.ActuatorState")
    msgs = list(reader.iter_messages(topics=["/slave/actuators"], log_time_order=True))
    assert len(msgs) == 5000
    for i in (0, 1234, 4999):
        m = cls.FromString(msgs[i][2].data)
        assert (m.q1_m, m.q2_m, m.z_m) == (i, i + 0.1, i + 0.2)
        assert msgs[i][2].log_time == msgs[i][2].publish_time == T0_NS + i * 1_000_000
        assert msgs[i][2].sequence == i


def test_topics_on_one_time_base_are_interleaved_in_file_order(write_run) -> None:
    path = write_run(ramp_frames(3000), chunk_size=1 << 13)
    times = [m.log_time for _, _, m in _mcap(path).iter_messages(log_time_order=False)]
    assert times == sorted(times)
    assert len(times) == 6000


def test_different_time_bases_merge_in_log_time_order(write_run) -> None:
    fast = T0_NS + np.arange(4000, dtype=np.int64) * 1_000_000  # 1 kHz
    slow = T0_NS + 500_000 + np.arange(400, dtype=np.int64) * 10_000_000  # 100 Hz, offset
    frames = {
        "/slave/actuators": TopicFrame(fast, {"q1_m": np.arange(4000.0)}),
        "/needle/load": TopicFrame(slow, {"force_n": np.arange(400.0), "deflection_m": np.zeros(400)}),
    }
    path = write_run(frames, chunk_size=1 << 12, block_samples=1000)
    times = [m.log_time for _, _, m in _mcap(path).iter_messages(log_time_order=False)]
    assert times == sorted(times) and len(times) == 4400
    back = read_topic(path, "/needle/load")
    np.testing.assert_array_equal(back.t_ns, slow)
    np.testing.assert_array_equal(back.columns["force_n"], np.arange(400.0))
    back = read_topic(path, "/slave/actuators")
    np.testing.assert_array_equal(back.columns["q1_m"], np.arange(4000.0))
    assert "z_m" not in back.columns and "q2_m" not in back.columns  # never given: absent, not 0


def test_write_message_metadata_and_attachment_from_path(tmp_path: Path) -> None:
    upload = tmp_path / "upload.csv"
    payload = os.urandom(3 * (1 << 20) + 17)  # several streaming pieces, odd tail
    upload.write_bytes(payload)
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        ev = w.register_topic("/events")
        Log = registry().message_class("foxglove.Log")
        w.write_message(ev, T0_NS + 5, log_bytes(T0_NS + 5, {"kind": "annotation", "text": "start"}))
        raw = w.add_channel("/rig/json", message_encoding="json", schema_name="", schema_encoding="", schema_data=b"")
        w.write_message(raw, T0_NS + 7, b'{"x": 1}', publish_time_ns=T0_NS + 6, sequence=42)
        w.add_metadata("run", {"rig": "bench-a", "kind": "staircase"})
        w.add_attachment("upload.csv", "text/csv", upload, log_time_ns=T0_NS, create_time_ns=T0_NS - 1)
        w.finish()
    reader = _mcap(path)
    msgs = {ch.topic: m for _, ch, m in reader.iter_messages()}
    assert Log.FromString(msgs["/events"].data).message == "start"
    assert (msgs["/rig/json"].data, msgs["/rig/json"].publish_time, msgs["/rig/json"].sequence) == (b'{"x": 1}', T0_NS + 6, 42)
    assert reader.get_summary().channels[raw].schema_id == 0
    [meta] = list(reader.iter_metadata())
    assert (meta.name, meta.metadata) == ("run", {"rig": "bench-a", "kind": "staircase"})
    [att] = list(reader.iter_attachments())
    assert (att.name, att.media_type, att.log_time, att.create_time) == ("upload.csv", "text/csv", T0_NS, T0_NS - 1)
    assert att.data == payload


def test_attachment_from_path_is_streamed_not_loaded(tmp_path: Path) -> None:
    big = tmp_path / "big.bin"
    with open(big, "wb") as f:
        for _ in range(16):
            f.write(os.urandom(1 << 20))
    with open(os.devnull, "wb") as sink:
        w = RunMcapWriter(sink)
        tracemalloc.start()
        w.add_attachment("big.bin", "application/octet-stream", big)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    # 16 MiB attached; pieces are 1 MiB, so a few MiB at most are live at once
    assert peak < 4 * (1 << 20), peak


def test_memory_stays_bounded_for_an_hour_at_1khz() -> None:
    """3.6 M samples in 1 s blocks: traced memory at the end is what it was early on."""
    block = 1000 * 60  # one minute per call
    i = np.arange(block, dtype=np.float64)
    with open(os.devnull, "wb") as sink:
        w = RunMcapWriter(sink, compression="")
        tracemalloc.start()
        peaks = []
        for minute in range(60):
            t = T0_NS + (minute * block + np.arange(block, dtype=np.int64)) * 1_000_000
            w.write_frames({"/slave/actuators": TopicFrame(t, {"q1_m": i, "q2_m": i, "z_m": i})})
            peaks.append(tracemalloc.get_traced_memory()[0])
        tracemalloc.stop()
        w.finish()
    # live memory after a block: one pending partial chunk (<1 MiB) plus the chunk index
    # list (~100 B per chunk, ~200 chunks): no growth with the run's length beyond that
    assert max(peaks) < 4 * (1 << 20), peaks
    assert peaks[-1] - peaks[5] < 256 * 1024, (peaks[5], peaks[-1])


def test_flush_writes_the_open_chunk(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    f = open(path, "wb")
    w = RunMcapWriter(f, chunk_size=1 << 20, compression="")
    w.write_frames(ramp_frames(100))
    before = path.stat().st_size
    w.flush(fsync=True)
    assert path.stat().st_size > before + 100 * 2 * 31  # uncompressed: all 200 records went out
    w.finish()
    f.close()


@pytest.mark.parametrize(
    "frames, match",
    [
        ({"/nope": TopicFrame(np.arange(3), {})}, "not in the registry"),
        ({"/slave/actuators": TopicFrame(np.arange(3), {"q9_m": np.zeros(3)})}, "unknown field 'q9_m'"),
        ({"/events": TopicFrame(np.arange(3), {})}, "no fixed layout"),
        ({"/slave/actuators": TopicFrame(np.arange(3) - 1, {"q1_m": np.zeros(3)})}, "negative"),
    ],
)
def test_bad_frames_are_refused_with_the_reason(frames, match) -> None:
    w = RunMcapWriter(io.BytesIO())
    with pytest.raises(ValueError, match=match):
        w.write_frames(frames)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="compression"):
        RunMcapWriter(io.BytesIO(), compression="gzip")
    w = RunMcapWriter(io.BytesIO())
    with pytest.raises(ValueError, match="channel_id 7"):
        w.write_message(7, 0, b"")
    with pytest.raises(ValueError, match="must be str"):
        w.add_metadata("m", {"a": 1})
    w.finish()
    with pytest.raises(ValueError, match="finished"):
        w.write_frames(ramp_frames(2))


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_every_compression_reads_back(write_run, compression: str) -> None:
    path = write_run(ramp_frames(2000), compression=compression, chunk_size=1 << 14)
    assert {ci.compression for ci in _mcap(path).get_summary().chunk_indexes} == {compression}
    back = read_topic(path, "/lines/pressure")
    np.testing.assert_array_equal(back.columns["line2_pa"], -np.arange(2000.0) - 1)


def test_threaded_compression_writes_the_same_bytes(tmp_path: Path) -> None:
    frames = ramp_frames(20_000)
    out = {}
    for threads in (1, 2):
        buf = io.BytesIO()
        w = RunMcapWriter(buf, chunk_size=1 << 14, threads=threads)
        w.write_frames(frames)
        w.flush()
        w.write_frames(ramp_frames(100, t0_ns=T0_NS + 10**11))
        w.finish()
        out[threads] = buf.getvalue()
    assert out[1] == out[2]


def test_attachment_stream_that_does_not_add_up_is_refused() -> None:
    w = RunMcapWriter(io.BytesIO())
    with pytest.raises(ValueError, match="got 3 bytes, announced 5"):
        w.add_attachment_stream("a.bin", "application/octet-stream", [b"abc"], 5)
    with pytest.raises(ValueError, match="finished"):  # the record on disk is wrong now
        w.add_metadata("m", {})


def test_message_records_are_checked_and_renumbered() -> None:
    from mrlab.store.mcap import records as rec

    recs = rec.message(9, 4, 100, 99, b"xy") + rec.message(9, 5, 101, 100, b"z")
    offs = np.array([0, 31 + 2])
    w = RunMcapWriter(io.BytesIO())
    cid = w.add_channel("/rig/raw", message_encoding="raw", schema_name="", schema_encoding="", schema_data=b"")
    with pytest.raises(ValueError, match=r"channel ids \[9\] were not added"):
        w.write_message_records(recs, offs)
    with pytest.raises(ValueError, match="no entry in channel_map"):
        w.write_message_records(recs, offs, {8: cid})
    with pytest.raises(ValueError, match="Message records"):
        w.write_message_records(recs, np.array([1]))
    assert w.write_message_records(recs, offs, {9: cid}) == 2
    buf = io.BytesIO()
    w2 = RunMcapWriter(buf)
    c2 = w2.add_channel("/rig/raw", message_encoding="raw", schema_name="", schema_encoding="", schema_data=b"")
    w2.write_message_records(recs, offs, {9: c2})
    w2.finish()
    msgs = [m for _, _, m in make_reader(io.BytesIO(buf.getvalue())).iter_messages()]
    assert [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data) for m in msgs] == [(c2, 4, 100, 99, b"xy"), (c2, 5, 101, 100, b"z")]


def test_interleave_copies_runs_as_the_per_byte_merge_did() -> None:
    """Known truth: the per-byte scatter merge (the previous implementation) on time bases
    of different widths and rates, with ties and a non-monotone base."""
    import numpy as np

    from mrlab.store.mcap.frames import interleave

    rng = np.random.default_rng(5)
    for trial in range(20):
        groups = []
        for g in range(int(rng.integers(2, 5))):
            n, width, k = int(rng.integers(0, 60)), int(rng.integers(1, 40)), int(rng.integers(1, 3))
            t = np.sort(rng.integers(0, 50, n)).astype(np.int64) if trial % 5 else rng.integers(0, 50, n).astype(np.int64)
            rows = rng.integers(0, 256, (n, width * k)).astype(np.uint8)
            groups.append((t, list(range(10 * g, 10 * g + k)), rows, [width * i for i in range(k)]))
        t_all = np.concatenate([g[0] for g in groups])
        widths = np.concatenate([np.full(g[0].size, g[2].shape[1], dtype=np.int64) for g in groups])
        order = np.argsort(t_all, kind="stable")
        start = np.empty(order.size, dtype=np.int64)
        start[order] = np.concatenate(([0], np.cumsum(widths[order])[:-1])).astype(np.int64)
        want = np.empty(int(widths.sum()), dtype=np.uint8)
        base = 0
        for t, _, rows, _ in groups:
            rs = start[base: base + t.size]
            base += t.size
            want[rs[:, None] + np.arange(rows.shape[1])[None, :]] = rows
        buf, offs, ch, tt = interleave(groups)
        assert np.array_equal(buf, want), trial
        assert np.all(np.diff(offs) > 0) and offs.size == sum(g[0].size * len(g[1]) for g in groups)
