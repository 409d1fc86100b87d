"""Reading run files: the summary, windowed topic reads through the chunk and message
indexes (touching only overlapping chunks), runs with events, blocks, raw messages, and
the fallbacks (foreign layouts, files without indexes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from mcap.writer import IndexType, Writer

from mrlab.errors import CorruptMcap, NotFound
from mrlab.schemas import registry
from mrlab.signals import TopicFrame
from mrlab.store.mcap import reader as reader_mod
from mrlab.store.mcap.foxglove import log_bytes
from mrlab.store.mcap.reader import iter_blocks, read_raw_messages, read_run, read_summary, read_topic
from mrlab.store.mcap.writer import RunMcapWriter
from tests.store.mcap.mcap_samples import T0_NS, ramp_frames

MS = 1_000_000


def test_summary_lists_channels_counts_times_metadata_attachments(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=1 << 13)
        w.write_frames(ramp_frames(3000))
        w.add_metadata("run", {"rig": "bench-a", "clock_epoch_ns": str(T0_NS)})
        w.add_attachment("upload.csv", "text/csv", b"t_s\n0\n", log_time_ns=T0_NS)
        w.finish()
    s = read_summary(path)
    assert s.profile == "mrlab"
    assert s.topics == ["/lines/pressure", "/slave/actuators"]
    ch = s.channel("/slave/actuators")
    assert (ch.schema_name, ch.schema_encoding, ch.message_encoding) == ("mrlab.ActuatorState", "protobuf", "protobuf")
    assert (ch.message_count, ch.start_ns, ch.end_ns) == (3000, T0_NS, T0_NS + 2999 * MS)
    assert s.message_count == 6000 and s.statistics.chunk_count > 2
    assert s.metadata == [("run", {"rig": "bench-a", "clock_epoch_ns": str(T0_NS)})]
    assert [(a.name, a.media_type, a.size) for a in s.attachments] == [("upload.csv", "text/csv", 6)]
    assert s.indexed
    with pytest.raises(NotFound, match="/nope"):
        s.channel("/nope")


def test_summary_of_an_unfinished_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    f = open(path, "wb")
    w = RunMcapWriter(f)
    w.write_frames(ramp_frames(10))
    w.flush()
    with pytest.raises(CorruptMcap, match="no end magic"):
        read_summary(path)
    # ...but the data already flushed reads with a scan
    np.testing.assert_array_equal(read_topic(path, "/slave/actuators").columns["q1_m"], np.arange(10.0))
    f.close()


def test_window_is_half_open_and_touches_only_overlapping_chunks(write_run, monkeypatch) -> None:
    n = 100_000
    path = write_run(ramp_frames(n), chunk_size=1 << 14)
    chunks = read_summary(path).chunk_indexes
    opened = []
    real = reader_mod.McapFile.chunk_records

    def spy(self, ci):
        opened.append(ci.chunk_start_offset)
        return real(self, ci)

    monkeypatch.setattr(reader_mod.McapFile, "chunk_records", spy)
    a, b = T0_NS + 50_000 * MS, T0_NS + 51_000 * MS  # a 1 % window
    fr = read_topic(path, "/slave/actuators", a, b)
    assert len(fr) == 1000 and fr.t_ns[0] == a and fr.t_ns[-1] == b - MS  # [a, b)
    np.testing.assert_array_equal(fr.columns["q2_m"], np.arange(50_000, 51_000) + 0.1)
    overlapping = [ci for ci in chunks if ci.message_end_time >= a and ci.message_start_time < b]
    assert set(opened) == {ci.chunk_start_offset for ci in overlapping}
    assert len(opened) <= 0.03 * len(chunks), (len(opened), len(chunks))


def test_empty_and_bad_windows(write_run) -> None:
    path = write_run(ramp_frames(100))
    assert len(read_topic(path, "/slave/actuators", T0_NS + 5 * MS, T0_NS + 5 * MS)) == 0
    assert len(read_topic(path, "/slave/actuators", T0_NS + 10**12)) == 0
    with pytest.raises(ValueError, match="end_ns"):
        read_topic(path, "/slave/actuators", 10, 5)
    with pytest.raises(NotFound, match="/needle/imu"):
        read_topic(path, "/needle/imu")


_FIELDS = {
    "/slave/actuators": ("q1_m", "q2_m", "z_m"),
    "/needle/load": ("force_n", "deflection_m"),
    "/controller/state": ("mode", "fault", "pressure_loop", "angle_feedback"),
}


@st.composite
def _runs(draw):
    frames = {}
    for topic in draw(st.lists(st.sampled_from(sorted(_FIELDS)), min_size=1, max_size=3, unique=True)):
        n = draw(st.integers(0, 400))
        steps = draw(arrays(np.int64, n, elements=st.integers(0, 5 * MS)))
        t = T0_NS + np.cumsum(steps)
        if n and draw(st.booleans()):  # out-of-order log times are legal MCAP too
            t = t[np.asarray(draw(st.permutations(range(n))))]
        if topic == "/controller/state":  # fixed32 fields: integers survive as float64
            cols = {f: draw(arrays(np.uint32, n)).astype(np.float64) for f in _FIELDS[topic]}
        else:
            cols = {f: draw(arrays(np.float64, n, elements=st.floats(allow_nan=False, width=64))) for f in _FIELDS[topic]}
        frames[topic] = TopicFrame(t, cols)
    return frames


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(frames=_runs(), chunk_size=st.sampled_from([200, 4096, 1 << 20]), window=st.tuples(st.integers(-MS, 2000 * MS), st.integers(0, 2000 * MS)))
def test_roundtrip_property(tmp_path_factory, frames, chunk_size, window) -> None:
    """Any frames -> write -> read_topic gives them back, whole and over any window."""
    path = tmp_path_factory.mktemp("rt") / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=chunk_size, block_samples=97)
        w.write_frames(frames)
        w.finish()
    a = T0_NS + window[0]
    b = a + window[1]
    for topic, fr in frames.items():
        if len(fr) == 0:
            continue
        whole = read_topic(path, topic)
        order = np.argsort(fr.t_ns, kind="stable")
        np.testing.assert_array_equal(whole.t_ns, fr.t_ns[order])
        for k, v in fr.columns.items():
            np.testing.assert_array_equal(whole.columns[k], v[order])
        part = read_topic(path, topic, a, b)
        keep = (fr.t_ns[order] >= a) & (fr.t_ns[order] < b)
        np.testing.assert_array_equal(part.t_ns, fr.t_ns[order][keep])
        for k, v in fr.columns.items():
            np.testing.assert_array_equal(part.columns[k], v[order][keep])


def test_read_run_with_events_verdicts_and_metadata(tmp_path: Path) -> None:
    reg = registry()
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        w.write_frames(ramp_frames(1000))
        Verdict = reg.message_class("mrlab.Verdict")
        ev = {"kind": "fault", "severity": "error", "text": "line 1 over-pressure", "source": "rig", "duration_s": 0.25}
        w.write_message(w.register_topic("/events"), T0_NS + 100 * MS, log_bytes(T0_NS + 100 * MS, ev))
        w.write_message(
            w.register_topic("/validation/verdicts"),
            T0_NS + 900 * MS,
            Verdict(check_id="motion_transmission.dead_zone", spec_ids=["A2"], status="inconclusive", value=float("nan")).SerializeToString(),
        )
        w.add_metadata("run", {"rig": "bench-a", "clock_epoch_ns": str(T0_NS)})
        w.finish()
    run = read_run(path)
    assert sorted(run.topics) == ["/lines/pressure", "/slave/actuators"]  # events are not sample topics
    assert run.t0_ns == T0_NS and run.metadata["rig"] == "bench-a"
    t_s, q1 = run.signal("slave_q1")
    np.testing.assert_allclose(t_s, np.arange(1000) / 1000.0, atol=1e-12)  # ns -> s rounding only
    np.testing.assert_array_equal(q1, np.arange(1000.0))
    assert [e["topic"] for e in run.events] == ["/events", "/validation/verdicts"]
    assert run.events[0]["text"] == "line 1 over-pressure" and run.events[0]["t_ns"] == T0_NS + 100 * MS
    assert {k: run.events[0][k] for k in ev} == ev  # foxglove.Log on /events, read back as the event
    assert run.events[1]["spec_ids"] == ["A2"] and run.events[1]["status"] == "inconclusive"
    assert np.isnan(run.events[1]["value"]) and run.events[1]["threshold"] == 0.0  # plain floats, defaults present
    windowed = read_run(path, ["/lines/pressure"], T0_NS, T0_NS + 500 * MS)
    assert list(windowed.topics) == ["/lines/pressure"] and len(windowed.topics["/lines/pressure"]) == 500
    assert [e["topic"] for e in windowed.events] == ["/events"]


def test_iter_blocks_covers_the_run_in_bounded_windows(write_run) -> None:
    path = write_run(ramp_frames(25_000), chunk_size=1 << 14)
    blocks = list(iter_blocks(path, block_ns=3_000 * MS))
    assert len(blocks) == 9
    for blk in blocks:
        t = blk.topics["/slave/actuators"].t_ns
        assert t[-1] - t[0] < 3_000 * MS
    q1 = np.concatenate([b.topics["/slave/actuators"].columns["q1_m"] for b in blocks])
    np.testing.assert_array_equal(q1, np.arange(25_000.0))
    with pytest.raises(ValueError, match="block_ns"):
        next(iter_blocks(path, block_ns=0))


def test_raw_messages_of_a_passthrough_channel(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=256)
        cid = w.add_channel("/rig/log", message_encoding="json", schema_name="", schema_encoding="", schema_data=b"")
        for i in range(50):
            w.write_message(cid, T0_NS + i * MS, b'{"i": %d}' % i)
        w.finish()
    got = list(read_raw_messages(path, "/rig/log", T0_NS + 10 * MS, T0_NS + 20 * MS))
    assert got == [(T0_NS + i * MS, b'{"i": %d}' % i) for i in range(10, 20)]
    with pytest.raises(ValueError, match="read_raw_messages"):
        read_topic(path, "/rig/log")


def test_foreign_layout_decodes_per_message(tmp_path: Path) -> None:
    """A rig's protobuf encoder drops zero fields: not the fixed layout, still decoded."""
    reg = registry()
    cls = reg.message_class("mrlab.ActuatorState")
    path = tmp_path / "rig.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        cid = w.add_channel(
            "/slave/actuators", message_encoding="protobuf", schema_name="mrlab.ActuatorState",
            schema_encoding="protobuf", schema_data=reg.schema_data("mrlab.ActuatorState"),
        )
        for i in range(20):
            w.write_message(cid, T0_NS + i, cls(q1_m=float(i), z_m=0.0).SerializeToString())
        w.finish()
    fr = read_topic(path, "/slave/actuators")
    np.testing.assert_array_equal(fr.columns["q1_m"], np.arange(20.0))
    np.testing.assert_array_equal(fr.columns["z_m"], np.zeros(20))


