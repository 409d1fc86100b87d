"""Whole-file reads decode chunk by chunk into arrays of the channel's message count
(bounded memory): same columns as windowed reads and blocks; the sink joins pieces when
a count does not add up, and flags a channel whose chunks decode to other fields."""

from __future__ import annotations

import numpy as np

from mrlab.store.mcap.decode import _Sink
from mrlab.store.mcap.reader import iter_blocks, read_run, read_topic
from tests.store.mcap.mcap_samples import T0_NS, ramp_frames

MS = 1_000_000


def test_whole_read_equals_windows_and_blocks(write_run) -> None:
    n = 20_000
    path = write_run(ramp_frames(n), chunk_size=1 << 13)
    whole = read_run(path)
    halves = [read_topic(path, "/slave/actuators", a, b) for a, b in
              ((None, T0_NS + 7_777 * MS), (T0_NS + 7_777 * MS, None))]
    blocks = list(iter_blocks(path, block_ns=3_000 * MS))
    for topic, fr in whole.topics.items():
        assert len(fr) == n and np.all(np.diff(fr.t_ns) > 0)
        joined = np.concatenate([b.topics[topic].t_ns for b in blocks])
        np.testing.assert_array_equal(joined, fr.t_ns)
    slave = whole.topics["/slave/actuators"]
    for k, v in slave.columns.items():
        np.testing.assert_array_equal(np.concatenate([h.columns[k] for h in halves]), v)


def piece(a: int, b: int, dtype=np.float64):
    return np.arange(a, b, dtype=np.int64), {"x": np.arange(a, b).astype(dtype), "y": -np.arange(a, b).astype(dtype)}


def joined(s: _Sink):
    parts = s.out()
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1]["x"] for p in parts])


def test_sink_fills_the_expected_count_in_place() -> None:
    s = _Sink(10)
    s.add(*piece(0, 4))
    s.add(*piece(4, 10))
    parts = s.out()
    assert len(parts) == 1
    np.testing.assert_array_equal(parts[0][0], np.arange(10))
    np.testing.assert_array_equal(parts[0][1]["y"], -np.arange(10.0))


def test_sink_spills_on_more_or_fewer_than_expected_and_flags_another_layout() -> None:
    more = _Sink(5)
    for a in range(0, 12, 4):
        more.add(*piece(a, a + 4))
    t, x = joined(more)
    np.testing.assert_array_equal(t, np.arange(12))
    np.testing.assert_array_equal(x, np.arange(12.0))
    fewer = _Sink(100)
    fewer.add(*piece(0, 3))
    assert [len(p[0]) for p in fewer.out()] == [3]
    other = _Sink(8)  # fields or types that change: the channel is decoded whole instead
    other.add(*piece(0, 4))
    assert not other.mixed
    other.add(*piece(4, 8, dtype=object))
    assert other.mixed
    fewer_fields = _Sink(8)
    fewer_fields.add(*piece(0, 4))
    t, cols = piece(4, 8)
    del cols["y"]
    fewer_fields.add(t, cols)
    assert fewer_fields.mixed
    unknown = _Sink(0)  # no statistics: pieces kept as they come
    unknown.add(*piece(0, 2))
    unknown.add(*piece(2, 5))
    assert [len(p[0]) for p in unknown.out()] == [2, 3]


def test_chunks_with_other_fields_read_as_the_whole_channel(tmp_path) -> None:
    from mrlab.signals import TopicFrame
    from mrlab.store.mcap.decode import _decode_part, _Decoders
    from mrlab.store.mcap.mcapfile import McapFile
    from mrlab.store.mcap.writer import RunMcapWriter

    t = T0_NS + np.arange(4000, dtype=np.int64) * MS
    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=1 << 12)
        w.write_frames({"/slave/actuators": TopicFrame(t[:2000], {"q1_m": np.ones(2000), "q2_m": np.zeros(2000)})})
        w.write_frames({"/slave/actuators": TopicFrame(t[2000:], {"q1_m": np.full(2000, 2.0)})})
        w.finish()
    got = read_topic(path, "/slave/actuators")
    with McapFile(path) as mf:
        info = mf.summary.channels_on("/slave/actuators")[0]
        t_all, want = _decode_part(_Decoders(mf), info, mf.gather([info.id])[info.id])
    np.testing.assert_array_equal(got.t_ns, t_all)
    assert set(got.columns) == set(want)
    for k, v in want.items():
        np.testing.assert_array_equal(got.columns[k], v)
