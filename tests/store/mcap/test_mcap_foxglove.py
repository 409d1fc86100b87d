"""Run files as Foxglove reads them: /events as foxglove.Log (schemas from the official
package), each event in the chunk of its time (no overlapping chunk time ranges), the
robot as FrameTransforms and a SceneUpdate; every file read by both readers."""

from __future__ import annotations

import numpy as np

from mrlab.schemas import registry
from mrlab.signals import RunSignals
from mrlab.store.mcap.foxglove import event_from_log, log_bytes, needle_quaternions
from mrlab.store.runfile import load_run, write_run
from tests.mcap_readers import assert_no_overlapping_chunks, both_readers

T0 = 1_700_000_000_000_000_000


def _run(n: int = 20_000, events: int = 5) -> RunSignals:
    t = np.arange(n) / 1000.0
    run = RunSignals.from_flat(t, {"slave_q1": np.sin(t) * 1e-3, "slave_q2": np.cos(t) * 1e-3, "line1": t * 10},
                               t0_ns=T0, metadata={"rig": "r"})
    run.events = [{"topic": "/events", "t_ns": T0 + int(k * (n / events) * 1e6), "kind": "protocol", "severity": "info",
                   "text": f"step {k}", "duration_s": 0.5 * k, "source": "simulator"} for k in range(events)]
    return run


def test_events_are_foxglove_log_in_the_chunk_of_their_time(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        write_run(_run(), f, threads=1)
    got = both_readers(path)  # asserts no two chunks overlap
    assert len(got["chunks"]) >= 2  # events at 0-16 s fall in both
    assert got["channels"]["/events"]["schema"] == "foxglove.Log" and got["channels"]["/events"]["count"] == 5
    if "first" in got:
        first = got["first"]["/events"]
        assert first["message"] == "step 0" and first["name"] == "simulator/protocol" and first["level"] == 2
    back = load_run(path)
    assert [(e["text"], e["duration_s"], e["kind"], e["source"]) for e in back.events] == [
        (f"step {k}", 0.5 * k, "protocol", "simulator") for k in range(5)]


def test_queued_messages_merge_in_time_order_across_writes(tmp_path) -> None:
    """queue_message before, between and after sample writes: every message in log-time
    order in the file, chunks disjoint, late ones flushed at finish."""
    from mcap.reader import make_reader

    from mrlab.signals import TopicFrame
    from mrlab.store.mcap.writer import RunMcapWriter

    path = tmp_path / "q.mcap"
    t = T0 + np.arange(6000, dtype=np.int64) * 1_000_000
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=1 << 12, block_samples=500)
        ev = w.register_topic("/events")
        for k in (-1, 0, 2500, 2500, 5999, 9000):
            w.queue_message(ev, int(T0 + k * 1_000_000), log_bytes(0, {"text": str(k)}))
        w.write_frames({"/slave/actuators": TopicFrame(t[:3000], {"q1_m": np.zeros(3000)})})
        w.write_frames({"/slave/actuators": TopicFrame(t[3000:], {"q1_m": np.ones(3000)})})
        w.finish()
    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        times = [m.log_time for _, _, m in r.iter_messages(log_time_order=False)]
        assert times == sorted(times) and len(times) == 6006
        assert_no_overlapping_chunks([(c.message_start_time, c.message_end_time) for c in r.get_summary().chunk_indexes])
    both_readers(path)


def test_log_round_trip_and_needle_rotation() -> None:
    cls = registry().message_class("foxglove.Log")
    for ev in ({"kind": "fault", "severity": "error", "text": "over (for a while)", "duration_s": 0.0, "source": "rig/a"},
               {"kind": "", "severity": "warning", "text": "x", "duration_s": 1e-3, "source": ""}):
        assert event_from_log(cls.FromString(log_bytes(5, ev))) == ev
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[0] = [0, 0, -1]  # straight down: the fixed axis
    q = needle_quaternions(d)
    x, y, z, w = q.T
    # R(q) e_z = third column of the rotation matrix
    col = np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    np.testing.assert_allclose(col, d, atol=1e-12)


def test_foxglove_view_adds_verdicts_and_the_robot(tmp_path) -> None:
    """The downloaded view: the run copied whole, verdicts of the sidecar and the robot
    (/tf, /robot/scene) merged in at their times; both readers; cached by content."""
    from mrlab.store.mcap.foxview import POSE_RATE_HZ, cached_view

    n = 10_000  # 10 s at 1 kHz
    t = np.arange(n) / 1000.0
    run = RunSignals.from_flat(t, {"slave_q1": 5e-3 * np.sin(t), "slave_q2": 5e-3 * np.cos(t), "slave_z": 0.01 * t / t[-1]},
                               t0_ns=T0)
    mcap, side = tmp_path / "run.mcap", tmp_path / "run.verdicts.mcap"
    with open(mcap, "wb") as f:
        write_run(run, f, threads=1)
    verdicts = RunSignals(t0_ns=T0)
    verdicts.events = [{"topic": "/validation/verdicts", "t_ns": T0 + k * 2_000_000_000, "check_id": f"c{k}", "status": "pass",
                        "spec_ids": ["A1"], "value": 1.0} for k in range(4)]
    with open(side, "wb") as f:
        write_run(verdicts, f, threads=1)
    out = cached_view("r1", mcap, tmp_path / "cache", verdicts_path=side, verdicts=True, robot=True)
    got = both_readers(out)
    ch = got["channels"]
    poses = int(round(10 * POSE_RATE_HZ))
    assert ch["/slave/actuators"]["count"] == n and ch["/validation/verdicts"]["count"] == 4
    assert abs(ch["/tf"]["count"] - poses) <= 1 and ch["/robot/scene"]["count"] == ch["/tf"]["count"]
    assert ch["/tf"]["schema"] == "foxglove.FrameTransforms" and ch["/robot/scene"]["schema"] == "foxglove.SceneUpdate"
    if "first" in got:
        tf = got["first"]["/tf"]["transforms"]
        assert [(x["parent_frame_id"], x["child_frame_id"]) for x in tf] == [("world", "pivot"), ("pivot", "needle_tip")]
        ent = got["first"]["/robot/scene"]["entities"][0]
        assert ent["id"] == "robot" and len(ent["lines"]) == 6 and len(ent["spheres"]) == 2
    back = load_run(out)
    assert [e["check_id"] for e in back.events] == ["c0", "c1", "c2", "c3"]
    np.testing.assert_array_equal(back.topics["/slave/actuators"].columns["q1_m"], run.topics["/slave/actuators"].columns["q1_m"])
    again = cached_view("r1", mcap, tmp_path / "cache", verdicts_path=side, verdicts=True, robot=True)
    assert again == out and len(list((tmp_path / "cache").iterdir())) == 1
    plain = cached_view("r1", mcap, tmp_path / "cache", verdicts_path=side, verdicts=False, robot=False)
    assert set(both_readers(plain)["channels"]) == {"/slave/actuators"}