def test_files_without_indexes_are_read_by_scan(tmp_path: Path) -> None:
    reg = registry()
    cls = reg.message_class("mrlab.LinePressures")
    for name, kw in {"unchunked": dict(use_chunking=False), "no_index": dict(index_types=IndexType.NONE)}.items():
        path = tmp_path / f"{name}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, **kw)
            w.start("rig", "test")
            sid = w.register_schema("mrlab.LinePressures", "protobuf", reg.schema_data("mrlab.LinePressures"))
            cid = w.register_channel("/lines/pressure", "protobuf", sid)
            for i in range(30):
                w.add_message(cid, T0_NS + i * MS, cls(line1_pa=i + 1.0, line2_pa=2.0, line3_pa=3.0).SerializeToString(), T0_NS + i * MS)
            w.finish()
        assert not read_summary(path).indexed
        fr = read_topic(path, "/lines/pressure", T0_NS + 5 * MS, T0_NS + 8 * MS)
        np.testing.assert_array_equal(fr.columns["line1_pa"], [6.0, 7.0, 8.0])
        assert read_summary(path).channel("/lines/pressure").message_count == 30


def test_unregistered_protobuf_topic_decodes_with_the_files_own_schema(tmp_path: Path) -> None:
    reg = registry()
    cls = reg.message_class("mrlab.NeedleLoad")
    path = tmp_path / "rig.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        cid = w.add_channel("/rig/extra_load", message_encoding="protobuf", schema_name="mrlab.NeedleLoad",
                            schema_encoding="protobuf", schema_data=reg.schema_data("mrlab.NeedleLoad"))
        for i in range(5):
            w.write_message(cid, T0_NS + i, cls(force_n=i * 0.5).SerializeToString())
        w.finish()
    fr = read_topic(path, "/rig/extra_load")
    np.testing.assert_array_equal(fr.columns["force_n"], np.arange(5) * 0.5)  # 0.0 set explicitly: present
    assert fr.columns["force_n"].dtype == np.float64
    assert "deflection_m" not in fr.columns  # never set (proto3 optional): absent, not 0


def test_events_of_older_files_are_mrlab_event(tmp_path: Path) -> None:
    """Run files written before /events became foxglove.Log carry mrlab.Event: read as before."""
    reg = registry()
    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        cid = w.add_channel("/events", message_encoding="protobuf", schema_name="mrlab.Event", schema_encoding="protobuf",
                            schema_data=reg.schema_data("mrlab.Event"))
        w.write_message(cid, T0_NS, reg.message_class("mrlab.Event")(kind="annotation", text="mark", duration_s=2.0).SerializeToString())
        w.write_frames(ramp_frames(10))
        w.finish()
    [ev] = read_run(path).events
    assert (ev["kind"], ev["text"], ev["duration_s"]) == ("annotation", "mark", 2.0)
