"""The run MCAP files open in Rerun directly (its MCAP loader), besides the .rrd export."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from tests.replay.replay_helpers import rerun_cli, staircase_signals, with_events, write_run_mcap


@pytest.fixture
def run_mcap(tmp_path):
    return write_run_mcap(tmp_path / "run.mcap", with_events(staircase_signals(duration_s=3.0)))


def test_rerun_mcap_loader_reads_every_topic_with_every_message(run_mcap):
    from rerun.chunk import McapReader

    rows: Counter = Counter()
    for ch in McapReader(str(run_mcap)).stream():
        if not ch.is_static:
            rows[ch.entity_path] += ch.num_rows
    for topic in ("/slave/actuators", "/master/human/actuators", "/lines/pressure", "/needle/imu", "/controller/state"):
        assert rows[topic] == 3000, topic  # 3 s at 1 kHz, one row per message
    assert rows["/validation/verdicts"] == 2 and rows["/events"] == 1


def test_protobuf_channels_decode_to_typed_fields(run_mcap):
    from rerun.chunk import McapReader

    run = staircase_signals(duration_s=3.0)
    for ch in McapReader(str(run_mcap)).stream():
        if ch.entity_path == "/slave/actuators" and not ch.is_static:
            rb = ch.to_record_batch()
            msgs = rb.column("mrlab.ActuatorState:message").to_pylist()
            got = np.array([m[0]["q1_m"] for m in msgs])
            t = rb.column("message_log_time").to_numpy().astype("datetime64[ns]").astype(np.int64)
            expect = run.signal("slave_q1")[1]
            idx = np.round((t - run.t0_ns) / 1e6).astype(int)  # 1 kHz: sample index from the time
            np.testing.assert_array_equal(got, expect[idx])  # doubles survive bit for bit
            return
    pytest.fail("no /slave/actuators chunk")


def test_rerun_cli_checks_and_converts_the_mcap(run_mcap, tmp_path):
    check = rerun_cli("mcap", "check", str(run_mcap))
    assert check.returncode == 0, check.stderr
    assert "/slave/actuators" in check.stdout
    out = tmp_path / "raw.rrd"
    conv = rerun_cli("mcap", "convert", str(run_mcap), "-o", str(out))
    assert conv.returncode == 0, conv.stderr
    assert rerun_cli("rrd", "verify", str(out)).returncode == 0


def test_a_damaged_mcap_is_reported_not_loaded(run_mcap, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(run_mcap.read_bytes()[: run_mcap.stat().st_size // 3])  # truncated mid-chunk
    res = rerun_cli("mcap", "convert", str(bad), "-o", str(tmp_path / "bad.rrd"))
    check = rerun_cli("mcap", "check", str(bad))
    assert res.returncode != 0 or check.returncode != 0
