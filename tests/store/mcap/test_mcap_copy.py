"""rewrite(): a rig-written MCAP becomes a run MCAP with every record kept; registry
topics are checked (message name + encoding), unknown channels pass through."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.writer import Writer as ProtobufWriter

from mrlab.errors import CorruptMcap
from mrlab.schemas import registry
from mrlab.store.mcap.copy import rewrite
from mrlab.store.mcap.reader import read_summary, read_topic
from mrlab.store.mcap.writer import RunMcapWriter
from tests.store.mcap.mcap_samples import T0_NS

MS = 1_000_000


def _rig_file(path: Path, n: int = 500) -> None:
    reg = registry()
    Act, Lines = reg.message_class("mrlab.ActuatorState"), reg.message_class("mrlab.LinePressures")
    with open(path, "wb") as f:
        w = ProtobufWriter(f, chunk_size=4096)
        for i in range(n):
            t = T0_NS + i * MS
            w.write_message("/slave/actuators", Act(q1_m=i * 1e-3, q2_m=0.0, z_m=-i * 1e-3), log_time=t, publish_time=t - 5, sequence=i)
            if i % 10 == 0:
                w.write_message("/lines/pressure", Lines(line1_pa=1e5 + i, line2_pa=2e5, line3_pa=3e5), log_time=t, publish_time=t, sequence=i // 10)
        w.add_metadata("rig", {"name": "bench-a", "firmware": "1.2"})
        w.add_attachment(T0_NS, T0_NS, "calibration.json", "application/json", b'{"gain": 2}')
        raw = w._writer  # the underlying mcap Writer: a foreign, schemaless JSON channel
        raw.add_message(raw.register_channel("/rig/diag", "json", 0), T0_NS, b'{"ok": true}', T0_NS)
        w.finish()


def _messages(path: Path) -> list[tuple]:
    with open(path, "rb") as f:
        return sorted((c.topic, m.log_time, m.publish_time, m.sequence, m.data) for _, c, m in make_reader(f).iter_messages())


def test_rig_file_is_copied_whole(tmp_path: Path) -> None:
    src, dst = tmp_path / "rig.mcap", tmp_path / "run.mcap"
    _rig_file(src)
    with open(dst, "wb") as f:
        w = RunMcapWriter(f)
        report = rewrite(src, w)
        w.finish()
    assert report.problems == []
    assert report.unknown_topics == ["/rig/diag"]
    assert report.topics == ["/lines/pressure", "/rig/diag", "/slave/actuators"]
    assert report.messages == 500 + 50 + 1 and report.attachments == 1 and report.metadata == 1
    assert _messages(dst) == _messages(src)  # times, sequence and bytes kept
    s = read_summary(dst)
    assert s.indexed and s.channel("/slave/actuators").schema_name == "mrlab.ActuatorState"
    assert dict(s.metadata)["rig"] == {"name": "bench-a", "firmware": "1.2"}
    with open(dst, "rb") as f:
        [att] = list(make_reader(f).iter_attachments())
    assert (att.name, att.data) == ("calibration.json", b'{"gain": 2}')
    fr = read_topic(dst, "/slave/actuators")  # protobuf drops q2_m = 0: per-message decode
    np.testing.assert_allclose(fr.columns["q1_m"], np.arange(500) * 1e-3, rtol=0, atol=0)
    np.testing.assert_array_equal(fr.columns["q2_m"], np.zeros(500))


def test_registry_mismatches_are_reported_not_hidden(tmp_path: Path) -> None:
    src, dst = tmp_path / "rig.mcap", tmp_path / "run.mcap"
    with open(src, "wb") as f:
        w = Writer(f)
        w.start("", "rig")
        sid = w.register_schema("rig.Pose", "jsonschema", b"{}")
        cid = w.register_channel("/slave/actuators", "json", sid)
        w.add_message(cid, T0_NS, b'{"q1": 1}', T0_NS)
        w.finish()
    with open(dst, "wb") as f:
        rw = RunMcapWriter(f)
        report = rewrite(src, rw)
        rw.finish()
    assert len(report.problems) == 1
    assert "/slave/actuators" in report.problems[0] and "rig.Pose" in report.problems[0] and "mrlab.ActuatorState" in report.problems[0]
    assert _messages(dst) == _messages(src)  # kept as it is; the caller decides
    with open(dst, "wb") as f:
        rw = RunMcapWriter(f)
        assert rewrite(src, rw, registry_check=False).problems == []


def test_damaged_source_is_refused_with_the_reason(tmp_path: Path) -> None:
    src = tmp_path / "rig.mcap"
    _rig_file(src)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[:-100])
    with open(tmp_path / "run.mcap", "wb") as f:
        with pytest.raises(CorruptMcap, match="truncated"):
            rewrite(cut, RunMcapWriter(f))
